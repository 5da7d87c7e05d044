"""A start configuration from inverse kinematics: the arm posture that puts E where asked.

The platform's pose is given (G and the heading); the arm coordinates are found by
bounded nonlinear least squares (``scipy.optimize.least_squares``, trust-region
reflective, with the task Jacobian's E rows from Pinocchio as its Jacobian), in two
stages:

1. ``|E(theta) - E*|^2 + w |theta - theta_0|^2`` within the joint limits (less
   :data:`LIMIT_MARGIN` of each range at either end), from the
   preferred posture ``theta_0`` (default :meth:`MobileManipulator.home_posture`): the
   redundancy is resolved towards ``theta_0``;
2. ``|E(theta) - E*|^2`` alone, from there, within the limits: E is then exactly where
   asked (to ``tol``), on the solution nearest the first stage's.

A target out of reach (or only reachable outside the joint limits) is refused with the
distance left. Pink (``pin-pink``) solves differential inverse kinematics, a velocity
per step from a quadratic program over weighted tasks; a start configuration is one
converged solve, which the bounded least squares gives without a QP solver.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares

from mm_pin.errors import InvalidInputError
from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import FloatArray, as_vector

__all__ = ["LIMIT_MARGIN", "POSTURE_WEIGHT", "arm_for_tip"]

#: The share of each joint's range kept clear at either end: a start on a limit leaves it at the first motion.
LIMIT_MARGIN = 0.05

#: w of the first stage [m^2 / rad^2]: a radian of posture weighs as 3 cm of E.
POSTURE_WEIGHT = 1e-3


def arm_for_tip(
    robot: MobileManipulator,
    pose: ArrayLike,
    tip: ArrayLike,
    posture: ArrayLike | None = None,
    *,
    tol: float = 1e-9,
) -> FloatArray:
    """The configuration q (nq,) with the platform at ``pose`` and E at ``tip`` (module docstring).

    Parameters
    ----------
    robot : MobileManipulator
        The robot.
    pose : array_like, shape (3,)
        ``(x_G, y_G, phi)`` in [m], [m], [rad]; the wheel angles are 0.
    tip : array_like, shape (3,) or (2,)
        E in the world in [m]: (x, y, z) with z in Pinocchio's world frame (the platform
        frame's origin at z = 0), or (x, y) for an arm that moves E in the plane.
    posture : array_like, shape (n_arm,), optional
        The posture the redundancy is resolved towards (default the home posture);
        clipped into the joint limits.
    tol : float
        The largest distance [m] left between E and ``tip``.

    Raises
    ------
    InvalidInputError
        ``tip`` is out of the arm's reach within its joint limits (less the margin).
    """
    layout = robot.layout
    x_G, y_G, phi = as_vector(pose, 3, "pose", ("x_G", "y_G", "phi"))
    rows = [r for r in ("x_E", "y_E", "z_E") if r in layout.task_names]
    target = np.asarray(tip, dtype=np.float64).reshape(-1)
    if target.size == 3 and len(rows) == 2:
        target = target[:2]  # a planar arm: E's height is its own
    target = as_vector(target, len(rows), "tip", tuple(rows))
    e_rows = [layout.task_names.index(r) for r in rows]
    lo, hi = (np.array(v) for v in zip(*robot.arm_joint_limits, strict=True))
    inset = np.where(np.isfinite(hi - lo), LIMIT_MARGIN * (hi - lo), 0.0)
    lo, hi = lo + inset, hi - inset
    theta0 = robot.home_posture() if posture is None else as_vector(posture, layout.n_arm, "posture")
    inside = np.where(np.isfinite(theta0), np.clip(theta0, lo, hi), 0.0)
    base = np.array([x_G, y_G, phi, 0.0, 0.0])
    zero_nu = np.zeros(layout.n)

    def q_of(theta: FloatArray) -> FloatArray:
        return np.concatenate((base, theta))

    def miss(theta: FloatArray) -> FloatArray:
        return robot.task_position(q_of(theta))[e_rows] - target

    def miss_jacobian(theta: FloatArray) -> FloatArray:
        J, _ = robot.task_jacobian(q_of(theta), zero_nu)
        return J[np.ix_(e_rows, range(2, layout.n))]

    w = np.sqrt(POSTURE_WEIGHT)
    eye = w * np.eye(layout.n_arm)
    first = least_squares(
        lambda th: np.concatenate((miss(th), w * (th - inside))),
        inside,
        jac=lambda th: np.vstack((miss_jacobian(th), eye)),
        bounds=(lo, hi),
        method="trf",
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
    )
    second = least_squares(
        miss, first.x, jac=miss_jacobian, bounds=(lo, hi), method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15
    )
    left = float(np.linalg.norm(miss(second.x)))
    if not left <= tol:
        where = ", ".join(f"{r} = {v:.4g}" for r, v in zip(rows, target, strict=True))
        raise InvalidInputError(
            f"{robot.source}: E cannot reach ({where}) m within the joint limits from the pose "
            f"(x_G, y_G, phi) = ({x_G:g}, {y_G:g}, {phi:g}): {left:.3g} m short at best"
        )
    return q_of(second.x)
