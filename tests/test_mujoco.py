"""MuJoCo, a second engine with real contact wheels, against the rolling plant (optional: needs ``mujoco``).

The MJCF is generated from the packaged URDF (``tests/mujoco_model.py``). Both engines start at
rest; the wheels get constant torques within friction for 1 s, the arm is free. MuJoCo's soft
contacts first settle for 0.3 s.
"""

from __future__ import annotations

import numpy as np
import pytest

import mm_pin as mp

mujoco = pytest.importorskip("mujoco", reason="mujoco is not installed (pip install mujoco): the second-engine check")

from tests.mujoco_model import mjcf  # noqa: E402
from tests.test_actuators import ConstantTorque  # noqa: E402

TAU = (2.0, 1.0)  # N m: a curve, within friction


def _mujoco_run(robot: mp.MobileManipulator, dt: float, duration: float) -> np.ndarray:
    """(x, y, yaw) of the platform after ``duration`` s, relative to where it settled."""
    model = mujoco.MjModel.from_xml_string(mjcf(robot.urdf_xml, dt))
    data = mujoco.MjData(model)
    for _ in range(round(0.3 / dt)):
        mujoco.mj_step(model, data)
    data.qvel[:] = 0.0
    x0, y0 = data.qpos[0], data.qpos[1]
    left, right = model.joint("wheel_left_joint").dofadr[0], model.joint("wheel_right_joint").dofadr[0]
    for _ in range(round(duration / dt)):
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[left], data.qfrc_applied[right] = TAU
        mujoco.mj_step(model, data)
        assert data.ncon == 4  # both wheels and both casters on the ground throughout
    w, x, y, z = data.qpos[3:7]
    return np.array([data.qpos[0] - x0, data.qpos[1] - y0, np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))])


def test_mujoco_converges_onto_the_rolling_plant() -> None:
    """The gap to mm_pin's rolling run halves with MuJoCo's step (first order): 53, 27, 13 um here."""
    robot = mp.MobileManipulator.from_urdf()
    ours = mp.Simulator(robot, dt=1e-4).run(ConstantTorque([*TAU, 0.0, 0.0]), np.zeros(7), np.zeros(4), 1.0)
    end = ours.q[-1, :3]
    assert np.hypot(*end[:2]) > 0.2 and abs(end[2]) > 0.1  # it went somewhere, and turned
    gaps = [float(np.abs(_mujoco_run(robot, dt, 1.0) - end).max()) for dt in (2e-4, 1e-4, 5e-5)]
    assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 3e-5, gaps
    assert gaps[1] / gaps[2] > 1.6, gaps
