"""Reduced dynamics of the rolling mobile manipulator, forward dynamics, task kinematics.

The full model is the paper's eq. 9 without friction:

    M(q) v_dot + h(q, v) = B (tau + tau_d) + A^T lambda,      A v = 0.

With the constant basis S (``A S = 0``, ``v = S nu``, ``v_dot = S nu_dot``) and
``S^T B = I`` (S's actuated rows are the identity), projecting onto the admissible
motions removes lambda:

    M_r(q) nu_dot + h_r(q, nu) = tau + tau_d,    M_r = S^T M S,  h_r = S^T h(q, S nu).

This is the reduced form the paper's eqs. 10-11 split into an arm part and a platform
part; here it is one n x n system (n = 2 + the arm's joints), so all wheel/arm couplings
(the paper's R_v, M_v2, C_r2, C_v2 terms) are kept exactly. M and h come from Pinocchio's
``crba`` and ``nonLinearEffects``; h holds gravity too, which does work on a spatial arm
(the planar root's vertical reactions are not part of the planar model: they are the
support loads of :mod:`mm_pin.plants.loads`).

The functions here take Pinocchio's configuration vector ``q_pin``, the basis ``S_pin``
(nv, n) in Pinocchio's velocity order and a ``data`` to write into; they do not validate
input. :class:`mm_pin.model.robot.MobileManipulator` wraps them with checks and the
physical coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mm_pin.validation import FloatArray


def reduced_dynamics(
    model: pin.Model, data: pin.Data, S_pin: FloatArray, q_pin: FloatArray, nu: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``M_r = S^T M S`` (n, n) and ``h_r = S^T h(q, S nu)`` (n,)."""
    M = pin.crba(model, data, q_pin)
    h = pin.nonLinearEffects(model, data, q_pin, S_pin @ nu)
    M_r = S_pin.T @ M @ S_pin
    return 0.5 * (M_r + M_r.T), S_pin.T @ h


def forward_dynamics(
    model: pin.Model, data: pin.Data, S_pin: FloatArray, q_pin: FloatArray, nu: FloatArray, tau_total: FloatArray
) -> FloatArray:
    """``nu_dot = M_r^-1 (tau_total - h_r)``, shape (n,), where ``tau_total = tau + tau_d``."""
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

    ``B_pin`` (nv, n) maps actuator torques onto Pinocchio's velocity coordinates.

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


@dataclass(frozen=True)
class TaskPlan:
    """How the task rows of a layout are read from Pinocchio (:class:`mm_pin.model.layout.TaskSpec`).

    Attributes
    ----------
    n_task : int
        Task rows.
    frames : tuple of (int, int, int, int)
        ``(frame id, first task row, first component, component count)``: a run of task
        rows that are consecutive world components (x, y, z) of one frame's origin.
    heading : int or None
        The task row of the heading phi (its Jacobian row is omega's row of S).
    posture : tuple of (int, int, int)
        ``(task row, nu column, physical q index)`` of each arm coordinate held as a task row.
    """

    n_task: int
    frames: tuple[tuple[int, int, int, int], ...]
    heading: int | None
    posture: tuple[tuple[int, int, int], ...] = ()


def task_position(model: pin.Model, data: pin.Data, q_pin: FloatArray, plan: TaskPlan, q: FloatArray) -> FloatArray:
    """The task position (n_task,) from Pinocchio's frame placements; [m], [rad]. ``q`` is the physical one."""
    pin.forwardKinematics(model, data, q_pin)
    out = np.empty(plan.n_task)
    for fid, row, comp, count in plan.frames:
        out[row : row + count] = pin.updateFramePlacement(model, data, fid).translation[comp : comp + count]
    if plan.heading is not None:
        out[plan.heading] = q[2]
    for row, _, index in plan.posture:
        out[row] = q[index]
    return out


def task_kinematics(
    model: pin.Model,
    data: pin.Data,
    S_pin: FloatArray,
    q_pin: FloatArray,
    nu: FloatArray,
    plan: TaskPlan,
    heading_row: FloatArray,
    q: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Task position (n_task,), Jacobian J (n_task, n) w.r.t. nu, and J_dot nu (n_task,), in one pass.

    ``q`` is the physical configuration (its heading and arm coordinates are task rows as
    they are: Pinocchio stores the heading as (cos, sin)).

    The rows of a point come from Pinocchio's frame Jacobians in world axes
    (``LOCAL_WORLD_ALIGNED``), multiplied by S; the heading row ``heading_row`` (n,) is
    omega's row of S; a posture row is the unit row of its joint. ``J_dot nu`` is the
    frames' classical acceleration at zero ``nu_dot`` (``S`` is constant, so ``v_dot = 0``);
    the heading's and the posture rows' are zero.

    This is evaluated at every control sample, so it makes the fewest Pinocchio and
    NumPy calls that give these numbers (the same numbers as the straightforward
    sequence, to the last bit): the joint Jacobians are computed from the placements
    ``forwardKinematics`` has just computed, and only the task frames' placements are
    updated (the same product ``updateFramePlacements`` makes for every frame).
    """
    v = S_pin.dot(nu)
    _forward_kinematics(model, data, q_pin, v, _zeros(v.shape[0]))
    _joint_jacobians(model, data)
    n_task = plan.n_task
    J = _zeros((n_task, S_pin.shape[1]))
    p = _empty(n_task)
    a = _zeros(n_task)
    for fid, row, comp, count in plan.frames:
        rows, comps = slice(row, row + count), slice(comp, comp + count)
        J[rows] = _frame_jacobian(model, data, fid, _LWA)[comps].dot(S_pin)
        a[rows] = _frame_acceleration(model, data, fid, _LWA).linear[comps]
    for fid, row, comp, count in plan.frames:
        p[row : row + count] = _frame_placement(model, data, fid).translation[comp : comp + count]
    if plan.heading is not None:
        J[plan.heading] = heading_row  # omega's row of S: d(phi)/dt = omega
        p[plan.heading] = q[2]
    for row, column, index in plan.posture:
        J[row, column] = 1.0
        p[row] = q[index]
    return p, J, a


_forward_kinematics = pin.forwardKinematics
_joint_jacobians = pin.computeJointJacobians
_frame_jacobian = pin.getFrameJacobian
_frame_acceleration = pin.getFrameClassicalAcceleration
_frame_placement = pin.updateFramePlacement
_LWA = pin.LOCAL_WORLD_ALIGNED
_zeros = np.zeros
_empty = np.empty
_array = np.array
