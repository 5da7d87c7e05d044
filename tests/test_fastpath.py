"""The rolling plant's fast path equals the straightforward one to 1e-12.

The reference here is written from the public API only: accelerations from
:func:`mm_pin.model.dynamics.forward_dynamics` (what :meth:`MobileManipulator.forward_dynamics`
evaluates, without the round trip through physical coordinates) and configuration updates
by ``pinocchio.integrate`` with the commutator-free RK4 formulas of the
:mod:`mm_pin.plants.rolling` docstring, written out literally. No timing is asserted here.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin
import pytest

from mm_pin.laws.controller import FunctionController
from mm_pin.model import dynamics
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants.kernels import PlantKernel
from mm_pin.sim.simulator import Bounds, Simulator

TOL = 1e-12
Q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 1.2])
NU0 = np.array([2.0, 1.5, 0.2, -0.2])


def random_states(seed: int, n: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Physical q (x, y in [-10, 10], angles in [-pi, pi], arm in [-2.5, 2.5]), nu, tau."""
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        q = np.concatenate([rng.uniform(-10, 10, 2), rng.uniform(-np.pi, np.pi, 3), rng.uniform(-2.5, 2.5, 2)])
        states.append((q, rng.uniform(-3, 3, 4), rng.uniform(-5, 5, 4)))
    return states


class Reference:
    """The straightforward plant: public forward dynamics and the documented RK4 step."""

    def __init__(self, robot: MobileManipulator) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        self.S = robot.S_pin

    def accel(self, q_pin: np.ndarray, nu: np.ndarray, tau_total: np.ndarray) -> np.ndarray:
        return dynamics.forward_dynamics(self.model, self.data, self.S, q_pin, nu, tau_total)

    def step(
        self,
        q_pin: np.ndarray,
        nu: np.ndarray,
        tau: np.ndarray,
        t: float,
        h: float,
        disturbance: Callable[[float], np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Y2 = Y + h/2 F1, Y3 = Y + h/2 F2, Y4 = Y2 + h (F3 - F1/2),
        Y' = Y + h/12 (3 F1 + 2 F2 + 2 F3 - F4) + h/12 (-F1 + 2 F2 + 2 F3 + 3 F4), F = (S nu, nu_dot)."""
        model, S = self.model, self.S

        def total(time: float) -> np.ndarray:
            return tau if disturbance is None else tau + disturbance(time)

        def plus(q: np.ndarray, nu_incr: np.ndarray) -> np.ndarray:
            return pin.integrate(model, q, S @ nu_incr)

        nu1, a1 = nu, self.accel(q_pin, nu, total(t))
        q2, nu2 = plus(q_pin, h / 2 * nu1), nu + h / 2 * a1
        a2 = self.accel(q2, nu2, total(t + h / 2))
        q3, nu3 = plus(q_pin, h / 2 * nu2), nu + h / 2 * a2
        a3 = self.accel(q3, nu3, total(t + h / 2))
        q4, nu4 = plus(q2, h * (nu3 - nu1 / 2)), nu2 + h * (a3 - a1 / 2)
        a4 = self.accel(q4, nu4, total(t + h))
        q_half = plus(q_pin, h / 12 * (3 * nu1 + 2 * nu2 + 2 * nu3 - nu4))
        q_new = plus(q_half, h / 12 * (-nu1 + 2 * nu2 + 2 * nu3 + 3 * nu4))
        nu_new = nu + h / 12 * (3 * a1 + 2 * a2 + 2 * a3 - a4) + h / 12 * (-a1 + 2 * a2 + 2 * a3 + 3 * a4)
        return q_new, nu_new


def wobble(t: float) -> np.ndarray:
    """A smooth disturbance torque in [N m]."""
    return np.array([0.3 * np.sin(7.0 * t), -0.2 * np.cos(5.0 * t), 0.05 * np.sin(11.0 * t), 0.02 * t])


@pytest.fixture(scope="module")
def reference(robot: MobileManipulator) -> Reference:
    return Reference(robot)


def kernel(robot: MobileManipulator, dt: float = 1e-3) -> PlantKernel:
    """The rolling plant's kernel on a data of its own."""
    return PlantKernel(robot.model, robot.model.createData(), robot.S_pin, dt)


def fast_step(
    k: PlantKernel,
    q_pin: np.ndarray,
    nu: np.ndarray,
    a1: np.ndarray,
    tau: np.ndarray,
    t: float,
    disturbance: Callable[[float], np.ndarray] | None,
) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's step with the stage torques as the rolling plant forms them."""
    if disturbance is None:
        return k.step(q_pin, nu, a1, tau, tau)
    return k.step(q_pin, nu, a1, tau + disturbance(t + 0.5 * k.dt), tau + disturbance(t + k.dt))


def test_fast_accel_equals_public_forward_dynamics(robot: MobileManipulator) -> None:
    k = kernel(robot)
    worst_a = worst_M = 0.0
    for q, nu, tau in random_states(6, 50):
        nu_dot, M_r = k.accel(robot.q_to_pinocchio(q), nu, tau)
        M_r_ref, _ = robot.reduced_dynamics(q, nu)
        worst_a = max(worst_a, float(np.abs(nu_dot - robot.forward_dynamics(q, nu, tau)).max()))
        worst_M = max(worst_M, float(np.abs(M_r - M_r_ref).max()))
    assert worst_a <= TOL
    assert worst_M <= TOL


@pytest.mark.parametrize("disturbance", [None, wobble], ids=["no-disturbance", "disturbance"])
def test_fast_step_run_equals_reference_step_run(
    robot: MobileManipulator, reference: Reference, disturbance: Callable[[float], np.ndarray] | None
) -> None:
    """1 s at dt = 1 ms from the benchmark state and from three random ones."""
    dt, n_steps = 1e-3, 1000
    k = kernel(robot, dt)
    starts = [(Q0, NU0, np.array([0.4, -0.3, 0.1, -0.05])), *random_states(7, 3)]
    for q0, nu0, tau in starts:
        q_fast = q_ref = robot.q_to_pinocchio(q0)
        nu_fast = nu_ref = nu0
        worst = 0.0
        for i in range(n_steps):
            t = i * dt
            tau_0 = tau if disturbance is None else tau + disturbance(t)
            a1, _ = k.accel(q_fast, nu_fast, tau_0)
            q_fast, nu_fast = fast_step(k, q_fast, nu_fast, a1, tau, t, disturbance)
            q_ref, nu_ref = reference.step(q_ref, nu_ref, tau, t, dt, disturbance)
            worst = max(worst, float(np.abs(q_fast - q_ref).max()), float(np.abs(nu_fast - nu_ref).max()))
        assert worst <= TOL, f"start q0={q0}, nu0={nu0}: max deviation {worst:.3g}"


def test_simulator_run_follows_reference_step(robot: MobileManipulator, reference: Reference) -> None:
    """Simulator.run (held constant torque) logs the reference trajectory to 1e-12."""
    dt, tau = 1e-3, np.array([0.4, -0.3, 0.1, -0.05])
    res = Simulator(robot, dt=dt, bounds=Bounds(joint_limits=False)).run(
        FunctionController(lambda t, y: tau), Q0, NU0, 1.0
    )
    q_pin, nu = robot.q_to_pinocchio(Q0), NU0
    q_log, nu_log = [robot.q_from_pinocchio(q_pin)], [nu]
    for k in range(len(res) - 1):
        q_pin, nu = reference.step(q_pin, nu, tau, k * dt, dt)
        q_log.append(robot.q_from_pinocchio(q_pin))
        nu_log.append(nu)
    q_ref = np.array(q_log)
    q_ref[:, 2:5] = np.unwrap(q_ref[:, 2:5], axis=0)
    assert np.abs(res.q - q_ref).max() <= TOL
    assert np.abs(res.nu - np.array(nu_log)).max() <= TOL


def test_changing_dt_after_first_use_is_honoured(robot: MobileManipulator, reference: Reference) -> None:
    """A simulator whose dt changes between runs steps with the new dt (its plant's kernel is rebuilt)."""
    sim = Simulator(robot, dt=1e-3)
    q_pin, nu, tau = robot.q_to_pinocchio(Q0), NU0, np.array([0.1, 0.2, -0.1, 0.05])
    for dt in (1e-3, 2.5e-4):
        sim.dt = dt
        res = sim.run(FunctionController(lambda t, y: tau), Q0, NU0, dt, backend="python")
        q_fast, nu_fast = robot.q_to_pinocchio(res.q[-1]), res.nu[-1]
        q_ref, nu_ref = reference.step(q_pin, nu, tau, 0.0, dt)
        assert np.abs(q_fast - q_ref).max() <= TOL
        assert np.abs(nu_fast - nu_ref).max() <= TOL


def test_a_failed_lapack_solve_falls_back_to_numpy(robot: MobileManipulator, monkeypatch: pytest.MonkeyPatch) -> None:
    """When dgesv reports failure (info != 0), the result is numpy.linalg.solve's."""
    from mm_pin.plants import kernels as _fastpath

    def failing_dgesv(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        return a, np.zeros(4, dtype=np.int32), np.full_like(b, np.nan), 1

    monkeypatch.setattr(_fastpath, "dgesv", failing_dgesv)
    (q, nu, tau), *_ = random_states(8, 1)
    k = kernel(robot)
    nu_dot, _ = k.accel(robot.q_to_pinocchio(q), nu, tau)
    assert np.abs(nu_dot - robot.forward_dynamics(q, nu, tau)).max() <= TOL
    q_pin = robot.q_to_pinocchio(q)
    q_fast, nu_fast = fast_step(k, q_pin, nu, nu_dot, tau, 0.0, None)
    q_ref, nu_ref = Reference(robot).step(q_pin, nu, tau, 0.0, 1e-3)
    assert np.abs(q_fast - q_ref).max() <= TOL
    assert np.abs(nu_fast - nu_ref).max() <= TOL


# --------------------------------------------------------------------------- the closed loop
# A straightforward RAC-PIAFC closed loop written from the public API and the docstrings
# only: the RAC law of mm_pin.laws.rac (weighted least squares, here by
# numpy.linalg.lstsq on W^1/2 J), robot.task_kinematics, eq. 21 of mm_pin.laws.afc,
# ideal sensors (the torque held over the previous period and the acceleration at its
# end), robot.forward_dynamics and the Reference RK4 step above.


def reference_closed_loop(
    robot: MobileManipulator, duration: float, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    from mm_pin.disturbances import Vibration
    from mm_pin.experiments.scenarios import TUNED_GAINS, paper_initial_state, paper_reference

    ref, gains, vibration = paper_reference(), TUNED_GAINS, Vibration.paper()
    Kp, Kd, w = gains.rac.Kp, gains.rac.Kd, gains.rac.heading_weight
    sqrt_w = np.sqrt(np.array([1.0, 1.0, w, 1.0, 1.0]))
    plant = Reference(robot)
    q, nu = paper_initial_state(robot)
    q_pin = robot.q_to_pinocchio(q)
    tau_held, sigma = np.zeros(4), np.zeros(4)
    a_meas = robot.forward_dynamics(q, nu, tau_held + vibration(0.0))
    qs, nus, taus = [q], [nu], []
    for k in range(round(duration / dt) + 1):
        t = k * dt
        sample = ref.sample(t)
        p, J, J_dot_nu = robot.task_kinematics(q, nu)
        error = sample.position - p
        error[2] = np.angle(np.exp(1j * error[2]))  # the heading error, wrapped
        a = sample.acceleration + Kd * (sample.velocity - J @ nu) + Kp * error
        nu_dot_ref = np.linalg.lstsq(sqrt_w[:, None] * J, sqrt_w * (a - J_dot_nu), rcond=None)[0]
        e = nu_dot_ref - a_meas  # tau_m = tau_held, a_m = a_meas (ideal sensors)
        sigma = sigma + dt * e
        tau = tau_held + gains.IN_P * e + gains.IN_I * sigma
        taus.append(tau)
        if k == round(duration / dt):
            break
        q_pin, nu = plant.step(q_pin, nu, tau, t, dt, vibration)
        q_next = robot.q_from_pinocchio(q_pin)
        q_next[2:5] = q[2:5] + np.angle(np.exp(1j * (q_next[2:5] - q[2:5])))  # continuous angles
        q = q_next
        tau_held = tau
        a_meas = robot.forward_dynamics(q, nu, tau_held + vibration((k + 1) * dt))
        qs.append(q)
        nus.append(nu)
    return np.array(qs), np.array(nus), np.array(taus), np.array([k * dt for k in range(len(qs))])


@pytest.mark.parametrize("backend", ["python", "native"])
def test_closed_loop_rac_piafc_run_equals_the_straightforward_loop(robot: MobileManipulator, backend: str) -> None:
    """1 s of the paper's RAC-PIAFC run under vibration: Simulator.run (either loop) vs the loop above."""
    from mm_pin.disturbances import Vibration
    from mm_pin.experiments.scenarios import TUNED_GAINS, make_controller, paper_initial_state, paper_reference
    from mm_pin.sensors import ActuatorSensors, SensorSpec

    dt = 1e-3
    controller = make_controller("rac-piafc", robot, paper_reference(), TUNED_GAINS, dt)
    q0, nu0 = paper_initial_state(robot)
    res = Simulator(robot, dt=dt, Ts=dt).run(
        controller,
        q0,
        nu0,
        1.0,
        disturbance=Vibration.paper(),
        sensors=ActuatorSensors(SensorSpec.ideal(), dt),
        backend=backend,
    )
    assert res.metadata["backend"] == backend
    q_ref, nu_ref, tau_ref, t_ref = reference_closed_loop(robot, 1.0, dt)
    assert len(res) == len(q_ref) == 1001
    assert np.abs(res.t - t_ref).max() <= 1e-15
    assert np.abs(res.q - q_ref).max() <= TOL
    assert np.abs(res.nu - nu_ref).max() <= TOL
    # Torques reach 174 N m in the start transient: compare relative to their scale.
    assert np.abs(res.tau - tau_ref).max() <= TOL * max(1.0, float(np.abs(tau_ref).max()))


def test_the_loops_model_quantities_equal_the_robot_path_bitwise(robot: MobileManipulator) -> None:
    """The Python loops' model-quantity kernel vs robot.task_kinematics / reduced_dynamics, bit for bit."""
    from mm_pin.laws.protocol import DYNAMIC_QUANTITIES, KINEMATIC_QUANTITIES, ModelQuantitiesKernel, views

    kernel = ModelQuantitiesKernel(robot)
    layout = robot.layout
    rng = np.random.default_rng(9)
    for _ in range(300):
        q = np.concatenate([rng.uniform(-10, 10, 2), rng.uniform(-50, 50, 3), rng.uniform(-2.5, 2.5, 2)])
        nu = rng.uniform(-30, 30, 4)
        y = np.concatenate([q, nu, np.zeros(8)])
        mq = kernel(y, KINEMATIC_QUANTITIES | DYNAMIC_QUANTITIES)
        _, m, _ = views(layout, y, mq, np.zeros(layout.ref_size))
        p, J, J_dot_nu = robot.task_kinematics(q, nu)
        M_r, h_r = robot.reduced_dynamics(q, nu)
        for fast, slow in ((m.task_position, p), (m.J, J), (m.Jdot_nu, J_dot_nu), (m.M_r, M_r), (m.h_r, h_r)):
            assert fast.shape == slow.shape and np.array_equal(fast, slow)


def test_task_kinematics_equals_the_straightforward_pinocchio_sequence(robot: MobileManipulator) -> None:
    """forwardKinematics + computeJointJacobians(q) + updateFramePlacements + frame Jacobians, written out."""
    model, data = robot.model, robot.model.createData()
    S, lwa = robot.S_pin, pin.LOCAL_WORLD_ALIGNED
    fid_F, fid_E = model.getFrameId("arm_joint_1"), model.getFrameId("tip")
    rng = np.random.default_rng(10)
    for _ in range(200):
        q = np.concatenate([rng.uniform(-10, 10, 2), rng.uniform(-np.pi, np.pi, 3), rng.uniform(-2.5, 2.5, 2)])
        nu = rng.uniform(-30, 30, 4)
        q_pin = robot.q_to_pinocchio(q)
        pin.forwardKinematics(model, data, q_pin, S @ nu, np.zeros(model.nv))
        pin.computeJointJacobians(model, data, q_pin)
        pin.updateFramePlacements(model, data)
        J_F = pin.getFrameJacobian(model, data, fid_F, lwa)[:2] @ S
        J_E = pin.getFrameJacobian(model, data, fid_E, lwa)[:2] @ S
        a_F = pin.getFrameClassicalAcceleration(model, data, fid_F, lwa).linear
        a_E = pin.getFrameClassicalAcceleration(model, data, fid_E, lwa).linear
        F, E = data.oMf[fid_F].translation, data.oMf[fid_E].translation
        p, J, J_dot_nu = dynamics.task_kinematics(
            robot.model, robot.model.createData(), S, q_pin, nu, robot.task_plan, robot.heading_row, q
        )
        assert np.array_equal(p, [F[0], F[1], q[2], E[0], E[1]])
        assert np.array_equal(J, np.vstack([J_F, S[2], J_E]))
        assert np.array_equal(J_dot_nu, [a_F[0], a_F[1], 0.0, a_E[0], a_E[1]])


def test_unwrapped_angles_continue_the_previous_ones(robot: MobileManipulator) -> None:
    """Coordinates.unwrap vs previous + the wrapped difference to Pinocchio's angle (complex exponentials)."""
    coordinates = robot.coordinates
    rng = np.random.default_rng(11)
    q = np.concatenate([rng.uniform(-10, 10, 2), rng.uniform(-np.pi, np.pi, 3), rng.uniform(-2.5, 2.5, 2)])
    previous = q.tolist()
    for _ in range(2000):
        q_next = np.asarray(previous) + np.concatenate(
            [rng.normal(0, 0.05, 2), rng.normal(0, 1.0, 3), rng.normal(0, 0.05, 2)]
        )
        out = coordinates.unwrap(previous, robot.q_to_pinocchio(q_next))
        expected = q_next.copy()
        for i in (2, 3, 4):  # heading and wheels: the step's angle continued from the previous value
            expected[i] = previous[i] + np.angle(np.exp(1j * (q_next[i] - previous[i])))
        assert np.abs(np.asarray(out) - expected).max() <= 1e-12
        previous = out


def test_fast_solve_equals_numpy_solve_and_raises_alike() -> None:
    from mm_pin.plants.kernels import solve

    rng = np.random.default_rng(12)
    for _ in range(200):
        a = rng.normal(size=(4, 4)) + 4 * np.eye(4)
        b = rng.normal(size=4) * 100
        assert np.array_equal(solve(a, b), np.linalg.solve(a, b))
    with pytest.raises(np.linalg.LinAlgError):
        solve(np.zeros((4, 4)), np.ones(4))


def test_ideal_actuator_sensors_fast_path_equals_the_general_formulas() -> None:
    """The stacked (tau, nu_dot) path of ActuatorSensors vs _raw + filter + delay, per sample."""
    from mm_pin.sensors import ActuatorSensors, Measurement, SensorSpec

    rng = np.random.default_rng(13)
    for spec in (SensorSpec.ideal(), SensorSpec(filter_cutoff_hz=30.0), SensorSpec(extra_delay_samples=2)):
        fast, slow = ActuatorSensors(spec, 1e-3), ActuatorSensors(spec, 1e-3)
        slow._plain = False  # force the general path
        for k in range(50):
            truth = Measurement(
                k * 1e-3, rng.normal(size=7), rng.normal(size=4), rng.normal(size=4) * 300, rng.normal(size=4) * 50
            )
            a, b = fast.measure(truth), slow.measure(truth)
            assert np.array_equal(a.tau, b.tau) and np.array_equal(a.nu_dot, b.nu_dot)
            assert a.q is truth.q and a.nu is truth.nu and a.t == truth.t
