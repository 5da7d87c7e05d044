"""``mm-pin info``: the robot's parameters read from its URDF and its reduced inertia at rest."""

from __future__ import annotations

import argparse

import numpy as np

from mm_pin.cli.common import load_robot

NAME = "info"
HELP = "the robot's parameters and reduced inertia"
DESCRIPTION = "The robot: parameters read from the URDF and the reduced inertia at rest."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """No argument but ``--urdf``."""


def run(args: argparse.Namespace) -> int:
    """``mm-pin info``; returns the exit code."""
    robot = load_robot(args)
    g = robot.geometry
    layout = robot.layout
    print(f"robot: {robot.source}")
    print(f"  {layout.describe()}")
    print(f"  wheel radius r = {g.r} m, half track b = {g.b} m, G to F d = {g.d} m")
    if g.links:
        lengths = ", ".join(f"l{i + 1} = {v} m" for i, v in enumerate(g.links))
        print(f"  planar arm, link lengths {lengths} (reach {sum(g.links):.3f} m)")
    print(f"  torque limits {robot.effort_limits.tolist()} N m ({', '.join(layout.actuator_names)})")
    M_r, _ = robot.reduced_dynamics(np.zeros(layout.nq), np.zeros(layout.n))
    print("  reduced inertia M_r at rest, every joint at 0 [kg m^2]:")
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
