"""The simulator's fast plant path equals the straightforward one to 1e-12.

The reference here is written from the public API only: accelerations from
:func:`mm_pin.dynamics.forward_dynamics` (what :meth:`MobileManipulator.forward_dynamics`
evaluates, without the round trip through physical coordinates) and configuration updates
by ``pinocchio.integrate`` with the commutator-free RK4 formulas of the
:mod:`mm_pin.simulator` docstring, written out literally. No timing is asserted here.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin
import pytest

from mm_pin import dynamics
from mm_pin.controllers.base import FunctionController
from mm_pin.robot import MobileManipulator
from mm_pin.simulator import Bounds, Simulator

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
        self.S = robot._S_pin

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


def test_fast_accel_equals_public_forward_dynamics(robot: MobileManipulator) -> None:
    sim = Simulator(robot, dt=1e-3)
    worst_a = worst_M = 0.0
    for q, nu, tau in random_states(6, 50):
        nu_dot, M_r = sim._accel(robot.q_to_pinocchio(q), nu, tau)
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
    sim = Simulator(robot, dt=dt)
    starts = [(Q0, NU0, np.array([0.4, -0.3, 0.1, -0.05])), *random_states(7, 3)]
    for q0, nu0, tau in starts:
        q_fast = q_ref = robot.q_to_pinocchio(q0)
        nu_fast = nu_ref = nu0
        worst = 0.0
        for k in range(n_steps):
            t = k * dt
            tau_0 = tau if disturbance is None else tau + disturbance(t)
            a1, _ = sim._accel(q_fast, nu_fast, tau_0)
            q_fast, nu_fast = sim._step(q_fast, nu_fast, a1, tau, t, disturbance)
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
    sim = Simulator(robot, dt=1e-3)
    q_pin, nu, tau = robot.q_to_pinocchio(Q0), NU0, np.array([0.1, 0.2, -0.1, 0.05])
    for dt in (1e-3, 2.5e-4):
        sim.dt = dt
        a1, _ = sim._accel(q_pin, nu, tau)
        q_fast, nu_fast = sim._step(q_pin, nu, a1, tau, 0.0, None)
        q_ref, nu_ref = reference.step(q_pin, nu, tau, 0.0, dt)
        assert np.abs(q_fast - q_ref).max() <= TOL
        assert np.abs(nu_fast - nu_ref).max() <= TOL


def test_a_failed_lapack_solve_falls_back_to_numpy(robot: MobileManipulator, monkeypatch: pytest.MonkeyPatch) -> None:
    """When dgesv reports failure (info != 0), the result is numpy.linalg.solve's."""
    from mm_pin import _fastpath

    def failing_dgesv(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        return a, np.zeros(4, dtype=np.int32), np.full_like(b, np.nan), 1

    monkeypatch.setattr(_fastpath, "dgesv", failing_dgesv)
    sim = Simulator(robot, dt=1e-3)
    (q, nu, tau), *_ = random_states(8, 1)
    nu_dot, _ = sim._accel(robot.q_to_pinocchio(q), nu, tau)
    assert np.abs(nu_dot - robot.forward_dynamics(q, nu, tau)).max() <= TOL
    q_pin = robot.q_to_pinocchio(q)
    q_fast, nu_fast = sim._step(q_pin, nu, nu_dot, tau, 0.0, None)
    q_ref, nu_ref = Reference(robot).step(q_pin, nu, tau, 0.0, 1e-3)
    assert np.abs(q_fast - q_ref).max() <= TOL
    assert np.abs(nu_fast - nu_ref).max() <= TOL
