"""``mm-pin margins``: stability margins of the linearised closed loops (:mod:`mm_pin.stability`).

Closed-loop poles, loop-at-a-time margins, disk margins and sensitivity peaks, linearised
on the paper's circle (or at its start), or along a saved run (frozen time).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mm_pin.cli.common import (
    CONFIG_HELP,
    OWN_LAW_HELP,
    check_controllers,
    listed_names,
    load_robot,
    output_file,
    positive_float,
    replay_robots,
    replayable,
    run_config,
)
from mm_pin.errors import InvalidInputError

if TYPE_CHECKING:  # pragma: no cover
    from mm_pin.experiments.config import RunConfig

NAME = "margins"
HELP = "stability margins of the linearised closed loops"
DESCRIPTION = (
    "Closed-loop poles, loop-at-a-time margins, disk margins and sensitivity peaks, linearised on "
    "the paper's circle at each controller's relative equilibrium (mm_pin.stability)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """A saved run (optional), the controllers, gains, period and sensors, and the output."""
    controllers, _, gains = listed_names()
    parser.add_argument(
        "run", nargs="?", default=None, help="a saved run (.npz): linearise along it (frozen time) instead"
    )
    parser.add_argument(
        "--controllers",
        nargs="+",
        default=None,
        help=f"from {controllers}, {OWN_LAW_HELP} (default rac rac-afc rac-piafc computed-torque; with a run: its own)",
    )
    parser.add_argument("--along", type=positive_float, default=None, help="with a run: spacing in s (default 0.1)")
    parser.add_argument("--plot", default=None, metavar="FILE.png", help="with a run: plot the margins against time")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --plot file")
    parser.add_argument(
        "--gains", nargs="+", default=None, help=f"gain sets from {gains} (default: the config's, or paper tuned)"
    )
    parser.add_argument(
        "--Ts",
        type=positive_float,
        default=None,
        help="control period in s (default: the config's Ts, else its dt, else 0.001)",
    )
    parser.add_argument("--config", default=None, metavar="FILE.toml", help=CONFIG_HELP)
    parser.add_argument(
        "--prototype-sensors", action="store_true", help="model the 30 Hz filter of SensorSpec.prototype()"
    )
    parser.add_argument(
        "--at",
        choices=["circle", "start"],
        default="circle",
        help="linearise on the circle (the paper's, or the config's [task]; steady run, default) or at its start "
        "configuration held at rest",
    )
    parser.add_argument("--json", action="store_true", help="print JSON records instead of a table")


def run(args: argparse.Namespace) -> int:
    """``mm-pin margins``; returns the exit code."""
    import warnings

    from mm_pin.experiments.config import SENSOR_PRESETS
    from mm_pin.experiments.margins import margins_table
    from mm_pin.experiments.scenarios import GAIN_SETS, MARGIN_LAWS
    from mm_pin.stability.margins import margins_markdown

    config = run_config(args)
    controllers = list(MARGIN_LAWS) if args.controllers is None else args.controllers
    check_controllers(controllers)
    robot = None if args.run is not None else load_robot(args, config)
    if args.gains is not None:
        gain_sets = [config.gain_set(g, robot) for g in args.gains]
    elif config.gains is not None:
        gain_sets = [config.gain_set(None, robot)]
    elif robot is not None and not GAIN_SETS["tuned"].fits(robot.layout):
        gain_sets = [config.gain_set("default", robot)]
    else:
        gain_sets = [GAIN_SETS["paper"], GAIN_SETS["tuned"]]
    # The control period the run file's simulation uses: its Ts, else its dt (simulate's default), else 1 ms.
    Ts = next(v for v in (args.Ts, config.Ts, config.dt, 1e-3) if v is not None)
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
        assert robot is not None
        reference = None
        if config.task is not None:
            reference = config.task.circle(robot) if args.at == "circle" else config.task.at_rest(robot)
        records = margins_table(robot, controllers, gain_sets, Ts=Ts, sensors=sensors, at=args.at, reference=reference)
    if args.json:
        print(json.dumps(records, indent=1))
    else:
        paper = "the paper's" if config.task is None else "the [task]'s"
        where = f"on {paper} circle" if args.at == "circle" else f"at {paper} start, held at rest"
        print(f"linearised {where}, Ts = {Ts:g} s, sensors {'ideal' if sensors is None else 'as configured'}")
        print(margins_markdown(records))
    return 0


def _margins_along(args: argparse.Namespace, config: RunConfig, sensors: Any) -> int:
    """``mm-pin margins RUN.npz --along DT``: the frozen-time linearisation along a saved run."""
    import warnings

    from mm_pin.experiments.scenarios import GAIN_SETS, resolve_law, task_reference
    from mm_pin.sim.result import SimResult
    from mm_pin.stability.along import along_markdown, margins_along

    plot = output_file(args.plot, (".png",), args.force) if args.plot is not None else None
    run = replayable(SimResult.load(args.run), args.run)
    robot = replay_robots(args, [run])[0]
    choice = args.controllers[0] if args.controllers else str(run.metadata.get("controller", ""))
    gains_name = run.metadata.get("gains")
    named = args.gains[0] if args.gains else (gains_name if gains_name in GAIN_SETS else None)
    gains = config.gain_set(named, robot)
    Ts = float(run.metadata.get("Ts", 1e-3))
    law = resolve_law(choice, robot, task_reference(robot), gains, Ts)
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

        figure = margins_along_figure(
            rows, f"{law.name}: margins along {Path(args.run).name}", robot.layout.actuator_names
        )
        save_figure(figure, plot, overwrite=args.force, dpi=100)
        print(f"saved {plot}")
    return 0
