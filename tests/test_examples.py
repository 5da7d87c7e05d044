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


def test_replay_to_html_writes_one_page_and_never_overwrites_it(tmp_path: Path) -> None:
    page = tmp_path / "replay.html"
    command = [sys.executable, str(EXAMPLES / "replay_html.py"), str(page), "--duration", "0.5"]
    first = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert first.returncode == 0, first.stderr
    assert "RAC-AFC: completed" in first.stdout and "RAC-PIAFC: completed" in first.stdout
    text = page.read_text(encoding="utf-8")
    assert "<html>" in text and "</html>" in text and "http://" not in text.split("<body>")[0]
    again = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert again.returncode == 2 and "exists" in again.stderr and "--force" in again.stderr
    assert page.read_text(encoding="utf-8") == text


def test_your_own_law_compared_with_the_built_ins_tabulated_and_plotted(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    command = [sys.executable, str(EXAMPLES / "compare_own_law.py"), "--out", str(out), "--duration", "1"]
    first = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert first.returncode == 0, first.stderr
    rows = [line.split("|")[1].strip() for line in first.stdout.splitlines() if line.startswith("| ")][1:]
    assert rows == ["sliding-mode", "rac-piafc", "computed-torque"]
    written = sorted(p.name for p in out.iterdir())
    assert written == [
        "computed-torque_vibration.npz",
        "rac-piafc_vibration.npz",
        "sliding-mode_vibration.npz",
        "tip_error.png",
    ]
    png = (out / "tip_error.png").read_bytes()
    assert png.startswith(b"\x89PNG")
    again = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert again.returncode == 2 and "exists" in again.stderr
    assert (out / "tip_error.png").read_bytes() == png
