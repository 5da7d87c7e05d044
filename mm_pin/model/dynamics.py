"""Reduced dynamics of the rolling mobile manipulator, forward dynamics, task Jacobians.

The full model is the paper's eq. 9 without friction and gravity (the plane is level and
every joint axis is vertical or horizontal through its centre of mass, so gravity does
no work):

    M(q) v_dot + h(q, v) = B (tau + tau_d) + A^T lambda,      A v = 0.

With the constant basis S (``A S = 0``, ``v = S nu``, ``v_dot = S nu_dot``) and
``S^T B = I`` (S's actuated rows are the identity), projecting onto the admissible
motions removes lambda:

    M_r(q) nu_dot + h_r(q, nu) = tau + tau_d,    M_r = S^T M S,  h_r = S^T h(q, S nu).

This is the reduced form the paper's eqs. 10-11 split into an arm part and a platform
part; here it is one 4x4 system, so all wheel/arm couplings (the paper's R_v, M_v2, C_r2,
C_v2 terms) are kept exactly. M and h come from Pinocchio's ``crba`` and
``nonLinearEffects``.

The functions here take Pinocchio's configuration vector ``q_pin`` (nq = 10), the basis
``S_pin`` (7, 4) in Pinocchio's velocity order and a ``data`` to write into; they do not
validate input. :class:`mm_pin.model.robot.MobileManipulator` wraps them with checks and the
physical coordinates.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from mm_pin.validation import FloatArray


def reduced_dynamics(
    model: pin.Model, data: pin.Data, S_pin: FloatArray, q_pin: FloatArray, nu: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``M_r = S^T M S`` (4, 4) and ``h_r = S^T h(q, S nu)`` (4,)."""
    M = pin.crba(model, data, q_pin)
    h = pin.nonLinearEffects(model, data, q_pin, S_pin @ nu)
    M_r = S_pin.T @ M @ S_pin
    return 0.5 * (M_r + M_r.T), S_pin.T @ h


def forward_dynamics(
    model: pin.Model, data: pin.Data, S_pin: FloatArray, q_pin: FloatArray, nu: FloatArray, tau_total: FloatArray
) -> FloatArray:
    """``nu_dot = M_r^-1 (tau_total - h_r)``, shape (4,), where ``tau_total = tau + tau_d``."""
    M_r, h_r = reduced_dynamics(model, data, S_pin, q_pin, nu)
    return np.asarray(np.linalg.solve(M_r, tau_total - h_r), dtype=np.float64)


def constraint_forces(
    model: pin.Model,
    data: pin.Data,
    S_pin: FloatArray,
    A_pin: FloatArray,
    B_pin: FloatArray,
    q_pin: FloatArray,
    nu: FloatArray,
    tau_total: FloatArray,
) -> FloatArray:
    """Multipliers lambda (3,) in [N] such that ``M S nu_dot + h - B tau_total = A^T lambda``.

    ``B_pin`` (7, 4) maps actuator torques onto Pinocchio's velocity coordinates.

    The residual of the full equations of motion lies in the range of ``A^T`` (that is
    what the projection removed); lambda is its exact least-squares coordinate,
    ``(A A^T)^-1 A r``.
    """
    M = pin.crba(model, data, q_pin)
    h = pin.nonLinearEffects(model, data, q_pin, S_pin @ nu)
    M_r = S_pin.T @ M @ S_pin
    nu_dot = np.linalg.solve(M_r, tau_total - S_pin.T @ h)
    residual = M @ (S_pin @ nu_dot) + h - B_pin @ tau_total
    return np.linalg.solve(A_pin @ A_pin.T, A_pin @ residual)


def task_position(
    model: pin.Model, data: pin.Data, q_pin: FloatArray, fid_F: int, fid_E: int, phi: float
) -> FloatArray:
    """(x_F, y_F, phi, x_E, y_E) from Pinocchio's frame placements; [m], [rad]."""
    pin.forwardKinematics(model, data, q_pin)
    F = pin.updateFramePlacement(model, data, fid_F).translation
    E = pin.updateFramePlacement(model, data, fid_E).translation
    return np.array([F[0], F[1], phi, E[0], E[1]])


def task_kinematics(
    model: pin.Model,
    data: pin.Data,
    S_pin: FloatArray,
    q_pin: FloatArray,
    nu: FloatArray,
    fid_F: int,
    fid_E: int,
    heading_row: FloatArray,
    phi: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Task position (5,), Jacobian J (5, 4) w.r.t. nu, and J_dot nu (5,), in one pass.

    The task is (x_F, y_F, phi, x_E, y_E); ``phi`` (the heading) is passed in because
    Pinocchio stores it as (cos, sin).

    The linear rows come from Pinocchio's frame Jacobians in world axes
    (``LOCAL_WORLD_ALIGNED``), multiplied by S; the heading row ``heading_row`` (4,) is omega's row of S.
    ``J_dot nu`` is the frames' classical acceleration at zero ``nu_dot`` (``S`` is
    constant, so ``v_dot = 0``); the heading's is zero.

    This is evaluated at every control sample, so it makes the fewest Pinocchio and
    NumPy calls that give these numbers (the same numbers as the straightforward
    sequence, to the last bit): the joint Jacobians are computed from the placements
    ``forwardKinematics`` has just computed, only the two frames' placements are
    updated (the same product ``updateFramePlacements`` makes for every frame), and the
    small vectors are assembled from Python floats.
    """
    v = S_pin.dot(nu)
    _forward_kinematics(model, data, q_pin, v, _zeros(v.shape[0]))
    _joint_jacobians(model, data)
    J = _empty((5, 4))
    J[0:2] = _frame_jacobian(model, data, fid_F, _LWA)[0:2].dot(S_pin)
    J[2] = heading_row  # omega's row of S: d(phi)/dt = omega
    J[3:5] = _frame_jacobian(model, data, fid_E, _LWA)[0:2].dot(S_pin)
    aFx, aFy, _ = _frame_acceleration(model, data, fid_F, _LWA).linear.tolist()
    aEx, aEy, _ = _frame_acceleration(model, data, fid_E, _LWA).linear.tolist()
    Fx, Fy, _ = _frame_placement(model, data, fid_F).translation.tolist()
    Ex, Ey, _ = _frame_placement(model, data, fid_E).translation.tolist()
    return _array((Fx, Fy, phi, Ex, Ey)), J, _array((aFx, aFy, 0.0, aEx, aEy))


_forward_kinematics = pin.forwardKinematics
_joint_jacobians = pin.computeJointJacobians
_frame_jacobian = pin.getFrameJacobian
_frame_acceleration = pin.getFrameClassicalAcceleration
_frame_placement = pin.updateFramePlacement
_LWA = pin.LOCAL_WORLD_ALIGNED
_zeros = np.zeros
_empty = np.empty
_array = np.array
