"""The wheels' ground contact points from Pinocchio's kinematics: positions, velocity Jacobian, drift.

An independent reference for :mod:`mm_pin.model.constraints`: the contact point's
velocity written from Pinocchio's frame Jacobians must vanish on ``v = S nu``
(``J_c S = 0``), and its drift closes the constrained dynamics' acceleration balance.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import FloatArray, as_vector


def contact_points_in_world(robot: MobileManipulator, q: ArrayLike) -> FloatArray:
    """Ground contact points of the left and right wheel, shape (2, 3), in [m].

    The contact point is a geometric point, the wheel centre minus r along the world
    vertical, not a point fixed on the wheel.
    """
    q = robot.check_q(q)
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, robot.q_to_pinocchio(q))
    radii = robot.geometry.radii
    return np.array(
        [
            data.oMf[model.getFrameId(name)].translation - np.array([0.0, 0.0, r])
            for name, r in zip(_wheel_frames(robot), radii, strict=True)
        ]
    )


def contact_point_jacobian(robot: MobileManipulator, q: ArrayLike) -> FloatArray:
    """Planar velocity Jacobian of the wheels' ground contact points, shape (4, nv).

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
    rows = []
    for name, r in zip(_wheel_frames(robot), robot.geometry.radii, strict=True):
        offset = np.array([0.0, 0.0, -r])  # c - o, world axes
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
    v = as_vector(v, robot.layout.nv, "v", robot.layout.v_names)
    model = robot.model
    data = model.createData()
    qp = robot.q_to_pinocchio(q)
    vp = robot.v_to_pinocchio(v)
    pin.forwardKinematics(model, data, qp, vp, np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    out = []
    for name, r in zip(_wheel_frames(robot), robot.geometry.radii, strict=True):
        offset = np.array([0.0, 0.0, -r])
        acc = pin.getFrameClassicalAcceleration(model, data, model.getFrameId(name), pin.LOCAL_WORLD_ALIGNED)
        out.append((acc.linear + np.cross(acc.angular, offset))[:2])
    return np.concatenate(out)


def _wheel_frames(robot: MobileManipulator) -> tuple[str, str]:
    """The wheels' body frames (their joints' child links), left then right."""
    model = robot.model
    names = []
    for joint in robot.layout.wheels:
        jid = model.getJointId(joint)
        names.append(next(f.name for f in model.frames if f.parentJoint == jid and f.type == pin.FrameType.BODY))
    return names[0], names[1]
