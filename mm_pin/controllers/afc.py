"""Active force control (eqs. 17-19) and proportional-integral AFC (eqs. 20-21) on RAC.

Both sit behind the RAC of :mod:`mm_pin.controllers.rac`, which supplies
``nu_dot_ref``. The measurements are what :mod:`mm_pin.sensors` reports at the control
instant t_k: the actuator torque ``tau_m`` held over the previous period (a current
sensor, eq. 18b) and the acceleration ``a_m`` at its end; the AFC loop therefore has one
sample of delay by construction.

RAC-AFC (eqs. 18-19), with a fixed diagonal estimate IN:

    Q_hat_k = tau_m,k - IN a_m,k                       (eq. 18b)
    tau_k   = IN nu_dot_ref,k + Q_hat_k                (eq. 19: tau_m + IN (nu_dot_ref - a_m))

Sign: the plant here is ``M_r nu_dot + h_r = tau + tau_d``, so with IN equal to the
true inertia Q_hat converges to ``-(tau_d - h_r)``, the torque that cancels the
disturbance (eq. 18a defines Q' with the same sign, as ``T_q' - IN' theta_ddot``).

RAC-PIAFC (eq. 21). Our reading: the paper adds to eq. 19 an integral of the same
acceleration error ``e = nu_dot_ref - a_m`` that eq. 19 multiplies by IN; what is
integrated is that error, sampled at Ts and summed by the rectangle rule including the
current sample:

    e_k     = nu_dot_ref,k - a_m,k
    sigma_k = sigma_(k-1) + Ts e_k                     (the integral of eq. 20a)
    tau_k   = tau_m,k + IN_P e_k + IN_I sigma_k        (eq. 21)

With IN_I = 0 and IN_P = IN this is RAC-AFC exactly. On a single inertia J with
p = IN_P/J and q = IN_I Ts / J, the loop's characteristic polynomial is
``z^2 + (p + q - 2) z + (1 - p)``: stable iff 0 < p < 2, q > 0 and 2p + q < 4.

Torque saturation: the commanded torque is clipped to the limits; the AFC's own
memory is the *measured* torque, so it never winds up, and the PIAFC integral is
frozen (conditional integration) on any actuator whose command is saturated in the
direction the error pushes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from mm_pin._validation import FloatArray
from mm_pin.controllers.rac import RAC, RACGains, check_gain_vector
from mm_pin.references.base import TaskReference
from mm_pin.robot import ACTUATOR_NAMES, MobileManipulator
from mm_pin.sensors import Measurement


class RACAFC(RAC):
    """RAC with active force control, ``tau = IN nu_dot_ref + tau_m - IN a_m``.

    Parameters are those of :class:`~mm_pin.controllers.rac.RAC`; ``IN`` (4,) is the
    fixed inertia estimate in [kg m^2], actuator order.
    """

    name = "rac-afc"

    def compute(self, t: float, y: Measurement) -> FloatArray:
        nu_dot_ref, error = self.law(t, y)
        Q_hat = y.tau - self.IN * y.nu_dot
        tau = self.saturate(self.IN * nu_dot_ref + Q_hat)
        self._signals = {"nu_dot_ref": nu_dot_ref, "task_error": error, "Q_hat": Q_hat}
        return tau


class RACPIAFC(RAC):
    """RAC with proportional-integral active force control (eq. 21).

    Parameters
    ----------
    robot, reference, gains, torque_limit
        As for :class:`~mm_pin.controllers.rac.RAC`.
    IN_P : array_like, shape (4,)
        Proportional inertia estimate in [kg m^2], actuator order.
    IN_I : array_like, shape (4,)
        Integral gain in [kg m^2/s], actuator order (>= 0).
    Ts : float
        Control period in [s] (the integration step of the estimator).
    """

    name = "rac-piafc"

    def __init__(
        self,
        robot: MobileManipulator,
        reference: TaskReference,
        gains: RACGains,
        IN_P: ArrayLike,
        IN_I: ArrayLike,
        Ts: float,
        torque_limit: ArrayLike | None = None,
    ) -> None:
        super().__init__(robot, reference, gains, IN_P, torque_limit)
        self.IN_P = self.IN
        self.IN_I = check_gain_vector(IN_I, 4, "IN_I", ACTUATOR_NAMES)
        self.Ts = float(check_gain_vector([Ts], 1, "Ts", ("Ts",), positive=True)[0])
        self._sigma = np.zeros(4)

    def reset(self) -> None:
        self._sigma = np.zeros(4)

    def compute(self, t: float, y: Measurement) -> FloatArray:
        nu_dot_ref, error = self.law(t, y)
        tau_m, a_m, IN_P = y.tau, y.nu_dot, self.IN_P
        e = nu_dot_ref - a_m
        sigma = self._sigma + self.Ts * e
        command = tau_m + IN_P * e + self.IN_I * sigma
        if self.torque_limit is None:
            tau = command
        else:
            tau = self.saturate(command)
            pushing = (command != tau) & (np.sign(e) == np.sign(command))
            sigma = np.where(pushing, self._sigma, sigma)
        self._sigma = sigma
        self._signals = {
            "nu_dot_ref": nu_dot_ref,
            "task_error": error,
            "Q_hat": tau_m - IN_P * a_m,
            "integral": sigma.copy(),
        }
        return tau
