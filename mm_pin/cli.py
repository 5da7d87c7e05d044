"""The ``mm-pin`` command line, a thin layer over the library.

Every command prints one clear line and exits non-zero on bad input; package errors are
never shown as tracebacks.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from mm_pin.errors import MMPinError
from mm_pin.robot import MobileManipulator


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


def _cmd_simulate(args: argparse.Namespace) -> int:
    from mm_pin.controllers.base import ZeroTorque
    from mm_pin.simulator import Simulator

    robot = MobileManipulator.from_urdf(args.urdf)
    if args.controller != "zero":
        raise MMPinError(f"unknown controller {args.controller!r}; choose from ['zero']")
    q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 1.2])
    nu0 = np.array([2.0, 1.5, 0.2, -0.2])
    result = Simulator(robot, dt=args.dt).run(ZeroTorque(), q0, nu0, args.duration)
    print(result.summary())
    E0 = robot.kinetic_energy(result.q[0], result.nu[0])
    E1 = robot.kinetic_energy(result.q[-1], result.nu[-1])
    print(f"  kinetic energy {E0:.9f} J -> {E1:.9f} J (relative change {abs(E1 / E0 - 1):.2e})")
    if args.output:
        path = result.save(args.output, overwrite=args.force)
        print(f"saved {path}")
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

    sim = sub.add_parser("simulate", help="simulate one run and print its summary")
    sim.add_argument("--controller", default="zero", help="controller name (default: zero, open loop)")
    sim.add_argument("--duration", type=_positive_float, default=5.0, help="simulated time in s")
    sim.add_argument("--dt", type=_positive_float, default=1e-3, help="plant step in s")
    sim.add_argument("-o", "--output", default=None, help="save the run to this .npz file")
    sim.add_argument("--force", action="store_true", help="overwrite an existing output file")
    sim.set_defaults(func=_cmd_simulate)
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
