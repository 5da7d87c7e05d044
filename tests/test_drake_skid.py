"""Drake, a second engine with compliant contacts, against the slip plant on two skids (optional: needs ``drake``).

The model is ``tests/drake_model.py``: the packaged URDF's bodies and joints, sphere wheels,
frictionless caster balls and a ground half-space on equal point-contact springs
(``k = 1e6`` N/m, Hunt & Crossley damping critical on the slowest chassis mode), TAMSI's
regularised Coulomb friction with the stiction tolerance matched to the slip plant's
regularisation. Both engines start at rest, in static equilibrium; the wheels get constant
torques well beyond friction (20 N m is 182 N at the rim, mu N is 63 N) for 0.3 s, the
arm is free. About 7 s on one core (2.8 s of tests, the rest importing Drake).

* **Spin** ``(20, -20)`` N m: the gap shrinks with Drake's step (first order) onto the slip
  plant's own error at its 25 us step.
* **Forward skid** ``(20, 12)`` N m: both wheels slide, friction is ``mu N`` forward on each
  and the loads of the wheels are equal, so it does not turn. The casters' loads shift by
  55 N (the pitch moment of the acceleration). Drake's Hunt & Crossley damping takes a net
  impulse from that shift (``tests.drake_model.damping_impulse``), which the wheels' loads
  pay: the platform falls behind at a constant rate, as predicted, and the gap halves when
  ``d / k`` does (k four times stiffer at the same damping ratio). The slip plant's
  quasi-static loads are that model's rigid limit.
"""

from __future__ import annotations

import numpy as np
import pytest

import mm_pin as mp
from mm_pin.plants.slip import SlipModel, SlipPlant

pytest.importorskip("pydrake", reason="drake is not installed (pip install drake): the skid cross-check")

from tests.drake_model import (
    DrakeContact,
    DrakeRobot,
    damping_impulse,
    matched_stiction_tolerance,
    tamsi_unavailable,
)
from tests.test_actuators import ConstantTorque

if tamsi_unavailable():
    pytest.skip(tamsi_unavailable(), allow_module_level=True)

DURATION = 0.3  # s
OURS_DT = 2.5e-5  # s: the slip plant's step (first order; 25 us is 2e-5 rad of yaw from its limit)
GRID = 4e-4  # s: both runs compared at the coarsest Drake step's times
SLIP_STIFFNESS = 1e5  # N s/m: the slip plant's default


def _ours(robot: mp.MobileManipulator, tau: tuple[float, float]) -> mp.SimResult:
    plant = SlipPlant(robot, SlipModel(stiffness=SLIP_STIFFNESS, mu=0.6))
    return mp.Simulator(plant, dt=OURS_DT, Ts=OURS_DT).run(
        ConstantTorque([*tau, 0.0, 0.0]), np.zeros(7), np.zeros(4), DURATION
    )


def _contact(robot: mp.MobileManipulator, k: float = 1e6) -> DrakeContact:
    return DrakeContact(stiffness=k, stiction_tolerance=matched_stiction_tolerance(robot, SLIP_STIFFNESS))


def _gaps(robot: mp.MobileManipulator, ours: mp.SimResult, tau: tuple[float, float], dt: float, k: float = 1e6):  # type: ignore[no-untyped-def]
    """Largest gaps over the run: platform position [m], yaw [rad], wheel rates [rad/s]; and the Drake run."""
    drake = DrakeRobot(robot, dt, _contact(robot, k)).run(tau, DURATION, every=round(GRID / dt))
    step = round(GRID / OURS_DT)
    q, nu = ours.q[::step], ours.nu[::step]
    assert len(q) == len(drake.t)
    xy = float(np.hypot(*(drake.pose[:, :2] - q[:, :2]).T).max())
    yaw = float(np.abs(drake.pose[:, 2] - q[:, 2]).max())
    wheel = float(np.abs(drake.wheel - nu[:, :2]).max())
    return xy, yaw, wheel, drake


def _assert_skid(robot: mp.MobileManipulator, run: mp.SimResult) -> None:
    """The run skidded: slip far above the law's regularisation, rims far faster than the platform."""
    eps = 0.6 * run.signals["N"][:, :2].min() / SLIP_STIFFNESS  # mu N / k, 0.6 mm/s
    late = run.t > 0.01
    assert np.abs(run.signals["slip"][late, 1:3]).min() > 100 * eps
    rim = robot.geometry.r * np.abs(run.nu[-1, :2])
    v = run.signals["v_platform"][-1]
    platform = np.abs(v[0] + np.array([-1.0, 1.0]) * robot.geometry.b * v[2])  # the wheels' contact points
    assert np.all(rim > 3.0 * platform) and np.all(rim - platform > 1.5), (rim, platform)  # m/s


@pytest.fixture(scope="module")
def robot() -> mp.MobileManipulator:
    return mp.MobileManipulator.from_urdf()


def test_a_spin_agrees_and_the_gap_shrinks_with_drakes_step(robot: mp.MobileManipulator) -> None:
    """(20, -20) N m: yaw gaps 113, 49, 17 urad and wheel gaps 0.052, 0.026, 0.020 rad/s at 200, 100, 50 us.

    The spin is -0.190 rad after 0.3 s, the wheels at 78 rad/s; the platform's centre stays
    within 0.6 mm of where it started and the engines agree on it to 2 um. Drake's loads
    follow the quasi-static ones (the heave stays within 1 nm) and no contact is lost.
    """
    tau = (20.0, -20.0)
    ours = _ours(robot, tau)
    _assert_skid(robot, ours)
    assert ours.q[-1, 2] == pytest.approx(-0.190, abs=0.002)
    runs = [_gaps(robot, ours, tau, dt) for dt in (2e-4, 1e-4, 5e-5)]
    xy, yaw, wheel = (np.array([r[i] for r in runs]) for i in range(3))
    drake = runs[-1][3]
    assert np.all(drake.N > 50.0)  # every contact loaded at every sample
    assert np.ptp(drake.z) < 1e-7
    assert np.all(xy < 5e-6), xy
    assert yaw[0] > yaw[1] > yaw[2] and yaw[0] / yaw[1] > 1.6 and yaw[2] < 4e-5, yaw  # first order in Drake's dt
    assert wheel[0] > wheel[1] > wheel[2] and wheel[0] / wheel[1] > 1.6 and wheel[2] < 0.03, wheel


def test_a_forward_skid_agrees_up_to_the_damping_impulse_of_the_load_shift(robot: mp.MobileManipulator) -> None:
    """(20, 12) N m: 0.132 m in 0.3 s; the gap (0.36 mm at k = 1e6 N/m) is the predicted Hunt-Crossley loss.

    The platform's velocity deficit over the second half of the run matches
    ``mu (J_L + J_R) / m`` of :func:`tests.drake_model.damping_impulse` within 15 %, and
    the gap halves when ``d / k`` halves (k = 4e6 N/m at the same damping ratio).
    """
    tau = (20.0, 12.0)
    ours = _ours(robot, tau)
    _assert_skid(robot, ours)
    assert ours.q[-1, 0] == pytest.approx(0.132, abs=0.002) and abs(ours.q[-1, 2]) < 1e-4  # straight on
    xy, yaw, wheel, drake = _gaps(robot, ours, tau, 5e-5)
    assert np.all(drake.N > 20.0)
    assert 1e-4 < xy < 5e-4 and yaw < 3e-5 and wheel < 0.12, (xy, yaw, wheel)
    # The predicted loss: the quasi-static loads step at t = 0 from rest's to the skid's.
    contact = _contact(robot)
    d = DrakeRobot.dissipation(robot, contact)
    N = ours.signals["N"]
    J = damping_impulse(robot, d, contact.stiffness, N[0], N[-1])
    mass = sum(inertia.mass for inertia in robot.model.inertias)
    predicted = 0.6 * (J[0] + J[1]) / mass  # m/s, about -1.35 mm/s
    half = len(drake.t) // 2
    step = round(GRID / OURS_DT)
    lag = drake.pose[:, 0] - ours.q[::step, 0]
    measured = (lag[-1] - lag[half]) / (drake.t[-1] - drake.t[half])
    assert measured == pytest.approx(predicted, rel=0.15), (measured, predicted)
    stiff, _, _, _ = _gaps(robot, ours, tau, 5e-5, k=4e6)
    assert 0.35 < stiff / xy < 0.65, (stiff, xy)
