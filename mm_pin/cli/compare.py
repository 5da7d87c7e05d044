"""``mm-pin compare``: the paper's comparison, every controller on every disturbance, as a table of metrics.

Gains, robot and scenario come from ``--config FILE.toml`` (:mod:`mm_pin.experiments.config`);
flags given on the command line override the file. ``--out`` saves every run, the figures
and the table (:mod:`mm_pin.viz.report`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mm_pin.cli.common import (
    CONFIG_HELP,
    OWN_LAW_HELP,
    add_scenario_flags,
    check_controllers,
    listed_names,
    load_robot,
    run_config,
    scenario_flags,
)
from mm_pin.cli.progress import PROGRESS_EVERY, Progress, progress_enabled
from mm_pin.errors import InvalidInputError
from mm_pin.files import refuse_existing

if TYPE_CHECKING:  # pragma: no cover
    from mm_pin.experiments.scenarios import Scenario

#: The disturbances compared when neither ``--disturbances`` nor the config names any.
DEFAULT_DISTURBANCES = ("none", "vibration", "impact")

NAME = "compare"
HELP = "the paper's comparison: controllers x disturbances"
DESCRIPTION = "The paper's comparison: every controller on every disturbance, as a table of metrics."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Controllers, disturbances, gains, output, then the scenario flags."""
    controllers, disturbances, gains = listed_names()
    parser.add_argument(
        "--controllers",
        nargs="+",
        default=["rac", "rac-afc", "rac-piafc", "computed-torque"],
        help=f"from {controllers}, {OWN_LAW_HELP}",
    )
    parser.add_argument(
        "--disturbances",
        nargs="+",
        default=None,
        help=f"from {disturbances} (default: the config's, or none vibration impact)",
    )
    parser.add_argument(
        "--gains", default=None, help=f"gain set, one of {gains}; replaces the config's [gains] (default tuned)"
    )
    parser.add_argument("--config", default=None, metavar="FILE.toml", help=CONFIG_HELP)
    parser.add_argument("--json", action="store_true", help="print one JSON record per run instead of a table")
    parser.add_argument("--out", default=None, help="save every run, the figures and the table in this folder")
    parser.add_argument("--force", action="store_true", help="overwrite existing files in --out")
    parser.add_argument("--quick", action="store_true", help="3 s runs (1 s settling), for smoke tests")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar (there is none off a terminal)")
    add_scenario_flags(parser)


def run(args: argparse.Namespace) -> int:
    """``mm-pin compare``; returns the exit code."""
    from mm_pin.experiments.compare import compare

    config = run_config(args)
    check_controllers(args.controllers)
    names = config.disturbance_names(args.disturbances, default=DEFAULT_DISTURBANCES)
    quick: dict[str, Any] = {"duration": 3.0, "settle": 1.0} if args.quick else {}
    scenarios = [config.scenario(name, **quick, **scenario_flags(args)) for name in names]
    out = _output_dir(args.out) if args.out is not None else None
    robot = load_robot(args, config)
    gains = config.gain_set(args.gains, robot)
    if out is not None:
        from mm_pin.experiments.scenarios import resolve_law, task_reference

        names = [resolve_law(c, robot, task_reference(robot), gains, scenarios[0].Ts).name for c in args.controllers]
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


def _check_compare_targets(out: Path, names: Sequence[str], scenarios: Sequence[Scenario], force: bool) -> None:
    """Refuse, before any run, every file of ``compare --out`` that exists (without --force) or is a folder."""
    from mm_pin.experiments.compare import run_file
    from mm_pin.viz.report import report_files

    planned = [run_file(out, c, s.name) for c in names for s in scenarios]
    planned += report_files(out, [s.name for s in scenarios])
    for path in planned:
        if path.is_dir():
            raise InvalidInputError(f"{str(path)!r} is a folder; compare --out writes a file of that name there")
        refuse_existing(path, force, "pass --force")
