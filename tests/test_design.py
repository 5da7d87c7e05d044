"""The AFC inertia design (mm_pin.design): analytic optima, the certificate against Pinocchio, the issue's numbers."""

from __future__ import annotations

import numpy as np
import pytest

import mm_pin as mp
from mm_pin.design import InfeasibleDesignError, afc_inertia, design_inertia, estimator_radius, mass_matrix_model
from mm_pin.disturbances import with_inertia_scale, with_payload
from mm_pin.errors import InvalidInputError
from mm_pin.experiments import scenarios

TUNED_IN = [0.3, 0.3, 0.08, 0.01]
TUNED_GAINS = scenarios.TUNED_GAINS


@pytest.fixture(scope="module")
def robot() -> mp.MobileManipulator:
    return mp.MobileManipulator.from_urdf()


@pytest.fixture(scope="module")
def design(robot: mp.MobileManipulator):  # type: ignore[no-untyped-def]
    return afc_inertia(robot, grid=33)


def test_one_inertia_plant_gives_in_equal_to_j_and_gamma_zero() -> None:
    J = np.diag([0.4, 0.4, 0.2, 0.03])
    IN, gamma = design_inertia([J], [J])
    np.testing.assert_allclose(IN, np.diag(J), rtol=1e-6)
    assert abs(gamma) < 1e-6


def test_two_diagonal_configurations_give_the_closed_form_optimum() -> None:
    """Per coordinate, IN_a in [(1-g) M_a, (1+g) m_a]: g_a = (M_a - m_a)/(M_a + m_a), the largest binds."""
    A = np.diag([0.40, 0.42, 0.15, 0.027])
    B = np.diag([0.45, 0.41, 0.21, 0.026])
    lo, hi = np.minimum(np.diag(A), np.diag(B)), np.maximum(np.diag(A), np.diag(B))
    expected = float(np.max((hi - lo) / (hi + lo)))
    IN, gamma = design_inertia([A, B], [A, B])
    assert gamma == pytest.approx(expected, abs=1e-7)
    worst = int(np.argmax((hi - lo) / (hi + lo)))
    assert IN[worst] == pytest.approx(2 * lo[worst] * hi[worst] / (lo[worst] + hi[worst]), rel=1e-5)
    assert max(estimator_radius(A, IN), estimator_radius(B, IN)) == pytest.approx(expected, abs=1e-6)


def test_a_gamma_below_the_optimum_is_infeasible_with_the_reason() -> None:
    A, B = np.diag([0.40, 0.42, 0.15, 0.027]), np.diag([0.45, 0.41, 0.21, 0.026])
    with pytest.raises(InfeasibleDesignError, match=r"gamma = 0.05 is not achievable .* the least is 0\.16"):
        design_inertia([A, B], [A, B], gamma=0.05)


def test_a_solver_failure_or_missing_cvxpy_is_said_as_such_not_as_no_solution(monkeypatch: pytest.MonkeyPatch) -> None:
    """A SolverError was read as an infeasible program ('the design has no solution'); a missing cvxpy was an
    ImportError traceback. A design that ends without a solution now says when the solver failed on the way
    (the searches still step past a failure: near the edge of feasibility Clarabel fails now and then), and a
    missing cvxpy is a DesignSolverError naming the extra (cvxpy is the ``design`` extra, not a dependency)."""
    import subprocess
    import sys

    import cvxpy

    from mm_pin.errors import DesignSolverError

    J = np.diag([0.4, 0.4, 0.2, 0.03])

    def fail(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        raise cvxpy.error.SolverError("Solver 'CLARABEL' failed. Try another solver.")

    with monkeypatch.context() as patch:
        patch.setattr(cvxpy.Problem, "solve", fail)
        with pytest.raises(
            InfeasibleDesignError, match=r"no solution, as far as the solver found: it failed on 1 of the programs"
        ):
            design_inertia([J], [J])

    def stop_at_the_limit(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        self._status = "user_limit"  # Clarabel's MaxIterations / MaxTime: returned, not raised
        return None

    with monkeypatch.context() as patch:
        patch.setattr(cvxpy.Problem, "solve", stop_at_the_limit)
        patch.setattr(cvxpy.Problem, "status", property(lambda self: getattr(self, "_status", None)))
        with pytest.raises(InfeasibleDesignError, match=r"as far as the solver found: .*'status user_limit'"):
            design_inertia([J], [J])
    with monkeypatch.context() as patch:
        patch.setitem(sys.modules, "cvxpy", None)  # import cvxpy raises ImportError
        with pytest.raises(DesignSolverError, match=r"need cvxpy .*'design' extra.* pip install 'mm_pin\[design\]'"):
            design_inertia([J], [J])
    # Through the CLI: one line and exit 2 (the job cannot run here), not a traceback.
    code = "import sys; sys.modules['cvxpy'] = None; from mm_pin.cli import main; sys.exit(main(['tune']))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 2, (out.returncode, out.stderr)
    assert "pip install 'mm_pin[design]'" in out.stderr and "Traceback" not in out.stderr
    with pytest.raises(InfeasibleDesignError, match=r"is not achievable .* the least is 0\.16\d*$"):
        A, B = np.diag([0.40, 0.42, 0.15, 0.027]), np.diag([0.45, 0.41, 0.21, 0.026])
        design_inertia([A, B], [A, B], gamma=0.05)  # a plain infeasible program says nothing of the solver


def test_reduced_inertia_depends_on_the_arm_angles_only(robot: mp.MobileManipulator) -> None:
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(-3, 3, size=7)
        moved = q.copy()
        moved[:5] = rng.uniform(-10, 10, size=5)
        np.testing.assert_array_equal(
            robot.reduced_dynamics(q, np.zeros(4))[0], robot.reduced_dynamics(moved, np.zeros(4))[0]
        )


def test_the_trigonometric_model_is_exact(robot: mp.MobileManipulator) -> None:
    model = mass_matrix_model(robot)
    rng = np.random.default_rng(7)
    for theta in rng.uniform(-2.9, 2.9, size=(20, 2)):
        q = np.array([0, 0, 0, 0, 0, *theta])
        np.testing.assert_allclose(model(theta), robot.reduced_dynamics(q, np.zeros(4))[0], atol=1e-14)


def test_the_tuned_in_matches_the_issues_independent_numbers(robot: mp.MobileManipulator) -> None:
    """Issue 11 (an independent model): eigenvalue 3.45 at (-1.3, 0), beyond 2 on 28 % of the joint box."""
    model = mass_matrix_model(robot)
    th1, th2 = np.linspace(-2.9, 2.9, 59), np.linspace(-2.6, 2.6, 53)
    rho = np.array([[estimator_radius(model((a, b)), TUNED_IN) for b in th2] for a in th1])
    assert rho.max() + 1 == pytest.approx(3.45, abs=0.01)
    i, j = np.unravel_index(rho.argmax(), rho.shape)
    assert (th1[i], th2[j]) == (pytest.approx(-1.3), pytest.approx(0.0))
    assert (rho > 1).mean() == pytest.approx(0.28, abs=0.01)


def test_the_certificate_holds_at_random_plants_from_pinocchio(robot: mp.MobileManipulator, design) -> None:  # type: ignore[no-untyped-def]
    """rho(I - M_r^-1 IN) <= gamma at random arm angles, payloads and inertia scales, M_r from Pinocchio."""
    rng = np.random.default_rng(11)
    (lo1, hi1), (lo2, hi2) = robot.arm_joint_limits
    worst = 0.0
    for _ in range(40):
        theta = (rng.uniform(lo1, hi1), rng.uniform(lo2, hi2))
        payload = rng.uniform(0.0, 2.0)
        scale = rng.uniform(0.8, 1.2)
        q = np.array([0, 0, 0, 0, 0, *theta])
        nominal = robot.reduced_dynamics(q, np.zeros(4))[0]
        loaded = with_payload(robot, payload).reduced_dynamics(q, np.zeros(4))[0]
        worst = max(worst, estimator_radius(scale * nominal + (loaded - nominal), design.IN))
    assert worst <= design.gamma + 1e-6
    assert design.gamma < 1.0  # stable everywhere in the set


def test_the_design_is_certified_on_the_packaged_robot(design) -> None:  # type: ignore[no-untyped-def]
    assert design.gamma_grid <= design.gamma + 1e-6
    assert design.fit_residual < 1e-12
    assert np.all(design.IN > 0)
    assert "[gains]\nIN = [" in design.toml()


def test_a_coarse_grid_is_refused_with_the_remedy(robot: mp.MobileManipulator) -> None:
    with pytest.raises(InfeasibleDesignError, match="use a finer grid"):
        afc_inertia(robot, grid=5)


def _held_at_rest(robot: mp.MobileManipulator, plant: mp.MobileManipulator, theta, IN, IN_I=None) -> mp.SimResult:  # type: ignore[no-untyped-def]
    """RAC-AFC (RAC-PIAFC with ``IN_I``) holding the arm at ``theta`` with a 1 mrad kick of joint 1, on ``plant``."""
    import dataclasses

    from mm_pin.experiments.scenarios import make_controller
    from mm_pin.references import PointToPointReference

    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, *theta])
    task = robot.task_position(q)
    IN = np.asarray(IN, dtype=float)
    if IN_I is None:
        name, gains = "rac-afc", dataclasses.replace(TUNED_GAINS, IN=IN)
    else:
        name, gains = "rac-piafc", dataclasses.replace(TUNED_GAINS, IN_P=IN, IN_I=np.asarray(IN_I, dtype=float))
    law = make_controller(name, robot, PointToPointReference(task, task, 1.0), gains, 1e-3)
    kicked = q.copy()
    kicked[5] += 1e-3
    return mp.Simulator(plant).run(law, kicked, np.zeros(4), 0.3, raise_on_divergence=False)


def test_runs_inside_the_certified_set_stay_put_and_the_tuned_in_does_not(robot: mp.MobileManipulator, design) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(5)
    (lo1, hi1), (_, hi2) = robot.arm_joint_limits
    drift = 0.0
    for _ in range(50):
        theta = (rng.uniform(lo1, hi1), rng.choice([-1, 1]) * rng.uniform(0.1, hi2))  # off the stretched arm
        plant = with_payload(with_inertia_scale(robot, rng.uniform(0.8, 1.2)), rng.uniform(0.0, 2.0))
        run = _held_at_rest(robot, plant, theta, design.IN)
        assert not run.diverged, (theta, run.metadata["reason"])
        drift = max(drift, float(np.abs(run.q[:, 5:7] - np.asarray(theta)).max()))
    assert drift < 0.05
    tuned = _held_at_rest(robot, robot, (-1.3, 0.6), TUNED_IN)  # the issue: diverges within 24 ms
    assert tuned.diverged and tuned.t[-1] < 0.05


def test_tune_designs_a_second_robot_whose_runs_are_stable(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Another URDF (link 1 0.5 m and 0.9 kg instead of 0.4 m and 0.5 kg): its own certified IN, through --config."""
    import subprocess
    import sys

    from mm_pin.model.robot import packaged_urdf_path

    text = packaged_urdf_path().read_text()
    text = text.replace('<origin xyz="0.4 0 0.035" rpy="0 0 0"/>', '<origin xyz="0.5 0 0.035" rpy="0 0 0"/>')
    link_1 = '<mass value="0.5"/>\n      <inertia ixx="0.00010416666666666667"'
    assert link_1 in text
    text = text.replace(link_1, link_1.replace("0.5", "0.9"))  # link 1 heavier
    (tmp_path / "other.urdf").write_text(text)
    cli = [sys.executable, "-m", "mm_pin.cli"]
    tune = subprocess.run(
        [*cli, "tune", "--urdf", "other.urdf", "--grid", "25", "-o", "in.toml"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert tune.returncode == 0, tune.stderr
    assert "IN = [" in (tmp_path / "in.toml").read_text()
    packaged = afc_inertia(mp.MobileManipulator.from_urdf(), grid=25).IN
    other = afc_inertia(mp.MobileManipulator.from_urdf(tmp_path / "other.urdf"), grid=25, Kd=260.0).IN
    assert not np.allclose(packaged, other, rtol=1e-3)  # its own design, not the packaged one
    run = subprocess.run(
        [
            *cli,
            "simulate",
            "--urdf",
            "other.urdf",
            "--config",
            "in.toml",
            "--controller",
            "rac-afc",
            "--duration",
            "1",
            "-q",
            "-o",
            "run.npz",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    result = mp.SimResult.load(tmp_path / "run.npz")
    assert not result.diverged
    np.testing.assert_allclose(
        [float(v) for v in (tmp_path / "in.toml").read_text().split("IN = [")[1].split("]")[0].split(",")],
        other,
        rtol=1e-5,
    )


@pytest.mark.parametrize("kd_scale", [0.5, 1.0, 2.0, 4.0])
def test_the_full_loop_ceiling_matches_the_full_linear_model(robot: mp.MobileManipulator, kd_scale: float) -> None:
    """2 / (1 + Kd Ts / 2) of the estimator's bound: the full loop's boundary, to 1 %, along two IN directions."""
    import dataclasses

    from mm_pin.design import full_loop_ceiling
    from mm_pin.laws import RACAFC
    from mm_pin.references import PointToPointReference
    from mm_pin.stability.linearise import linear_plant, operating_point, stability_boundary

    q0, _ = scenarios.paper_initial_state(robot)
    task = robot.task_position(q0)
    hold = PointToPointReference(task, task, 1.0)
    rac = dataclasses.replace(TUNED_GAINS.rac, Kd=np.asarray(TUNED_GAINS.rac.Kd) * kd_scale)
    plant = linear_plant(robot, operating_point(robot, hold, RACAFC(robot, hold, rac, TUNED_GAINS.IN)))
    expected = full_loop_ceiling(260.0 * kd_scale, 1e-3) / 2.0  # the arm's Kd, the fastest mode
    for direction in (np.diag(plant.M_r), np.asarray(TUNED_GAINS.IN)):
        c_estimator = 2.0 / np.linalg.eigvals(np.linalg.solve(plant.M_r, np.diag(direction))).real.max()
        c_full = stability_boundary(
            plant, lambda c, d=direction: RACAFC(robot, hold, rac, c * d), 0.05 * c_estimator, 1.5 * c_estimator
        )
        assert c_full / c_estimator == pytest.approx(expected, rel=0.01)


def test_a_design_with_the_full_loop_ceiling_keeps_below_it(robot: mp.MobileManipulator) -> None:
    from mm_pin.design import full_loop_ceiling

    ceiling = full_loop_ceiling(2600.0, 1e-3)  # a stiff loop: 2 / 2.3, tighter than this design's 1.22
    design = afc_inertia(robot, grid=33, Kd=2600.0)
    model = mass_matrix_model(robot)
    (lo1, hi1), (lo2, hi2) = robot.arm_joint_limits
    rng = np.random.default_rng(3)
    for theta in zip(rng.uniform(lo1, hi1, 30), rng.uniform(lo2, hi2, 30), strict=True):
        eig = np.linalg.eigvals(np.linalg.solve(0.8 * model(theta), np.diag(design.IN))).real
        assert eig.max() <= ceiling + 1e-6
    assert design.gamma < 1.0


def test_tune_applies_the_full_loop_ceiling_by_default(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import json
    import subprocess
    import sys

    from mm_pin.design import full_loop_ceiling

    out = subprocess.run(
        [sys.executable, "-m", "mm_pin.cli", "tune", "--grid", "33", "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    record = json.loads(out.stdout)
    expected = afc_inertia(mp.MobileManipulator.from_urdf(), grid=33, Kd=260.0)
    np.testing.assert_allclose(record["IN"], expected.IN, rtol=1e-6)
    assert full_loop_ceiling(260.0, 1e-3) == pytest.approx(1.7699, abs=1e-4)


def test_beyond_the_full_loop_ceiling_the_designed_in_diverges_where_it_is_tightest(
    robot: mp.MobileManipulator, design
) -> None:  # type: ignore[no-untyped-def]
    """The designed IN scaled so that its largest eigenvalue sits at 0.9 and 1.1 x the ceiling, at its worst corner."""
    import itertools

    from mm_pin.design import full_loop_ceiling

    model = mass_matrix_model(robot)
    corners = list(itertools.product(*(np.linspace(lo, hi, 33) for lo, hi in robot.arm_joint_limits)))
    corners = [c for c in corners if abs(c[1]) > 0.05]  # off the RAC's singular stretched arm
    lam = [float(np.linalg.eigvals(np.linalg.solve(0.8 * model(c), np.diag(design.IN))).real.max()) for c in corners]
    worst = int(np.argmax(lam))
    theta, top = corners[worst], lam[worst]
    light = with_inertia_scale(robot, 0.8)
    ceiling = full_loop_ceiling(260.0, 1e-3)
    below = _held_at_rest(robot, light, theta, design.IN * 0.9 * ceiling / top)
    above = _held_at_rest(robot, light, theta, design.IN * 1.1 * ceiling / top)
    assert not below.diverged, below.metadata["reason"]
    assert above.diverged


# ----------------------------------------------------------------------------------- PIAFC
def _piafc_step_map(M: np.ndarray, P: np.ndarray, I_: np.ndarray, Ts: float) -> np.ndarray:
    """One sample of eq. 21 on ``M a = tau`` as a matrix on (tau, sigma), built by stepping basis states.

    The one-sample-delay loop at a zero reference and disturbance (the error dynamics about
    any constant pair): ``a_m = M^-1 tau_m``, ``e = -a_m``, ``sigma += Ts e``,
    ``tau = tau_m + P e + I sigma``. Written from the law, not from the polynomial.
    """
    n = M.shape[0]
    columns = []
    for state in np.eye(2 * n):
        tau, sigma = state[:n], state[n:]
        e = -np.linalg.solve(M, tau)
        sigma = sigma + Ts * e
        columns.append(np.concatenate([tau + P * e + I_ * sigma, sigma]))
    return np.array(columns).T


def _random_case(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    A = rng.normal(size=(n, n))
    M = A @ A.T + 0.1 * np.eye(n)
    P = rng.uniform(0.05, 2.2, n) * np.diag(M)
    Q = rng.uniform(0.0, 1.2, n) * np.diag(M)
    return M, P, Q


def test_piafc_matrix_conditions_are_the_scalar_ones_for_one_inertia() -> None:
    """For one inertia J, the three matrices at rho = 1 are positive iff 0 < p < 2, q > 0 and 2p + q < 4."""
    from mm_pin.design import piafc_lmis

    J = np.array([[0.7]])
    for p in np.linspace(-0.5, 2.5, 31) + 1e-3 * np.pi:  # off the boundaries, where rounding decides
        for q in np.linspace(-0.5, 4.5, 41) + 1e-3 * np.e:
            holds = all(float(X[0, 0]) > 0 for X in piafc_lmis(J, J, p * J, q * J, 1.0))
            assert holds == (0 < p < 2 and q > 0 and 2 * p + q < 4)
            assert holds == (np.abs(np.roots([1.0, p + q - 2.0, 1.0 - p])).max() < 1), (p, q)


def test_piafc_matrix_condition_at_radius_one_is_exact_for_coupled_inertias() -> None:
    """IN_I > 0 and 2 IN_P + Ts IN_I < 4 M: stable iff it holds, on 4000 random coupled M (both outcomes occur)."""
    from mm_pin.design import piafc_estimator_matrix, piafc_lmis

    rng = np.random.default_rng(11)
    outcomes = set()
    for _ in range(4000):
        M, P, Q = _random_case(rng, int(rng.integers(2, 5)))
        radius = float(np.abs(np.linalg.eigvals(piafc_estimator_matrix(M, P, Q, 1.0))).max())
        if abs(radius - 1.0) < 1e-6:
            continue
        holds = all(np.linalg.eigvalsh(X)[0] > 0 for X in piafc_lmis(M, M, np.diag(P), np.diag(Q), 1.0))
        assert holds == (radius < 1.0)
        outcomes.add(holds)
    assert outcomes == {True, False}


def test_piafc_certified_radius_bounds_the_simulated_estimator() -> None:
    """At random coupled 4 x 4 inertias the certified radius bounds eq. 21's own step map, which the model matches."""
    from mm_pin.design import piafc_certified_radius, piafc_estimator_matrix

    rng = np.random.default_rng(12)
    checked = 0
    while checked < 20:
        M, P, Q = _random_case(rng, 4)
        certified = piafc_certified_radius(P, Q, 1.0, [M], [M])
        if not certified < 1.0:
            continue
        stepped = _piafc_step_map(M, P, Q, 1.0)
        np.testing.assert_allclose(np.poly(stepped), np.poly(piafc_estimator_matrix(M, P, Q, 1.0)), atol=1e-9)
        assert float(np.abs(np.linalg.eigvals(stepped)).max()) <= certified + 1e-6
        checked += 1


def test_the_piafc_radius_condition_below_one_is_only_sufficient() -> None:
    """A coupled M, P, Q whose estimator contracts at 0.826 per sample, yet B = IN_P - (1 - rho^2) M fails at 0.9."""
    from mm_pin.design import piafc_estimator_matrix, piafc_lmis

    M = np.array([[2.19, -0.69], [-0.69, 1.29]])
    P, Q = np.array([2.21, 0.24]), np.array([0.68, 0.94])
    radius = np.abs(np.linalg.eigvals(_piafc_step_map(M, P, Q, 1.0))).max()
    assert radius == pytest.approx(0.8261, abs=1e-4)
    assert np.abs(np.linalg.eigvals(piafc_estimator_matrix(M, P, Q, 1.0))).max() == pytest.approx(radius, abs=1e-12)
    C, B, A = piafc_lmis(M, M, np.diag(P), np.diag(Q), 0.9)
    assert np.linalg.eigvalsh(C)[0] > 0 and np.linalg.eigvalsh(A)[0] > 0  # the necessary two hold
    assert np.linalg.eigvalsh(B)[0] < -0.01


def test_one_inertia_piafc_design_is_deadbeat() -> None:
    """For one inertia J the least radius is 0: IN_P = J and Ts IN_I = J put both roots at z = 0."""
    from mm_pin.design import design_piafc

    J = np.diag([0.4, 0.4, 0.2, 0.03])
    IN_P, IN_I, rho = design_piafc([J], [J], Ts=1e-3)
    np.testing.assert_allclose(IN_P, np.diag(J), rtol=1e-3)
    np.testing.assert_allclose(1e-3 * IN_I, np.diag(J), rtol=1e-3)
    assert rho < 1e-3


def test_a_piafc_radius_below_the_least_is_infeasible_with_the_reason() -> None:
    from mm_pin.design import design_piafc

    A, B = np.diag([0.40, 0.42, 0.15, 0.027]), np.diag([0.45, 0.41, 0.21, 0.026])
    with pytest.raises(InfeasibleDesignError, match=r"rho = 0.05 is not certifiable .* the least is 0\.4"):
        design_piafc([A, B], [A, B], Ts=1e-3, rho=0.05)


@pytest.fixture(scope="module")
def piafc_design(robot: mp.MobileManipulator):  # type: ignore[no-untyped-def]
    from mm_pin.design import piafc_inertia

    return piafc_inertia(robot, grid=33)


def test_the_piafc_design_is_certified_at_random_plants_from_pinocchio(
    robot: mp.MobileManipulator, piafc_design
) -> None:  # type: ignore[no-untyped-def]
    from mm_pin.design import piafc_estimator_matrix

    d = piafc_design
    assert d.law == "rac-piafc" and d.gamma < 1.0 and np.all(d.IN_I > 0)
    assert "IN_P = [" in d.toml() and "IN_I = [" in d.toml()
    rng = np.random.default_rng(4)
    (lo1, hi1), (lo2, hi2) = robot.arm_joint_limits
    worst = 0.0
    for _ in range(40):
        q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, rng.uniform(lo1, hi1), rng.uniform(lo2, hi2)])
        scale, payload = rng.uniform(0.8, 1.2), rng.uniform(0.0, 2.0)
        plant = with_payload(with_inertia_scale(robot, scale), payload)
        M_r = plant.reduced_dynamics(q, np.zeros(4))[0]
        worst = max(worst, float(np.abs(np.linalg.eigvals(piafc_estimator_matrix(M_r, d.IN, d.IN_I, 1e-3))).max()))
    assert worst <= d.gamma + 1e-9
    # The integral cannot beat the AFC's slowest direction: radius >= sqrt(1 - p) per mode.
    afc = afc_inertia(robot, grid=33)
    assert d.gamma >= np.sqrt(afc.gamma) - 1e-4


def test_piafc_runs_inside_the_certified_set_stay_put(robot: mp.MobileManipulator, piafc_design) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(6)
    (lo1, hi1), (_, hi2) = robot.arm_joint_limits
    for _ in range(12):
        theta = (rng.uniform(lo1, hi1), rng.choice([-1, 1]) * rng.uniform(0.1, hi2))
        plant = with_payload(with_inertia_scale(robot, rng.uniform(0.8, 1.2)), rng.uniform(0.0, 2.0))
        run = _held_at_rest(robot, plant, theta, piafc_design.IN, piafc_design.IN_I)
        assert not run.diverged, (theta, run.metadata["reason"])
        assert float(np.abs(run.q[:, 5:7] - np.asarray(theta)).max()) < 0.05


def test_piafc_full_loop_mode_conditions_match_the_roots() -> None:
    """Jury's conditions of (z-1)^3 + ((p+q) z - p)((1+k) z - 1), as piafc_inertia states them, against np.roots."""
    rng = np.random.default_rng(9)
    for _ in range(3000):
        p, q, k = rng.uniform(0.0, 2.2), rng.uniform(0.0, 1.0) ** 3, rng.uniform(0.0, 1.5)
        poly = np.polyadd(np.poly([1.0, 1.0, 1.0]), np.polymul([p + q, -p], [1.0 + k, -1.0]))
        radius = np.abs(np.roots(poly)).max()
        if abs(radius - 1.0) < 1e-7:
            continue
        jury = (
            q * k > 0 and 2 * p + q < 4 / (1 + k / 2) and 1 - (p - 1) ** 2 > abs(q * k + 2 * p - p * (p + q) * (1 + k))
        )
        assert jury == (radius < 1), (p, q, k)


def test_the_piafc_design_with_kd_is_stable_in_the_full_linear_loop(robot: mp.MobileManipulator) -> None:
    """The Kd = 260 PIAFC design on the full linear model, held at rest at 12 corners (0.8 and 1.2 x inertia)."""
    import dataclasses

    from mm_pin.design import piafc_inertia
    from mm_pin.experiments.scenarios import make_controller
    from mm_pin.references import PointToPointReference
    from mm_pin.stability import linearise

    d = piafc_inertia(robot, grid=33, Kd=260.0)
    gains = dataclasses.replace(TUNED_GAINS, IN_P=d.IN, IN_I=d.IN_I)
    worst = 0.0
    for theta in ((-1.3, 0.05), (-1.3, -0.05), (0.0, 1.2), (2.5, -2.4), (-2.8, 2.5), (1.0, 0.3)):
        q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, *theta])
        task = robot.task_position(q)
        law = make_controller("rac-piafc", robot, PointToPointReference(task, task, 1.0), gains, 1e-3)
        for scale in (0.8, 1.2):
            loop = linearise(with_inertia_scale(robot, scale), law, elbow=1 if theta[1] > 0 else -1)
            worst = max(worst, loop.growth_radius())
    assert worst < 1.0


def test_tune_designs_piafc_through_the_cli(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """``mm-pin tune --law rac-piafc -o f.toml``: IN_P and IN_I that --config reads back."""
    import json
    import subprocess
    import sys

    from mm_pin.design import piafc_inertia
    from mm_pin.experiments.config import load_config

    path = tmp_path / "piafc.toml"
    cmd = [sys.executable, "-m", "mm_pin.cli", "tune", "--law", "rac-piafc", "--grid", "33", "--json", "-o", str(path)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    record = json.loads(out.stdout.split("\nsaved")[0])
    expected = piafc_inertia(mp.MobileManipulator.from_urdf(), grid=33, Kd=260.0)
    assert record["law"] == "rac-piafc"
    np.testing.assert_allclose(record["IN"], expected.IN, rtol=1e-6)
    np.testing.assert_allclose(record["IN_I"], expected.IN_I, rtol=1e-6)
    gains = load_config(path).gains
    np.testing.assert_allclose(gains.IN_P, expected.IN, rtol=1e-5)
    np.testing.assert_allclose(gains.IN_I, expected.IN_I, rtol=1e-5)


def test_the_elbow_branch_of_the_linearisation_is_chosen(robot: mp.MobileManipulator) -> None:
    """At theta = (-2.175, -1.3) the default start (theta_2 > 0) lands outside joint 1's limits; elbow=-1 does not."""
    from mm_pin.errors import InvalidInputError
    from mm_pin.experiments.scenarios import make_controller
    from mm_pin.references import PointToPointReference
    from mm_pin.stability import linearise, operating_point

    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -2.175, -1.3])
    task = robot.task_position(q)
    law = make_controller("rac-afc", robot, PointToPointReference(task, task, 1.0), TUNED_GAINS, 1e-3)
    with pytest.raises(InvalidInputError, match="outside arm_joint_1's limits"):
        linearise(robot, law)
    point = operating_point(robot, None, law, elbow=-1)
    np.testing.assert_allclose(point.s[3:5], [-2.175, -1.3], atol=1e-9)
    assert np.isfinite(linearise(robot, law, elbow=-1).growth_radius())


@pytest.fixture(scope="module")
def three_joint_design():  # type: ignore[no-untyped-def]
    from mm_pin.model.generated import generated_robot, planar_arm

    arm = generated_robot(planar_arm(3))
    return arm, afc_inertia(arm)  # branch and bound: the default beyond two joints


def test_branch_and_bound_certifies_a_three_joint_arm_at_random_plants_from_pinocchio(three_joint_design) -> None:  # type: ignore[no-untyped-def]
    """rho(I - M_r^-1 IN) <= gamma at random configurations of a 3-joint arm, at the set's extremes."""
    arm, design = three_joint_design
    assert design.method == "branch-and-bound"
    assert design.joint_names == tuple(j.name for j in arm.layout.arm)
    rng = np.random.default_rng(5)
    box = np.array(arm.arm_joint_limits)
    n = arm.layout.n
    loaded_arm = with_payload(arm, 2.0)
    worst = 0.0
    corners = [box[np.arange(3), c] for c in np.ndindex(2, 2, 2)]
    for theta in [*rng.uniform(box[:, 0], box[:, 1], size=(150, 3)), *corners]:
        q = np.zeros(arm.layout.nq)
        q[arm.layout.arm_q] = theta
        nominal = arm.reduced_dynamics(q, np.zeros(n))[0]
        payload = loaded_arm.reduced_dynamics(q, np.zeros(n))[0] - nominal
        for scale, carried in ((0.8, 0.0), (1.2, 1.0), (0.8, 1.0), (1.2, 0.0)):  # the set's extreme plants
            worst = max(worst, estimator_radius(scale * nominal + carried * payload, design.IN))
    assert worst <= design.gamma + 1e-9
    assert design.gamma < 1.0
    # fewer cells than a default grid (25 corners per joint) would have, each one verified
    assert design.cells < 24**3


def test_branch_and_bound_is_no_worse_than_the_grid_on_the_packaged_robot(robot: mp.MobileManipulator, design) -> None:  # type: ignore[no-untyped-def]
    """Both certify the whole box; refining only where the design binds loses less to the cells' margins."""
    adaptive = afc_inertia(robot, method="branch-and-bound")
    assert adaptive.method == "branch-and-bound"
    assert adaptive.gamma <= design.gamma + 1e-9
    assert adaptive.sdp_points < design.sdp_points  # a small active set of corners, not all 33^2


def test_a_design_over_part_of_the_box_holds_at_random_plants_there_and_is_no_worse(
    robot: mp.MobileManipulator, design
) -> None:  # type: ignore[no-untyped-def]
    """box=: the certificate over a sub-box, checked at random plants inside it from Pinocchio."""
    box = [(0.2, 0.8), (0.3, 1.2)]
    part = afc_inertia(robot, grid=17, box=box)
    assert part.joint_box == tuple(box)
    assert part.gamma <= design.gamma + 1e-9  # a smaller set
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(30):
        q = np.array([0, 0, 0, 0, 0, rng.uniform(*box[0]), rng.uniform(*box[1])])
        nominal = robot.reduced_dynamics(q, np.zeros(4))[0]
        loaded = with_payload(robot, rng.uniform(0.0, 2.0)).reduced_dynamics(q, np.zeros(4))[0]
        worst = max(worst, estimator_radius(rng.uniform(0.8, 1.2) * nominal + (loaded - nominal), part.IN))
    assert worst <= part.gamma + 1e-6


@pytest.mark.parametrize(
    ("box", "match"),
    [
        ([(0.2, 0.8)], "box has 1 ranges, expected 2"),
        ([(0.2, 0.8), (1.0, 0.5)], r"box range of theta_2 = \[1, 0\.5\], expected finite lo < hi"),
        ([(0.2, 0.8), (0.0, 9.0)], r"box range of theta_2 = \[0, 9\] leaves the joint's limits"),
    ],
)
def test_a_bad_box_is_refused_by_name(robot: mp.MobileManipulator, box, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InvalidInputError, match=match):
        afc_inertia(robot, grid=9, box=box)


def test_the_gain_margin_target_is_met_exactly_and_holds_at_random_plants(robot: mp.MobileManipulator) -> None:
    """gain_margin=: the largest eigenvalue of M_r^-1 IN over the set is the loop's boundary over the target."""
    from mm_pin.design import full_loop_ceiling

    boundary = full_loop_ceiling(260.0, 1e-3)
    for target in (1.35, 2.0):
        scaled = afc_inertia(robot, grid=33, Kd=260.0, payload_kg=0.0, gain_margin=target)
        assert scaled.gain_margin == pytest.approx(target, rel=1e-9)
        rng = np.random.default_rng(5)
        top = 0.0
        for _ in range(40):
            (lo1, hi1), (lo2, hi2) = robot.arm_joint_limits
            q = np.array([0, 0, 0, 0, 0, rng.uniform(lo1, hi1), rng.uniform(lo2, hi2)])
            M = rng.uniform(0.8, 1.2) * robot.reduced_dynamics(q, np.zeros(4))[0]
            top = max(top, float(np.max(np.linalg.eigvals(np.linalg.solve(M, np.diag(scaled.IN))).real)))
        assert top <= boundary / target * (1 + 1e-9)
        assert scaled.gamma < 1.0
    with pytest.raises(InvalidInputError, match=r"gain_margin = 0\.9, expected a factor > 1"):
        afc_inertia(robot, grid=9, gain_margin=0.9)


def test_the_model_evaluates_alike_in_chunks(robot: mp.MobileManipulator, monkeypatch: pytest.MonkeyPatch) -> None:
    from mm_pin.design import mass_model as mm

    model = mass_matrix_model(robot)
    points = np.random.default_rng(1).uniform(-2, 2, (37, 2))
    whole = model.evaluate(points)
    monkeypatch.setattr(mm, "_EVALUATION_NUMBERS", 1)
    np.testing.assert_allclose(model.evaluate(points), whole, rtol=0, atol=1e-15)
    for k in (0, 17):
        q = np.array([0, 0, 0, 0, 0, *points[k]])
        np.testing.assert_allclose(whole[k], robot.reduced_dynamics(q, np.zeros(4))[0], atol=1e-12)


@pytest.mark.parametrize(
    ("example", "half", "grid"),
    [
        ("turtlebot3_open_manipulator_x.toml", 0.2, 5),
        ("locobot_px100_kobuki.toml", 0.2, 5),
        ("tiago.toml", 0.05, 3),  # (the wx250s, 18 s more of the suite, is run as these are by hand: docs/design.md)
    ],
)
def test_tune_certifies_a_real_robot_around_its_task_and_its_design_runs_stable(
    example: str, half: float, grid: int
) -> None:
    """Three real robots of examples/ (TIAGo's eight arm coordinates took over 400 s before the corners were
    contracted coordinate by coordinate): --around-task, the sampled margins stated, a stable run with the IN."""
    import json
    import subprocess
    import sys
    import warnings
    from dataclasses import replace
    from pathlib import Path

    from mm_pin.errors import URDFWarning
    from mm_pin.experiments.compare import run_one
    from mm_pin.experiments.config import load_config

    path = Path(__file__).resolve().parent.parent / "examples" / example
    args = ["tune", "--config", str(path), "--around-task", str(half), "--payload", "0", "--method", "grid"]
    out = subprocess.run(
        [sys.executable, "-m", "mm_pin.cli", *args, "--grid", str(grid), "--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    record = json.loads(out.stdout)
    assert record["gamma"] < 1.0 and record["method"] == "grid"
    assert record["sampled"]["stable"] is True and record["sampled"]["at"] == "circle task"
    config = load_config(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)
        robot = mp.MobileManipulator.from_urdf(config.urdf, **config.robot_options)
    q0, _ = config.task.start(robot)
    for x, (lo, hi) in zip(q0[robot.layout.arm_q], record["joint_box"], strict=True):
        assert lo <= x <= hi and hi - lo <= 2 * half + 1e-12
    gains = replace(config.gain_set(None, robot), IN=np.array(record["IN"]))
    outcome = run_one(robot, "rac-afc", config.scenario("none", duration=4.0, settle=3.0), gains=gains)
    assert outcome.result.metadata["status"] == "completed"
    assert outcome.metrics.valid_fraction == 1.0 and outcome.metrics.tip_error_max_m < 1e-4


def test_a_grid_too_fine_to_hold_is_refused_before_it_is_built(robot: mp.MobileManipulator) -> None:
    """grid^n_arm corners above MAX_CORNERS: a sentence at once (it was minutes, then a MemoryError)."""
    from mm_pin.design.certificate import MAX_CORNERS, certified_set

    too_fine = int(np.sqrt(MAX_CORNERS)) + 1  # the packaged robot has two arm coordinates
    with pytest.raises(InvalidInputError, match=rf"grid = {too_fine} makes .* corners over 2 arm coordinate"):
        certified_set(robot, grid=too_fine)


def test_around_a_continuous_joints_posture_the_box_keeps_the_arc_through_pi(robot: mp.MobileManipulator) -> None:
    """--around-task clipped a continuous joint to [-pi, pi]: at 3.0 rad +/- 0.4 it certified [2.6, pi] only.

    The arc through pi is kept whole; the design over it holds where the clipped box did not reach (3.3 rad,
    the same configuration as 3.3 - 2 pi), checked on M_r from Pinocchio there; a limited joint is still clipped.
    """
    from mm_pin.design.mass_model import box_around, continuous_joints, joint_box

    xml = robot.urdf_xml.replace(
        '<joint name="arm_joint_2" type="revolute">', '<joint name="arm_joint_2" type="continuous">'
    )
    xml = xml.replace(
        '<limit lower="-2.6" upper="2.6" effort="62.5" velocity="3.0"/>', '<limit effort="62.5" velocity="3.0"/>'
    )
    free = mp.MobileManipulator.from_urdf_string(xml, "continuous_elbow.urdf")
    assert continuous_joints(free) == (False, True)
    box = box_around(free, [2.8, 3.0], 0.4)
    assert box == ((2.4, 2.9), (2.6, 3.4))  # joint 1 clipped to its limit 2.9, joint 2 across pi
    assert box_around(free, [0.0, 3.0], 4.0)[1] == (-np.pi, np.pi)  # a turn or more: every configuration
    with pytest.raises(InvalidInputError, match=r"more than one turn of a continuous joint"):
        joint_box(free, [(-1.0, 1.0), (0.0, 7.0)])
    with pytest.raises(InvalidInputError, match=r"leaves the joint's limits \[-2\.9, 2\.9\]"):
        joint_box(free, [(2.0, 3.0), (0.0, 1.0)])
    design = afc_inertia(free, payload_kg=0.0, inertia_error=0.0, grid=5, box=box)
    M_r = free.reduced_dynamics(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2.8, 3.3]), np.zeros(4))[0]
    assert estimator_radius(M_r, design.IN) <= design.gamma + 1e-9


def test_the_grid_evaluation_of_the_mass_model_equals_the_pointwise_one_and_pinocchio() -> None:
    """The corners of a grid certificate are contracted one coordinate at a time (TIAGo's 8 coordinates on a grid
    of 3 took hours point by point): the same M_r as point by point to round-off, and as Pinocchio's at the corners."""
    import itertools

    from mm_pin.design.mass_model import set_extremes
    from mm_pin.model.generated import generated_robot, spatial_arm

    robot = generated_robot(spatial_arm())
    low, _, residual = set_extremes(robot, 0.0, 0.0)
    axes = [np.linspace(-1.0, 1.2, 3 + i) for i in range(robot.layout.n_arm)]
    points = np.array(list(itertools.product(*axes)))
    grid = low.evaluate_grid(axes)
    assert grid.shape == (len(points), robot.layout.n, robot.layout.n)
    pointwise = low.evaluate(points)
    assert np.abs(grid - pointwise).max() <= 1e-13 * np.abs(pointwise).max()
    for k in (0, len(points) // 2, len(points) - 1):
        q = np.concatenate((np.zeros(5), points[k]))
        M_r = robot.reduced_dynamics(q, np.zeros(robot.layout.n))[0]
        assert np.abs(grid[k] - M_r).max() <= 1e-9 * np.abs(M_r).max() + residual
    with pytest.raises(InvalidInputError, match=r"axes: 3 arrays, expected 4"):
        low.evaluate_grid(axes[:3])
