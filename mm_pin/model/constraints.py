"""Rolling without slip: the constraint matrix A and the basis S.

The platform's twist is expressed, as Pinocchio's planar joint does, in the platform's
own frame: ``v = (v_x, v_y, omega, dtheta_L, dtheta_R, arm rates)``. Each driven
wheel's ground contact point has zero velocity in the ground plane (paper, eqs. 1-2):

* no lateral slip of the axle:                 ``v_y = 0``
* rolling of the left wheel at (0, +b):        ``v_x - b omega - r_L s_L dtheta_L = 0``
* rolling of the right wheel at (0, -b):       ``v_x + b omega - r_R s_R dtheta_R = 0``

(each wheel with its own radius, ``r_L = r_R = r`` on the packaged robot)

(s = +1 when the wheel joint's axis is +y, so a positive rate drives forward). Written in
the body frame these rows do not depend on q, hence ``A v = 0`` with a constant A (3, nv)
and ``v = S nu`` with a constant S (nv, n) whose platform rows are eq. 3-4 of the paper:
``v_x = r/2 (s_L dtheta_L + s_R dtheta_R)``, ``omega = r/(2b) (s_R dtheta_R - s_L dtheta_L)``.
Because S is constant, ``v_dot = S nu_dot`` exactly (no S_dot term).

Of the four planar contact-velocity components (x and y at each wheel) only three are
independent: both lateral components act along the same axle line. The matrix A keeps
the three independent rows; :func:`mm_pin.model.contacts.contact_point_jacobian` gives
all four from Pinocchio's kinematics, as an independent reference (A S = 0 is tested against it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mm_pin.validation import FloatArray

if TYPE_CHECKING:  # pragma: no cover
    from mm_pin.model.description import RobotGeometry
    from mm_pin.model.layout import Layout

#: Rows of the constraint matrix A (and entries of the constraint forces lambda).
CONSTRAINT_NAMES: tuple[str, ...] = ("lateral", "rolling_left", "rolling_right")


def constraint_basis(geometry: RobotGeometry, layout: Layout) -> FloatArray:
    """The constraint basis S (nv, n), ``v = S nu``, physical velocity order.

    Parameters
    ----------
    geometry : RobotGeometry
        Wheel radius r, half track b and wheel axis signs.
    layout : Layout
        The sizes: nv = 5 + n_arm, n = 2 + n_arm.
    """
    (rL, rR), b = geometry.radii, geometry.b
    sL, sR = geometry.wheel_sign
    S = np.zeros((layout.nv, layout.n))
    S[0, 0], S[0, 1] = 0.5 * rL * sL, 0.5 * rR * sR
    S[2, 0], S[2, 1] = -0.5 * rL * sL / b, 0.5 * rR * sR / b
    S[3:, :] = np.eye(layout.n)
    return S


def constraint_matrix(geometry: RobotGeometry, layout: Layout) -> FloatArray:
    """The constraint matrix A (3, nv), ``A v = 0``, rows ``CONSTRAINT_NAMES``.

    Each row, multiplied by its multiplier (a force in [N]), is the generalized force of
    that ground reaction: the lateral row is a force along the platform's y axis at G,
    the rolling rows a longitudinal force at a wheel's contact point (which also exerts
    -r*F on the wheel and -/+ b*F of yaw moment on the platform).
    """
    (rL, rR), b = geometry.radii, geometry.b
    sL, sR = geometry.wheel_sign
    A = np.zeros((3, layout.nv))
    A[0, 1] = 1.0
    A[1, 0], A[1, 2], A[1, 3] = 1.0, -b, -rL * sL
    A[2, 0], A[2, 2], A[2, 4] = 1.0, b, -rR * sR
    return A
