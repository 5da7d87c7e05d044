"""Resolved acceleration control (paper, eqs. 12-16), and "RAC only".

For each task coordinate ``p in (x_F, y_F, phi, x_E, y_E)`` the RAC forms the commanded
task acceleration

    a_p = p_ddot_ref + Kd_p (p_dot_ref - p_dot) + Kp_p (p_ref - p)        (eqs. 12-16)

and resolves it into actuator accelerations through the task Jacobian (``p_dot = J nu``,
``p_ddot = J nu_dot + J_dot nu``, :meth:`MobileManipulator.task_kinematics`):

    nu_dot_ref = argmin || W^(1/2) (J nu_dot + J_dot nu - a) ||^2.

Five tasks, four actuators: the heading is not independent of F's motion (the platform
is nonholonomic; F's velocity fixes the two wheel rates, and with them omega). The paper
leaves this implicit; here the heading enters the weighted least squares with weight
``heading_weight`` (W = diag(1, 1, w, 1, 1)) and the paper's very small heading gains
(Kp = 0.004, Kd = 0.001), so that it biases the solution only slightly. The tip rows are
met exactly by the arm joints away from arm singularities.

"RAC only" (paper, section 3.1, "directly connected to the actuators") applies
``tau = IN nu_dot_ref``, a fixed diagonal inertia times the resolved acceleration, with
no disturbance compensation.

The arithmetic is written once, in :func:`resolved_acceleration` (a helper any law may
call, from Python or compiled), and the laws of this family are pure steps on the law
protocol (:mod:`mm_pin.laws.protocol`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidGainsError
from mm_pin.laws.protocol import (
    KINEMATIC_QUANTITIES,
    Law,
    jitable,
    matmul,
    matvec,
    measurement_vector,
    model_quantities,
    reference_sample,
    solve_linear,
    task_bias,
    task_jacobian,
    task_position,
    wrap_angle,
)
from mm_pin.model.robot import ACTUATOR_NAMES, TASK_NAMES, MobileManipulator
from mm_pin.references.base import TaskReference
from mm_pin.sensors import Measurement
from mm_pin.validation import FloatArray, as_vector


def check_gain_vector(
    value: ArrayLike, size: int, name: str, labels: tuple[str, ...], *, positive: bool = False
) -> FloatArray:
    """Validate a diagonal gain: shape (size,), finite, >= 0 (> 0 with ``positive``)."""
    array = as_vector(value, size, name, labels, error=InvalidGainsError)
    bad = array <= 0 if positive else array < 0
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        expected = "> 0" if positive else ">= 0"
        raise InvalidGainsError(f"{name}[{i}] ({labels[i]}) = {array[i]:g}, expected {expected}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class RACGains:
    """Gains of the resolved acceleration control, task order (x_F, y_F, phi, x_E, y_E).

    Attributes
    ----------
    Kp : ndarray, shape (5,)
        Proportional gains in [1/s^2].
    Kd : ndarray, shape (5,)
        Derivative gains in [1/s].
    heading_weight : float
        Weight of the heading row in the least-squares resolution (>= 0; 0 ignores it).
    """

    Kp: FloatArray
    Kd: FloatArray
    heading_weight: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "Kp", check_gain_vector(self.Kp, 5, "Kp", TASK_NAMES))
        object.__setattr__(self, "Kd", check_gain_vector(self.Kd, 5, "Kd", TASK_NAMES))
        w = check_gain_vector([self.heading_weight], 1, "heading_weight", ("phi",))
        object.__setattr__(self, "heading_weight", float(w[0]))

    @classmethod
    def paper(cls) -> RACGains:
        """Section 5: Kp = diag(450, 450, 0.004, 325, 325), Kd = diag(320, 320, 0.001, 260, 260)."""
        return cls(Kp=np.array([450.0, 450.0, 0.004, 325.0, 325.0]), Kd=np.array([320.0, 320.0, 0.001, 260.0, 260.0]))

    def weights(self) -> FloatArray:
        """W's diagonal (5,): (1, 1, heading_weight, 1, 1)."""
        return np.array([1.0, 1.0, self.heading_weight, 1.0, 1.0])


# ----------------------------------------------------------------------------- the arithmetic, once
@jitable
def weighted_resolution(J: FloatArray, w: FloatArray, b: FloatArray) -> FloatArray:
    """``argmin || W^(1/2) (J x - b) ||^2`` (4,) by the normal equations ``J^T W J x = J^T W b``."""
    JW = J.T * w
    return solve_linear(matmul(JW, J), matvec(JW, b))


@jitable
def resolved_acceleration(
    y: FloatArray, mq: FloatArray, ref: FloatArray, Kp: FloatArray, Kd: FloatArray, w: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``nu_dot_ref`` (4,) in [rad/s^2] and the task error ``p_ref - p`` (5,) of eqs. 12-16.

    ``y``, ``mq`` and ``ref`` as in the law protocol (needs task_position, J, Jdot_nu);
    ``Kp``, ``Kd`` (5,) the task gains, ``w`` (5,) the diagonal of W.
    """
    J = task_jacobian(mq)
    error = ref[0:5] - task_position(mq)
    error[2] = wrap_angle(error[2])
    a = ref[10:15] + Kd * (ref[5:10] - matvec(J, y[7:11])) + Kp * error
    return weighted_resolution(J, w, a - task_bias(mq)), error


@jitable
def saturate(tau: FloatArray, limit: FloatArray) -> FloatArray:
    """``tau`` clipped to ``[-limit, limit]`` (an infinite limit leaves it as it is)."""
    return np.minimum(np.maximum(tau, -limit), limit)


def rac_step(
    t: float, y: FloatArray, mq: FloatArray, ref: FloatArray, x: FloatArray, p: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """RAC only: ``tau = IN nu_dot_ref``; p = (Kp (5), Kd (5), w (5), IN (4), torque limit (4))."""
    nu_dot_ref, error = resolved_acceleration(y, mq, ref, p[0:5], p[5:10], p[10:15])
    tau = saturate(p[15:19] * nu_dot_ref, p[19:23])
    return tau, x, np.concatenate((nu_dot_ref, error))


def limit_vector(torque_limit: FloatArray | None) -> FloatArray:
    """The torque limit as a parameter block (4,): infinite where there is none."""
    return np.full(4, np.inf) if torque_limit is None else np.asarray(torque_limit, dtype=np.float64)


class ResolvedAcceleration:
    """The RAC law of eqs. 12-16 as a callable: measurement and time in, ``nu_dot_ref`` out.

    A convenience over :func:`resolved_acceleration` with model quantities computed on
    ``robot`` in Python (laws get them from the loop instead).

    Parameters
    ----------
    robot : MobileManipulator
        The controller's kinematic model (its URDF dimensions).
    reference : TaskReference
        The task reference.
    gains : RACGains
        PD gains and heading weight.
    """

    def __init__(self, robot: MobileManipulator, reference: TaskReference, gains: RACGains) -> None:
        self.robot = robot
        self.reference = reference
        self.gains = gains

    def __call__(self, t: float, y: Measurement) -> tuple[FloatArray, FloatArray]:
        """``nu_dot_ref`` (4,) in [rad/s^2] and the task error ``p_ref - p`` (5,)."""
        yy = measurement_vector(y)
        mq = model_quantities(self.robot, yy, KINEMATIC_QUANTITIES)
        g = self.gains
        return resolved_acceleration(yy, mq, reference_sample(self.reference, t), g.Kp, g.Kd, g.weights())


class RACLaw(Law):
    """Common part of the RAC family: robot, reference, task gains and torque limit.

    Parameters
    ----------
    robot : MobileManipulator
        The controller's model (kinematics, and dynamics for computed torque).
    reference : TaskReference
        Task reference.
    gains : RACGains
        RAC gains.
    torque_limit : array_like, shape (4,), optional
        Saturation |tau_i| <= limit_i in [N m].
    """

    needs = KINEMATIC_QUANTITIES
    signal_sizes = {"nu_dot_ref": 4, "task_error": 5}

    def __init__(
        self,
        robot: MobileManipulator,
        reference: TaskReference,
        gains: RACGains,
        torque_limit: ArrayLike | None = None,
    ) -> None:
        self.model = robot
        self.reference = reference
        self.gains = gains
        self.torque_limit = (
            None
            if torque_limit is None
            else check_gain_vector(torque_limit, 4, "torque_limit", ACTUATOR_NAMES, positive=True)
        )
        self.reset()

    @property
    def robot(self) -> MobileManipulator:
        """The controller's model (the same as :attr:`model`)."""
        assert self.model is not None
        return self.model

    def _rac_params(self) -> list[FloatArray]:
        g = self.gains
        return [g.Kp, g.Kd, g.weights()]

    def _rac_param_names(self) -> list[str]:
        return [f"{k}_{n}" for k in ("Kp", "Kd", "w") for n in TASK_NAMES]

    def is_smooth(self) -> bool:
        return self.torque_limit is None


class RAC(RACLaw):
    """RAC only: ``tau = IN nu_dot_ref`` with a fixed diagonal inertia IN.

    Parameters
    ----------
    robot : MobileManipulator
        The controller's kinematic model.
    reference : TaskReference
        Task reference.
    gains : RACGains
        RAC gains.
    IN : array_like, shape (4,)
        Diagonal inertia in [kg m^2], actuator order (wheel L, wheel R, joint 1, joint 2).
    torque_limit : array_like, shape (4,), optional
        Saturation |tau_i| <= limit_i in [N m].
    """

    name = "rac"
    step = staticmethod(rac_step)

    def __init__(
        self,
        robot: MobileManipulator,
        reference: TaskReference,
        gains: RACGains,
        IN: ArrayLike,
        torque_limit: ArrayLike | None = None,
    ) -> None:
        super().__init__(robot, reference, gains, torque_limit)
        self.IN = check_gain_vector(IN, 4, "IN", ACTUATOR_NAMES, positive=True)

    def params(self) -> FloatArray:
        return np.concatenate([*self._rac_params(), self.IN, limit_vector(self.torque_limit)])

    def param_names(self) -> tuple[str, ...]:
        return (*self._rac_param_names(), *(f"IN_{a}" for a in ACTUATOR_NAMES), *(f"limit_{a}" for a in ACTUATOR_NAMES))
