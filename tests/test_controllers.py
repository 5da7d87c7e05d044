"""Controllers against analytic closed-loop behaviour."""

from __future__ import annotations

import numpy as np
import pytest

from mm_pin.disturbances import ConstantLoad
from mm_pin.errors import InvalidGainsError
from mm_pin.experiments.compare import run_one
from mm_pin.experiments.scenarios import PAPER_GAINS, PAPER_SCENARIOS, TUNED_GAINS, paper_initial_state
from mm_pin.laws import RACAFC, RACPIAFC, ComputedTorque, RACGains
from mm_pin.laws.rac import RAC
from mm_pin.model.robot import MobileManipulator
from mm_pin.references import CircleReference, PointToPointReference
from mm_pin.sensors import Measurement
from mm_pin.sim.simulator import Simulator

IN = TUNED_GAINS.IN


def hold_reference(robot: MobileManipulator, q: np.ndarray) -> PointToPointReference:
    task = robot.task_position(q)
    return PointToPointReference(task, task, 1.0)


def test_computed_torque_error_has_the_poles_of_s2_kd_s_kp(robot: MobileManipulator) -> None:
    """e'' + Kd e' + Kp e = 0 per task: poles -2 and -8 for Kp = 16, Kd = 10."""
    q_goal = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -0.9, 1.2])
    ref = hold_reference(robot, q_goal)
    q0 = q_goal.copy()
    q0[5] += 0.05  # the tip starts off its reference; F and heading on theirs
    gains = RACGains(Kp=[16, 16, 0, 16, 16], Kd=[10, 10, 0, 10, 10], heading_weight=0.0)
    res = Simulator(robot).run(ComputedTorque(robot, ref, gains), q0, np.zeros(4), 3.0)
    e = res.signals["task_error"][:, 3]  # x_E error, e(0) = e0, e'(0) = 0
    e0 = e[0]
    t = res.t
    analytic = e0 * (8 * np.exp(-2 * t) - 2 * np.exp(-8 * t)) / 6
    assert np.abs(e - analytic).max() < 5e-3 * abs(e0)
    # The slowest measured decay rate matches the slow pole (-2).
    late = (t > 1.5) & (t < 2.5)
    rate = -np.polyfit(t[late], np.log(np.abs(e[late])), 1)[0]
    assert rate == pytest.approx(2.0, rel=0.01)


def test_computed_torque_with_exact_model_tracks_to_integration_accuracy(robot: MobileManipulator) -> None:
    ref = CircleReference.paper()
    s = ref.sample(0.0)
    q0 = robot.configuration_from_task(s.position[:2], np.pi / 2 - 0.0299, s.position[3:], elbow=1)
    J, _ = robot.task_jacobian(q0, np.zeros(4))
    rows = [0, 1, 3, 4]
    nu0 = np.linalg.solve(J[rows], s.velocity[rows])
    gains = RACGains(Kp=[450, 450, 0, 325, 325], Kd=[320, 320, 0, 260, 260], heading_weight=0.0)
    res = Simulator(robot, dt=1e-3).run(ComputedTorque(robot, ref, gains), q0, nu0, 5.0)
    err = np.abs(res.signals["task_error"][:, rows]).max()
    assert err < 1e-6


def test_afc_rejects_a_constant_load_with_zero_steady_state_error(robot: MobileManipulator) -> None:
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -0.9, 1.2])
    ref = hold_reference(robot, q)
    load = ConstantLoad([0.5, -0.3, 0.05, 0.02])
    sim = Simulator(robot)
    g = RACGains(Kp=[100, 100, 0, 100, 100], Kd=[20, 20, 0, 20, 20], heading_weight=0.0)
    afc = sim.run(RACAFC(robot, ref, g, IN), q, np.zeros(4), 4.0, disturbance=load)
    rac = sim.run(RAC(robot, ref, g, IN), q, np.zeros(4), 4.0, disturbance=load)
    afc_final = np.abs(afc.signals["task_error"][-1]).max()
    rac_final = np.abs(rac.signals["task_error"][-1]).max()
    assert afc_final < 1e-9
    assert rac_final > 1e-4  # RAC alone keeps an offset: the test can tell them apart
    # The AFC's estimate converges to the torque that cancels the load, -tau_d.
    np.testing.assert_allclose(afc.signals["Q_hat"][-1], -load.torque, atol=1e-8)


def test_piafc_without_integral_equals_afc_sample_for_sample(robot: MobileManipulator) -> None:
    q0, nu0 = paper_initial_state(robot)
    ref = CircleReference.paper()
    g = RACGains.paper()
    sim = Simulator(robot)
    dist = PAPER_SCENARIOS["vibration"].disturbance
    afc = sim.run(RACAFC(robot, ref, g, IN), q0, nu0, 2.0, disturbance=dist)
    piafc = sim.run(RACPIAFC(robot, ref, g, IN, np.zeros(4), 1e-3), q0, nu0, 2.0, disturbance=dist)
    np.testing.assert_allclose(piafc.tau, afc.tau, atol=1e-9, rtol=1e-12)
    np.testing.assert_allclose(piafc.q, afc.q, atol=1e-12)


def piafc_at_rest(robot: MobileManipulator, limit=None) -> tuple[RACPIAFC, np.ndarray]:
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -0.9, 1.2])
    task = robot.task_position(q)
    goal = task + np.array([0.01, 0.0, 0.0, 0.0, 0.02])  # a constant task error: a constant nu_dot_ref
    ctrl = RACPIAFC(
        robot, PointToPointReference(goal, goal, 1.0), RACGains.paper(), IN, [0.5, 0.5, 0.2, 0.1], 1e-3, limit
    )
    return ctrl, q


def measurement(q: np.ndarray, k: int, tau: np.ndarray, a: np.ndarray) -> Measurement:
    return Measurement(1e-3 * k, q, np.zeros(4), a, tau)


def test_piafc_sums_the_acceleration_error_by_the_rectangle_rule(robot: MobileManipulator) -> None:
    """sigma_k = sigma_(k-1) + Ts (nu_dot_ref - a_m,k); tau_k = tau_m,k + IN_P e_k + IN_I sigma_k."""
    ctrl, q = piafc_at_rest(robot)
    rng = np.random.default_rng(3)
    sigma = np.zeros(4)
    for k in range(20):
        tau_m, a_m = rng.normal(0, 1, 4), rng.normal(0, 5, 4)
        tau = ctrl.compute(1e-3 * k, measurement(q, k, tau_m, a_m))
        e = ctrl.signals()["nu_dot_ref"] - a_m
        sigma = sigma + 1e-3 * e
        np.testing.assert_allclose(ctrl.signals()["integral"], sigma, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(tau, tau_m + ctrl.IN_P * e + ctrl.IN_I * sigma, rtol=1e-13, atol=1e-13)
    ctrl.reset()
    ctrl.compute(0.0, measurement(q, 0, np.zeros(4), np.zeros(4)))
    np.testing.assert_allclose(ctrl.signals()["integral"], 1e-3 * ctrl.signals()["nu_dot_ref"])


def test_saturation_limits_torque_and_freezes_the_integral(robot: MobileManipulator) -> None:
    """Conditional integration: a saturated actuator whose error pushes further keeps its sigma."""
    limit = np.array([1e-3, 1e3, 1e-3, 1e3])  # wheel L and joint 1 saturate, the others never
    ctrl, q = piafc_at_rest(robot, limit)
    before = None
    for k in range(10):
        tau = ctrl.compute(1e-3 * k, measurement(q, k, np.zeros(4), np.zeros(4)))
        assert np.all(np.abs(tau) <= limit)
        sigma = ctrl.signals()["integral"]
        e = ctrl.signals()["nu_dot_ref"]
        if before is not None:
            saturated = np.abs(tau) == limit
            np.testing.assert_array_equal(saturated, [True, False, True, False])
            np.testing.assert_array_equal(sigma[saturated], before[saturated])  # frozen
            np.testing.assert_allclose(sigma[~saturated], before[~saturated] + 1e-3 * e[~saturated])
        before = sigma.copy()


def test_paper_gains_diverge_and_are_reported_as_diverged(robot: MobileManipulator) -> None:
    import dataclasses

    unlimited = dataclasses.replace(PAPER_SCENARIOS["none"], limits=False)
    outcome = run_one(robot, "rac-afc", unlimited, gains=PAPER_GAINS)
    assert outcome.metrics.diverged
    assert np.isnan(outcome.metrics.tip_error_mean_m)
    assert outcome.result.t[-1] < 1.0
    # The drives' limits bound the growth for a while (3.3 s here), but the loop is unstable all the same.
    limited = run_one(robot, "rac-afc", PAPER_SCENARIOS["none"], gains=PAPER_GAINS)
    assert limited.metrics.diverged and 1.0 < limited.result.t[-1] < 15.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"Kp": [1, 2, 3], "Kd": [1] * 5}, r"Kd has shape \(5,\), expected \(3,\)"),
        ({"Kp": [1] * 5, "Kd": [1] * 5, "rows": ("x_F", "y_F")}, r"Kp has shape \(5,\), expected \(2,\)"),
        ({"Kp": [1, -1], "Kd": [1, 1], "rows": ("x_E", "theta_3")}, r"Kp\[1\] \(theta_3\) = -1, expected >= 0"),
        ({"Kp": [1, 2, -3, 4, 5], "Kd": [1] * 5}, r"Kp\[2\] \(phi\) = -3, expected >= 0"),
        ({"Kp": [1] * 5, "Kd": [1, np.nan, 1, 1, 1]}, r"Kd\[1\] \(y_F\) is nan"),
        ({"Kp": [1] * 5, "Kd": [1] * 5, "heading_weight": -1}, r"heading_weight = -1, expected a finite number >= 0"),
    ],
)
def test_bad_rac_gains_raise(kwargs: dict, match: str) -> None:
    with pytest.raises(InvalidGainsError, match=match):
        RACGains(**kwargs)


@pytest.mark.parametrize(
    ("IN", "match"),
    [
        ([1, 1, 1], r"IN has shape \(3,\)"),
        ([1, 0, 1, 1], r"IN\[1\] \(wheel_right\) = 0, expected > 0"),
        ([1, 1, np.inf, 1], "is inf"),
    ],
)
def test_bad_inertia_estimates_raise(robot: MobileManipulator, IN: list, match: str) -> None:
    with pytest.raises(InvalidGainsError, match=match):
        RACAFC(robot, CircleReference.paper(), RACGains.paper(), IN)


def test_bad_piafc_integral_gain_raises(robot: MobileManipulator) -> None:
    with pytest.raises(InvalidGainsError, match=r"IN_I\[3\] \(arm_joint_2\) = -0.1"):
        RACPIAFC(robot, CircleReference.paper(), RACGains.paper(), IN, [0, 0, 0, -0.1], 1e-3)
