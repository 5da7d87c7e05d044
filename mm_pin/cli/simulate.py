"""``mm-pin simulate``: one controller on the paper's task, optionally streamed live to meshcat.

Gains, robot and scenario come from ``--config FILE.toml`` (:mod:`mm_pin.experiments.config`);
flags given on the command line override the file. ``--live`` streams the run at real-time
pace to a meshcat viewer (:class:`LiveSession`).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from mm_pin.cli.common import (
    CONFIG_HELP,
    HOST_HELP,
    OWN_LAW_HELP,
    add_scenario_flags,
    check_controllers,
    listed_names,
    load_robot,
    output_file,
    positive_float,
    positive_int,
    reference_paths,
    run_config,
    scenario_flags,
    serve_until_interrupted,
)
from mm_pin.cli.progress import PROGRESS_EVERY, Progress, progress_enabled
from mm_pin.errors import InvalidInputError
from mm_pin.model.robot import MobileManipulator

if TYPE_CHECKING:  # pragma: no cover
    import meshcat

    from mm_pin.experiments.metrics import RunMetrics
    from mm_pin.experiments.scenarios import Scenario
    from mm_pin.sim.result import SimResult
    from mm_pin.validation import FloatArray
    from mm_pin.viz.live import LiveViewer

#: Simulator callback period in plant steps with a live viewer.
LIVE_EVERY = 10
#: How long a live run waits for the meshcat server to acknowledge one command [ms].
LIVE_REPLY_TIMEOUT_MS = 5000

NAME = "simulate"
HELP = "simulate one controller on the paper's task"
DESCRIPTION = "Simulate one controller on the paper's task (F and the tip on their circles)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The run, its output and ``--live``, then the scenario flags."""
    controllers, disturbances, gains = listed_names()
    parser.add_argument(
        "--controller", default="rac-piafc", help=f"one of {controllers} (default rac-piafc), {OWN_LAW_HELP}"
    )
    parser.add_argument("--disturbance", default=None, help=f"one of {disturbances} (default: the config's, or none)")
    parser.add_argument(
        "--gains", default=None, help=f"gain set, one of {gains}; replaces the config's [gains] (default tuned)"
    )
    parser.add_argument(
        "--duration", type=positive_float, default=None, help="simulated time in s (default: the config's, or 15)"
    )
    parser.add_argument("--config", default=None, metavar="FILE.toml", help=CONFIG_HELP)
    parser.add_argument("-o", "--output", default=None, help="save the run to this .npz file")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output file")
    parser.add_argument(
        "--strict",
        action="store_true",
        help="exit with code 3 when the run is not physical throughout (a contact unloads, a wheel needs more "
        "than friction gives, the robot tips over); default: a warning, exit 0",
    )
    parser.add_argument(
        "-q", "--quiet", action="store_true", help="no start line and no progress bar (there is none off a terminal)"
    )
    parser.add_argument(
        "--live",
        action="store_true",
        help="stream the run at real-time pace to a meshcat viewer on 127.0.0.1: prints its URL, waits for Enter "
        "(on a terminal) so that you can open it first, keeps serving after the run until Ctrl-C",
    )
    parser.add_argument("--no-wait", action="store_true", help="with --live: start at once and exit when the run ends")
    parser.add_argument("--host", default="127.0.0.1", metavar="ADDRESS", help=f"with --live: {HOST_HELP}")
    parser.add_argument(
        "--backend",
        choices=("auto", "native", "python"),
        default="auto",
        help="simulation loop: the compiled one (native), the Python one, or the compiled one where it applies "
        "(auto, default); both give the same run to round-off",
    )
    parser.add_argument(
        "--log-every",
        type=positive_int,
        default=1,
        metavar="N",
        help="log every N-th plant step and the last (default 1: every step): for runs too long to log in full",
    )
    add_scenario_flags(parser)


def run(args: argparse.Namespace) -> int:
    """``mm-pin simulate``; returns the exit code."""
    from mm_pin.experiments.compare import run_one

    config = run_config(args)
    check_controllers([args.controller])
    names = config.disturbance_names([args.disturbance] if args.disturbance is not None else None)
    if len(names) != 1:
        raise InvalidInputError(
            f"config key [scenario].disturbance lists {len(names)} disturbances {names}; "
            "simulate runs one: pass --disturbance NAME"
        )
    scenario = config.scenario(names[0], duration=args.duration, **scenario_flags(args))
    output = output_file(args.output, (".npz",), args.force) if args.output is not None else None
    robot = load_robot(args, config)
    gains = config.gain_set(args.gains, robot)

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
            print(_support_line(m))
        if output is not None:
            path = outcome.result.save(output, overwrite=args.force)
            print(f"saved {path}")
        if not m.diverged and not m.physical:  # after the save: a refused save is then the one line
            print(
                f"mm-pin: warning: the run is physical only until t = {m.physical_until_s:.3f} s "
                f"({_why(robot, outcome.result, m)}); what "
                "follows is the rolling model's, not the robot's",
                file=sys.stderr,
            )
        if m.diverged:
            print(f"mm-pin: the run diverged: {outcome.result.metadata.get('reason')}", file=sys.stderr)
        if live is not None and not args.no_wait and not live.stopped:
            print(f"run finished; the viewer stays at {live.url} until Ctrl-C", flush=True)
            serve_until_interrupted(live.viewer)
    if m.diverged:
        return 1
    return 3 if args.strict and not m.physical else 0


def _support_line(m: RunMetrics) -> str:
    """The loads, the tip-over margin and the validity of a run, in one line (at the samples they were evaluated)."""
    if not m.contacts:
        return "  support: not evaluated"
    least = min(range(len(m.contacts)), key=lambda i: m.normal_load_min_N[i])
    loads = f"least normal load {m.normal_load_min_N[least]:.4g} N ({m.contacts[least]})"
    verdict = "physical throughout" if m.physical else f"physical until {m.physical_until_s:.3f} s"
    where = _samples(m.conditions.get("load_stride"))
    return (
        f"  support ({where}): {loads}, tip-over margin >= {100 * m.tip_margin_min_m:.3g} cm, "
        f"friction use <= {m.friction_ratio_max:.3g}, valid {math.floor(1e5 * m.valid_fraction) / 1e3:g} % "
        f"({verdict}); "
        f"on the drive limits {max(m.drive_limited_s, default=0.0):.3g} s (the most of any drive, in total)"
    )


def _why(robot: MobileManipulator, result: SimResult, m: RunMetrics) -> str:
    """Why the run left the physical range at its first invalid sample: tipping, an unloaded contact, friction."""
    import numpy as np

    from mm_pin.experiments.support import support_loads

    stride = m.conditions.get("load_stride")
    history = support_loads(robot, result, stride=stride if isinstance(stride, int) and stride >= 1 else 1)
    bad = np.flatnonzero(~history.valid)
    if not bad.size:
        return "a contact unloads or a wheel needs more than friction gives"
    k = int(bad[0])
    if history.tip_margin[k] < 0:
        return (
            "the robot tips over: its centre of pressure is outside the support polygon, by "
            f"{-100 * history.tip_margin[k]:.3g} cm"
        )
    if not history.supported[k]:
        return f"a contact unloads: {history.contacts[int(np.argmin(history.N[k]))]} carries {history.N[k].min():.3g} N"
    return f"a wheel needs more than friction gives: friction use {history.friction_use[k].max():.3g}"


def _samples(stride: object) -> str:
    """Which logged samples the support was evaluated at: "every sample", "every 2nd sample", "every 10th sample"."""
    if stride == 1:
        return "every sample"
    if not isinstance(stride, int):
        return "at the samples it was evaluated"
    suffix = "th" if 10 <= stride % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(stride % 10, "th")
    return f"every {stride}{suffix} sample"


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


def _frame_live_scene(live: LiveViewer, robot: MobileManipulator, scenario: Scenario) -> None:
    """Draw the task's reference paths over the run and frame the camera on them."""
    live.show_references(*reference_paths(robot, scenario.duration))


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
        Address the new server's page listens on (``--host``; see :func:`mm_pin.viz.viewer.create_viewer`).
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
        from mm_pin.viz.live import LiveOptions, LiveViewer
        from mm_pin.viz.viewer import create_viewer

        self.viewer = create_viewer(host=host) if viewer is None else viewer
        self.stopped = False
        try:
            self.live = LiveViewer(robot, self.viewer, options=LiveOptions(realtime=True))
            _frame_live_scene(self.live, robot, scenario)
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
        from mm_pin.viz.viewer import shutdown_viewer

        shutdown_viewer(self.viewer)
