"""MuJoCo, a second engine with real contact wheels, against the rolling and the slip plant (needs ``mujoco``).

The MJCF is generated from the packaged URDF (``tests/mujoco_model.py``). Both engines start at
rest; the wheels get constant torques for a while, the arm is free. MuJoCo's soft contacts
first settle for 0.3 s.

* Within friction, MuJoCo converges onto the rolling plant as its step shrinks.
* In a skid it does not converge onto the slip plant, and the reason is measured here. MuJoCo's
  convex soft contact loads a sliding contact more than the rigid-body equations do, by more the
  faster it slides: the wheels' mean normal force is 10 % above the slip plant's at a mean slip of
  0.09 m/s, 30 % at 0.25 m/s and 75 % at 0.7 m/s, where it loses contact on most steps
  (``python analysis/skid_engines.py``). Its step and its contact time constant do not change it.
  Its friction is Coulomb on those loads: scaled by them, the spin agrees with the slip plant's to
  0.2 %. The skid's independent reference is Drake (``tests/test_drake_skid.py``), whose compliant
  point contacts load a sliding wheel as the springs do.
"""

from __future__ import annotations

import numpy as np
import pytest

import mm_pin as mp

mujoco = pytest.importorskip("mujoco", reason="mujoco is not installed (pip install mujoco): the second-engine check")

from tests.mujoco_model import mjcf  # noqa: E402
from tests.test_actuators import ConstantTorque  # noqa: E402

TAU = (2.0, 1.0)  # N m: a curve, within friction


def _mujoco_run(
    robot: mp.MobileManipulator, dt: float, duration: float, tau: tuple[float, float] = TAU, rolling: bool = True
) -> tuple[np.ndarray, float]:
    """(x, y, yaw) of the platform after ``duration`` s, relative to where it settled, and the wheels' mean load [N].

    ``rolling``: assert that all four contacts hold at every step.
    """
    model = mujoco.MjModel.from_xml_string(mjcf(robot.urdf_xml, dt))
    data = mujoco.MjData(model)
    for _ in range(round(0.3 / dt)):
        mujoco.mj_step(model, data)
    data.qvel[:] = 0.0
    x0, y0 = data.qpos[0], data.qpos[1]
    left, right = model.joint("wheel_left_joint").dofadr[0], model.joint("wheel_right_joint").dofadr[0]
    wheels = {model.body("wheel_left").id, model.body("wheel_right").id}
    force, load, n = np.zeros(6), 0.0, round(duration / dt)
    for _ in range(n):
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[left], data.qfrc_applied[right] = tau
        mujoco.mj_step(model, data)
        assert data.ncon == 4 or not rolling  # both wheels and both casters on the ground throughout
        for i in range(data.ncon):
            contact = data.contact[i]
            if {model.geom_bodyid[contact.geom1], model.geom_bodyid[contact.geom2]} & wheels:
                mujoco.mj_contactForce(model, data, i, force)
                load += force[0] / (2 * n)
    w, x, y, z = data.qpos[3:7]
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([data.qpos[0] - x0, data.qpos[1] - y0, yaw]), float(load)


def test_mujoco_converges_onto_the_rolling_plant() -> None:
    """The gap to mm_pin's rolling run halves with MuJoCo's step (first order): 53, 27, 13 um here."""
    robot = mp.MobileManipulator.from_urdf()
    ours = mp.Simulator(robot, dt=1e-4).run(ConstantTorque([*TAU, 0.0, 0.0]), np.zeros(7), np.zeros(4), 1.0)
    end = ours.q[-1, :3]
    assert np.hypot(*end[:2]) > 0.2 and abs(end[2]) > 0.1  # it went somewhere, and turned
    gaps = [float(np.abs(_mujoco_run(robot, dt, 1.0)[0] - end).max()) for dt in (2e-4, 1e-4, 5e-5)]
    assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 3e-5, gaps
    assert gaps[1] / gaps[2] > 1.6, gaps


def test_in_a_skid_mujoco_moves_by_coulomb_friction_on_its_own_larger_loads(robot: mp.MobileManipulator) -> None:
    """Spins in place at 8.5 and 9 N m for 0.1 s: the wheels slide (up to 0.18 and 0.28 m/s) on all four contacts.

    MuJoCo turns 10.4 % and 16.8 % further than the slip plant, and its wheels carry 10.2 % and
    16.7 % more load: traction is mu N in both, on different N. The excess stays as MuJoCo's step
    shrinks (it is its contact model, not its step); the yaw scaled by the load ratio agrees to
    0.2 %, and closer at the finer step.
    """
    from mm_pin.plants.slip import SlipModel, SlipPlant

    for tau in ((8.5, -8.5), (9.0, -9.0)):
        plant = SlipPlant(robot, SlipModel(1e5))
        ours = mp.Simulator(plant, dt=1e-5, Ts=1e-5).run(
            ConstantTorque([*tau, 0.0, 0.0]), np.zeros(7), np.zeros(4), 0.1
        )
        assert np.abs(ours.signals["slip"][:, 1:]).max() > 0.15  # 250 times mu N / k: it skids
        yaw, load = ours.q[-1, 2], float(ours.signals["N"][:, :2].mean())
        residuals = []
        for dt in (1e-4, 5e-5):
            pose, mj_load = _mujoco_run(robot, dt, 0.1, tau)
            excess, load_excess = pose[2] / yaw - 1, mj_load / load - 1
            assert 0.08 < load_excess < 0.2 and abs(excess - load_excess) < 0.003, (tau, dt, excess, load_excess)
            residuals.append(abs(excess - load_excess))
        assert residuals[1] < residuals[0], residuals
