"""End-to-end: the mm-pin command as a user runs it (subprocesses)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

MM_PIN = [sys.executable, "-m", "mm_pin.cli"]


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*MM_PIN, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_help_on_every_command() -> None:
    for cmd in ([], ["info"], ["simulate"], ["compare"]):
        out = run(*cmd, "--help")
        assert out.returncode == 0, out.stderr
        assert "usage: mm-pin" in out.stdout


def test_info_prints_the_urdf_parameters() -> None:
    out = run("info")
    assert out.returncode == 0
    assert "wheel radius r = 0.11 m" in out.stdout and "reduced inertia" in out.stdout


def test_simulate_save_and_refuse_overwrite(tmp_path: Path) -> None:
    target = tmp_path / "run.npz"
    out = run(
        "simulate", "--controller", "rac-piafc", "--disturbance", "vibration", "--duration", "2", "-o", str(target)
    )
    assert out.returncode == 0, out.stderr
    assert target.is_file() and "saved" in out.stdout
    again = run("simulate", "--duration", "1", "-o", str(target))
    assert again.returncode != 0
    assert "exists" in again.stderr and "Traceback" not in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1


def test_compare_json_records() -> None:
    out = run("compare", "--json", "--quick", "--controllers", "rac", "rac-afc", "--disturbances", "none", "vibration")
    assert out.returncode == 0, out.stderr
    records = json.loads(out.stdout)
    assert len(records) == 4
    keys = {
        "controller",
        "disturbance",
        "tip_error_mean_m",
        "tip_error_rms_m",
        "tip_error_max_m",
        "F_error_mean_m",
        "F_error_max_m",
        "peak_torque_Nm",
        "diverged",
    }
    for r in records:
        assert keys <= set(r)
        assert r["diverged"] is False
    assert {(r["controller"], r["disturbance"]) for r in records} == {
        ("rac", "none"),
        ("rac", "vibration"),
        ("rac-afc", "none"),
        ("rac-afc", "vibration"),
    }


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["simulate", "--controller", "bogus", "--duration", "1"], "unknown controller 'bogus'"),
        (["simulate", "--duration", "-3"], "expected a positive number"),
        (["compare", "--disturbances", "earthquake"], "unknown disturbance"),
        (["compare", "--gains", "magic"], "unknown gain set"),
    ],
)
def test_bad_input_gives_one_line_and_nonzero_exit(args: list[str], message: str) -> None:
    out = run(*args)
    assert out.returncode != 0
    assert message in out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize(
    "script",
    [["analysis/paper_figures.py", "--quick"], ["analysis/tune_in.py"], ["analysis/piafc_conditions.py", "--quick"]],
)
def test_analysis_scripts_run_in_quick_mode(script: list[str], tmp_path: Path) -> None:
    root = Path(__file__).resolve().parents[1]
    args = [sys.executable, str(root / script[0]), *script[1:]]
    if script[0] != "analysis/tune_in.py":
        args += ["--out", str(tmp_path / "out")]
    out = subprocess.run(args, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    if script[0] == "analysis/paper_figures.py":
        assert (tmp_path / "out" / "fig8_vibration.png").is_file()
        assert (tmp_path / "out" / "metrics.md").is_file()
    if script[0] == "analysis/tune_in.py":
        assert "tuned IN = [0.3, 0.3, 0.08, 0.01]" in out.stdout
