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
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mm_pin._fastpath import TaskKinematicsKernel, solve
from mm_pin._validation import FloatArray, as_vector
from mm_pin.controllers.base import Controller
from mm_pin.errors import InvalidGainsError
from mm_pin.references.base import TaskReference
from mm_pin.robot import ACTUATOR_NAMES, TASK_NAMES, MobileManipulator
from mm_pin.sensors import Measurement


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


_PI = float(np.pi)
_TWO_PI = 2.0 * float(np.pi)


def task_error(reference_position: FloatArray, position: FloatArray) -> FloatArray:
    """``p_ref - p`` (5,) with the heading difference wrapped to (-pi, pi]."""
    error = reference_position - position
    error[2] = (error[2] + np.pi) % (2.0 * np.pi) - np.pi
    return error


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


class ResolvedAcceleration:
    """The RAC law of eqs. 12-16: measurement and time in, ``nu_dot_ref`` out.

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
        self._w = np.array([1.0, 1.0, gains.heading_weight, 1.0, 1.0])
        self._kinematics: TaskKinematicsKernel | None = None

    def _kernel(self) -> TaskKinematicsKernel:
        """The task-kinematics kernel of :attr:`robot` (rebuilt if the robot is replaced)."""
        kernel = self._kinematics
        if kernel is None or not kernel.matches(self.robot):
            kernel = self._kinematics = TaskKinematicsKernel(self.robot)
        return kernel

    def __call__(self, t: float, y: Measurement) -> tuple[FloatArray, FloatArray]:
        """``nu_dot_ref`` (4,) in [rad/s^2] and the task error ``p_ref - p`` (5,)."""
        # The formulas of the class docstring with the fewest NumPy calls (the same
        # numbers, to the last bit, as task_error, ``@`` and numpy.linalg.solve).
        ref = self.reference.sample(t)
        kernel = self._kinematics
        if kernel is None or not kernel.matches(self.robot):
            kernel = self._kernel()
        p, J, J_dot_nu = kernel(y.q, y.nu)
        error = ref.position - p
        error[2] = (float(error[2]) + _PI) % _TWO_PI - _PI  # task_error's wrap, on a float
        gains = self.gains
        a = ref.acceleration + gains.Kd * (ref.velocity - J.dot(y.nu)) + gains.Kp * error
        JW = J.T * self._w
        nu_dot_ref = solve(JW.dot(J), JW.dot(a - J_dot_nu))
        return nu_dot_ref, error


class RAC(Controller):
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

    def __init__(
        self,
        robot: MobileManipulator,
        reference: TaskReference,
        gains: RACGains,
        IN: ArrayLike,
        torque_limit: ArrayLike | None = None,
    ) -> None:
        self.law = ResolvedAcceleration(robot, reference, gains)
        self.IN = check_gain_vector(IN, 4, "IN", ACTUATOR_NAMES, positive=True)
        self.torque_limit = (
            None
            if torque_limit is None
            else check_gain_vector(torque_limit, 4, "torque_limit", ACTUATOR_NAMES, positive=True)
        )
        self._signals: dict[str, FloatArray] = {}

    def saturate(self, tau: FloatArray) -> FloatArray:
        """Clip to the torque limits, if any."""
        if self.torque_limit is None:
            return tau
        return np.clip(tau, -self.torque_limit, self.torque_limit)

    def compute(self, t: float, y: Measurement) -> FloatArray:
        nu_dot_ref, error = self.law(t, y)
        tau = self.saturate(self.IN * nu_dot_ref)
        self._signals = {"nu_dot_ref": nu_dot_ref, "task_error": error}
        return tau

    def signals(self) -> Mapping[str, FloatArray]:
        return self._signals
