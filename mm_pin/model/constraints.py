"""Rolling without slip: the constraint matrix A, the basis S, contact-point Jacobians.

The platform's twist is expressed, as Pinocchio's planar joint does, in the platform's
own frame: ``v = (v_x, v_y, omega, dtheta_L, dtheta_R, dtheta_1, dtheta_2)``. Each driven
wheel's ground contact point has zero velocity in the ground plane (paper, eqs. 1-2):

* no lateral slip of the axle:                 ``v_y = 0``
* rolling of the left wheel at (0, +b):        ``v_x - b omega - r s_L dtheta_L = 0``
* rolling of the right wheel at (0, -b):       ``v_x + b omega - r s_R dtheta_R = 0``

(s = +1 when the wheel joint's axis is +y, so a positive rate drives forward). Written in
the body frame these rows do not depend on q, hence ``A v = 0`` with a constant A (3, 7)
and ``v = S nu`` with a constant S (7, 4) whose platform rows are eq. 3-4 of the paper:
``v_x = r/2 (s_L dtheta_L + s_R dtheta_R)``, ``omega = r/(2b) (s_R dtheta_R - s_L dtheta_L)``.
Because S is constant, ``v_dot = S nu_dot`` exactly (no S_dot term).

Of the four planar contact-velocity components (x and y at each wheel) only three are
independent: both lateral components act along the same axle line. The matrix A keeps
the three independent rows; :func:`contact_point_jacobian` gives all four from
Pinocchio's kinematics, as an independent reference (A S = 0 is tested against it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from mm_pin.validation import FloatArray, as_vector

if TYPE_CHECKING:  # pragma: no cover
    from mm_pin.model.robot import MobileManipulator, RobotGeometry

#: Rows of the constraint matrix A (and entries of the constraint forces lambda).
CONSTRAINT_NAMES: tuple[str, ...] = ("lateral", "rolling_left", "rolling_right")


def constraint_basis(geometry: RobotGeometry) -> FloatArray:
    """The constraint basis S (7, 4), ``v = S nu``, physical velocity order.

    Parameters
    ----------
    geometry : RobotGeometry
        Wheel radius r, half track b and wheel axis signs.
    """
    r, b = geometry.r, geometry.b
    sL, sR = geometry.wheel_sign
    S = np.zeros((7, 4))
    S[0, 0], S[0, 1] = 0.5 * r * sL, 0.5 * r * sR
    S[2, 0], S[2, 1] = -0.5 * r * sL / b, 0.5 * r * sR / b
    S[3:, :] = np.eye(4)
    return S


def constraint_matrix(geometry: RobotGeometry) -> FloatArray:
    """The constraint matrix A (3, 7), ``A v = 0``, rows ``CONSTRAINT_NAMES``.

    Each row, multiplied by its multiplier (a force in [N]), is the generalized force of
    that ground reaction: the lateral row is a force along the platform's y axis at G,
    the rolling rows a longitudinal force at a wheel's contact point (which also exerts
    -r*F on the wheel and -/+ b*F of yaw moment on the platform).
    """
    r, b = geometry.r, geometry.b
    sL, sR = geometry.wheel_sign
    A = np.zeros((3, 7))
    A[0, 1] = 1.0
    A[1, 0], A[1, 2], A[1, 3] = 1.0, -b, -r * sL
    A[2, 0], A[2, 2], A[2, 4] = 1.0, b, -r * sR
    return A


def contact_points_in_world(robot: MobileManipulator, q: ArrayLike) -> FloatArray:
    """Ground contact points of the left and right wheel, shape (2, 3), in [m].

    The contact point is a geometric point, the wheel centre minus r along the world
    vertical, not a point fixed on the wheel.
    """
    q = robot.check_q(q)
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, robot.q_to_pinocchio(q))
    r = robot.geometry.r
    return np.array(
        [
            data.oMf[model.getFrameId(name)].translation - np.array([0.0, 0.0, r])
            for name in ("wheel_left", "wheel_right")
        ]
    )


def contact_point_jacobian(robot: MobileManipulator, q: ArrayLike) -> FloatArray:
    """Planar velocity Jacobian of the wheels' ground contact points, shape (4, 7).

    Rows: (x_L, y_L, x_R, y_R) velocity components, in world axes, of the material
    point of each wheel that touches the ground, ``v_o + omega x (c - o)``; columns:
    physical velocity order. Built from Pinocchio's frame Jacobians, independently of
    :func:`constraint_matrix`; rank 3.
    """
    q = robot.check_q(q)
    model = robot.model
    data = model.createData()
    qp = robot.q_to_pinocchio(q)
    pin.computeJointJacobians(model, data, qp)
    pin.updateFramePlacements(model, data)
    offset = np.array([0.0, 0.0, -robot.geometry.r])  # c - o, world axes
    rows = []
    for name in ("wheel_left", "wheel_right"):
        J = pin.getFrameJacobian(model, data, model.getFrameId(name), pin.LOCAL_WORLD_ALIGNED)
        J_contact = J[:3] - pin.skew(offset) @ J[3:]
        rows.append(J_contact[:2])
    return np.array([robot.v_from_pinocchio(row) for row in np.vstack(rows)])


def contact_point_drift(robot: MobileManipulator, q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Acceleration drift ``d/dt(J_c) v`` of the contact-point velocities, shape (4,).

    The constraint ``J_c(q) v = 0`` differentiates to ``J_c v_dot + drift = 0``. The
    contact point is geometric, so its drift is the wheel centre's classical
    acceleration plus ``alpha x (c - o)`` (no ``omega x (omega x (c - o))`` term of a
    material point), both at zero joint acceleration.
    """
    q = robot.check_q(q)
    v = as_vector(v, 7, "v")
    model = robot.model
    data = model.createData()
    qp = robot.q_to_pinocchio(q)
    vp = robot.v_to_pinocchio(v)
    pin.forwardKinematics(model, data, qp, vp, np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    offset = np.array([0.0, 0.0, -robot.geometry.r])
    out = []
    for name in ("wheel_left", "wheel_right"):
        acc = pin.getFrameClassicalAcceleration(model, data, model.getFrameId(name), pin.LOCAL_WORLD_ALIGNED)
        out.append((acc.linear + np.cross(acc.angular, offset))[:2])
    return np.concatenate(out)
