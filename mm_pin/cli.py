"""The ``mm-pin`` command line, a thin layer over the library.

Every command prints one clear line and exits non-zero on bad input; package errors are
never shown as tracebacks. Commands: ``info``, ``simulate``, ``compare``, ``view``.
``simulate`` and ``compare`` read gains, robot and scenario from ``--config FILE.toml``
(:mod:`mm_pin.experiments.config`); flags given on the command line override the file.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, TextIO

import numpy as np

from mm_pin.errors import InvalidInputError, MMPinError, one_line
from mm_pin.files import output_path, refuse_existing
from mm_pin.model.robot import MobileManipulator

if TYPE_CHECKING:  # pragma: no cover
    import meshcat

    from mm_pin.experiments.config import RunConfig
    from mm_pin.experiments.scenarios import Scenario
    from mm_pin.sim.simulator import SimResult
    from mm_pin.validation import FloatArray
    from mm_pin.viz.meshcat import LiveViewer

#: Simulator callback period in plant steps: progress bar alone, and with a live viewer.
PROGRESS_EVERY = 100
LIVE_EVERY = 10
#: A progress bar appears only once a run has taken this long (wall-clock seconds).
PROGRESS_DELAY_S = 1.0
#: How long a live run waits for the meshcat server to acknowledge one command [ms].
LIVE_REPLY_TIMEOUT_MS = 5000
DEFAULT_DISTURBANCES = ("none", "vibration", "impact")


# ---------------------------------------------------------------------------- helpers
def _config(args: argparse.Namespace) -> RunConfig:
    from mm_pin.experiments.config import RunConfig, load_config

    return load_config(args.config) if getattr(args, "config", None) else RunConfig()


def _robot(args: argparse.Namespace, config: RunConfig | None = None) -> MobileManipulator:
    """``--urdf`` if given, else the config's ``[robot].urdf``, else the packaged robot."""
    path = args.urdf if args.urdf is not None else (config.urdf if config is not None else None)
    return MobileManipulator.from_urdf(path)


def _check_controllers(names: Sequence[str]) -> None:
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


def _output_file(name: str, suffixes: tuple[str, ...], force: bool, *, ignore_case: bool = False) -> Path:
    """The file a result will be written to, refused now (before any work) if it exists.

    ``suffixes[0]`` is appended when the name has none of ``suffixes`` (as the writers do).
    An empty name, a folder and a missing folder are refused (:func:`mm_pin.files.output_path`).
    """
    target = output_path(name, suffixes, ignore_case=ignore_case)
    refuse_existing(target, force, "pass --force")
    return target


def _output_dir(name: str) -> Path:
    """The folder of ``compare --out``: a non-empty name that is not an existing file."""
    if not name.strip():
        raise InvalidInputError(f"--out is {name!r}, expected a folder name such as 'out/compare'")
    folder = Path(name)
    if folder.exists() and not folder.is_dir():
        raise InvalidInputError(f"--out {name!r} is a file, expected a folder")
    if folder.is_symlink() and not folder.exists():
        raise InvalidInputError(f"--out {name!r} is a dangling symlink, expected a folder")
    return folder


# ---------------------------------------------------------------------------- progress
def progress_enabled(quiet: bool, stream: TextIO | None = None) -> bool:
    """Whether to draw a progress bar: not with ``--quiet``, and only on a terminal."""
    if quiet:
        return False
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


class Progress:
    """A tqdm bar over the simulated seconds of one or several consecutive runs.

    It is a simulator callback (``progress(t, q, nu)``); a time smaller than the last one
    seen (times grow within a run) means the next run has started. The bar is drawn on ``file`` only once
    ``delay`` wall-clock seconds have passed, so short runs print nothing.

    Parameters
    ----------
    durations : sequence of float
        Simulated duration in [s] of each run, in the order they will run.
    desc : str
        Label left of the bar.
    file : text stream, optional
        Where to draw (default ``sys.stderr``).
    delay : float, optional
        Wall-clock seconds before the bar appears.
    """

    def __init__(
        self, durations: Sequence[float], desc: str, *, file: TextIO | None = None, delay: float = PROGRESS_DELAY_S
    ) -> None:
        from tqdm import tqdm

        self._durations = [float(d) for d in durations]
        self.total = float(sum(self._durations))
        self._run = 0
        self._base = 0.0
        self._last_t = -np.inf
        self.bar = tqdm(
            total=self.total,
            desc=desc,
            file=sys.stderr if file is None else file,
            delay=delay,
            leave=False,
            ncols=min(shutil.get_terminal_size((100, 24)).columns, 120) or 100,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s simulated [{elapsed}<{remaining}]",
        )

    def __call__(self, t: float, q: FloatArray | None = None, nu: FloatArray | None = None) -> None:
        if t <= self._last_t and self._run < len(self._durations) - 1:
            self._base += self._durations[self._run]
            self._run += 1
        self._last_t = t
        position = min(self._base + float(t), self.total)
        if position > self.bar.n:
            self.bar.update(position - self.bar.n)

    def close(self) -> None:
        """Remove the bar."""
        self.bar.close()


def _callbacks(*functions: Callable[[float, FloatArray, FloatArray], None] | None) -> Any:
    """One simulator callback calling every non-None function, or None if there are none."""
    active = [f for f in functions if f is not None]
    if not active:
        return None
    if len(active) == 1:
        return active[0]

    def fan_out(t: float, q: FloatArray, nu: FloatArray) -> None:
        for f in active:
            f(t, q, nu)

    return fan_out


# ---------------------------------------------------------------------------- meshcat
def _paper_paths(runs: Sequence[SimResult]) -> tuple[FloatArray | None, FloatArray | None]:
    """The paper's reference paths of F and of the tip (K, 2) over the runs of the paper's scenarios."""
    from mm_pin.experiments.scenarios import PAPER_SCENARIOS, paper_reference

    ends = [float(r.t[-1]) for r in runs if r.metadata.get("scenario") in PAPER_SCENARIOS]
    if not ends:
        return None, None
    t = np.linspace(0.0, max(max(ends), 0.05), 600)
    path = paper_reference().path(t)  # (K, 5): x_F, y_F, phi, x_E, y_E
    return path[:, 0:2], path[:, 3:5]


def _frame_live_scene(live: LiveViewer, scenario: Scenario) -> None:
    """Draw the paper's reference paths over the run and frame the camera on them."""
    from mm_pin.experiments.scenarios import paper_reference

    path = paper_reference().path(np.linspace(0.0, scenario.duration, 600))  # x_F, y_F, phi, x_E, y_E
    reference_F, reference_tip = path[:, 0:2], path[:, 3:5]
    live.show_references(reference_F, reference_tip)


class LiveSession:
    """``simulate --live``: a meshcat server on 127.0.0.1 and a :class:`LiveViewer` streaming one run.

    It is a simulator callback (``session(t, q, nu)``). If the server stops answering
    for ``LIVE_REPLY_TIMEOUT_MS`` (a meshcat server that misses a request would otherwise
    block this process forever), streaming stops with one warning and the run goes on.

    Parameters
    ----------
    robot : MobileManipulator
        The simulated robot.
    scenario : Scenario
        The run (its duration frames the camera on the paper's reference paths).
    q0 : array_like, shape (7,)
        Initial configuration, shown before the run starts.
    wait : bool
        On a terminal, wait for Enter (the user opens the page first) before returning.
    viewer : meshcat.Visualizer, optional
        Stream to this viewer (default: a new server on loopback, stopped by :meth:`close`).
    host : str, optional
        Address the new server's page listens on (``--host``; see :func:`mm_pin.viz.meshcat.create_viewer`).
    """

    def __init__(
        self,
        robot: MobileManipulator,
        scenario: Scenario,
        q0: FloatArray,
        *,
        wait: bool,
        viewer: meshcat.Visualizer | None = None,
        host: str = "127.0.0.1",
    ) -> None:
        from mm_pin.viz.meshcat import LiveOptions, LiveViewer, create_viewer

        self.viewer = create_viewer(host=host) if viewer is None else viewer
        self.stopped = False
        try:
            self.live = LiveViewer(robot, self.viewer, options=LiveOptions(realtime=True))
            _frame_live_scene(self.live, scenario)
            self.live.show(q0, force=True)
            print(f"meshcat viewer at {self.url}", flush=True)
            if wait and sys.stdin is not None and sys.stdin.isatty():
                # Not viewer.wait(): after a wait that has to poll, meshcat 0.3.2's server
                # no longer reads this client's next command (see .notes/cli.md).
                with contextlib.suppress(EOFError):
                    input("open it in a browser, then press Enter to start (Ctrl-C to stop) ")
            self._set_reply_timeout(LIVE_REPLY_TIMEOUT_MS)
        except BaseException:
            self.close()
            raise

    @property
    def url(self) -> str:
        """The viewer's page."""
        return str(self.viewer.url())

    def _set_reply_timeout(self, milliseconds: int) -> None:
        socket = getattr(getattr(self.viewer, "window", None), "zmq_socket", None)
        if socket is not None:
            import zmq

            socket.setsockopt(zmq.RCVTIMEO, milliseconds)

    def _guard(self, send: Callable[[], object]) -> None:
        if self.stopped:
            return
        import zmq

        try:
            send()
        except zmq.ZMQError as exc:
            self.stopped = True
            print(
                f"mm-pin: warning: the meshcat server stopped answering ({exc}); live view stopped, the run goes on",
                file=sys.stderr,
            )

    def __call__(self, t: float, q: FloatArray, nu: FloatArray | None = None) -> None:
        self._guard(lambda: self.live(t, q))

    def flush(self) -> None:
        """Show the last pose the rate limit dropped."""
        self._guard(self.live.flush)

    def close(self) -> None:
        """Stop the server started for this session (nothing for a viewer passed in)."""
        from mm_pin.viz.meshcat import shutdown_viewer

        shutdown_viewer(self.viewer)


def _serve_until_interrupted(viewer: meshcat.Visualizer) -> None:
    """Keep the meshcat server (and this process) alive until Ctrl-C."""
    proc = getattr(getattr(viewer, "window", None), "server_proc", None)
    try:
        while proc is None or proc.poll() is None:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("stopped")
        return
    raise MMPinError(f"the meshcat server exited unexpectedly (exit code {proc.returncode})")


# ---------------------------------------------------------------------------- commands
def _cmd_tune(args: argparse.Namespace) -> int:
    """``mm-pin tune``: the AFC's diagonal IN, certified over the robot's joint box (mm_pin.design)."""
    from mm_pin.design import afc_inertia, piafc_inertia
    from mm_pin.files import write_bytes

    config = _config(args)
    output = _output_file(args.output, (".toml",), args.force) if args.output is not None else None
    robot = _robot(args, config)
    common = {"payload_kg": args.payload, "inertia_error": args.inertia_error, "grid": args.grid, "Ts": args.Ts}
    Kd = args.Kd if args.Kd > 0 else None
    if args.law == "rac-piafc":
        design = piafc_inertia(robot, rho=args.gamma, Kd=Kd, **common)
    else:
        design = afc_inertia(robot, gamma=args.gamma, Kd=Kd, **common)
    if args.json:
        record = {
            "law": design.law,
            "IN": design.IN.tolist(),
            "IN_I": None if design.IN_I is None else design.IN_I.tolist(),
            "gamma": design.gamma,
            "gamma_grid": design.gamma_grid,
            "joint_box": [list(b) for b in design.joint_box],
            "payload_kg": design.payload_kg,
            "inertia_error": design.inertia_error,
            "grid": list(design.grid),
            "cell_margin": design.cell_margin,
        }
        print(json.dumps(record, indent=1))
    else:
        (a1, b1), (a2, b2) = design.joint_box
        print(f"robot: {robot.source}")
        if design.IN_I is None:
            print(
                f"IN = {np.round(design.IN, 6).tolist()} kg m^2 (wheel L, wheel R, joint 1, joint 2): "
                f"estimator rho(I - M_r^-1 IN) <= {design.gamma:.4f} (stable below 1)"
            )
        else:
            print(
                f"IN_P = {np.round(design.IN, 6).tolist()} kg m^2, IN_I = {np.round(design.IN_I, 6).tolist()} "
                f"kg m^2/s (wheel L, wheel R, joint 1, joint 2): PIAFC estimator radius <= {design.gamma:.4f} "
                "(stable below 1)"
            )
        print(
            f"  certified for theta_1 in [{a1:g}, {b1:g}], theta_2 in [{a2:g}, {b2:g}] rad (between the "
            f"{design.grid[0]} x {design.grid[1]} grid corners too), payload 0-{design.payload_kg:g} kg, "
            f"inertia +/-{100 * design.inertia_error:g} %; the estimator only, not the full loop"
        )
        print(design.toml(), end="")
    if output is not None:
        write_bytes(output, design.toml().encode("utf-8"), overwrite=args.force)
        print(f"saved {output} (pass it as --config)")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    robot = _robot(args)
    g = robot.geometry
    print(f"robot: {robot.source}")
    print(f"  wheel radius r = {g.r} m, half track b = {g.b} m, G to F d = {g.d} m")
    print(f"  link lengths l1 = {g.l1} m, l2 = {g.l2} m (reach {g.l1 + g.l2:.3f} m)")
    print(f"  torque limits {robot.effort_limits.tolist()} N m (wheel L, wheel R, joint 1, joint 2)")
    M_r, _ = robot.reduced_dynamics(np.zeros(7), np.zeros(4))
    print("  reduced inertia M_r at rest, arm stretched ahead [kg m^2]:")
    for row in M_r:
        print("    " + "  ".join(f"{x:+.4f}" for x in row))
    from mm_pin.sim import native as _native_loop

    if _native_loop.available():
        print("simulation loop: compiled (mm_pin._closed_loop), for every law of the law protocol")
    else:
        print(f"simulation loop: Python only ({_native_loop.unavailable_reason()})")
    from mm_pin.laws import compile as _compile

    if _compile.available():
        print("laws: compiled by numba from their Python step (called without the GIL)")
    else:
        print(f"laws: plain Python steps ({_compile.unavailable_reason()})")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from mm_pin.experiments.compare import run_one

    config = _config(args)
    _check_controllers([args.controller])
    names = config.disturbance_names([args.disturbance] if args.disturbance is not None else None)
    if len(names) != 1:
        raise InvalidInputError(
            f"config key [scenario].disturbance lists {len(names)} disturbances {names}; "
            "simulate runs one: pass --disturbance NAME"
        )
    scenario = config.scenario(names[0], duration=args.duration, **_scenario_flags(args))
    gains = config.gain_set(args.gains)
    output = _output_file(args.output, (".npz",), args.force) if args.output is not None else None
    robot = _robot(args, config)

    with contextlib.ExitStack() as stack:
        live = None
        if args.live:
            from mm_pin.experiments.scenarios import paper_initial_state

            live = LiveSession(robot, scenario, paper_initial_state(robot)[0], wait=not args.no_wait, host=args.host)
            stack.callback(live.close)
        progress = None
        if progress_enabled(args.quiet):
            progress = Progress([scenario.duration], f"{args.controller} / {scenario.name}")
            stack.callback(progress.close)
        if not args.quiet:  # says the run has started (also to a script waiting on it)
            print(f"simulating {args.controller} / {scenario.name}: {scenario.duration:g} s", flush=True)
        outcome = run_one(
            robot,
            args.controller,
            scenario,
            gains=gains,
            callback=_callbacks(live, progress),
            callback_every=LIVE_EVERY if live is not None else PROGRESS_EVERY,
            backend=args.backend,
            log_every=args.log_every,
        )
        if progress is not None:
            progress.close()
        if live is not None:
            live.flush()
        print(outcome.result.summary())
        m = outcome.metrics
        if not m.diverged:
            print(
                f"  tip error mean {1e3 * m.tip_error_mean_m:.4g} mm, max {1e3 * m.tip_error_max_m:.4g} mm; "
                f"F error mean {1e3 * m.F_error_mean_m:.4g} mm (after {m.settle_s:g} s)"
            )
        if output is not None:
            path = outcome.result.save(output, overwrite=args.force)
            print(f"saved {path}")
        if m.diverged:
            print(f"mm-pin: the run diverged: {outcome.result.metadata.get('reason')}", file=sys.stderr)
        if live is not None and not args.no_wait and not live.stopped:
            print(f"run finished; the viewer stays at {live.url} until Ctrl-C", flush=True)
            _serve_until_interrupted(live.viewer)
    return 1 if m.diverged else 0


def _scenario_flags(args: argparse.Namespace) -> dict[str, Any]:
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


def _add_scenario_flags(parser: argparse.ArgumentParser) -> None:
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
    parser.add_argument("--ramp-time", type=_positive_float, default=None, help="T of --start ramped in s (default 3)")
    parser.add_argument(
        "--plant",
        choices=("rolling", "slip"),
        default=None,
        help="the rolling plant (default) or the plant that can slip (mm_pin.plants.slip; dt 0.1 ms)",
    )
    parser.add_argument(
        "--slip-stiffness", type=_positive_float, default=None, help="the slip plant's k in N s/m (default 1e5)"
    )


def _check_compare_targets(out: Path, names: Sequence[str], scenarios: Sequence[Scenario], force: bool) -> None:
    """Refuse, before any run, every file of ``compare --out`` that exists (without --force) or is a folder."""
    from mm_pin.viz.report import report_files

    planned = [out / f"{c}_{s.name}.npz" for c in names for s in scenarios]
    planned += report_files(out, [s.name for s in scenarios])
    for path in planned:
        if path.is_dir():
            raise InvalidInputError(f"{str(path)!r} is a folder; compare --out writes a file of that name there")
        refuse_existing(path, force, "pass --force")


def _cmd_compare(args: argparse.Namespace) -> int:
    from mm_pin.experiments.compare import compare

    config = _config(args)
    _check_controllers(args.controllers)
    names = config.disturbance_names(args.disturbances, default=DEFAULT_DISTURBANCES)
    quick: dict[str, Any] = {"duration": 3.0, "settle": 1.0} if args.quick else {}
    scenarios = [config.scenario(name, **quick, **_scenario_flags(args)) for name in names]
    gains = config.gain_set(args.gains)
    out = _output_dir(args.out) if args.out is not None else None
    robot = _robot(args, config)
    if out is not None:
        from mm_pin.experiments.scenarios import paper_reference, resolve_law

        names = [resolve_law(c, robot, paper_reference(), gains, scenarios[0].Ts).name for c in args.controllers]
        _check_compare_targets(out, names, scenarios, args.force)
    extra: dict[str, Any] = {}
    progress = None
    if progress_enabled(args.quiet):
        progress = Progress([s.duration for s in scenarios for _ in args.controllers], "compare")
        extra = {"callback": progress, "callback_every": PROGRESS_EVERY}
    try:
        table = compare(
            args.controllers, scenarios, robot=robot, gains=gains, out_dir=out, overwrite=args.force, **extra
        )
    finally:
        if progress is not None:
            progress.close()
    written = []
    if out is not None:
        from mm_pin.experiments.scenarios import scenario_reference
        from mm_pin.viz.report import write_report

        written = write_report(table, robot, scenario_reference(robot, scenarios[0]), out, overwrite=args.force)
    if args.json:
        print(json.dumps(table.records(), indent=1))
        return 0
    first = scenarios[0]
    limits = "actuator limits on" if first.limits else "no actuator limits (--no-limits)"
    start = "the paper's start" if first.start == "paper" else f"the ramped start (T = {first.ramp_time:g} s)"
    print(f"gains: {table.gains}; {start}; {limits}; errors after a settling window of {table.rows[0].settle_s:g} s")
    print(table.to_markdown())
    if out is not None:
        print(f"runs saved in {out}/ (*.npz); figures and table:")
        for path in written:
            print(f"  {path}")
    return 0


def _replay_robots(args: argparse.Namespace, runs: Sequence[SimResult]) -> list[MobileManipulator]:
    """``--urdf`` for every run, else the robot stored in each run (never a path the file names).

    ``--urdf`` must be the robot a run stores (its meshes' folder, say): another robot is refused.
    """
    if args.urdf is not None:
        from mm_pin.sim.simulator import urdf_sha256

        robot = MobileManipulator.from_urdf(args.urdf)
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


def _replayable(run: SimResult, path: str) -> SimResult:
    """``run``, refused in a sentence when it has no sample to show (a run that diverged at t = 0)."""
    if len(run) == 0:
        why = f": {run.metadata.get('reason')}" if run.diverged else ""
        raise InvalidInputError(f"run {path!r} has no samples (it stopped before its first sample{why})")
    return run


def _run_names(paths: Sequence[str]) -> list[str]:
    stems = [Path(p).stem for p in paths]
    if len(set(stems)) == len(stems):
        return stems
    return [f"{i}_{stem}" for i, stem in enumerate(stems)]


def _cmd_margins(args: argparse.Namespace) -> int:
    import warnings

    from mm_pin.experiments.config import SENSOR_PRESETS
    from mm_pin.experiments.scenarios import GAIN_SETS, MARGIN_LAWS
    from mm_pin.stability.margins import margins_markdown, margins_table

    config = _config(args)
    controllers = list(MARGIN_LAWS) if args.controllers is None else args.controllers
    _check_controllers(controllers)
    if args.gains is not None:
        gain_sets = [config.gain_set(g) for g in args.gains]
    elif config.gains is not None:
        gain_sets = [config.gains]
    else:
        gain_sets = [GAIN_SETS["paper"], GAIN_SETS["tuned"]]
    Ts = args.Ts if args.Ts is not None else (config.Ts if config.Ts is not None else 1e-3)
    if args.prototype_sensors:
        sensors = SENSOR_PRESETS["prototype"]()
    elif config.sensors is not None:
        sensors = SENSOR_PRESETS[config.sensors]()
    else:
        sensors = None
    if args.run is not None:
        return _margins_along(args, config, sensors)
    if args.along is not None or args.plot is not None:
        raise InvalidInputError("--along and --plot need a saved run: mm-pin margins RUN.npz --along 0.1")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        records = margins_table(_robot(args, config), controllers, gain_sets, Ts=Ts, sensors=sensors, at=args.at)
    if args.json:
        print(json.dumps(records, indent=1))
    else:
        where = "on the paper's circle" if args.at == "circle" else "at the paper's start, held at rest"
        print(f"linearised {where}, Ts = {Ts:g} s, sensors {'ideal' if sensors is None else 'as configured'}")
        print(margins_markdown(records))
    return 0


def _margins_along(args: argparse.Namespace, config: RunConfig, sensors: Any) -> int:
    """``mm-pin margins RUN.npz --along DT``: the frozen-time linearisation along a saved run."""
    import warnings

    from mm_pin.experiments.scenarios import GAIN_SETS, paper_reference, resolve_law
    from mm_pin.sim.simulator import SimResult
    from mm_pin.stability.along import along_markdown, margins_along

    plot = _output_file(args.plot, (".png",), args.force) if args.plot is not None else None
    run = _replayable(SimResult.load(args.run), args.run)
    robot = _replay_robots(args, [run])[0]
    choice = args.controllers[0] if args.controllers else str(run.metadata.get("controller", ""))
    gains_name = run.metadata.get("gains")
    gains = config.gain_set(args.gains[0] if args.gains else (gains_name if gains_name in GAIN_SETS else None))
    Ts = float(run.metadata.get("Ts", 1e-3))
    law = resolve_law(choice, robot, paper_reference(), gains, Ts)
    every = 0.1 if args.along is None else args.along
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        rows = margins_along(run, law, robot, every=every, sensors=sensors)  # type: ignore[arg-type]
    if args.json:
        print(json.dumps([r.as_dict() for r in rows], indent=1))
    else:
        print(
            f"{Path(args.run).name}: law {law.name!r}, gains {gains.name}, frozen-time linearisation every {every:g} s"
        )
        print(along_markdown(rows))
    if plot is not None:
        from mm_pin.viz.plots import margins_along_figure
        from mm_pin.viz.report import save_figure

        figure = margins_along_figure(rows, f"{law.name}: margins along {Path(args.run).name}")
        save_figure(figure, plot, overwrite=args.force, dpi=100)
        print(f"saved {plot}")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from mm_pin.sim.simulator import SimResult

    html = _output_file(args.html, (".html", ".htm"), args.force, ignore_case=True) if args.html is not None else None
    runs = [_replayable(SimResult.load(p), p) for p in args.runs]
    robots = _replay_robots(args, runs)
    reference_F, reference_tip = _paper_paths(runs)
    common = {
        "names": _run_names(args.runs),
        "reference_F": reference_F,
        "reference_tip": reference_tip,
        "speed": args.speed,
        "fps": args.fps,
    }
    what = f"{len(runs)} run(s) at speed x{args.speed:g}" + (
        ", with the paper's reference paths" if reference_F is not None else ""
    )
    from mm_pin.viz.meshcat import create_viewer, export_html, replay, shutdown_viewer

    if html is not None:
        path = export_html(runs, html, robots, overwrite=args.force, **common)
        print(f"saved {path}: {what}; open it in a browser (plays offline)")
        return 0
    viewer = create_viewer(host=args.host)
    try:
        replay(runs, robots, viewer=viewer, **common)
        print(f"meshcat viewer at {viewer.url()}: {what}; press Ctrl-C to stop", flush=True)
        _serve_until_interrupted(viewer)
    finally:
        shutdown_viewer(viewer)
    return 0


# ---------------------------------------------------------------------------- parser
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


def _positive_float(text: str) -> float:
    return _finite_float(text, allow_zero=False)


def _non_negative_float(text: str) -> float:
    return _finite_float(text, allow_zero=True)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``mm-pin simulate: error: ...; see --help``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _add_urdf(command: argparse.ArgumentParser) -> None:
    # Also accepted after the command; SUPPRESS keeps a value given before it.
    command.add_argument("--urdf", default=argparse.SUPPRESS, help="robot URDF (as before the command)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mm-pin``."""
    parser = _Parser(
        prog="mm-pin",
        description="Mobile manipulator on Pinocchio: RAC / AFC / PIAFC.",
        epilog="Every command has --help. Bad input exits with code 2 and one line on stderr.",
    )
    parser.add_argument(
        "--urdf", default=None, help="robot URDF (default: the config's [robot].urdf, or the packaged robot)"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="{info,simulate,compare,margins,view,tune}")

    info = sub.add_parser(
        "info",
        help="the robot's parameters and reduced inertia",
        description="The robot: parameters read from the URDF and the reduced inertia at rest.",
    )
    info.set_defaults(func=_cmd_info)
    _add_urdf(info)

    from mm_pin.experiments.scenarios import CONTROLLERS, GAIN_SETS, PAPER_SCENARIOS

    controllers, disturbances, gains = sorted(CONTROLLERS), sorted(PAPER_SCENARIOS), sorted(GAIN_SETS)
    config_help = "TOML file with [gains], [robot] and [scenario] (see mm_pin.experiments.config); flags override it"
    host_help = (
        "address the meshcat page listens on (default 127.0.0.1, this machine only); another address, such as "
        "0.0.0.0, is an explicit opt-in to serve the page to other machines (the command socket stays on 127.0.0.1)"
    )

    sim = sub.add_parser(
        "simulate",
        help="simulate one controller on the paper's task",
        description="Simulate one controller on the paper's task (F and the tip on their circles).",
    )
    own = "or your own law as path/to/file.py:Name or package.module:Name"
    sim.add_argument("--controller", default="rac-piafc", help=f"one of {controllers} (default rac-piafc), {own}")
    sim.add_argument("--disturbance", default=None, help=f"one of {disturbances} (default: the config's, or none)")
    sim.add_argument(
        "--gains", default=None, help=f"gain set, one of {gains}; replaces the config's [gains] (default tuned)"
    )
    sim.add_argument(
        "--duration", type=_positive_float, default=None, help="simulated time in s (default: the config's, or 15)"
    )
    sim.add_argument("--config", default=None, metavar="FILE.toml", help=config_help)
    sim.add_argument("-o", "--output", default=None, help="save the run to this .npz file")
    sim.add_argument("--force", action="store_true", help="overwrite an existing output file")
    sim.add_argument(
        "-q", "--quiet", action="store_true", help="no start line and no progress bar (there is none off a terminal)"
    )
    sim.add_argument(
        "--live",
        action="store_true",
        help="stream the run at real-time pace to a meshcat viewer on 127.0.0.1: prints its URL, waits for Enter "
        "(on a terminal) so that you can open it first, keeps serving after the run until Ctrl-C",
    )
    sim.add_argument("--no-wait", action="store_true", help="with --live: start at once and exit when the run ends")
    sim.add_argument("--host", default="127.0.0.1", metavar="ADDRESS", help=f"with --live: {host_help}")
    sim.add_argument(
        "--backend",
        choices=("auto", "native", "python"),
        default="auto",
        help="simulation loop: the compiled one (native), the Python one, or the compiled one where it applies "
        "(auto, default); both give the same run to round-off",
    )
    sim.add_argument(
        "--log-every",
        type=_positive_int,
        default=1,
        metavar="N",
        help="log every N-th plant step and the last (default 1: every step): for runs too long to log in full",
    )
    sim.set_defaults(func=_cmd_simulate)
    _add_scenario_flags(sim)
    _add_urdf(sim)

    cmp_ = sub.add_parser(
        "compare",
        help="the paper's comparison: controllers x disturbances",
        description="The paper's comparison: every controller on every disturbance, as a table of metrics.",
    )
    cmp_.add_argument(
        "--controllers",
        nargs="+",
        default=["rac", "rac-afc", "rac-piafc", "computed-torque"],
        help=f"from {controllers}, {own}",
    )
    cmp_.add_argument(
        "--disturbances",
        nargs="+",
        default=None,
        help=f"from {disturbances} (default: the config's, or none vibration impact)",
    )
    cmp_.add_argument(
        "--gains", default=None, help=f"gain set, one of {gains}; replaces the config's [gains] (default tuned)"
    )
    cmp_.add_argument("--config", default=None, metavar="FILE.toml", help=config_help)
    cmp_.add_argument("--json", action="store_true", help="print one JSON record per run instead of a table")
    cmp_.add_argument("--out", default=None, help="save every run, the figures and the table in this folder")
    cmp_.add_argument("--force", action="store_true", help="overwrite existing files in --out")
    cmp_.add_argument("--quick", action="store_true", help="3 s runs (1 s settling), for smoke tests")
    cmp_.add_argument("-q", "--quiet", action="store_true", help="no progress bar (there is none off a terminal)")
    cmp_.set_defaults(func=_cmd_compare)
    _add_scenario_flags(cmp_)
    _add_urdf(cmp_)

    tune = sub.add_parser(
        "tune",
        help="the AFC's inertia IN (or PIAFC's IN_P, IN_I), certified over the joint box, payloads and errors",
        description="Designs the diagonal IN that minimises the AFC estimator's worst contraction "
        "rho(I - M_r^-1 IN) over every arm angle within the URDF's limits, every payload and every inertia error "
        "in the given ranges (a semidefinite program; mm_pin.design.afc_inertia), or with --law rac-piafc the "
        "IN_P, IN_I that minimise the PIAFC estimator's radius. Prints a [gains] snippet that --config accepts.",
    )
    tune.add_argument(
        "--law", choices=("rac-afc", "rac-piafc"), default="rac-afc", help="whose inertia (default rac-afc)"
    )
    tune.add_argument("--payload", type=_non_negative_float, default=2.0, help="largest payload in kg (default 2)")
    tune.add_argument(
        "--inertia-error", type=_non_negative_float, default=0.2, help="relative inertia error, +/- (default 0.2)"
    )
    tune.add_argument("--grid", type=_positive_int, default=33, help="grid corners per arm angle (default 33)")
    tune.add_argument(
        "--gamma", type=_non_negative_float, default=None, help="ask for this contraction (radius) instead"
    )
    tune.add_argument(
        "--Kd",
        type=_non_negative_float,
        default=260.0,
        help="the RAC's arm velocity gain in 1/s (default 260, the tuned gains'): keep eig(M_r^-1 IN) "
        "below the full loop's 2/(1 + Kd Ts/2) too (PIAFC: 2 IN_P + Ts IN_I below 4 M_r/(1 + Kd Ts/2)); "
        "0 for the estimator's bound alone",
    )
    tune.add_argument(
        "--Ts", type=_positive_float, default=1e-3, help="sampling period in s, with --Kd (default 0.001)"
    )
    tune.add_argument("--config", default=None, metavar="FILE.toml", help="take the robot from its [robot].urdf")
    tune.add_argument("-o", "--output", default=None, metavar="FILE.toml", help="write the [gains] snippet here")
    tune.add_argument("--force", action="store_true", help="overwrite an existing --output file")
    tune.add_argument("--json", action="store_true", help="print the design as JSON")
    tune.set_defaults(func=_cmd_tune)
    _add_urdf(tune)

    margins = sub.add_parser(
        "margins",
        help="stability margins of the linearised closed loops",
        description="Closed-loop poles, loop-at-a-time margins, disk margins and sensitivity peaks, linearised on "
        "the paper's circle at each controller's relative equilibrium (mm_pin.stability).",
    )
    margins.add_argument(
        "run", nargs="?", default=None, help="a saved run (.npz): linearise along it (frozen time) instead"
    )
    margins.add_argument(
        "--controllers",
        nargs="+",
        default=None,
        help=f"from {controllers}, {own} (default rac rac-afc rac-piafc computed-torque; with a run: its own)",
    )
    margins.add_argument("--along", type=_positive_float, default=None, help="with a run: spacing in s (default 0.1)")
    margins.add_argument("--plot", default=None, metavar="FILE.png", help="with a run: plot the margins against time")
    margins.add_argument("--force", action="store_true", help="overwrite an existing --plot file")
    margins.add_argument(
        "--gains", nargs="+", default=None, help=f"gain sets from {gains} (default: the config's, or paper tuned)"
    )
    margins.add_argument(
        "--Ts", type=_positive_float, default=None, help="control period in s (default: the config's, or 0.001)"
    )
    margins.add_argument("--config", default=None, metavar="FILE.toml", help=config_help)
    margins.add_argument(
        "--prototype-sensors", action="store_true", help="model the 30 Hz filter of SensorSpec.prototype()"
    )
    margins.add_argument(
        "--at",
        choices=["circle", "start"],
        default="circle",
        help="linearise on the paper's circle (steady run, default) or at its start configuration held at rest",
    )
    margins.add_argument("--json", action="store_true", help="print JSON records instead of a table")
    margins.set_defaults(func=_cmd_margins)
    _add_urdf(margins)

    view = sub.add_parser(
        "view",
        help="replay saved runs in meshcat (or write them as one HTML file)",
        description="Replay saved runs (.npz) in 3-D: the first opaque, the others as ghosts, with the traces of F "
        "and of the tip and, for the paper's scenarios, their reference paths. Without --html, a meshcat server "
        "is started on 127.0.0.1 and its URL printed; Ctrl-C stops it.",
    )
    view.add_argument("runs", nargs="+", metavar="RUN.npz", help="run files written by simulate -o or compare --out")
    view.add_argument("--html", default=None, metavar="OUT.html", help="write one self-contained HTML file instead")
    view.add_argument("--speed", type=_positive_float, default=1.0, help="playback speed factor (default 1)")
    view.add_argument("--fps", type=_positive_float, default=30.0, help="playback frame rate (default 30)")
    view.add_argument("--force", action="store_true", help="overwrite an existing --html file")
    view.add_argument("--host", default="127.0.0.1", metavar="ADDRESS", help=f"without --html: {host_help}")
    view.set_defaults(func=_cmd_view)
    _add_urdf(view)
    return parser


class _Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C (every cleanup runs) but exiting with 128 + 15."""


def _interrupt(signum: int, frame: Any) -> None:
    raise _Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mm-pin``; returns the exit code.

    SIGTERM is handled like Ctrl-C, so that a meshcat server started here is stopped too.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = None
    with contextlib.suppress(ValueError):  # not in the main thread: leave signals alone
        previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        code = int(args.func(args))
        sys.stdout.flush()  # so that a closed pipe is reported here, not at exit
        return code
    except MMPinError as exc:
        print(f"mm-pin: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (`mm-pin compare --json | head`): stop quietly
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as exc:  # a file system problem: still one line
        print(f"mm-pin: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        terminated = isinstance(exc, _Terminated)
        print(f"mm-pin: {'terminated' if terminated else 'interrupted'}", file=sys.stderr)
        return 143 if terminated else 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
