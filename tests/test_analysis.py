"""The stability analysis scripts run as a user runs them (quick modes)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_margins_script_reports_paper_gains_unstable_and_tuned_stable() -> None:
    out = subprocess.run(
        [sys.executable, str(ROOT / "analysis" / "margins.py"), "--json"], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    records = {(r["law"], r["gains"]): r for r in json.loads(out.stdout)}
    for law in ("rac", "rac-afc", "rac-piafc"):
        assert records[(law, "paper")]["stable"] is False
        assert records[(law, "tuned")]["stable"] is True
    afc = records[("rac-afc", "tuned")]
    assert len(afc["loops"]) == 4 and afc["critical_loop"] in {m["actuator"] for m in afc["loops"]}
    assert 0 < afc["disk_margin"] < 2


def test_stability_map_script_writes_pngs(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, str(ROOT / "analysis" / "stability_map.py"), "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert sorted(p.name for p in tmp_path.glob("*.png")) == [
        "map_inertia_filter_joints.png",
        "map_inertia_filter_wheels.png",
        "map_piafc_joints.png",
        "map_piafc_wheels.png",
    ]


def test_analysis_scripts_do_not_overwrite_without_force(tmp_path: Path) -> None:
    (tmp_path / "keep.md").write_text("a user's file")
    out = subprocess.run(
        [sys.executable, str(ROOT / "analysis" / "stability_map.py"), "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode != 0 and "already holds results" in out.stderr
    assert (tmp_path / "keep.md").read_text() == "a user's file"
    assert not list(tmp_path.glob("*.png"))


def test_the_real_robot_robustness_script_shows_the_certificate_capping_the_disk_margin() -> None:
    """docs/design.md's reading: the disk margin grows with IN, the certificate stops it at x 1, x 3 is unstable."""
    import re

    script = ROOT / "analysis" / "tune_robustness_real.py"
    out = subprocess.run([sys.executable, str(script), "--samples", "2"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    rows = dict(re.findall(r"x ([\d.]+): gain margin [\d.]+, (.*)", out.stdout))
    margins = [float(re.match(r"disk margin ([\d.]+)", rows[s])[1]) for s in ("0.5", "1", "1.5", "2")]  # type: ignore[index]
    assert margins == sorted(margins) and margins[0] > 0
    assert abs(margins[1] / margins[0] - 2.0) < 0.1  # in proportion to IN
    assert rows["3"] == "not stable"
    assert "x 1: gain margin 1.000" in out.stdout
