"""Reduced dynamics against independent references.

* Pinocchio's full-model dynamics with Lagrange multipliers (a KKT solve whose
  constraint is the wheels' contact-point Jacobian from Pinocchio's kinematics);
* the paper's eq. 8 written out by hand (with its full-track b);
* energy and symmetry laws of Lagrangian mechanics.
"""

from __future__ import annotations

import numpy as np
import pytest

from mm_pin.model import contacts
from mm_pin.model.robot import MobileManipulator

from .conftest import random_states

STATES = 50


def kkt_accelerations(robot: MobileManipulator, q, nu, tau):
    """Full-model constrained dynamics: [M -Jc^T; Jc 0] [v_dot; f] = [B tau - h; -drift]."""
    S = robot.constraint_basis()
    v = S @ nu
    M = robot.mass_matrix(q)
    h = robot.nonlinear_effects(q, v)
    Jc = contacts.contact_point_jacobian(robot, q)
    drift = contacts.contact_point_drift(robot, q, v)
    B = np.zeros((7, 4))
    B[3:, :] = np.eye(4)
    K = np.block([[M, -Jc.T], [Jc, np.zeros((4, 4))]])
    rhs = np.concatenate([B @ tau - h, -drift])
    # Jc has rank 3 (both lateral rows act on the same axle line): minimum-norm solve.
    sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
    return sol[:7], sol[7:]


@pytest.mark.parametrize("which", ["robot", "flipped_robot"])
def test_reduced_dynamics_match_kkt_constrained_dynamics(which: str, request: pytest.FixtureRequest) -> None:
    robot = request.getfixturevalue(which)
    S = robot.constraint_basis()
    worst = 0.0
    for q, nu, tau in random_states(1, STATES, robot):
        v_dot_kkt, _ = kkt_accelerations(robot, q, nu, tau)
        v_dot = S @ robot.forward_dynamics(q, nu, tau)
        worst = max(worst, np.abs(v_dot - v_dot_kkt).max())
    assert worst < 1e-9


def test_constraint_forces_match_kkt_contact_forces(robot: MobileManipulator) -> None:
    """lambda = (lateral total, rolling L, rolling R) equals the KKT contact forces."""
    for q, nu, tau in random_states(2, 20, robot):
        _, f = kkt_accelerations(robot, q, nu, tau)
        # f: world (x, y) force at each contact; express in the platform frame.
        c, s = np.cos(q[2]), np.sin(q[2])
        R_T = np.array([[c, s], [-s, c]])
        f_L, f_R = R_T @ f[:2], R_T @ f[2:]
        lam = robot.constraint_forces(q, nu, tau)
        assert lam[0] == pytest.approx(f_L[1] + f_R[1], abs=1e-8)
        assert lam[1] == pytest.approx(f_L[0], abs=1e-8)
        assert lam[2] == pytest.approx(f_R[0], abs=1e-8)


def test_reduced_mass_matrix_is_symmetric_positive_definite(robot: MobileManipulator) -> None:
    for q, nu, _ in random_states(3, STATES, robot):
        M_r, _ = robot.reduced_dynamics(q, nu)
        np.testing.assert_allclose(M_r, M_r.T, atol=1e-14)
        assert np.linalg.eigvalsh(M_r).min() > 1e-3


def test_reduced_dynamics_invariant_to_platform_pose_and_wheel_angles(robot: MobileManipulator) -> None:
    """Symmetry: the plane is homogeneous and wheels are axisymmetric."""
    rng = np.random.default_rng(4)
    for q, nu, _ in random_states(4, 10, robot):
        moved = q.copy()
        moved[:5] = rng.uniform(-5, 5, 5)
        for a, b in zip(robot.reduced_dynamics(q, nu), robot.reduced_dynamics(moved, nu), strict=True):
            np.testing.assert_allclose(a, b, atol=1e-12)


def test_velocity_terms_are_quadratic_and_power_neutral(robot: MobileManipulator) -> None:
    """h_r(q, k nu) = k^2 h_r(q, nu) and nu^T (M_r_dot/2 nu - h_r) = 0 (skew symmetry)."""
    eps = 1e-6
    for q, nu, _ in random_states(5, 20, robot):
        _M_r, h_r = robot.reduced_dynamics(q, nu)
        _, h_r2 = robot.reduced_dynamics(q, 2.0 * nu)
        np.testing.assert_allclose(h_r2, 4.0 * h_r, atol=1e-12)
        # M_r_dot along the motion by central differences (M_r depends on theta_1, theta_2 only).
        dq = np.zeros(7)
        dq[5:] = nu[2:] * eps
        M_plus, _ = robot.reduced_dynamics(q + dq, nu)
        M_minus, _ = robot.reduced_dynamics(q - dq, nu)
        M_r_dot = (M_plus - M_minus) / (2 * eps)
        assert abs(nu @ (0.5 * M_r_dot @ nu - h_r)) < 1e-8


def eq8_platform_and_tip(robot: MobileManipulator, q: np.ndarray) -> np.ndarray:
    """The paper's eq. 8 with its b read as the full track (2 x half track), rows (xE, yE, xF, yF)."""
    g = robot.geometry
    r, d, l1, l2 = g.r, g.d, g.l1, g.l2
    b_full = 2.0 * g.b
    phi, t1, t2 = q[2], q[5], q[6]
    J11 = -l1 * np.sin(t1) - l2 * np.sin(t1 + t2)
    J12 = -l2 * np.sin(t1 + t2)
    J21 = l1 * np.cos(t1) + l2 * np.cos(t1 + t2)
    J22 = l2 * np.cos(t1 + t2)
    Rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    T = np.block([[Rot, np.zeros((2, 2))], [np.zeros((2, 2)), Rot]])
    K = np.array(
        [
            [r / 2 - J11 * r / b_full, r / 2 + J11 * r / b_full, J11, J12],
            [-(d + J21) * r / b_full, (d + J21) * r / b_full, J21, J22],
            [r / 2, r / 2, 0, 0],
            [-d * r / b_full, d * r / b_full, 0, 0],
        ]
    )
    return T @ K


def test_task_jacobian_equals_paper_eq8_with_full_track(robot: MobileManipulator) -> None:
    for q, nu, _ in random_states(6, STATES, robot):
        J, _ = robot.task_jacobian(q, nu)
        expected = eq8_platform_and_tip(robot, q)
        np.testing.assert_allclose(J[[3, 4, 0, 1]], expected, atol=1e-12)
        # Heading row: eq. 3's third row, -r/(2b), r/(2b), with the half track.
        g = robot.geometry
        np.testing.assert_allclose(J[2], [-g.r / (2 * g.b), g.r / (2 * g.b), 0, 0], atol=1e-15)


def test_task_jacobian_and_drift_match_finite_differences(robot: MobileManipulator) -> None:
    """J nu = d/dt task and J_dot nu = d/dt (J) nu, by central differences along the motion."""
    S = robot.constraint_basis()
    h = 1e-5
    for q, nu, _ in random_states(7, 10, robot):
        J, Jdnu = robot.task_jacobian(q, nu)

        def q_at(s: float, q=q, nu=nu) -> np.ndarray:
            # Exact flow of q under constant nu is not needed: first order suffices for J nu.
            v = S @ nu
            out = q.copy()
            c, sn = np.cos(q[2]), np.sin(q[2])
            out[0] += s * (c * v[0] - sn * v[1])
            out[1] += s * (sn * v[0] + c * v[1])
            out[2:] += s * v[2:]
            return out

        rate = (robot.task_position(q_at(h)) - robot.task_position(q_at(-h))) / (2 * h)
        np.testing.assert_allclose(J @ nu, rate, atol=1e-8)
        J_plus, _ = robot.task_jacobian(q_at(h), nu)
        J_minus, _ = robot.task_jacobian(q_at(-h), nu)
        np.testing.assert_allclose((J_plus - J_minus) @ nu / (2 * h), Jdnu, atol=1e-7)


def test_wheel_reduced_inertia_matches_hand_computation(robot: MobileManipulator) -> None:
    """With the arm's terms removed, the wheel diagonal is m r^2/4 + I r^2/(4 b^2) + I_w.

    The platform (40 kg, 11.525 kg m^2 about G, COM at G), wheels (1 kg at +/- b, 0.05
    about the axle and about a diameter), arm masses all counted at their positions:
    this hand computation sums the URDF's inertias about G independently of Pinocchio.
    """
    g = robot.geometry
    q = np.zeros(7)  # arm stretched straight ahead along x
    M_r, _ = robot.reduced_dynamics(q, np.zeros(4))
    m_arm = [
        (0.5, g.d + 0.2, 0.006733333333333333),
        (0.35, g.d + g.l1 + 0.175, 0.0035991666666666667),
        (0.1, g.d + g.l1 + g.l2, 0.000036),
    ]
    m = 40.0 + 2.0 + sum(mi for mi, _, _ in m_arm)
    x_com_moment = sum(mi * xi for mi, xi, _ in m_arm)  # first moment about G along x
    I_G = 11.525 + 2 * (0.05 + 1.0 * g.b**2) + sum(Ii + mi * xi**2 for mi, xi, Ii in m_arm)
    # T = 1/2 m v^2 + 1/2 I_G w^2 + v_y-free cross term: G moves along x, COM offset along x
    # couples only with v_y (zero), so the wheel diagonal has no cross term.
    expected = m * g.r**2 / 4 + I_G * g.r**2 / (4 * g.b**2) + 0.05
    assert M_r[0, 0] == pytest.approx(expected, rel=1e-12)
    assert x_com_moment > 0
