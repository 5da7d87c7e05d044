"""End-to-end: the mm-pin command as a user runs it (subprocesses), plus its progress and live helpers."""

from __future__ import annotations

import base64
import dataclasses
import fcntl
import io
import json
import os
import pty
import re
import select
import signal
import struct
import subprocess
import sys
import termios
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mm_pin.model.robot import packaged_urdf_path

MM_PIN = [sys.executable, "-m", "mm_pin.cli"]


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*MM_PIN, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def run_many(commands: list[list[str]], cwd: Path | None = None) -> list[subprocess.CompletedProcess[str]]:
    """Run several mm-pin commands at once (independent processes, to use every core)."""
    procs = [
        subprocess.Popen([*MM_PIN, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd)
        for args in commands
    ]
    done = []
    for args, proc in zip(commands, procs, strict=True):
        stdout, stderr = proc.communicate(timeout=300)
        done.append(subprocess.CompletedProcess([*MM_PIN, *args], proc.returncode, stdout, stderr))
    return done


def assert_one_line_error(out: subprocess.CompletedProcess[str], message: str) -> None:
    assert out.returncode != 0, out.stdout
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert message in lines[0], out.stderr


def html_commands(html: str) -> list[dict[str, Any]]:
    """The meshcat commands embedded in a static HTML export."""
    import umsgpack  # a meshcat dependency

    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', html)
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]


def test_help_on_every_command() -> None:
    commands = ([], ["info"], ["simulate"], ["compare"], ["view"])
    outs = run_many([[*cmd, "--help"] for cmd in commands])
    for cmd, out in zip(commands, outs, strict=True):
        assert out.returncode == 0, out.stderr
        assert out.stdout.startswith(f"usage: mm-pin {' '.join(cmd)}".rstrip()), out.stdout
    assert "--config FILE.toml" in outs[2].stdout and "--config FILE.toml" in outs[3].stdout
    assert "--live" in outs[2].stdout and "--html OUT.html" in outs[4].stdout


def test_info_prints_the_urdf_parameters() -> None:
    out = run("info")
    assert out.returncode == 0
    assert "wheel_right_joint (right): r = 0.11 m, track 2b = 0.8 m" in out.stdout and "reduced inertia" in out.stdout
    urdf = ET.fromstring(packaged_urdf_path().read_text())
    total = sum(float(str(m.get("value"))) for m in urdf.iter("mass"))  # the file's own masses
    assert f"mass {total:.6g} kg" in out.stdout
    assert "simulation loop: compiled" in out.stdout


def test_simulate_save_and_refuse_overwrite(tmp_path: Path) -> None:
    target = tmp_path / "run.npz"
    out = run(
        "simulate", "--controller", "rac-piafc", "--disturbance", "vibration", "--duration", "2", "-o", str(target)
    )
    assert out.returncode == 0, out.stderr
    assert target.is_file() and "saved" in out.stdout
    again = run("simulate", "--duration", "1", "-o", str(tmp_path / "run"))  # .npz is appended, so it exists
    assert_one_line_error(again, "exists; pass --force")


def test_simulate_on_either_loop_prints_the_same_errors(tmp_path: Path) -> None:
    args = ("simulate", "--controller", "rac-piafc", "--disturbance", "vibration", "--duration", "1.5")
    outs = run_many([[*args, "--backend", backend] for backend in ("native", "python")])
    for out in outs:
        assert out.returncode == 0, out.stderr
    native, python = ([line for line in out.stdout.splitlines() if "error" in line] for out in outs)
    assert native and native == python


def test_end_to_end_simulate_view_compare(tmp_path: Path) -> None:
    """simulate -o run.npz -> view run.npz --html out.html -> compare --json --quick, as a user would."""
    sim = run(
        "simulate",
        "--controller",
        "rac-afc",
        "--disturbance",
        "vibration",
        "--duration",
        "1",
        "-o",
        "run.npz",
        cwd=tmp_path,
    )
    assert sim.returncode == 0, sim.stderr
    # no progress bar off a terminal; the one line says that the paper's start is not one a robot can make
    assert sim.stderr.startswith("mm-pin: warning: the run is physical only until t = 0.000 s")
    assert sim.stderr.count("\n") == 1
    assert "controller rac-afc: 1001 samples" in sim.stdout and "saved run.npz" in sim.stdout
    assert "(physical until 0.000 s)" in sim.stdout and "least normal load" in sim.stdout

    view = run("view", "run.npz", "--html", "out.html", "--speed", "4", cwd=tmp_path)
    assert view.returncode == 0, view.stderr
    assert view.stderr == ""
    assert "saved out.html: 1 run(s) at speed x4, with the paper's reference paths" in view.stdout
    html = (tmp_path / "out.html").read_text()
    assert "<script src=" not in html  # self-contained
    commands = html_commands(html)
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert "/meshcat/mm_pin/run/visuals/tip_0" in objects  # the robot, named after the file
    assert {"/meshcat/mm_pin/reference/F", "/meshcat/mm_pin/reference/tip"} <= objects
    assert {"/meshcat/mm_pin/run/traces/F", "/meshcat/mm_pin/run/traces/tip"} <= objects
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1
    clip = animations[0]["animations"][0]["clip"]
    assert clip["fps"] == 30 and len(clip["tracks"][0]["keys"]) == 8  # 1 s at x4, 30 fps: floor(7.5) + 1

    before = (tmp_path / "out.html").stat().st_mtime_ns
    again = run("view", "run.npz", "--html", "out.html", cwd=tmp_path)
    assert_one_line_error(again, "'out.html' exists; pass --force to replace it")
    assert (tmp_path / "out.html").stat().st_mtime_ns == before
    forced = run("view", "run.npz", "run.npz", "--html", "out.html", "--force", cwd=tmp_path)
    assert forced.returncode == 0, forced.stderr
    assert "2 run(s)" in forced.stdout  # the same file twice: distinct names 0_run, 1_run

    cmp_ = run("compare", "--json", "--quick", "--controllers", "rac-afc", "--disturbances", "vibration", cwd=tmp_path)
    assert cmp_.returncode == 0, cmp_.stderr
    (record,) = json.loads(cmp_.stdout)
    assert (record["controller"], record["disturbance"], record["diverged"]) == ("rac-afc", "vibration", False)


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


def test_config_file_and_flags_that_override_it(tmp_path: Path) -> None:
    (tmp_path / "cfg.toml").write_text(
        '[gains]\nIN_I = [0.1, 0.1, 0.3, 0.3]\n\n[scenario]\ndisturbance = "vibration"\nduration = 3.0\n'
    )
    out = run("simulate", "--config", "cfg.toml", "--duration", "0.5", "-o", "cfg_run", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    from mm_pin.sim.simulator import SimResult

    meta = SimResult.load(tmp_path / "cfg_run.npz").metadata
    assert meta["scenario"] == "vibration"  # from the file
    assert meta["gains"] == "tuned+cfg.toml"  # from the file
    assert meta["duration"] == 0.5  # the flag wins over the file's 3.0


def test_compare_out_refuses_existing_files_before_any_run(tmp_path: Path) -> None:
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    (out_dir / "fig7_no_disturbance.png").write_bytes(b"mine")
    out = run("compare", "--quick", "--controllers", "rac", "--disturbances", "none", "--out", str(out_dir))
    assert_one_line_error(out, "fig7_no_disturbance.png' exists; pass --force")
    assert out.stdout == ""  # refused before any run: no table, no run's line
    assert sorted(p.name for p in out_dir.iterdir()) == ["fig7_no_disturbance.png"]  # nothing written
    assert (out_dir / "fig7_no_disturbance.png").read_bytes() == b"mine"


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("bad")
    (folder / "malformed.toml").write_text("[gains\nIN = [0.3, 0.3]\n")
    (folder / "unknown_key.toml").write_text("[gains]\nKq = [1, 2, 3, 4, 5]\n")
    (folder / "short_IN.toml").write_text("[gains]\nIN = [0.3, 0.3, 0.08]\n")
    (folder / "corrupt.npz").write_bytes(b"PK\x03\x04 this is not a zip archive")
    np.savez(folder / "foreign.npz", x=np.zeros(3))
    return folder


BAD_INPUTS = [
    (["simulate", "--controller", "bogus", "--duration", "1"], "unknown controller 'bogus'"),
    (["simulate", "--duration", "-3"], "expected a positive number, got '-3'"),
    (["compare", "--controllers", "rac", "bogus"], "unknown controller 'bogus'"),
    (["compare", "--disturbances", "earthquake"], "unknown disturbance"),
    (["compare", "--gains", "magic"], "unknown gain set"),
    (["simulate", "--config", "malformed.toml"], "'malformed.toml' is not valid TOML: Expected ']'"),
    (["compare", "--config", "unknown_key.toml"], "unknown config key [gains].Kq (did you mean Kp?); valid keys"),
    (["simulate", "--config", "short_IN.toml"], "[gains].IN has 3 values, expected 4 (wheel_left, wheel_right"),
    (["simulate", "--config", "missing.toml"], "config file 'missing.toml' does not exist"),
    (["view", "missing.npz", "--html", "x.html"], "result file 'missing.npz' does not exist"),
    (["view", "corrupt.npz", "--html", "x.html"], "'corrupt.npz' is not a readable mm_pin result"),
    (["view", "foreign.npz"], "'foreign.npz' is not a readable mm_pin result"),
    (["view", "corrupt.npz", "--html", "no/such/folder/x.html"], "folder 'no/such/folder' does not exist"),
    (["view", "corrupt.npz", "--speed", "0"], "expected a positive number, got '0'"),
    (["simulate", "--duration", "1", "-o", "no/such/folder/run.npz"], "folder 'no/such/folder' does not exist"),
    (["simulate", "--urdf", "nope.urdf", "--duration", "1"], "URDF file 'nope.urdf' does not exist"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
]


def test_bad_input_gives_one_line_and_nonzero_exit(bad_files: Path) -> None:
    """Each bad input: a non-zero exit and exactly one line on stderr, never a traceback."""
    outs = run_many([args for args, _ in BAD_INPUTS], cwd=bad_files)
    for (args, message), out in zip(BAD_INPUTS, outs, strict=True):
        assert out.returncode == 2, (args, out.stderr)
        assert "Traceback" not in out.stderr, (args, out.stderr)
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], (args, out.stderr)
        assert lines[0].startswith("mm-pin"), (args, out.stderr)
    assert not (bad_files / "x.html").exists()


def test_live_view_streams_to_a_loopback_server() -> None:
    out = run("simulate", "--live", "--no-wait", "--duration", "0.3", "--quiet")
    assert out.returncode == 0, out.stderr
    assert re.search(r"^meshcat viewer at http://127\.0\.0\.1:\d+/static/$", out.stdout, re.M), out.stdout
    assert "controller rac-piafc: 301 samples" in out.stdout
    assert [line for line in out.stderr.splitlines() if "warning" in line and "physical only until" not in line] == []


def _sigint_default() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_progress_bar_on_a_terminal_and_ctrl_c() -> None:
    """On a terminal (here a pty) a run longer than a second draws a tqdm bar; Ctrl-C stops it in one line."""
    main_fd, child_fd = pty.openpty()
    fcntl.ioctl(child_fd, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    # The Python loop: the compiled one would finish 120 s before the bar's first second.
    cmd = [*MM_PIN, "simulate", "--duration", "120", "--backend", "python"]
    # Ctrl-C's default action in the child, as on a terminal: a job started in the background by a shell
    # without job control (``(make test &)``) inherits SIGINT ignored, and the run would rightly go on.
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=child_fd, preexec_fn=_sigint_default)
    os.close(child_fd)
    seen, interrupted = b"", False
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        ready, _, _ = select.select([main_fd], [], [], 0.2)
        if ready:
            try:
                chunk = os.read(main_fd, 65536)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            seen += chunk
        if not interrupted and b"s simulated" in seen:
            proc.send_signal(signal.SIGINT)  # what Ctrl-C does
            interrupted = True
    proc.communicate(timeout=60)
    os.close(main_fd)
    text = seen.decode("utf-8", "replace")
    assert interrupted, text[-500:]
    assert re.search(r"rac-piafc / none:\s+\d+%\|.*\| [\d.]+/120\.0 s simulated", text), text[-500:]
    assert proc.returncode == 130
    assert text.rstrip().splitlines()[-1].endswith("mm-pin: interrupted")
    assert "Traceback" not in text


# ---------------------------------------------------------------------------- in-process helpers
class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_is_silent_when_quiet_or_off_a_terminal() -> None:
    from mm_pin.cli import progress_enabled

    assert progress_enabled(False, _Tty())
    assert not progress_enabled(True, _Tty())
    assert not progress_enabled(False, io.StringIO())
    assert not progress_enabled(False, object())  # type: ignore[arg-type]


def test_progress_follows_consecutive_runs() -> None:
    from mm_pin.cli import Progress

    stream = _Tty()
    progress = Progress([2.0, 1.0], "compare", file=stream, delay=0.0)
    for t in np.arange(0.0, 2.0, 0.1):
        progress(float(t))
    assert progress.bar.n == pytest.approx(1.9)
    for t in (0.0, 0.5, 1.0):  # the second run starts again at t = 0
        progress(t)
    assert progress.bar.n == pytest.approx(3.0)
    progress.close()
    drawn = stream.getvalue()
    assert drawn.startswith("\rcompare:") and drawn.endswith("\r")  # drawn (no delay here), then cleared


@pytest.fixture(scope="module")
def short_scenario() -> Any:
    from mm_pin.experiments.scenarios import PAPER_SCENARIOS

    return dataclasses.replace(PAPER_SCENARIOS["vibration"], duration=0.3, settle=0.1)


def test_live_session_on_an_offline_viewer(robot: Any, short_scenario: Any) -> None:
    from mm_pin.cli import LiveSession
    from mm_pin.experiments.compare import run_one
    from mm_pin.experiments.scenarios import paper_initial_state
    from mm_pin.viz import create_viewer

    viewer = create_viewer(offline=True)
    q0 = paper_initial_state(robot)[0]
    session = LiveSession(robot, short_scenario, q0, wait=True, viewer=viewer)  # stdin is no terminal: no wait
    assert session.live.n_sent == 1  # the start pose, before the run
    run_one(robot, "rac-afc", short_scenario, callback=session, callback_every=10)
    session.flush()
    assert session.live.n_offered == 32 and session.live.n_sent >= 2 and not session.stopped
    scene = viewer.window.scene()
    assert "/meshcat/mm_pin/reference/F" in scene and "/meshcat/mm_pin/live/traces/tip" in scene
    session.close()  # nothing to stop for a viewer passed in


def test_live_session_stops_streaming_when_the_server_stops_answering(
    robot: Any, short_scenario: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    import zmq

    from mm_pin.cli import LiveSession
    from mm_pin.experiments.scenarios import paper_initial_state
    from mm_pin.viz import create_viewer

    session = LiveSession(
        robot, short_scenario, paper_initial_state(robot)[0], wait=False, viewer=create_viewer(offline=True)
    )
    calls = []

    def dead(t: float, q: Any) -> None:
        calls.append(t)
        raise zmq.Again()

    session.live = dead  # type: ignore[assignment]
    session(0.0, np.zeros(7))
    session(0.1, np.zeros(7))
    assert session.stopped and calls == [0.0]
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mm-pin: warning: the meshcat server stopped answering")


@pytest.mark.parametrize(
    "script",
    [
        ["analysis/paper_figures.py", "--quick"],
        ["analysis/tune_in.py"],
        ["analysis/piafc_conditions.py", "--quick"],
        ["analysis/feasibility.py", "--quick", "--plants", "rolling"],
    ],
)
def test_analysis_scripts_run_in_quick_mode(script: list[str], tmp_path: Path) -> None:
    root = Path(__file__).resolve().parents[1]
    args = [sys.executable, str(root / script[0]), *script[1:]]
    if script[0] not in ("analysis/tune_in.py", "analysis/feasibility.py"):
        args += ["--out", str(tmp_path / "out")]
    out = subprocess.run(args, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    if script[0] == "analysis/paper_figures.py":
        assert (tmp_path / "out" / "fig8_vibration.png").is_file()
        assert (tmp_path / "out" / "metrics.md").is_file()
    if script[0] == "analysis/tune_in.py":
        assert "tuned IN = [0.3, 0.3, 0.08, 0.01]" in out.stdout
    if script[0] == "analysis/feasibility.py":
        ramped = [line for line in out.stdout.splitlines() if "| ramped |" in line]
        assert len(ramped) == 5 and all("| 100.0 |" in line for line in ramped)  # valid throughout, every law


def test_margins_json_and_bad_controller() -> None:
    out = run("margins", "--json", "--controllers", "rac-afc", "--gains", "tuned", "paper")
    assert out.returncode == 0, out.stderr
    records = json.loads(out.stdout)
    assert [(r["law"], r["gains"], r["stable"]) for r in records] == [
        ("rac-afc", "tuned", True),
        ("rac-afc", "paper", False),
    ]
    assert {"disk_margin", "sensitivity_peak", "critical_loop", "loops"} <= set(records[0])
    bad = run("margins", "--controllers", "sliding-mode")
    assert bad.returncode == 2 and "unknown controller 'sliding-mode'" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    missing = run("margins", "--controllers", "no/such/file.py:Law")
    assert missing.returncode == 2 and "no such file" in missing.stderr


def test_view_refuses_an_absurd_frame_count(tmp_path: Path) -> None:
    run_file = tmp_path / "run.npz"
    assert run("simulate", "--duration", "0.5", "-q", "-o", str(run_file)).returncode == 0
    out = run("view", str(run_file), "--html", str(tmp_path / "x.html"), "--speed", "1e-9")
    assert out.returncode == 2 and "frames" in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_compare_json_with_out_writes_the_report_too(tmp_path: Path) -> None:
    out_dir = tmp_path / "out"
    args = ["compare", "--json", "--quick", "--controllers", "rac-afc", "--disturbances", "vibration", "--out"]
    out = run(*args, str(out_dir))
    assert out.returncode == 0, out.stderr
    assert (out_dir / "metrics.md").is_file() and (out_dir / "fig8_vibration.png").is_file()
    stale = out_dir / "fig7_no_disturbance.png"
    stale.write_bytes(b"old")
    again = run(*args, str(out_dir))
    assert again.returncode == 2 and "exists" in again.stderr
    forced = run(*args, str(out_dir), "--force")
    assert forced.returncode == 0, forced.stderr


def test_margins_along_a_saved_run_prints_plots_and_refuses_without_a_run(tmp_path: Path) -> None:
    saved = tmp_path / "run.npz"
    sim = run("simulate", "--controller", "rac-afc", "--duration", "0.3", "-o", str(saved), "-q")
    assert sim.returncode == 0, sim.stderr
    out = run("margins", str(saved), "--along", "0.1", "--json", "--plot", str(tmp_path / "along.png"))
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout[: out.stdout.rindex("]") + 1])
    assert [round(r["t"], 3) for r in rows] == [0.0, 0.1, 0.2, 0.3]
    assert all(r["stable"] for r in rows[1:]) and rows[1]["critical_loop"] == "arm_joint_2"
    assert (tmp_path / "along.png").stat().st_size > 1000
    again = run("margins", str(saved), "--plot", str(tmp_path / "along.png"))
    assert again.returncode == 2 and "exists" in again.stderr
    bad = run("margins", "--along", "0.1")
    assert bad.returncode == 2 and "need a saved run" in bad.stderr


def test_strict_exits_3_on_a_run_that_is_not_physical(tmp_path: Path) -> None:
    """The paper's start is not physical from its first sample: --strict says so in the exit code."""
    paper = run("simulate", "--duration", "0.3", "-q", "--strict", cwd=tmp_path)
    assert paper.returncode == 3, paper.stderr
    assert "physical only until t = 0.000 s" in paper.stderr
    ramped = run("simulate", "--duration", "0.3", "-q", "--strict", "--start", "ramped", cwd=tmp_path)
    assert ramped.returncode == 0, ramped.stderr
    assert "(physical throughout)" in ramped.stdout


def test_margins_analyse_the_control_period_the_run_file_simulates(tmp_path: Path) -> None:
    """A run file with dt = 2 ms and no Ts simulates at Ts = dt: margins linearise at that period, not at 1 ms."""
    config = tmp_path / "coarse.toml"
    config.write_text("[scenario]\ndt = 0.002\nduration = 1.0\n")
    out = run("margins", "--config", str(config), "--controllers", "rac-afc")
    assert out.returncode == 0, out.stderr
    assert "Ts = 0.002 s" in out.stdout


def test_a_robot_that_tips_over_is_warned_about_with_the_reason_and_strict_fails(tmp_path: Path) -> None:
    """20 kg at the tip, entered from rest within the drives' limits: the robot tips over from its first sample
    (MuJoCo agrees). The run used to end 'valid 0.0 %', exit 0, no warning."""
    config = tmp_path / "heavy.toml"
    config.write_text('[scenario]\npayload_kg = 20.0\nstart = "ramped"\nduration = 0.3\n')
    out = run("simulate", "--config", str(config), "--controller", "rac-afc", "-q", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    warning = [line for line in out.stderr.splitlines() if "warning: the run is physical only until" in line]
    assert len(warning) == 1
    assert "t = 0.000 s (the robot tips over: its centre of pressure is outside the support polygon, by" in warning[0]
    assert "valid 0 %" in out.stdout and "(physical until 0.000 s)" in out.stdout
    strict = run("simulate", "--config", str(config), "--controller", "rac-afc", "-q", "--strict", cwd=tmp_path)
    assert strict.returncode == 3


def test_the_support_line_names_its_sampling_in_words() -> None:
    from mm_pin.cli.simulate import _samples

    assert [_samples(k) for k in (1, 2, 3, 10, 11, 12, 22)] == [
        "every sample",
        "every 2nd sample",
        "every 3rd sample",
        "every 10th sample",
        "every 11th sample",
        "every 12th sample",
        "every 22nd sample",
    ]
    assert _samples(None) == "at the samples it was evaluated"
