"""Linear stability analysis against known results and against the nonlinear simulation."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest

from mm_pin.errors import InvalidInputError, SimulationDivergedError
from mm_pin.experiments.scenarios import TUNED_GAINS, paper_initial_state, paper_reference
from mm_pin.laws import RACAFC, ComputedTorque, FunctionController, Law, afc_estimate, afc_torque
from mm_pin.model.layout import ArmJoint, Layout
from mm_pin.model.robot import MobileManipulator
from mm_pin.references import PointToPointReference
from mm_pin.sensors import SensorSpec
from mm_pin.sim.simulator import Simulator
from mm_pin.stability.linearise import (
    LinearPlant,
    OperatingPoint,
    closed_loop,
    law_jacobians,
    linear_plant,
    operating_point,
    plant_jacobians,
    stability_boundary,
    world_state,
)
from mm_pin.stability.margins import analyse, continuous_rates
from mm_pin.validation import as_positive

from .conftest import random_states

Ts = 1e-3


# The analytic AFC estimator loop on one inertia: an independent reference for the sampled models' margins.
def continuous_afc_loop(M, IN, bandwidth: float, delay: float = 0.0, pade_order: int = 8):  # type: ignore[no-untyped-def]
    """Continuous AFC estimator loop with a first-order filter and a delay, broken at the torque.

    On the inertia ``M`` (n x n), with ``tau = IN r + Q_hat`` and
    ``Q_hat = g/(s+g) e^(-sT) (tau_m - IN a)``, ``M a = tau``, the loop gain in the
    negative-feedback convention is

        L(s) = g/(s+g) e^(-sT) (IN M^-1 - I),

    which for one inertia is ``(rho - 1) g/(s+g) e^(-sT)``, rho = IN/J. The delay is a
    Pade approximation of ``pade_order``; ``delay = 0`` omits it.

    Returns
    -------
    control.StateSpace
        L(s), n inputs and n outputs.
    """
    M = np.atleast_2d(np.asarray(M, dtype=float))
    n = M.shape[0]
    IN = np.diag(np.atleast_1d(np.asarray(IN, dtype=float)))
    g = as_positive(bandwidth, "bandwidth")
    T = as_positive(delay, "delay", allow_zero=True)
    gain = IN @ np.linalg.inv(M) - np.eye(n)
    filt = control.ss(-g * np.eye(n), g * np.eye(n), np.eye(n), np.zeros((n, n)))
    if T > 0:
        num, den = control.pade(T, pade_order)
        pade = control.ss(control.tf(num, den))
        filt = filt * control.append(*([pade] * n)) if n > 1 else filt * pade
    return control.ss(filt * control.ss([], [], [], gain))


def filter_delay_limit(rho: float, bandwidth: float) -> float:
    """Largest delay T in [s] keeping ``(rho - 1) g/(s+g) e^(-sT)`` stable in negative feedback.

    ``inf`` for 0 < rho <= 2 (stable for every delay); for rho > 2,
    ``arccos(-1/(rho - 1)) / (g sqrt(rho (rho - 2)))``; 0 for rho <= 0 (never stable).
    """
    g = as_positive(bandwidth, "bandwidth")
    if rho <= 0:
        return 0.0
    if rho <= 2:
        return float("inf")
    return float(np.arccos(-1.0 / (rho - 1.0)) / (g * np.sqrt(rho * (rho - 2.0))))


# ------------------------------------------------------------------ plant Jacobians
def test_pinocchio_derivatives_match_finite_differences(robot: MobileManipulator) -> None:
    h = 1e-6
    for q, nu, tau in random_states(40, 20, robot):
        jac = plant_jacobians(robot, q, nu, tau)
        for i in range(7):  # physical coordinates; only theta_1, theta_2 matter (symmetry)
            dq = np.zeros(7)
            dq[i] = h
            fd = (robot.forward_dynamics(q + dq, nu, tau) - robot.forward_dynamics(q - dq, nu, tau)) / (2 * h)
            np.testing.assert_allclose(jac.dq[:, i] if i >= 5 else 0.0 * fd, fd, atol=1e-6)
            if i < 5:
                np.testing.assert_allclose(jac.dq[:, i], 0.0, atol=1e-9)
        for i in range(4):
            dn = np.zeros(4)
            dn[i] = h
            fd = (robot.forward_dynamics(q, nu + dn, tau) - robot.forward_dynamics(q, nu - dn, tau)) / (2 * h)
            np.testing.assert_allclose(jac.dnu[:, i], fd, atol=1e-6)
            fd_tau = (robot.forward_dynamics(q, nu, tau + dn) - robot.forward_dynamics(q, nu, tau - dn)) / (2 * h)
            np.testing.assert_allclose(jac.dtau[:, i], fd_tau, atol=1e-7)


# ------------------------------------------------------------------ known results on an inertia
#: The packaged robot's layout (four actuators), for the bare inertias below.
LAYOUT = Layout((ArmJoint("arm_joint_1"), ArmJoint("arm_joint_2")))


def inertia_plant(M: np.ndarray, n_x: int = 0) -> LinearPlant:
    """A plant that is only the inertia M: nu_dot = M^-1 tau, nothing else (no robot, no RAC)."""
    A = np.zeros((9, 9))
    B = np.zeros((9, 4))
    B[5:9] = np.linalg.inv(M)
    point = OperatingPoint(np.zeros(9), np.zeros(4), 0.0, 0.0, 0.0, x=np.zeros(n_x))
    return LinearPlant(A, B, M, point, None, LAYOUT)


def estimator_afc_step(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    """The AFC estimator alone (nu_dot_ref = 0), from the package's building blocks."""
    Q_hat = afc_estimate(y, p.IN)
    return afc_torque(np.zeros_like(p.IN), Q_hat, p.IN, np.full_like(p.IN, np.inf)), x, Q_hat


class EstimatorAFC(Law):
    """Eq. 19 with nu_dot_ref = 0: the AFC estimator loop on its own, as a user's law."""

    name = "afc-estimator"
    parameters = {"IN": "actuator"}
    signal_sizes = {"Q_hat": "actuator"}
    step = staticmethod(estimator_afc_step)

    def __init__(self, IN) -> None:  # type: ignore[no-untyped-def]
        self.IN = np.asarray(IN, dtype=float)

    def params(self) -> dict:
        return {"IN": self.IN}


def estimator_piafc_step(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    """Eq. 21 with nu_dot_ref = 0; x = sigma."""
    e = -y.nu_dot
    sigma = x + p.Ts * e
    return y.tau + p.IN_P * e + p.IN_I * sigma, sigma, sigma


class EstimatorPIAFC(Law):
    name = "piafc-estimator"
    parameters = {"IN_P": "actuator", "IN_I": "actuator", "Ts": 1}
    state = {"s": "actuator"}
    signal_sizes = {"sigma": "actuator"}
    step = staticmethod(estimator_piafc_step)

    def __init__(self, IN_P, IN_I, Ts) -> None:  # type: ignore[no-untyped-def]
        self.IN_P, self.IN_I, self.Ts = np.asarray(IN_P, float), np.asarray(IN_I, float), float(Ts)

    def params(self) -> dict:
        return {"IN_P": self.IN_P, "IN_I": self.IN_I, "Ts": self.Ts}


def afc(robot: MobileManipulator, ref, IN) -> RACAFC:  # type: ignore[no-untyped-def]
    return RACAFC(robot, ref, TUNED_GAINS.rac, np.asarray(IN, dtype=float))


def estimator_poles(model) -> np.ndarray:
    """Closed-loop poles other than the plant's free integrators (z = 1) and dead states (z = 0)."""
    z = model.poles()
    return z[(np.abs(z - 1.0) > 1e-9) & (np.abs(z) > 1e-12)]


@pytest.mark.parametrize(
    ("rho", "stable"),
    [(0.2, True), (0.999, True), (1.0, True), (1.5, True), (1.98, True), (2.02, False), (3.0, False)],
)
def test_afc_on_one_inertia_has_its_pole_at_one_minus_rho(rho: float, stable: bool) -> None:
    J = 0.4
    M = np.diag([J, 1.0, 1.0, 1.0])
    IN = [rho * J, 1.0, 1.0, 1.0]  # the other three: IN = J, pole at 0
    model = closed_loop(inertia_plant(M), EstimatorAFC(IN), Ts=Ts)
    z = estimator_poles(model)
    if rho != 1.0:
        assert np.abs(z - (1.0 - rho)).min() < 1e-12
    assert (np.abs(z).max(initial=0.0) < 1.0) == stable


@pytest.mark.parametrize(
    ("p", "q"),
    [(0.5, 0.1), (1.0, 1.0), (1.9, 0.1), (1.5, 0.9), (1.5, 1.1), (0.3, 3.3), (0.3, 3.5), (2.1, 0.1), (1.0, 2.1)],
)
def test_piafc_on_one_inertia_matches_the_jury_conditions(p: float, q: float) -> None:
    """Stable iff 0 < p < 2, q > 0 and 2p + q < 4, poles of z^2 + (p + q - 2) z + (1 - p)."""
    J = 0.4
    M = np.diag([J, 1.0, 1.0, 1.0])
    law = EstimatorPIAFC([p * J, 1, 1, 1], [q * J / Ts, 0, 0, 0], Ts)
    model = closed_loop(inertia_plant(M, 4), law, Ts=Ts)
    expected = np.roots([1.0, p + q - 2.0, 1.0 - p])
    z = model.poles()
    for root in expected:  # a double root splits by ~sqrt(eps) numerically
        assert np.abs(z - root).min() < 1e-7
    predicted = 0 < p < 2 and q > 0 and 2 * p + q < 4
    assert (np.abs(expected).max() < 1.0) == predicted


def test_coupled_afc_contracts_with_the_spectral_radius_of_I_minus_Minv_IN(robot: MobileManipulator) -> None:
    q0, _ = paper_initial_state(robot)
    M, _ = robot.reduced_dynamics(q0, np.zeros(4))
    IN = np.array([0.3, 0.3, 0.08, 0.01])
    model = closed_loop(inertia_plant(M), EstimatorAFC(IN), Ts=Ts)
    expected = 1.0 - np.linalg.eigvals(np.linalg.solve(M, np.diag(IN)))
    z = estimator_poles(model)
    for root in expected:
        assert np.abs(z - root).min() < 1e-9


@pytest.mark.parametrize(("rho", "g"), [(1.5, 200.0), (2.0, 50.0), (3.0, 200.0), (5.0, 100.0), (9.0, 300.0)])
def test_filtered_afc_delay_limit(rho: float, g: float) -> None:
    """g/(s+g) with delay T: stable for all T iff 0 < rho <= 2, else T < arccos(-1/(rho-1))/(g sqrt(rho(rho-2)))."""
    T_max = filter_delay_limit(rho, g)
    L = continuous_afc_loop([[1.0]], [rho], g)
    _, pm, _, _, wgc, _ = control.stability_margins(L)
    if rho <= 2:
        assert T_max == np.inf and not np.isfinite(wgc)
        T_test = [0.01, 0.1]
        expect = [True, True]
    else:
        assert np.deg2rad(pm) / wgc == pytest.approx(T_max, rel=1e-9)
        T_test = [0.9 * T_max, 1.1 * T_max]
        expect = [True, False]
    for T, ok in zip(T_test, expect, strict=True):
        cl = control.feedback(continuous_afc_loop([[1.0]], [rho], g, T, pade_order=10), 1)
        assert (np.real(cl.poles()).max() < 0) == ok


# ------------------------------------------------------------------ the robot
@pytest.fixture(scope="module")
def circle_plant(robot: MobileManipulator) -> LinearPlant:
    ref = paper_reference()
    return linear_plant(robot, operating_point(robot, ref, afc(robot, ref, TUNED_GAINS.IN)))


def test_computed_torque_on_the_exact_model_has_the_poles_of_s2_kd_s_kp(robot: MobileManipulator) -> None:
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -0.9, 1.2])
    task = robot.task_position(q)
    ref = PointToPointReference(task, task, 1.0)
    rac = dataclasses.replace(TUNED_GAINS.rac, Kp=[16, 16, 0, 9, 9], Kd=[10, 10, 0, 10, 10], heading_weight=0.0)
    law = ComputedTorque(robot, ref, rac)
    plant = linear_plant(robot, operating_point(robot, ref, law))
    K_ct = law_jacobians(plant, law).D_s
    poles = np.linalg.eigvals(plant.A + plant.B @ K_ct)
    expected = [-2, -2, -8, -8, -1, -1, -9, -9]  # s^2 + 10 s + 16 (F), s^2 + 10 s + 9 (tip)
    for root in expected:
        assert np.abs(poles - root).min() < 1e-5
    assert np.abs(poles).min() < 1e-6  # the ninth: the platform's free heading at rest


def test_the_circle_is_a_relative_equilibrium(robot: MobileManipulator, circle_plant: LinearPlant) -> None:
    """The same LTI model at two points of the circle (t0 = 0 and 137 s)."""
    ref = paper_reference()
    law = afc(robot, ref, TUNED_GAINS.IN)
    other = linear_plant(robot, operating_point(robot, ref, law, t0=137.0))
    np.testing.assert_allclose(other.point.s, circle_plant.point.s, atol=1e-9)
    np.testing.assert_allclose(other.A, circle_plant.A, atol=1e-10)
    np.testing.assert_allclose(other.B, circle_plant.B, atol=1e-10)
    D_other, D_circle = law_jacobians(other, law).D_s, law_jacobians(circle_plant, law).D_s
    np.testing.assert_allclose(D_other, D_circle, atol=1e-5, rtol=1e-6)
    z0 = closed_loop(circle_plant, law).spectral_radius()
    z1 = closed_loop(other, law).spectral_radius()
    assert z0 == pytest.approx(z1, abs=1e-9)


def test_coupled_bound_predicted_and_confirmed_by_simulation(robot: MobileManipulator) -> None:
    """IN = c diag(M_r), one-sample delay: the estimator alone is stable only for c < 2 / lambda_max(M_r^-1 diag M_r).

    At the paper's start configuration (held at rest) that bound is below 1: even the true
    diagonal inertia diverges. The full loop (with the RAC and the dynamics) moves it a
    little; both sides of the full model's boundary are confirmed by simulation.
    """
    q0, _ = paper_initial_state(robot)
    task = robot.task_position(q0)
    hold = PointToPointReference(task, task, 1.0)
    plant = linear_plant(robot, operating_point(robot, hold, afc(robot, hold, TUNED_GAINS.IN)))
    M = plant.M_r
    D = np.diag(M)
    c_estimator = 2.0 / np.linalg.eigvals(np.linalg.solve(M, np.diag(D))).real.max()
    assert c_estimator == pytest.approx(0.5916, abs=1e-3)
    c_full = stability_boundary(plant, lambda c: afc(robot, hold, c * D), 0.2, 1.0)
    assert c_full == pytest.approx(c_estimator, rel=0.15)
    kicked = q0.copy()
    kicked[5] += 1e-3
    outcome = {}
    for c in (0.95 * c_full, 1.05 * c_full):
        try:
            Simulator(robot).run(RACAFC(robot, hold, TUNED_GAINS.rac, c * D), kicked, np.zeros(4), 2.0)
            outcome[round(c / c_full, 2)] = "stable"
        except SimulationDivergedError:
            outcome[round(c / c_full, 2)] = "diverged"
    assert outcome == {0.95: "stable", 1.05: "diverged"}


def test_slowest_pole_predicts_the_decay_of_a_small_error(robot: MobileManipulator, circle_plant: LinearPlant) -> None:
    model = closed_loop(circle_plant, afc(robot, paper_reference(), TUNED_GAINS.IN))
    rates = continuous_rates(model.poles(), Ts)
    slowest = -rates.real.max()
    point = circle_plant.point
    kick = np.zeros(9)
    kick[2] = 1e-3  # heading: excites the platform's zero dynamics
    q0, nu0 = world_state(point.s + kick, point.rate, 0.0)
    res = Simulator(robot).run(RACAFC(robot, paper_reference(), TUNED_GAINS.rac, TUNED_GAINS.IN), q0, nu0, 14.0)
    phi_r = res.q[:, 2] - point.rate * res.t
    dev = np.abs(phi_r - point.s[2])
    # Fitted over 8-14 s: before 8 s the faster 1.26-1.56 rad/s modes are still present (a 3-8 s
    # window gives 0.628 rad/s, 3.9 % off; issue 11).
    late = (res.t > 8.0) & (res.t < 14.0)
    measured = -np.polyfit(res.t[late], np.log(dev[late]), 1)[0]
    assert measured == pytest.approx(slowest, rel=0.01)


def test_report_of_tuned_and_paper_gains(robot: MobileManipulator, circle_plant: LinearPlant) -> None:
    tuned = analyse(closed_loop(circle_plant, afc(robot, paper_reference(), TUNED_GAINS.IN)))
    assert tuned.stable and 0 < tuned.disk_margin < 2
    assert all(m.gain_interval[0] < 1.0 < m.gain_interval[1] for m in tuned.loops)
    paper = closed_loop(circle_plant, afc(robot, paper_reference(), [2.4, 2.4, 0.0925, 0.0925]))
    assert paper.spectral_radius() > 1.0
    # The API says unstable when it is: no margin of an unstable loop (the CLI prints "—"), its poles and
    # each loop's gain interval (which then excludes the nominal gain 1 for some loop) kept.
    report = analyse(paper)
    assert not report.stable and report.verdict == "unstable" and report.unstable_poles > 0
    assert np.isnan([report.disk_margin, report.disk_gain_margin, report.sensitivity_peak]).all()
    for loop in report.loops:
        assert np.isnan([loop.gain_margin, loop.phase_margin_deg, loop.delay_margin_s, loop.stability_margin]).all()
    assert report.as_dict()["disk_margin"] is None


def test_sensor_filter_and_delay_are_states(robot: MobileManipulator, circle_plant: LinearPlant) -> None:
    law = afc(robot, paper_reference(), TUNED_GAINS.IN)
    ideal = closed_loop(circle_plant, law)
    spec = SensorSpec(filter_cutoff_hz=30.0, extra_delay_samples=1)
    lagged = closed_loop(circle_plant, law, sensors=spec)
    assert len(lagged.state_names) == len(ideal.state_names) + 8 + 8
    # The 30 Hz filter attenuates the estimator above its bandwidth: here it *raises* the
    # disk margin at the plant input (0.35 -> 0.77), as the prototype note of PARAMETERS.md found.
    assert analyse(lagged).disk_margin > 1.5 * analyse(ideal).disk_margin


def test_nonlinear_simulation_diverges_exactly_where_the_linear_model_says(
    robot: MobileManipulator, circle_plant: LinearPlant
) -> None:
    """24 gain sets (the tuned IN scaled by c) on both sides of the predicted boundary c_b."""
    base = TUNED_GAINS.IN
    ref = paper_reference()
    c_b = stability_boundary(circle_plant, lambda c: afc(robot, ref, c * base), 0.5, 3.0)
    scales = np.concatenate([np.linspace(0.5, 0.96, 12), np.linspace(1.04, 1.5, 12)]) * c_b
    point = circle_plant.point
    kick = np.zeros(9)
    kick[3] = 1e-3
    q0, nu0 = world_state(point.s + kick, point.rate, 0.0)
    agree = 0
    for c in scales:
        predicted = closed_loop(circle_plant, afc(robot, ref, c * base)).is_stable()
        try:
            Simulator(robot).run(RACAFC(robot, paper_reference(), TUNED_GAINS.rac, c * base), q0, nu0, 1.5)
            simulated = True
        except SimulationDivergedError:
            simulated = False
        agree += predicted == simulated
    assert agree == len(scales)


def test_linearisation_refuses_what_it_cannot_model(robot: MobileManipulator, circle_plant: LinearPlant) -> None:
    q0, _ = paper_initial_state(robot)
    task = robot.task_position(q0)
    moving = PointToPointReference(task, task + np.array([1.0, 0, 0, 1.0, 0]), 5.0)
    with pytest.raises(InvalidInputError, match=r"moves at t = 0\.5 s"):
        operating_point(robot, moving, afc(robot, moving, TUNED_GAINS.IN))
    lopsided = dataclasses.replace(TUNED_GAINS.rac, Kp=[450, 300, 0.004, 325, 325])
    with pytest.raises(InvalidInputError, match=r"not invariant under the reference's rotation"):
        operating_point(robot, paper_reference(), RACAFC(robot, paper_reference(), lopsided, TUNED_GAINS.IN))
    law = afc(robot, paper_reference(), TUNED_GAINS.IN)
    with pytest.raises(InvalidInputError, match="encoder"):
        closed_loop(circle_plant, law, sensors=SensorSpec(acceleration="encoder"))
    with pytest.raises(InvalidInputError, match="cannot be linearised; declare the state"):
        closed_loop(circle_plant, FunctionController(lambda t, y: np.zeros(4)))


def test_disk_gain_margin_is_a_factor_consistent_with_the_disk_size(
    robot: MobileManipulator, circle_plant: LinearPlant
) -> None:
    """Balanced disk of size alpha: gain factor (1 + alpha/2) / (1 - alpha/2) (Seiler et al. 2020)."""
    report = analyse(closed_loop(circle_plant, afc(robot, paper_reference(), TUNED_GAINS.IN)))
    alpha = report.disk_margin
    assert report.disk_gain_margin == pytest.approx((1 + alpha / 2) / (1 - alpha / 2), rel=1e-6)
    assert report.disk_gain_margin_dB == pytest.approx(20 * np.log10(report.disk_gain_margin), rel=1e-9)


def test_a_straight_line_at_constant_speed_is_a_relative_equilibrium(robot: MobileManipulator) -> None:
    """In the frame translating with the line the loop is time-invariant: the same model at t0 = 0 and 37 s."""
    from mm_pin.references import LineReference

    line = LineReference(start=[1.0, -2.0], direction=0.3, speed=0.2)
    law = afc(robot, line, TUNED_GAINS.IN)
    p0 = operating_point(robot, line, law)
    p1 = operating_point(robot, line, law, t0=37.0)
    assert p0.velocity == pytest.approx((0.2 * np.cos(0.3), 0.2 * np.sin(0.3)))
    assert p0.s[2] == pytest.approx(0.3, abs=1e-9)  # the platform heads along the line
    np.testing.assert_allclose(p1.s, p0.s, atol=1e-8)
    m0 = closed_loop(linear_plant(robot, p0), law)
    m1 = closed_loop(linear_plant(robot, p1), law)
    assert m0.is_stable()
    np.testing.assert_allclose(np.sort(np.abs(m0.poles())), np.sort(np.abs(m1.poles())), atol=1e-9)


def _python_control_margins(model) -> dict:  # type: ignore[no-untyped-def]
    """The reference: python-control on the whole grid, loop by loop from its own state-space loops."""
    from mm_pin.stability.margins import frequency_grid, loop_at

    omega = frequency_grid(model.Ts)
    loops = []
    for i in range(len(model.plant.layout.actuator_names)):
        response = control.frequency_response(loop_at(model, i), omega)
        gm, pm, _, wpc, wgc, _ = control.stability_margins(response)
        loops.append((gm, pm, wgc, wpc, np.abs(1.0 + np.ravel(response.frdata)).min()))
    dm, dgm, dpm = control.disk_margins(model.open_loop, omega)
    L_jw = np.moveaxis(np.asarray(control.frequency_response(model.open_loop, omega).frdata), -1, 0)
    S = [np.linalg.inv(np.eye(L_jw.shape[1]) + Lw) for Lw in L_jw]
    peaks = (max(np.linalg.norm(s, 2) for s in S), max(np.linalg.norm(np.eye(len(s)) - s, 2) for s in S))
    return {"disk": (dm, dgm, dpm), "peaks": peaks, "loops": loops}


def _margin_cases() -> list:  # type: ignore[type-arg]
    from pathlib import Path

    example = Path(__file__).resolve().parent.parent / "examples" / "locobot_wx250s_create3.toml"
    return [pytest.param(law, None, id=f"packaged-{law}") for law in ("rac-afc", "rac-piafc", "computed-torque")] + [
        pytest.param("rac-afc", example, id="wx250s-rac-afc")
    ]


@pytest.mark.parametrize(("law_name", "config_path"), _margin_cases())
def test_analyse_equals_python_control_on_the_whole_grid(robot: MobileManipulator, law_name: str, config_path) -> None:  # type: ignore[no-untyped-def]
    """Disk margins from mu where it can be largest, loops from one n x n response: python-control's numbers to 1e-6."""
    import warnings

    from mm_pin.errors import URDFWarning
    from mm_pin.experiments.config import load_config
    from mm_pin.experiments.scenarios import default_gains, resolve_law, task_reference

    if config_path is None:
        subject, reference, gains = robot, task_reference(robot), TUNED_GAINS
    else:
        config = load_config(config_path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", URDFWarning)
            subject = MobileManipulator.from_urdf(config.urdf, **config.robot_options)
        assert config.task is not None
        reference = config.task.circle(subject)
        gains = default_gains(subject)
    law = resolve_law(law_name, subject, reference, gains, Ts)
    model = closed_loop(linear_plant(subject, operating_point(subject, reference, law)), law, Ts)
    assert model.is_stable()
    expected = _python_control_margins(model)
    report = analyse(model)
    got = (report.disk_margin, report.disk_gain_margin_dB, report.disk_phase_margin_deg)
    assert got == pytest.approx(expected["disk"], rel=1e-6)
    assert (report.sensitivity_peak, report.complementary_peak) == pytest.approx(expected["peaks"], rel=1e-6)
    assert len(report.loops) == subject.layout.n >= 4
    for loop, ref_loop in zip(report.loops, expected["loops"], strict=True):
        mine = (loop.gain_margin, loop.phase_margin_deg, loop.crossover_gain_rad_s, loop.crossover_phase_rad_s)
        assert mine == pytest.approx(ref_loop[:4], rel=1e-6, nan_ok=True)
        assert loop.stability_margin == pytest.approx(ref_loop[4], rel=1e-6)


@pytest.mark.parametrize("law_name", ["rac-afc", "rac-piafc", "computed-torque"])
def test_the_law_is_differenced_compiled_once_it_is_built(
    robot: MobileManipulator, law_name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The compiled step (same source) gives the plain step's Jacobians to round-off, and is what runs."""
    from mm_pin.experiments.scenarios import resolve_law, task_reference
    from mm_pin.laws import compile as law_compile
    from mm_pin.sim.native import law_mode

    if not law_compile.available():
        pytest.skip("numba is not installed")
    reference = task_reference(robot)
    law = resolve_law(law_name, robot, reference, TUNED_GAINS, Ts)
    plant = linear_plant(robot, operating_point(robot, reference, law))
    with monkeypatch.context() as patch:
        patch.setattr(law_compile, "built_step", lambda step, spec: None)
        plain = law_jacobians(plant, law)
    assert law_mode(law, law.spec_for(robot.layout))[0] == "compiled"
    calls = []
    original = law_compile.FlatStep.__call__

    def counted(self, *args):  # type: ignore[no-untyped-def]
        out = original(self, *args)
        calls.append(out is not None)
        return out

    monkeypatch.setattr(law_compile.FlatStep, "__call__", counted)
    compiled = law_jacobians(plant, law)
    assert len(calls) >= 2 * (2 * robot.layout.n + 1) and all(calls)
    for f in dataclasses.fields(plain):
        a, b = getattr(plain, f.name), getattr(compiled, f.name)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-7 * max(1.0, float(np.abs(a).max(initial=0.0))))


def test_a_map_on_two_processes_is_the_map_on_one(robot: MobileManipulator, circle_plant: LinearPlant) -> None:
    """Rows computed in forked workers (closures inherited, not pickled): the same numbers; bad workers named."""
    from mm_pin.stability.maps import stability_map

    ref = paper_reference()

    def law_at(x: float, y: float, k: float) -> RACAFC:
        IN = np.array(TUNED_GAINS.IN, dtype=float)
        IN[:2] *= k * x
        IN[2:] *= k * y
        return afc(robot, ref, IN)

    xs, ys = np.array([0.5, 1.0, 3.0]), np.array([0.7, 1.0, 40.0])
    one = stability_map(circle_plant, law_at, xs, ys, Ts=Ts, k_max=4.0)
    two = stability_map(circle_plant, law_at, xs, ys, Ts=Ts, k_max=4.0, workers=2)
    np.testing.assert_array_equal(two.values, one.values)
    np.testing.assert_array_equal(two.margin, one.margin)
    centre = closed_loop(circle_plant, law_at(1.0, 1.0, 1.0), Ts).growth_radius()
    assert one.values[1, 1] == centre < 1.0 and one.margin[1, 1] > 1.0
    assert one.values[2, 2] > 1.0 and one.margin[2, 2] == 0.0  # 40 x the arm's IN: unstable, no margin
    for bad in (0, 1.5, True):
        with pytest.raises(InvalidInputError, match=f"workers = {bad!r}, expected an integer >= 1"):
            stability_map(circle_plant, law_at, xs, ys, Ts=Ts, workers=bad)  # type: ignore[arg-type]


def test_the_mu_bound_is_above_slycots_mu_and_below_the_largest_singular_value() -> None:
    """mu <= sigma_max(D M D^-1) for any positive diagonal D: the disk margin's frequency pruning rests on it."""
    from slycot import ab13md

    from mm_pin.stability.margins import mu_upper_bound

    rng = np.random.default_rng(11)
    M = rng.standard_normal((40, 4, 4)) + 1j * rng.standard_normal((40, 4, 4))
    M *= np.exp(rng.uniform(-3, 3, (40, 4, 1))) * np.exp(rng.uniform(-3, 3, (40, 1, 4)))  # badly scaled rows, columns
    bound = mu_upper_bound(M)
    sigma = np.linalg.svd(M, compute_uv=False)[:, 0]
    mu = np.array([ab13md(m, np.ones(4, dtype=int), np.full(4, 2, dtype=int))[0] for m in M])
    assert np.all(mu <= bound * (1 + 1e-6)) and np.all(bound <= sigma * (1 + 1e-12))
    assert np.median(bound / mu) < np.median(sigma / mu)  # the Perron scaling tightens it on such matrices


def test_a_law_invariant_to_first_order_only_is_linearised(robot: MobileManipulator) -> None:
    """The sliding-mode example with a narrow boundary layer (componentwise tanh: invariant under the rotation to
    first order, not beyond) was refused by a probe that saw tanh's cubic term; lopsided gains still are refused."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    try:
        from sliding_mode import SlidingMode
    finally:
        sys.path.pop(0)
    for phi in (0.001, 0.0005):
        law = SlidingMode(robot, paper_reference(), phi=phi)
        point = operating_point(robot, paper_reference(), law)
        assert point.residual < 1e-8
    lopsided = dataclasses.replace(TUNED_GAINS.rac, Kp=[450, 449, 0.004, 325, 325])  # 0.2 % apart
    with pytest.raises(InvalidInputError, match=r"not invariant under the reference's rotation to first order"):
        operating_point(robot, paper_reference(), RACAFC(robot, paper_reference(), lopsided, TUNED_GAINS.IN))
