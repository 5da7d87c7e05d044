"""The runnable examples of examples/ run as a user runs them, and print what the docs say."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_margins_of_three_inertias(tmp_path: Path) -> None:
    """The paper's IN is unstable; the tuned one has docs/stability.md's disk margin 0.35; the certified is stable."""
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / "margins.py")], capture_output=True, text=True, cwd=tmp_path, timeout=600
    )
    assert out.returncode == 0, out.stderr
    rows = {line.split()[0]: line for line in out.stdout.splitlines()[1:]}
    assert set(rows) == {"paper", "tuned", "certified"}
    assert rows["paper"].split()[1] == "unstable" and "no margin" in rows["paper"]
    for name in ("tuned", "certified"):
        assert rows[name].split()[1] == "stable" and "arm_joint_2" in rows[name]
    disk = {name: float(rows[name].split()[3]) for name in ("tuned", "certified")}
    assert round(disk["tuned"], 2) == 0.35
    assert 0 < disk["certified"] < disk["tuned"]
    assert re.search(r"scaled by [0-9.e+-]+ to [0-9.e+-]+$", rows["tuned"])
