"""Dynamic support loads (mm_pin.plants.loads): hand calculations, the weight, and the planar multipliers."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import mm_pin as mp
from mm_pin.errors import InvalidInputError
from mm_pin.experiments import scenarios
from mm_pin.experiments.metrics import static_normal_forces
from mm_pin.experiments.support import support_loads
from mm_pin.model import dynamics
from mm_pin.model.robot import packaged_urdf_path
from mm_pin.plants.loads import SupportLoads

G = 9.81
WHEEL_IYY = 0.05  # URDF: each wheel's inertia about its axle


@pytest.fixture(scope="module")
def robot() -> mp.MobileManipulator:
    return mp.MobileManipulator.from_urdf()


def one_caster_robot() -> mp.MobileManipulator:
    """The earlier layout: one 0.5 kg caster 0.35 m ahead, the chassis COM 4.43 mm behind G (planar-equivalent)."""
    text = packaged_urdf_path().read_text()
    start, end = text.index('  <joint name="caster_front_joint"'), text.index('  <joint name="arm_joint_1"')
    caster = (
        '<joint name="caster_joint" type="fixed"><parent link="base_link"/><child link="caster"/>'
        '<origin xyz="0.35 0 -0.07" rpy="0 0 0"/></joint><link name="caster"><inertial><origin xyz="0 0 0"/>'
        '<mass value="0.5"/><inertia ixx="0.00032" ixy="0" ixz="0" iyy="0.00032" iyz="0" izz="0.00032"/>'
        "</inertial></link>\n"
    )
    text = text[:start] + caster + text[end:]
    text = text.replace(
        '<origin xyz="0 0 0.05" rpy="0 0 0"/>\n      <mass value="39.5"/>',
        '<origin xyz="-0.004430379746835443 0 0.05"/>\n      <mass value="39.5"/>',
    )
    text = text.replace('izz="11.46343"', 'izz="11.462654683544304"')
    return mp.MobileManipulator.from_urdf_string(text)


@pytest.fixture(scope="module")
def one_caster() -> mp.MobileManipulator:
    return one_caster_robot()


def _com(robot: mp.MobileManipulator, q: np.ndarray) -> tuple[float, np.ndarray]:
    """Total mass and centre of mass in the platform frame (Pinocchio's centerOfMass)."""
    flat = np.concatenate([[0.0, 0.0, 0.0], q[3:]])
    return pin.computeTotalMass(robot.model), pin.centerOfMass(
        robot.model, robot.model.createData(), robot.q_to_pinocchio(flat)
    )


def test_three_contacts_at_rest_are_the_lever_rule(one_caster: mp.MobileManipulator) -> None:
    """With one caster the loads are determinate: N_c = W x_c / x_caster, the rest shared by the wheels by y_c."""
    loads = SupportLoads(one_caster)
    assert loads.contacts == ("wheel_left", "wheel_right", "caster")
    b = one_caster.geometry.b
    rng = np.random.default_rng(1)
    for q in rng.uniform(-2.5, 2.5, size=(10, 7)):
        m, c = _com(one_caster, q)
        W = m * G
        N_c = W * c[0] / 0.35
        N_L = 0.5 * (W - N_c) + 0.5 * W * c[1] / b
        np.testing.assert_allclose(static_normal_forces(one_caster, q), [N_L, W - N_c - N_L, N_c], rtol=1e-11)


def test_forward_acceleration_transfers_load_as_the_hand_calculation(one_caster: mp.MobileManipulator) -> None:
    """N_caster = (m g x_c - m a h - 2 I_w a / r) / x_caster: arm COM ahead, inertial pitch, wheel spin-up."""
    robot = one_caster
    loads = SupportLoads(robot)
    q, _ = scenarios.paper_initial_state(robot)
    m, c = _com(robot, q)
    r = robot.geometry.r
    h = c[2] + r  # COM height above the ground
    x_caster = loads.positions[2, 0]
    for a in (0.0, 0.3, 0.6, 1.0, -2.0):
        N = loads.normal_forces(q, np.zeros(4), np.array([a / r, a / r, 0.0, 0.0]))
        expected = (m * G * c[0] - m * a * h - 2 * WHEEL_IYY * a / r) / x_caster
        assert N[2] == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert N.sum() == pytest.approx(m * G, rel=1e-12)
    # The observation: a single caster unloads early. Here at 0.60 m/s^2 at the paper's start.
    a_lift = m * G * c[0] / (m * h + 2 * WHEEL_IYY / r)
    assert 0.5 < a_lift < 0.7
    assert loads.normal_forces(q, np.zeros(4), np.array([0.7 / r, 0.7 / r, 0.0, 0.0]))[2] < 0


def test_four_contacts_on_equal_springs_match_the_hand_calculation(robot: mp.MobileManipulator) -> None:
    """Symmetric layout, equal stiffness: N_wheel = W/4 +/- W y_c / (2 b), N_caster = W/4 +/- (sum x N) / (2 a)."""
    loads = SupportLoads(robot)
    assert loads.contacts == ("wheel_left", "wheel_right", "caster_front", "caster_rear")
    b, a_c, r = robot.geometry.b, 0.35, robot.geometry.r
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.7, -1.1])
    m, c = _com(robot, q)
    W = m * G
    for acc in (0.0, 1.5):
        N = loads.normal_forces(q, np.zeros(4), np.array([acc / r, acc / r, 0.0, 0.0]))
        sum_xN = W * c[0] - m * acc * (c[2] + r) - 2 * WHEEL_IYY * acc / r
        expected = [W / 4 + W * c[1] / (2 * b), W / 4 - W * c[1] / (2 * b)]
        expected += [W / 4 + sum_xN / (2 * a_c), W / 4 - sum_xN / (2 * a_c)]
        np.testing.assert_allclose(N, expected, rtol=1e-9)


def test_the_weight_is_carried_and_the_tangential_forces_are_the_rolling_multipliers(
    robot: mp.MobileManipulator,
) -> None:
    """Planar motion has no vertical acceleration: sum N = m g. F_x, F_y, M_z from 3-D RNEA equal the planar lambda."""
    loads = SupportLoads(robot)
    m = pin.computeTotalMass(robot.model)
    rng = np.random.default_rng(2)
    b = robot.geometry.b
    for _ in range(20):
        q, nu, tau = rng.uniform(-2, 2, 7), rng.normal(size=4), 5 * rng.normal(size=4)
        nu_dot = robot.forward_dynamics(q, nu, tau)
        W = loads.wrench(q, nu, nu_dot)
        lateral, long_L, long_R = dynamics.constraint_forces(
            robot.model,
            robot.model.createData(),
            robot.S_pin,
            robot.A_pin,
            robot.B_pin,
            robot.q_to_pinocchio(q),
            nu,
            tau,
        )
        assert W[2] == pytest.approx(m * G, rel=1e-12)
        assert loads.normal_forces(q, nu, nu_dot).sum() == pytest.approx(m * G, rel=1e-12)
        np.testing.assert_allclose([W[0], W[1], W[5]], [long_L + long_R, lateral, b * (long_R - long_L)], atol=1e-9)


def test_the_stiffness_moves_the_loads_but_not_their_resultant_or_the_tip_margin(robot: mp.MobileManipulator) -> None:
    q, nu, nu_dot = np.array([0, 0, 0, 0, 0, 0.4, 0.9]), np.array([1.0, 2.0, 0.3, -0.2]), np.array([3.0, 1.0, 0, 0])
    equal, soft = SupportLoads(robot), SupportLoads(robot, stiffness=[1.0, 1.0, 0.2, 0.2])
    N1, N2 = equal.normal_forces(q, nu, nu_dot), soft.normal_forces(q, nu, nu_dot)
    assert abs(N1[2] - N2[2]) > 1.0  # softer casters carry less
    P = equal.positions
    for N in (N1, N2):
        assert N.sum() == pytest.approx(N1.sum(), rel=1e-12)
        np.testing.assert_allclose(P.T @ N, P.T @ N1, rtol=1e-10)
    assert equal.tip_margin(q, nu, nu_dot) == pytest.approx(soft.tip_margin(q, nu, nu_dot), rel=1e-12)
    with pytest.raises(InvalidInputError, match="stiffness"):
        SupportLoads(robot, stiffness=[1.0, 1.0, 0.0, 1.0])


def test_the_tip_margin_at_rest_is_the_distance_to_the_diamonds_edge(robot: mp.MobileManipulator) -> None:
    """At rest the margin is a b / sqrt(a^2 + b^2), less the COM offset's projection on the nearest edge's normal."""
    loads = SupportLoads(robot)
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 1.2])
    _, c = _com(robot, q)
    a, b = 0.35, robot.geometry.b
    # The edges of the diamond (+/-a, 0), (0, +/-b): inward normals (-/+b, -/+a)/L at distance a b / L from G.
    L = np.hypot(a, b)
    expected = min(a * b / L - (sx * b * c[0] + sy * a * c[1]) / L for sx in (1, -1) for sy in (1, -1))
    assert loads.tip_margin(q, np.zeros(4), np.zeros(4)) == pytest.approx(expected, rel=1e-9)


def test_the_papers_start_loses_the_caster_and_friction(robot: mp.MobileManipulator) -> None:
    """The issue: the paper's start asks for a transient no robot could make. The history says when.

    The start demands a tip-over (the centre of pressure outside the support polygon); after it the
    run is valid to the end.
    """
    from mm_pin.experiments.scenarios import TUNED_GAINS, make_controller, paper_reference

    q0, nu0 = scenarios.paper_initial_state(robot)
    law = make_controller("rac-piafc", robot, paper_reference(), TUNED_GAINS, 1e-3)
    run = mp.Simulator(robot).run(law, q0, nu0, 1.0)
    history = support_loads(robot, run, stride=5)
    assert history.N.shape == (len(run.t[::5]), 4)
    assert not history.valid[0] and history.tip_margin[0] < 0
    intervals = history.valid_intervals()
    assert intervals[-1][1] == pytest.approx(run.t[-1], abs=5e-3)
    assert all(t0 <= t1 for t0, t1 in intervals)
    assert history.valid.sum() == pytest.approx(sum(round((b - a) / 0.005) + 1 for a, b in intervals))


def test_a_run_is_physical_only_up_to_its_first_invalid_sample() -> None:
    from mm_pin.experiments.support import LoadHistory

    t = np.arange(6) * 0.01
    N = np.full((6, 3), 10.0)
    N[2, 1] = -1.0  # a contact lifts at 0.02 s, then carries again
    use = np.full((6, 2), 0.5)
    history = LoadHistory(t, ("a", "b", "c"), N, np.full(6, 0.1), use, 0.6)
    assert history.physical_until() == pytest.approx(0.02)
    assert history.valid_intervals() == [(0.0, 0.01), (0.03, 0.05)]
    use[4, 0] = 1.5  # friction exceeded later changes nothing: the first invalid sample decides
    assert LoadHistory(t, ("a", "b", "c"), N, np.full(6, 0.1), use, 0.6).physical_until() == pytest.approx(0.02)
    N[2, 1] = 10.0
    use[4, 0] = 0.5
    assert LoadHistory(t, ("a", "b", "c"), N, np.full(6, 0.1), use, 0.6).physical_until() == pytest.approx(0.05)


@pytest.mark.parametrize("backend", ["auto", "python"])
def test_the_loads_a_rolling_plant_logs_equal_the_recomputed_ones(robot: mp.MobileManipulator, backend: str) -> None:
    """Logged at every step, on either loop, they are the per-sample recomputation (forward dynamics, rnea,
    the constraint's multipliers), through the torque's changes at the control instants, the drive limits and an
    impact; so the history read from the run is the recomputed one."""
    from mm_pin.experiments import support
    from mm_pin.experiments.compare import run_one
    from mm_pin.experiments.scenarios import Scenario

    impact = mp.Impact(amplitude=[5.0, 5.0, 0.9, 0.9], start=[0.05, 0.06, 0.07, 0.08], width=0.03)
    scenario = Scenario("impact", impact, duration=0.2, settle=0.1, limits=True, start="paper", Ts=2e-3)
    result = run_one(robot, "rac-piafc", scenario, backend=backend).result
    assert result.metadata["backend"] == ("python" if backend == "python" else "native")
    loads = SupportLoads(robot)
    assert support.logged_loads(loads, result)
    N, lam = support._computed_loads(loads, result, range(len(result)))
    assert np.abs(result.signals["N"] - N).max() <= 1e-9 * np.abs(N).max()
    assert np.abs(result.signals["lambda"] - lam).max() <= 1e-9 * np.abs(lam).max()
    logged = support_loads(robot, result)
    recomputed = support.load_history(loads, _without_loads(result))
    assert np.array_equal(logged.t, recomputed.t)
    np.testing.assert_allclose(logged.tip_margin, recomputed.tip_margin, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(logged.friction_use, recomputed.friction_use, rtol=1e-9, atol=1e-12)
    assert np.array_equal(logged.valid, recomputed.valid)


def _without_loads(result):  # type: ignore[no-untyped-def]
    """The run as one that did not log its loads."""
    from dataclasses import replace

    signals = {k: v for k, v in result.signals.items() if k not in ("N", "lambda")}
    return replace(result, signals=signals)


def test_a_run_that_logs_its_loads_is_judged_at_every_sample(robot: mp.MobileManipulator) -> None:
    """The paper's unlimited start is invalid from its first millisecond: judged at every sample, the record says
    so (physical until 0, at the latest 12 ms), finds the true least load between the 10th samples, and costs no
    recomputation."""
    from mm_pin.experiments.compare import run_one
    from mm_pin.experiments.metrics import compute_metrics
    from mm_pin.experiments.scenarios import Scenario, scenario_reference

    scenario = Scenario("none", duration=0.1, settle=0.05, limits=False, start="paper")
    outcome = run_one(robot, "rac", scenario)
    every, result = outcome.metrics, outcome.result
    assert every.conditions["load_stride"] == 1
    assert every.physical_until_s <= 0.012
    tenth = compute_metrics(robot, result, scenario_reference(robot, scenario), settle=0.05, load_stride=10)
    assert tenth.conditions["load_stride"] == 10
    history = support_loads(robot, result)
    assert len(history.t) == len(result)
    for i in range(4):
        assert every.normal_load_min_N[i] == pytest.approx(history.N[:, i].min(), rel=1e-12)
        assert every.normal_load_min_N[i] <= tenth.normal_load_min_N[i]
    assert every.valid_fraction == pytest.approx(history.valid.mean())


def test_the_rolling_plants_loads_option_is_checked(robot: mp.MobileManipulator) -> None:
    from mm_pin.plants.rolling import RollingPlant

    with pytest.raises(InvalidInputError, match=r"loads = 'yes', expected True, False or a SupportLoads"):
        RollingPlant(robot, loads="yes")  # type: ignore[arg-type]
    other = mp.MobileManipulator.from_urdf()
    with pytest.raises(InvalidInputError, match="loads are of the robot"):
        RollingPlant(robot, loads=SupportLoads(other))
    plant = RollingPlant(robot, loads=SupportLoads(robot, stiffness=[1.0, 1.0, 2.0, 2.0]))
    assert dict(plant.signal_sizes()) == {"N": 4, "lambda": 3}
    assert plant.metadata()["load_stiffness"] == [1.0, 1.0, 2.0, 2.0]
    assert dict(RollingPlant(robot).signal_sizes()) == {}
