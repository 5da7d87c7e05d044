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
