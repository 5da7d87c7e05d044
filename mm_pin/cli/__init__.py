"""The ``mm-pin`` command line, a thin layer over the library.

Every command prints one clear line and exits non-zero on bad input; package errors are
never shown as tracebacks. Commands, one module each: ``info`` (:mod:`mm_pin.cli.info`),
``simulate`` (:mod:`mm_pin.cli.simulate`), ``compare`` (:mod:`mm_pin.cli.compare`),
``tune`` (:mod:`mm_pin.cli.tune`), ``margins`` (:mod:`mm_pin.cli.margins`) and ``view``
(:mod:`mm_pin.cli.view`); what they share is in :mod:`mm_pin.cli.common` and
:mod:`mm_pin.cli.progress`, the parser and the entry point :func:`main` in
:mod:`mm_pin.cli.program`. ``simulate``, ``compare`` and ``margins`` read gains, robot and
scenario from ``--config FILE.toml`` (:mod:`mm_pin.experiments.config`); flags given on
the command line override the file.

Run it as ``mm-pin ...`` or ``python -m mm_pin.cli ...``.
"""

from __future__ import annotations

from mm_pin.cli.program import build_parser, main
from mm_pin.cli.progress import Progress, progress_enabled
from mm_pin.cli.simulate import LiveSession

__all__ = ["LiveSession", "Progress", "build_parser", "main", "progress_enabled"]
