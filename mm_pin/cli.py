"""The ``mm-pin`` command line, a thin layer over the library.

Every command prints one clear line and exits non-zero on bad input; package errors are
never shown as tracebacks.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mm_pin.errors import InvalidInputError, MMPinError, ResultExistsError
from mm_pin.robot import MobileManipulator

if TYPE_CHECKING:  # pragma: no cover
    from mm_pin.scenarios import GainSet, Scenario


def _cmd_info(args: argparse.Namespace) -> int:
    robot = MobileManipulator.from_urdf(args.urdf)
    g = robot.geometry
    print(f"robot: {robot.source}")
    print(f"  wheel radius r = {g.r} m, half track b = {g.b} m, G to F d = {g.d} m")
    print(f"  link lengths l1 = {g.l1} m, l2 = {g.l2} m (reach {g.l1 + g.l2:.3f} m)")
    print(f"  torque limits {robot.effort_limits.tolist()} N m (wheel L, wheel R, joint 1, joint 2)")
    M_r, _ = robot.reduced_dynamics(np.zeros(7), np.zeros(4))
    print("  reduced inertia M_r at rest, arm stretched ahead [kg m^2]:")
    for row in M_r:
        print("    " + "  ".join(f"{x:+.4f}" for x in row))
    return 0


def _scenarios(names: Sequence[str], quick: bool) -> list[Scenario]:
    from mm_pin.scenarios import PAPER_SCENARIOS

    out = []
    for name in names:
        if name not in PAPER_SCENARIOS:
            raise InvalidInputError(f"unknown disturbance {name!r}; choose from {sorted(PAPER_SCENARIOS)}")
        scenario = PAPER_SCENARIOS[name]
        out.append(dataclasses.replace(scenario, duration=3.0, settle=1.0) if quick else scenario)
    return out


def _gains(name: str) -> GainSet:
    from mm_pin.scenarios import GAIN_SETS

    if name not in GAIN_SETS:
        raise InvalidInputError(f"unknown gain set {name!r}; choose from {sorted(GAIN_SETS)}")
    return GAIN_SETS[name]


def _cmd_simulate(args: argparse.Namespace) -> int:
    from mm_pin.compare import run_one

    robot = MobileManipulator.from_urdf(args.urdf)
    scenario = _scenarios([args.disturbance], quick=False)[0]
    scenario = dataclasses.replace(scenario, duration=args.duration, settle=min(scenario.settle, 0.5 * args.duration))
    if args.output and Path(args.output).exists() and not args.force:
        raise ResultExistsError(f"{args.output!r} exists; pass --force to replace it")
    outcome = run_one(robot, args.controller, scenario, gains=_gains(args.gains))
    print(outcome.result.summary())
    m = outcome.metrics
    if not m.diverged:
        print(
            f"  tip error mean {1e3 * m.tip_error_mean_m:.4g} mm, max {1e3 * m.tip_error_max_m:.4g} mm; "
            f"F error mean {1e3 * m.F_error_mean_m:.4g} mm (after {m.settle_s:g} s)"
        )
    if args.output:
        path = outcome.result.save(args.output, overwrite=args.force)
        print(f"saved {path}")
    return 1 if m.diverged else 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from mm_pin.compare import compare
    from mm_pin.scenarios import paper_reference

    robot = MobileManipulator.from_urdf(args.urdf)
    scenarios = _scenarios(args.disturbances, args.quick)
    out = Path(args.out) if args.out else None
    table = compare(
        args.controllers, scenarios, robot=robot, gains=_gains(args.gains), out_dir=out, overwrite=args.force
    )
    if args.json:
        print(json.dumps(table.records(), indent=1))
        return 0
    print(f"gains: {table.gains}; errors after a settling window of {table.rows[0].settle_s:g} s")
    print(table.to_markdown())
    if out is not None:
        from mm_pin.viz.report import write_report

        written = write_report(table, robot, paper_reference(), out, overwrite=args.force)
        print(f"runs saved in {out}/ (*.npz); figures and table:")
        for path in written:
            print(f"  {path}")
    return 0


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mm-pin``."""
    parser = argparse.ArgumentParser(prog="mm-pin", description="Mobile manipulator on Pinocchio: RAC / AFC / PIAFC.")
    parser.add_argument("--urdf", default=None, help="robot URDF (default: the packaged robot)")
    sub = parser.add_subparsers(dest="command", required=True)

    info = sub.add_parser("info", help="the robot's parameters and reduced inertia")
    info.set_defaults(func=_cmd_info)

    from mm_pin.scenarios import CONTROLLERS, GAIN_SETS, PAPER_SCENARIOS

    controllers, disturbances, gains = sorted(CONTROLLERS), sorted(PAPER_SCENARIOS), sorted(GAIN_SETS)
    sim = sub.add_parser("simulate", help="simulate one controller on the paper's task")
    sim.add_argument("--controller", default="rac-piafc", help=f"one of {controllers} (default rac-piafc)")
    sim.add_argument("--disturbance", default="none", help=f"one of {disturbances} (default none)")
    sim.add_argument("--gains", default="tuned", help=f"gain set, one of {gains} (default tuned)")
    sim.add_argument("--duration", type=_positive_float, default=15.0, help="simulated time in s (default 15)")
    sim.add_argument("-o", "--output", default=None, help="save the run to this .npz file")
    sim.add_argument("--force", action="store_true", help="overwrite an existing output file")
    sim.set_defaults(func=_cmd_simulate)

    cmp_ = sub.add_parser("compare", help="the paper's comparison: controllers x disturbances")
    cmp_.add_argument(
        "--controllers",
        nargs="+",
        default=["rac", "rac-afc", "rac-piafc", "computed-torque"],
        help=f"from {controllers}",
    )
    cmp_.add_argument("--disturbances", nargs="+", default=["none", "vibration", "impact"], help=f"from {disturbances}")
    cmp_.add_argument("--gains", default="tuned", help=f"gain set, one of {gains} (default tuned)")
    cmp_.add_argument("--json", action="store_true", help="print one JSON record per run instead of a table")
    cmp_.add_argument("--out", default=None, help="save every run, the figures and the table in this folder")
    cmp_.add_argument("--force", action="store_true", help="overwrite existing files in --out")
    cmp_.add_argument("--quick", action="store_true", help="3 s runs (1 s settling), for smoke tests")
    cmp_.set_defaults(func=_cmd_compare)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mm-pin``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except MMPinError as exc:
        print(f"mm-pin: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
