"""The bad-input and fault table: every case a careful new user might try, against the CLI and the API.

For every CLI case: the exit status (2 for bad input, 1 for a diverged run), exactly one
line on stderr, no traceback, every file that existed before byte-identical (symlinks
still pointing where they pointed), and no ``*.partial*`` temporary left behind.
"""

from __future__ import annotations

import base64
import json
import multiprocessing
import os
import subprocess
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import mm_pin as mp
from mm_pin import files as _files
from mm_pin.errors import InvalidInputError, ResultExistsError, ResultFileError
from mm_pin.experiments import scenarios
from mm_pin.model.robot import packaged_urdf_path
from mm_pin.sim import native as _native_loop
from mm_pin.sim.simulator import SimResult, Simulator, check_memory, run_bytes, urdf_sha256

MM_PIN = [sys.executable, "-m", "mm_pin.cli"]

NAN_LAW = '''
import numpy as np
import mm_pin as mp


def nan_step(t, y, mq, ref, x, p):
    return np.full(y.tau.shape[0], np.nan), x, np.zeros(0)


class NanLaw(mp.Law):
    """Returns NaN torques from the first sample on: the run stops before its first sample."""

    name = "nan-law"
    parameters = {}
    step = staticmethod(nan_step)

    def __init__(self, robot, reference, gains=None, Ts=None):
        self.model, self.reference = robot, reference

    def params(self):
        return {}
'''


# ---------------------------------------------------------------------------- workspace
@pytest.fixture(scope="module")
def good_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    robot = mp.MobileManipulator.from_urdf()
    q0, nu0 = scenarios.paper_initial_state(robot)
    law = scenarios.resolve_law("rac-afc", robot, scenarios.paper_reference(), scenarios.TUNED_GAINS, 1e-3)
    result = Simulator(robot, dt=1e-3, Ts=1e-3).run(law, q0, nu0, 0.02)
    return result.save(tmp_path_factory.mktemp("good") / "good.npz")


def urdf_variant(old: str, new: str) -> str:
    text = packaged_urdf_path().read_text()
    assert old in text, old
    return text.replace(old, new, 1)


def crafted_npz(path: Path, entries: dict[str, np.ndarray]) -> None:
    np.savez(path, **entries)


def huge_header_npz(path: Path, good: Path) -> None:
    """A copy of a good run whose ``q`` entry claims a shape of 10^12 rows."""
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(path, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "q.npy":
                header = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000, 7), }"
                header = header.ljust(118) + "\n"
                data = b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode() + data[128:]
            dst.writestr(info, data)


def with_header(path: Path, good: Path, header: object) -> None:
    with np.load(good) as npz:
        entries = {k: npz[k] for k in npz.files}
    entries["__header__"] = np.array(json.dumps(header))
    crafted_npz(path, entries)


def tampered_robot(path: Path, good: Path) -> None:
    with np.load(good) as npz:
        entries = {k: npz[k] for k in npz.files}
    entries["__robot_urdf__"] = np.array(str(entries["__robot_urdf__"]).replace('"tip"', '"tip" ', 1))
    crafted_npz(path, entries)


def without_robot(path: Path, good: Path) -> None:
    with np.load(good) as npz:
        entries = {k: npz[k] for k in npz.files if k != "__robot_urdf__"}
    crafted_npz(path, entries)


def with_objects(path: Path, good: Path) -> None:
    with np.load(good) as npz:
        entries = {k: npz[k] for k in npz.files}
    entries["q"] = np.array([object()] * 3, dtype=object)
    np.savez(path, **entries)


@dataclass(frozen=True)
class Case:
    """One CLI case: files to prepare, the arguments, the exit status and a phrase of the one stderr line."""

    name: str
    args: tuple[str, ...]
    code: int
    phrase: str
    prepare: Callable[[Path, Path], None] | None = None


def _existing(work: Path, good: Path) -> None:
    (work / "taken.npz").write_bytes(b"a user's file")


def _symlink(work: Path, good: Path) -> None:
    (work / "victim.txt").write_text("keep me")
    (work / "link.npz").symlink_to(work / "victim.txt")
    (work / "link.html").symlink_to(work / "victim.txt")


def _dangling(work: Path, good: Path) -> None:
    (work / "dangling.npz").symlink_to(work / "never-created.txt")


def _urdf(text: str) -> Callable[[Path, Path], None]:
    def prepare(work: Path, good: Path) -> None:
        (work / "robot.urdf").write_text(text)

    return prepare


def _prepared(function: Callable[[Path, Path], None], name: str) -> Callable[[Path, Path], None]:
    def prepare(work: Path, good: Path) -> None:
        function(work / name, good)

    return prepare


def _law(work: Path, good: Path) -> None:
    (work / "nan_law.py").write_text(NAN_LAW)


def _empty_run(work: Path, good: Path) -> None:
    run = SimResult.load(good)
    empty = SimResult(
        t=run.t[:0],
        q=run.q[:0],
        nu=run.nu[:0],
        nu_dot=run.nu_dot[:0],
        tau=run.tau[:0],
        tau_d=run.tau_d[:0],
        metadata={**run.metadata, "status": "diverged", "reason": "controller output tau = [nan] is not finite"},
        robot_urdf=run.robot_urdf,
    )
    empty.save(work / "empty.npz")


def _rewritten(path: Path, good: Path, change: Callable[[dict[str, np.ndarray], dict], None]) -> None:
    """A copy of the good run with its entries (and its parsed header) changed by ``change``."""
    with np.load(good) as npz:
        entries = {k: npz[k] for k in npz.files}
    header = json.loads(str(entries["__header__"]))
    change(entries, header)
    entries["__header__"] = np.array(json.dumps(header))
    crafted_npz(path, entries)


def _stored_mesh(path: Path, good: Path) -> None:
    """A run whose stored robot (with a correct SHA-256) names a local file as a mesh."""
    secret = path.parent / "secret.obj"
    secret.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")

    def change(entries: dict[str, np.ndarray], header: dict) -> None:
        urdf = str(entries["__robot_urdf__"]).replace('<sphere radius="0.03"/>', f'<mesh filename="{secret}"/>', 1)
        entries["__robot_urdf__"] = np.array(urdf)
        header["metadata"]["robot_sha256"] = urdf_sha256(urdf)

    _rewritten(path, good, change)


def _decreasing_t(path: Path, good: Path) -> None:
    def change(entries: dict[str, np.ndarray], header: dict) -> None:
        entries["t"] = entries["t"][::-1].copy()

    _rewritten(path, good, change)


def _bad_Ts(path: Path, good: Path) -> None:
    def change(entries: dict[str, np.ndarray], header: dict) -> None:
        header["metadata"]["Ts"] = "abc"

    _rewritten(path, good, change)


def _corrupt_deflate(path: Path, good: Path) -> None:
    data = bytearray(good.read_bytes())
    with zipfile.ZipFile(good) as archive:
        info = archive.getinfo("q.npy")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra) + info.compress_size // 2
    data[start : start + 8] = b"\xff" * 8
    path.write_bytes(bytes(data))


def _deep_header(path: Path, good: Path) -> None:
    with np.load(good) as npz:
        entries = {k: npz[k] for k in npz.files}
    entries["__header__"] = np.array("[" * 100_000 + "]" * 100_000)
    crafted_npz(path, entries)


def _thinned_run(work: Path, good: Path) -> None:
    robot = mp.MobileManipulator.from_urdf()
    q0, nu0 = scenarios.paper_initial_state(robot)
    law = scenarios.resolve_law("rac-afc", robot, scenarios.paper_reference(), scenarios.TUNED_GAINS, 1e-3)
    Simulator(robot).run(law, q0, nu0, 0.05, log_every=10).save(work / "thin.npz")


def _report_folder(work: Path, good: Path) -> None:
    (work / "o" / "metrics.md").mkdir(parents=True)


def _dangling_out(work: Path, good: Path) -> None:
    (work / "o").symlink_to(work / "nowhere")


def _extreme_gains(work: Path, good: Path) -> None:
    (work / "extreme.toml").write_text('[gains]\nbase = "tuned"\nKp = [1e300, 1e300, 1e300, 1e300, 1e300]\n')


ARM_MOUNT = '<origin xyz="0.3 0 0.17" rpy="0 0 0"/>'
BASE_INERTIA = '<inertia ixx="6.0" ixy="0" ixz="0" iyy="6.0" iyz="0" izz="11.46343"/>'
CASES = [
    # Output names.
    Case("empty -o", ("simulate", "--duration", "0.01", "-o", ""), 2, "output file name"),
    Case("-o a folder", ("simulate", "--duration", "0.01", "-o", "."), 2, "is a folder"),
    Case("-o a/", ("simulate", "--duration", "0.01", "-o", "sub/"), 2, "is a folder"),
    Case("-o a folder without suffix", ("simulate", "--duration", "0.01", "-o", "sub"), 2, "is a folder"),
    Case("-o missing folder", ("simulate", "--duration", "0.01", "-o", "nowhere/run.npz"), 2, "does not exist"),
    Case("-o existing", ("simulate", "--duration", "0.01", "-o", "taken.npz"), 2, "exists", _existing),
    Case("-o symlink", ("simulate", "--duration", "0.01", "-o", "link.npz"), 2, "exists", _symlink),
    Case("-o dangling symlink", ("simulate", "--duration", "0.01", "-o", "dangling.npz"), 2, "exists", _dangling),
    Case("empty --html", ("view", "GOOD", "--html", ""), 2, "output file name"),
    Case("--html a folder", ("view", "GOOD", "--html", "."), 2, "is a folder"),
    Case("--html symlink", ("view", "GOOD", "--html", "link.html"), 2, "exists", _symlink),
    Case("empty --plot", ("margins", "GOOD", "--along", "0.01", "--plot", ""), 2, "output file name"),
    Case("compare --out ''", ("compare", "--quick", "--out", ""), 2, "--out"),
    Case("compare --out a file", ("compare", "--quick", "--out", "taken.npz"), 2, "is a file", _existing),
    # Resources.
    Case("duration 1e7", ("simulate", "--duration", "1e7"), 2, "GB of memory"),
    Case("duration 1e300", ("simulate", "--duration", "1e300"), 2, "plant steps"),
    Case("--log-every 0", ("simulate", "--duration", "0.01", "--log-every", "0"), 2, "--log-every"),
    Case("--log-every 1.5", ("simulate", "--duration", "0.01", "--log-every", "1.5"), 2, "--log-every"),
    # Result files.
    Case(
        "header a list",
        ("view", "list.npz"),
        2,
        "expected a JSON object",
        _prepared(lambda p, g: with_header(p, g, [1, 2]), "list.npz"),
    ),
    Case(
        "header a number",
        ("view", "num.npz"),
        2,
        "expected a JSON object",
        _prepared(lambda p, g: with_header(p, g, 3), "num.npz"),
    ),
    Case(
        "metadata a string",
        ("view", "meta.npz"),
        2,
        "metadata of type str",
        _prepared(lambda p, g: with_header(p, g, {"format": "mm_pin.SimResult/1", "metadata": "x"}), "meta.npz"),
    ),
    Case(
        "npy header claims 10^12 rows", ("view", "huge.npz"), 2, "claims shape", _prepared(huge_header_npz, "huge.npz")
    ),
    Case("object array", ("view", "objects.npz"), 2, "Python objects", _prepared(with_objects, "objects.npz")),
    Case(
        "no stored robot",
        ("view", "old.npz", "--html", "old.html"),
        2,
        "stores no robot",
        _prepared(without_robot, "old.npz"),
    ),
    Case(
        "tampered robot",
        ("view", "tampered.npz", "--html", "t.html"),
        2,
        "SHA-256",
        _prepared(tampered_robot, "tampered.npz"),
    ),
    Case("not a zip", ("view", "taken.npz"), 2, "not a readable mm_pin result", _existing),
    Case("a folder as the run", ("view", "sub"), 2, "is a folder"),
    Case(
        "--urdf of another robot",
        ("view", "GOOD", "--urdf", "robot.urdf", "--html", "o.html"),
        2,
        "is not the robot the run was made with",
        _urdf(urdf_variant(ARM_MOUNT, ARM_MOUNT.replace('xyz="0.3 0 0.17"', 'xyz="0.25 0 0.17"'))),
    ),
    Case(
        "t decreasing",
        ("view", "dec.npz", "--html", "d.html"),
        2,
        "strictly increasing",
        _prepared(_decreasing_t, "dec.npz"),
    ),
    Case(
        "metadata Ts a string",
        ("margins", "ts.npz", "--along", "0.01"),
        2,
        "expected a period",
        _prepared(_bad_Ts, "ts.npz"),
    ),
    Case(
        "corrupt deflate data",
        ("view", "z.npz", "--html", "z.html"),
        2,
        "not a readable mm_pin result",
        _prepared(_corrupt_deflate, "z.npz"),
    ),
    Case(
        "header nested 10^5 deep",
        ("view", "deep.npz", "--html", "d.html"),
        2,
        "not a readable mm_pin result",
        _prepared(_deep_header, "deep.npz"),
    ),
    Case(
        "margins along a thinned run",
        ("margins", "thin.npz", "--along", "0.01"),
        2,
        "logged every 10 steps",
        _thinned_run,
    ),
    Case("margins along with 10^300 points", ("margins", "GOOD", "--along", "1e-300"), 2, "expected at most"),
    Case("margins --Ts 1e-300", ("margins", "--Ts", "1e-300", "--controllers", "rac"), 2, "at least 1e-07 s"),
    Case("duration 1e308", ("simulate", "--duration", "1e308"), 2, "plant steps"),
    Case("tune on a grid too coarse", ("tune", "--grid", "5"), 2, "use a finer grid"),
    Case(
        "tune below the least gamma",
        ("tune", "--grid", "17", "--payload", "0", "--inertia-error", "0", "--gamma", "0.5"),
        2,
        "not achievable",
    ),
    Case("tune --inertia-error 1", ("tune", "--inertia-error", "1"), 2, "expected a fraction in [0, 1)"),
    Case(
        "compare: a report file is a folder",
        ("compare", "--quick", "--controllers", "rac", "--out", "o", "--force"),
        2,
        "is a folder",
        _report_folder,
    ),
    Case("compare --out dangling symlink", ("compare", "--quick", "--out", "o"), 2, "dangling symlink", _dangling_out),
    # Runs with no sample, extreme gains, linearisation.
    Case(
        "law NaN at t = 0", ("simulate", "--controller", "nan_law.py:NanLaw", "--duration", "0.01"), 1, "diverged", _law
    ),
    Case("view a run with no samples", ("view", "empty.npz", "--html", "e.html"), 2, "no samples", _empty_run),
    Case(
        "margins along a run with no samples", ("margins", "empty.npz", "--along", "0.01"), 2, "no samples", _empty_run
    ),
    Case(
        "extreme but valid gains",
        ("simulate", "--config", "extreme.toml", "--duration", "0.01", "--no-limits"),
        1,
        "diverged",
        _extreme_gains,
    ),
    Case("margins --Ts 1e6", ("margins", "--Ts", "1e6", "--controllers", "rac"), 2, "overflows"),
    # Physically impossible robots.
    Case(
        "negative mass",
        ("simulate", "--urdf", "robot.urdf", "--duration", "0.01"),
        2,
        "mass",
        _urdf(urdf_variant('<mass value="39.5"/>', '<mass value="-39.5"/>')),
    ),
    Case(
        "NaN mass",
        ("simulate", "--urdf", "robot.urdf", "--duration", "0.01"),
        2,
        "mass",
        _urdf(urdf_variant('<mass value="39.5"/>', '<mass value="nan"/>')),
    ),
    Case(
        "negative inertia",
        ("simulate", "--urdf", "robot.urdf", "--duration", "0.01"),
        2,
        "link 'base_link'",
        _urdf(urdf_variant(BASE_INERTIA, BASE_INERTIA.replace('izz="11.46343"', 'izz="-1"'))),
    ),
    Case(
        "inertia not PSD",
        ("simulate", "--urdf", "robot.urdf", "--duration", "0.01"),
        2,
        "link 'base_link'",
        _urdf(urdf_variant(BASE_INERTIA, BASE_INERTIA.replace('ixy="0"', 'ixy="9"'))),
    ),
    Case(
        "triangle inequality",
        ("simulate", "--urdf", "robot.urdf", "--duration", "0.01"),
        2,
        "triangle",
        _urdf(urdf_variant(BASE_INERTIA, BASE_INERTIA.replace('izz="11.46343"', 'izz="13"'))),
    ),
    Case(
        "joint limits reversed",
        ("simulate", "--urdf", "robot.urdf", "--duration", "0.01"),
        2,
        "lower = 2.9 >= upper = -2.9",
        _urdf(urdf_variant('lower="-2.9" upper="2.9"', 'lower="2.9" upper="-2.9"')),
    ),
    Case(
        "arm 1e308 m ahead",
        ("simulate", "--urdf", "robot.urdf", "--duration", "0.01"),
        2,
        "expected a length",
        _urdf(urdf_variant(ARM_MOUNT, ARM_MOUNT.replace('xyz="0.3 0 0.17"', 'xyz="1e308 0 0.17"'))),
    ),
    Case(
        "urdfdom: joint without limit",
        ("simulate", "--urdf", "robot.urdf"),
        2,
        "urdfdom",
        _urdf(urdf_variant('<limit lower="-2.9" upper="2.9" effort="62.5" velocity="3.0"/>', "")),
    ),
]


def _snapshot(work: Path) -> dict[str, tuple[str, bytes | str]]:
    """Every entry of the workspace: a file's bytes, a symlink's target."""
    out: dict[str, tuple[str, bytes | str]] = {}
    for path in work.rglob("*"):
        key = str(path.relative_to(work))
        if path.is_symlink():
            out[key] = ("link", os.readlink(path))
        elif path.is_file():
            out[key] = ("file", path.read_bytes())
    return out


def test_a_stored_robot_naming_a_local_file_as_mesh_is_replayed_without_reading_it(
    good_run: Path, tmp_path: Path
) -> None:
    """A run file may come from anyone: the viewer reads no path its stored URDF names, and draws a shape instead."""
    _stored_mesh(tmp_path / "mesh.npz", good_run)
    out = subprocess.run(
        [*MM_PIN, "view", "mesh.npz", "--html", "m.html"], capture_output=True, text=True, cwd=tmp_path, timeout=300
    )
    assert out.returncode == 0, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mm-pin: warning:"), out.stderr
    assert "is not read for a robot built from URDF text" in lines[0]
    page = (tmp_path / "m.html").read_text()
    secret = (tmp_path / "secret.obj").read_bytes()
    assert base64.b64encode(secret).decode() not in page and "f 1 2 3" not in page


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_cli_bad_input(case: Case, good_run: Path, tmp_path: Path) -> None:
    work = tmp_path / "work"
    work.mkdir()
    (work / "sub").mkdir()
    if case.prepare is not None:
        case.prepare(work, good_run)
    before = _snapshot(work)
    args = [str(good_run) if a == "GOOD" else a for a in case.args]
    out = subprocess.run(
        [*MM_PIN, *args, "-q"] if args[0] == "simulate" else [*MM_PIN, *args],
        capture_output=True,
        text=True,
        cwd=work,
        timeout=300,
    )
    assert out.returncode == case.code, (out.returncode, out.stdout[-500:], out.stderr)
    assert "Traceback" not in out.stderr, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert case.phrase in lines[0], lines[0]
    after = _snapshot(work)
    for key, value in before.items():
        assert after.get(key) == value, f"{key} changed"
    assert not (work / "never-created.txt").exists()
    leftovers = [p for p in work.rglob("*") if _files.PARTIAL_SUFFIX in p.name]
    assert not leftovers, leftovers


# ---------------------------------------------------------------------------- saving
def _save_at_barrier(args: tuple[str, str, object]) -> str:
    good, target, barrier = args
    run = SimResult.load(good)
    barrier.wait()  # type: ignore[attr-defined]
    try:
        run.save(target)
    except ResultExistsError as exc:
        return f"lost: {exc}"
    return "saved"


def test_two_processes_saving_one_name(good_run: Path, tmp_path: Path) -> None:
    """At the same instant: one complete, loadable file; the other process is told, in one line."""
    context = multiprocessing.get_context("spawn")
    with context.Manager() as manager, context.Pool(2) as pool:
        for round_ in range(8):
            target = tmp_path / f"same{round_}.npz"
            barrier = manager.Barrier(2)
            outcomes = pool.map(_save_at_barrier, [(str(good_run), str(target), barrier)] * 2)
            assert sorted(o.split(":")[0] for o in outcomes) == ["lost", "saved"], outcomes
            lost = next(o for o in outcomes if o.startswith("lost"))
            assert "\n" not in lost and "exists" in lost
            loaded = SimResult.load(target)
            np.testing.assert_array_equal(loaded.q, SimResult.load(good_run).q)
    assert not [p for p in tmp_path.iterdir() if _files.PARTIAL_SUFFIX in p.name]


def test_two_cli_runs_saving_one_name(tmp_path: Path) -> None:
    args = [*MM_PIN, "simulate", "--duration", "0.02", "-q", "-o", "same.npz"]
    procs = [
        subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in "ab"
    ]
    done = [(p.wait(timeout=300), p.stderr.read()) for p in procs]  # type: ignore[union-attr]
    assert sorted(code for code, _ in done) == [0, 2], done
    loser = next(err for code, err in done if code == 2)
    assert len(loser.strip().splitlines()) == 1 and "exists" in loser and "Traceback" not in loser
    SimResult.load(tmp_path / "same.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["same.npz"]


def test_save_never_follows_a_symlink(good_run: Path, tmp_path: Path) -> None:
    run = SimResult.load(good_run)
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    (tmp_path / "run.npz").symlink_to(victim)
    with pytest.raises(ResultExistsError, match="exists"):
        run.save(tmp_path / "run.npz")
    run.save(tmp_path / "run.npz", overwrite=True)  # replaces the link itself
    assert victim.read_text() == "keep me"
    assert not (tmp_path / "run.npz").is_symlink()
    SimResult.load(tmp_path / "run.npz")


@pytest.mark.parametrize("fault", [RuntimeError("disk on fire"), KeyboardInterrupt()])
def test_a_failed_write_leaves_nothing(tmp_path: Path, fault: BaseException) -> None:
    def write(handle: object) -> None:
        handle.write(b"half a file")  # type: ignore[attr-defined]
        raise fault

    with pytest.raises(type(fault)):
        _files.write_file(tmp_path / "out.bin", write)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("mask", [0o022, 0o077])
def test_saved_file_permissions_follow_the_umask(good_run: Path, tmp_path: Path, mask: int) -> None:
    """A saved file gets 0o666 & ~umask, as open() would give it (mkstemp alone makes 0o600)."""
    previous = os.umask(mask)
    try:
        path = SimResult.load(good_run).save(tmp_path / f"perm{mask:o}.npz")
    finally:
        os.umask(previous)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask


# ---------------------------------------------------------------------------- the robot of a run
def test_a_run_replays_its_own_robot_from_any_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The robot is stored in the run: a replay elsewhere, with the URDF gone, still has it."""
    text = (
        packaged_urdf_path()
        .read_text()
        .replace('<origin xyz="0.3 0 0.17" rpy="0 0 0"/>', '<origin xyz="0.25 0 0.17" rpy="0 0 0"/>')
    )
    urdf = tmp_path / "mine.urdf"
    urdf.write_text(text)
    robot = mp.MobileManipulator.from_urdf(urdf)
    q0, nu0 = scenarios.paper_initial_state(robot)
    law = scenarios.resolve_law("rac", robot, scenarios.paper_reference(), scenarios.TUNED_GAINS, 1e-3)
    path = Simulator(robot).run(law, q0, nu0, 0.01).save(tmp_path / "mine.npz")
    urdf.unlink()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    replayed = SimResult.load(path).robot()
    assert replayed.geometry.d == 0.25
    assert replayed.urdf_xml == text


def test_a_result_without_a_robot_is_not_replayed_as_another(good_run: Path) -> None:
    run = SimResult.load(good_run)
    old = SimResult(run.t, run.q, run.nu, run.nu_dot, run.tau, run.tau_d, run.signals, {"status": "completed"})
    with pytest.raises(ResultFileError, match="stores no robot"):
        old.robot()


# ---------------------------------------------------------------------------- numbers out of range
def test_overflowing_dynamics_name_the_input() -> None:
    robot = mp.MobileManipulator.from_urdf()
    q = np.zeros(7)
    with pytest.raises(InvalidInputError, match=r"forward_dynamics overflowed.*tau \+ tau_d reaches 1e\+308"):
        robot.forward_dynamics(q, np.zeros(4), [1e308, 1e308, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match=r"reduced_dynamics overflowed.*nu reaches 1e\+200"):
        robot.reduced_dynamics(q, [1e200, 0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match=r"constraint_forces overflowed.*nu reaches"):
        robot.constraint_forces(q, [0.0, 1e170, 0.0, 0.0], np.zeros(4))
    # Large but representable inputs are not refused.
    assert np.isfinite(robot.forward_dynamics(q, [1e100, 0.0, 0.0, 0.0], [1e300, 0.0, 0.0, 0.0])).all()


def test_an_operating_point_outside_the_joint_limits_is_refused() -> None:
    limits = '<limit lower="-2.9" upper="2.9" effort="62.5" velocity="3.0"/>'
    text = packaged_urdf_path().read_text().replace(limits, limits.replace('lower="-2.9"', 'lower="-0.5"'), 1)
    robot = mp.MobileManipulator.from_urdf_string(text)
    law = scenarios.resolve_law("rac", robot, scenarios.paper_reference(), scenarios.TUNED_GAINS, 1e-3)
    with pytest.raises(
        InvalidInputError, match=r"theta_1 = -?\d\.\d+ rad, outside arm_joint_1's limits \[-0.5000, 2.9000\]"
    ):
        mp.linearise(robot, law)


def test_memory_estimate_bounds_a_measured_run() -> None:
    """run_bytes is at or above what a run allocates (tracemalloc), and not wildly above."""
    import tracemalloc

    robot = mp.MobileManipulator.from_urdf()
    q0, nu0 = scenarios.paper_initial_state(robot)
    law = scenarios.resolve_law("rac-piafc", robot, scenarios.paper_reference(), scenarios.TUNED_GAINS, 1e-3)
    sim = Simulator(robot)
    sim.run(law, q0, nu0, 0.01)  # compile and warm up outside the measurement
    tracemalloc.start()
    result = sim.run(law, q0, nu0, 5.0)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    columns = sum(v.shape[1] for v in result.signals.values())
    native = result.metadata["backend"] == "native"
    estimate = run_bytes(
        len(result), columns, robot.layout, native=native, chunk=_native_loop.input_chunk(len(result), 1)
    )
    assert peak <= estimate <= 2 * peak, (peak, estimate)


def test_memory_refusal_gives_the_figures(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("mm_pin.sim.simulator.available_memory", lambda: 10**9)
    with pytest.raises(InvalidInputError, match=r"needs about 2 GB of memory for its logs but 1 GB are available"):
        check_memory(2 * 10**9, "a run")
    check_memory(10**8, "a run")


def test_npz_header_claiming_more_than_it_holds_is_refused(good_run: Path, tmp_path: Path) -> None:
    huge_header_npz(tmp_path / "huge.npz", good_run)
    with pytest.raises(ResultFileError, match=r"claims shape \(1000000000000, 7\)"):
        SimResult.load(tmp_path / "huge.npz")


def test_log_every_is_the_remedy_of_a_refused_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """With 15 MB available, 30 s logged at every step is refused (about 30 MB) and every 100th fits."""
    robot = mp.MobileManipulator.from_urdf()
    q0, nu0 = scenarios.paper_initial_state(robot)
    law = scenarios.resolve_law("rac", robot, scenarios.paper_reference(), scenarios.TUNED_GAINS, 1e-3)
    monkeypatch.setattr("mm_pin.sim.simulator.available_memory", lambda: 15 * 10**6)
    with pytest.raises(InvalidInputError, match=r"GB of memory.*--log-every N"):
        Simulator(robot).run(law, q0, nu0, 30.0)
    assert len(Simulator(robot).run(law, q0, nu0, 30.0, log_every=100)) == 301


def test_a_long_run_fits_with_log_every(tmp_path: Path) -> None:
    """The remedy the memory refusal names: the same run, logging every 100th step."""
    out = subprocess.run(
        [*MM_PIN, "simulate", "--duration", "30", "--log-every", "100", "-q", "-o", "long.npz"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    run = SimResult.load(tmp_path / "long.npz")
    assert len(run) == 301 and run.metadata["log_every"] == 100
    np.testing.assert_allclose(run.t[-1], 30.0)


def test_sigterm_during_a_run_saves_nothing_and_says_so(tmp_path: Path) -> None:
    """SIGTERM once the run has said it started (its first line), however long the imports took."""
    import signal

    proc = subprocess.Popen(
        [*MM_PIN, "simulate", "--duration", "600", "--backend", "python", "-o", "t.npz"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    first = proc.stdout.readline()  # blocks until the run has started (or the process ended)
    assert first.startswith("simulating rac-piafc / none: 600 s"), (first, proc.poll())
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert err.strip().splitlines() == ["mm-pin: terminated"]
    assert list(tmp_path.iterdir()) == []


def test_log_every_takes_any_integer_type_and_size() -> None:
    robot = mp.MobileManipulator.from_urdf()
    q0, nu0 = scenarios.paper_initial_state(robot)
    law = scenarios.resolve_law("rac", robot, scenarios.paper_reference(), scenarios.TUNED_GAINS, 1e-3)
    assert len(Simulator(robot).run(law, q0, nu0, 0.02, log_every=np.int64(5))) == 5
    assert len(Simulator(robot).run(law, q0, nu0, 0.02, log_every=2**63)) == 2  # the first and the last step


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"t": [0.0, np.nan]}, r"t\[1\] is not finite"),
        ({"t": [1.0, 0.5]}, "strictly increasing"),
        ({"metadata": {"dt": 0.0}}, "expected a period"),
        ({"metadata": {"log_every": 0}}, "expected an integer >= 1"),
    ],
)
def test_a_result_that_no_run_could_give_is_refused(change: dict, message: str) -> None:
    fields = {"t": [0.0, 0.001], "q": np.zeros((2, 7)), "nu": np.zeros((2, 4)), "nu_dot": np.zeros((2, 4))}
    fields |= {"tau": np.zeros((2, 4)), "tau_d": np.zeros((2, 4))}
    fields.update(change)
    with pytest.raises(InvalidInputError, match=message):
        SimResult(**fields)


def test_a_zip_directory_claiming_more_than_deflate_can_give_is_refused(good_run: Path, tmp_path: Path) -> None:
    """The zip directory's sizes are checked against the compressed bytes before NumPy allocates."""
    data = bytearray(good_run.read_bytes())
    with zipfile.ZipFile(good_run) as archive:
        info = archive.getinfo("q.npy")
    # q.npy's record in the central directory: its uncompressed size is at offset 24.
    offset = data.find(b"q.npy", data.find(b"PK\x01\x02")) - 46
    assert data[offset : offset + 4] == b"PK\x01\x02"
    data[offset + 24 : offset + 28] = (info.compress_size * 5000).to_bytes(4, "little")
    path = tmp_path / "forged.npz"
    path.write_bytes(bytes(data))
    with pytest.raises(ResultFileError, match="more than its compression can give"):
        SimResult.load(path)


def test_the_ground_grid_of_a_replay_far_from_the_origin_stays_small(good_run: Path) -> None:
    """A run that travels 1e9 m asked the viewer for 24 GB of grid lines; the grid now coarsens."""
    from mm_pin import viz as vz
    from mm_pin.viz.replays import MAX_GRID_LINES

    run = SimResult.load(good_run)
    q = run.q.copy()
    q[-1, 0] = 1e9
    far = SimResult(run.t, q, run.nu, run.nu_dot, run.tau, run.tau_d, run.signals, run.metadata, run.robot_urdf)
    viewer = vz.create_viewer(offline=True)
    vz.replay(far, far.robot(), viewer=viewer)
    ground = next(v["object"] for k, v in viewer.window.scene().items() if k.endswith("/ground"))
    points = ground["object"]["geometries"][0]["data"]["attributes"]["position"]["array"]
    lines = len(points.data) // (4 * 6)  # float32, two 3-D points per line
    assert 4 <= lines <= 4 * MAX_GRID_LINES


def test_linearising_at_a_singular_configuration_says_so() -> None:
    """The RAC's task is singular on the stretched arm: a sentence, not numpy's LinAlgError."""
    from mm_pin.references import PointToPointReference

    robot = mp.MobileManipulator.from_urdf()
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.3, 0.0])
    task = robot.task_position(q)
    law = scenarios.resolve_law("rac-afc", robot, PointToPointReference(task, task, 1.0), scenarios.TUNED_GAINS, 1e-3)
    with pytest.raises(InvalidInputError, match="singular configuration"):
        mp.linearise(robot, law)


def test_a_law_named_as_a_path_stays_in_the_output_folder(tmp_path: Path) -> None:
    from mm_pin.experiments.compare import run_file
    from mm_pin.files import file_stem

    assert file_stem("../../escaped") == "_._.._escaped" and file_stem("rac-piafc") == "rac-piafc"
    out = tmp_path / "box" / "out"
    for name in ("../../escaped", "/etc/passwd", "a/b", ".hidden", "..", ""):
        path = run_file(out, name, "vibration")
        assert path.parent == out and not path.name.startswith("."), (name, path)


def test_saturation_passes_an_overflow_on_as_not_finite() -> None:
    """A clipped inf would run on as bang-bang; saturate leaves it not finite, for the simulator to stop on."""
    import numpy as np

    from mm_pin.laws import saturate

    out = saturate(np.array([np.inf, -np.inf, 5.0, -5.0, 1.0]), np.array([2.0, 2.0, 2.0, 2.0, np.inf]))
    assert np.isnan(out[:2]).all()
    np.testing.assert_array_equal(out[2:], [2.0, -2.0, 1.0])
