"""What the ``mm-pin`` commands share: their run configuration, robot, output files and arguments.

* :func:`run_config`, :func:`load_robot`: ``--config FILE.toml`` (or the defaults) and the
  robot of ``--urdf`` (or the config's, or the packaged one).
* :func:`check_controllers`, :func:`output_file`: what is refused before any work (an
  unknown law, an existing output file without ``--force``).
* :func:`replayable`, :func:`replay_robots`: saved runs to show again, and their robots.
* :func:`reference_paths`, :func:`serve_until_interrupted`: the paper's task drawn in
  meshcat, and a meshcat server kept alive until Ctrl-C.
* :func:`scenario_flags`, :func:`add_scenario_flags`, :func:`add_urdf`, the argument types
  (:func:`positive_float`, :func:`non_negative_float`, :func:`positive_int`) and the help
  texts several commands repeat.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mm_pin.errors import InvalidInputError, MMPinError
from mm_pin.files import output_path, refuse_existing
from mm_pin.model.robot import MobileManipulator

if TYPE_CHECKING:  # pragma: no cover
    import meshcat

    from mm_pin.experiments.config import RunConfig
    from mm_pin.sim.result import SimResult
    from mm_pin.validation import FloatArray

#: Help of ``--config`` (simulate, compare, margins).
CONFIG_HELP = "TOML file with [gains], [robot] and [scenario] (see mm_pin.experiments.config); flags override it"
#: Help of ``--host`` (simulate --live, view).
HOST_HELP = (
    "address the meshcat page listens on (default 127.0.0.1, this machine only); another address, such as "
    "0.0.0.0, is an explicit opt-in to serve the page to other machines (the command socket stays on 127.0.0.1)"
)
#: How a user's own law is named (help of ``--controller`` and ``--controllers``).
OWN_LAW_HELP = "or your own law as path/to/file.py:Name or package.module:Name"


def listed_names() -> tuple[list[str], list[str], list[str]]:
    """The names the help texts list, sorted: the package's laws, the paper's disturbances, the gain sets."""
    from mm_pin.experiments.config import GAIN_SET_NAMES
    from mm_pin.experiments.scenarios import CONTROLLERS, PAPER_SCENARIOS

    return sorted(CONTROLLERS), sorted(PAPER_SCENARIOS), sorted(GAIN_SET_NAMES)


# ---------------------------------------------------------------------------- configuration
def run_config(args: argparse.Namespace) -> RunConfig:
    """``--config FILE.toml`` if the command has it and it is given, else the defaults."""
    from mm_pin.experiments.config import RunConfig, load_config

    return load_config(args.config) if getattr(args, "config", None) else RunConfig()


def load_robot(args: argparse.Namespace, config: RunConfig | None = None) -> MobileManipulator:
    """``--urdf`` if given, else the config's ``[robot].urdf`` (and its other keys), else the packaged robot.

    The robot options given on the command line (``--wheels``, ``--end-effector``, ...) win over the file's.
    """
    path = args.urdf if args.urdf is not None else (config.urdf if config is not None else None)
    keywords = {} if config is None or args.urdf is not None else dict(config.robot_options)
    keywords.update(robot_keywords(args))  # the command line over the file
    return MobileManipulator.from_urdf(path, **keywords)


def check_controllers(names: Sequence[str]) -> None:
    """Refuse, before any run, a name that is neither a package law nor a loadable ``file.py:Name``/``module:Name``."""
    from mm_pin.experiments.scenarios import CONTROLLERS, load_object

    unknown = [n for n in names if n not in CONTROLLERS and ":" not in n]
    if unknown:
        which = f"controller {unknown[0]!r}" if len(unknown) == 1 else f"controllers {unknown}"
        raise InvalidInputError(
            f"unknown {which}; choose from {sorted(CONTROLLERS)}, or name your own law as "
            "path/to/file.py:Name or package.module:Name"
        )
    for name in names:
        if name not in CONTROLLERS:
            load_object(name)  # raises, naming the file or module and what it defines


def output_file(name: str, suffixes: tuple[str, ...], force: bool, *, ignore_case: bool = False) -> Path:
    """The file a result will be written to, refused now (before any work) if it exists.

    ``suffixes[0]`` is appended when the name has none of ``suffixes`` (as the writers do).
    An empty name, a folder and a missing folder are refused (:func:`mm_pin.files.output_path`).
    """
    target = output_path(name, suffixes, ignore_case=ignore_case)
    refuse_existing(target, force, "pass --force")
    return target


# ---------------------------------------------------------------------------- saved runs
def replay_robots(args: argparse.Namespace, runs: Sequence[SimResult]) -> list[MobileManipulator]:
    """``--urdf`` for every run, else the robot stored in each run (never a path the file names).

    ``--urdf`` must be the robot a run stores (its meshes' folder, say): another robot is refused.
    """
    if args.urdf is not None:
        from mm_pin.sim.result import urdf_sha256

        robot = MobileManipulator.from_urdf(args.urdf, **robot_keywords(args))
        digest = urdf_sha256(robot.urdf_xml)
        for run in runs:
            recorded = run.metadata.get("robot_sha256")
            if recorded is not None and recorded != digest:
                raise InvalidInputError(
                    f"--urdf {args.urdf!r} (sha256 {digest[:12]}) is not the robot the run was made with "
                    f"(sha256 {str(recorded)[:12]}); omit --urdf to replay the robot stored in the run"
                )
        return [robot] * len(runs)
    cache: dict[str, MobileManipulator] = {}
    robots = []
    for run in runs:
        if run.robot_urdf not in cache:
            cache[run.robot_urdf] = run.robot()
        robots.append(cache[run.robot_urdf])
    return robots


def replayable(run: SimResult, path: str) -> SimResult:
    """``run``, refused in a sentence when it has no sample to show (a run that diverged at t = 0)."""
    if len(run) == 0:
        why = f": {run.metadata.get('reason')}" if run.diverged else ""
        raise InvalidInputError(f"run {path!r} has no samples (it stopped before its first sample{why})")
    return run


# ---------------------------------------------------------------------------- meshcat
def reference_paths(robot: MobileManipulator, duration: float) -> tuple[FloatArray, FloatArray]:
    """The paper's task for ``robot`` (``task_reference``): F's and E's paths (K, 2)."""
    from mm_pin.experiments.scenarios import task_reference

    task = robot.layout.task
    path = task_reference(robot).path(np.linspace(0.0, max(duration, 0.05), 600))
    F = [task.index("x_F"), task.index("y_F")]
    E = [task.index("x_E"), task.index("y_E")]
    return path[:, F], path[:, E]


def serve_until_interrupted(viewer: meshcat.Visualizer) -> None:
    """Keep the meshcat server (and this process) alive until Ctrl-C."""
    proc = getattr(getattr(viewer, "window", None), "server_proc", None)
    try:
        while proc is None or proc.poll() is None:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("stopped")
        return
    raise MMPinError(f"the meshcat server exited unexpectedly (exit code {proc.returncode})")


# ---------------------------------------------------------------------------- arguments
def scenario_flags(args: argparse.Namespace) -> dict[str, Any]:
    """The scenario flags given on the command line (``--no-limits``, ``--start``, ``--ramp-time``)."""
    flags: dict[str, Any] = {}
    if args.no_limits:
        flags["limits"] = False
    if args.start is not None:
        flags["start"] = args.start
    if args.ramp_time is not None:
        flags["ramp_time"] = args.ramp_time
    if args.plant is not None:
        flags["plant"] = args.plant
    if args.slip_stiffness is not None:
        flags["slip_stiffness"] = args.slip_stiffness
    return flags


def add_scenario_flags(parser: argparse.ArgumentParser) -> None:
    """The scenario flags of simulate and compare (read back by :func:`scenario_flags`)."""
    parser.add_argument(
        "--no-limits",
        action="store_true",
        help="no actuator limits (the paper's unlimited runs); default: the URDF's effort and torque-speed line",
    )
    parser.add_argument(
        "--start",
        choices=("paper", "ramped"),
        default=None,
        help="the paper's start (default) or the circle entered from the robot's pose at rest",
    )
    parser.add_argument("--ramp-time", type=positive_float, default=None, help="T of --start ramped in s (default 3)")
    parser.add_argument(
        "--plant",
        choices=("rolling", "slip"),
        default=None,
        help="the rolling plant (default) or the plant that can slip (mm_pin.plants.slip; dt 0.1 ms)",
    )
    parser.add_argument(
        "--slip-stiffness", type=positive_float, default=None, help="the slip plant's k in N s/m (default 1e5)"
    )


def _finite_float(text: str, *, allow_zero: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise argparse.ArgumentTypeError(
            f"expected a {'number >= 0' if allow_zero else 'positive number'}, got {text!r}"
        )
    return value


def positive_float(text: str) -> float:
    """An argument type: a finite number > 0."""
    return _finite_float(text, allow_zero=False)


def non_negative_float(text: str) -> float:
    """An argument type: a finite number >= 0."""
    return _finite_float(text, allow_zero=True)


def positive_int(text: str) -> int:
    """An argument type: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def add_urdf(command: argparse.ArgumentParser) -> None:
    """``--urdf`` and the robot options after the command too (``mm-pin info --urdf robot.urdf``)."""
    # Also accepted after the command; SUPPRESS keeps a value given before it.
    command.add_argument("--urdf", default=argparse.SUPPRESS, help="robot URDF (as before the command)")
    add_robot_options(command, argparse.SUPPRESS)


def add_robot_options(parser: argparse.ArgumentParser, default: Any = None) -> None:
    """What is what in the robot's URDF (:meth:`MobileManipulator.from_urdf`'s keywords)."""
    group = parser.add_argument_group("robot (what is what in the URDF; default: detected)")
    group.add_argument("--wheels", nargs=2, metavar=("LEFT", "RIGHT"), default=default, help="the wheel joints")
    group.add_argument("--arm", nargs="+", metavar="JOINT", default=default, help="the arm joints, base first")
    group.add_argument("--end-effector", metavar="LINK", default=default, help="the end effector's link")
    group.add_argument("--casters", nargs="+", metavar="LINK", default=default, help="the caster links")
    group.add_argument(
        "--lock",
        action="append",
        metavar="JOINT=VALUE",
        default=default,
        help="lock a joint at a value [rad or m] (every other joint is locked at 0); repeatable",
    )
    group.add_argument(
        "--wheel-radius", nargs="+", type=float, metavar="R", default=default, help="the wheel radius, or L R [m]"
    )
    group.add_argument(
        "--platform-point",
        nargs=2,
        type=float,
        metavar=("X", "Y"),
        default=default,
        help="F, the platform point the task holds: forward, left in the platform frame [m] (default: the arm base)",
    )
    group.add_argument(
        "--repair-inertia",
        action="store_true",
        default=default if default is not None else False,
        help="replace impossible inertias by the nearest physical ones (reported per link)",
    )


def robot_keywords(args: argparse.Namespace) -> dict[str, Any]:
    """The robot options given on the command line, as :meth:`MobileManipulator.from_urdf` keywords."""
    out: dict[str, Any] = {}
    for key in ("wheels", "arm", "end_effector", "casters"):
        if getattr(args, key, None) is not None:
            out[key] = getattr(args, key)
    locks = getattr(args, "lock", None)
    if locks:
        values = {}
        for item in locks:
            name, sep, value = item.partition("=")
            if not sep or not name:
                raise InvalidInputError(f"--lock {item!r}, expected JOINT=VALUE (a number, rad or m)")
            try:
                values[name] = float(value)
            except ValueError:
                raise InvalidInputError(f"--lock {item!r}: {value!r} is not a number (rad or m)") from None
        out["locked"] = values
    radius = getattr(args, "wheel_radius", None)
    if radius is not None:
        if len(radius) not in (1, 2):
            raise InvalidInputError(f"--wheel-radius {radius}, expected one radius or two (left right)")
        out["wheel_radius"] = radius[0] if len(radius) == 1 else tuple(radius)
    if getattr(args, "platform_point", None) is not None:
        out["platform_point"] = tuple(args.platform_point)
    if getattr(args, "repair_inertia", False):
        out["repair_inertia"] = True
    return out
