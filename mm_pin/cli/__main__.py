"""``python -m mm_pin.cli ...``: the ``mm-pin`` command."""

import sys

from mm_pin.cli import main

sys.exit(main())
