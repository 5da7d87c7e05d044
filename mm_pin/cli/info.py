"""``mm-pin info``: the robot's parameters read from its URDF and its reduced inertia at rest."""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin

from mm_pin.cli.common import load_robot
from mm_pin.model.description import file_root_link, joint_axis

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
    rL, rR = g.radii
    radius = f"r = {g.r:.6g} m" if rL == rR else f"r_L = {rL:.6g} m, r_R = {rR:.6g} m"
    print(f"  wheels {layout.wheels[0]} (left), {layout.wheels[1]} (right): {radius}, track 2b = {2 * g.b:.6g} m")
    which = "the arm's base" if robot.options.platform_point is None else "platform_point"
    print(
        f"  G to F ({which}, the task's platform point): d = {g.d + 0.0:.6g} m forward, {g.d_y + 0.0:.6g} m to the "
        f"left; platform frame {g.root_height + 0.0:.6g} m above the ground"
    )
    if g.axle_offset != (0.0, 0.0):
        x_a, y_a = g.axle_offset
        base = file_root_link(robot.urdf_xml)
        print(
            f"  platform frame G: the wheels' axle midpoint, at ({x_a:g}, {y_a:g}) m of {base} (the configuration's "
            "x, y are G's)"
        )
    model = robot.model
    data = model.createData()
    q_pin = pin.neutral(model)
    pin.forwardKinematics(model, data, q_pin)
    for joint in layout.arm:
        jid = model.getJointId(joint.name)
        axis = data.oMi[jid].rotation @ joint_axis(model, jid)
        axis_text = ", ".join(f"{a + 0.0:.3g}" for a in axis)
        print(f"  arm joint {joint.name} ({joint.kind}), axis ({axis_text}) in the platform frame at rest")
    print(f"  end effector {robot.end_effector}; casters {', '.join(robot.casters) or 'none'}")
    if robot.locked:
        locked = ", ".join(f"{name} = {value:g}" for name, value in robot.locked)
        print(f"  locked ({len(robot.locked)}): {locked}")
    for repair in robot.inertia_repairs:
        print(f"  repaired inertia: {repair.describe()}")
    com = pin.centerOfMass(model, data, q_pin)
    centre = ", ".join(f"{c + 0.0:.4g}" for c in com)
    print(f"  mass {pin.computeTotalMass(model):.6g} kg, centre of mass at rest ({centre}) m")
    pairs = zip(layout.arm, robot.arm_joint_limits, strict=True)
    limits = ", ".join(f"{j.name} [{lo:.4g}, {hi:.4g}]" for j, (lo, hi) in pairs)
    print(f"  joint limits: {limits}")
    if g.links:
        lengths = ", ".join(f"l{i + 1} = {v} m" for i, v in enumerate(g.links))
        print(f"  planar arm, link lengths {lengths} (reach {sum(g.links):.3f} m)")
    drives = []
    for name, effort, speed in zip(layout.actuator_names, robot.effort_limits, robot.velocity_limits, strict=True):
        e = f"{effort:.4g}" if np.isfinite(effort) else "none"
        v = f"{speed:.4g}" if np.isfinite(speed) else "none"
        drives.append(f"{name} {e} / {v}")
    print(
        f"  drive limits, effort [N m or N] / speed [rad/s or m/s] (URDF <limit>; none: unlimited): {', '.join(drives)}"
    )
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
