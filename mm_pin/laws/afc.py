"""Active force control (eqs. 17-19) and proportional-integral AFC (eqs. 20-21) on RAC.

Both sit behind the RAC of :mod:`mm_pin.laws.rac`, which supplies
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

Each law is a pure step (:mod:`mm_pin.laws.protocol`); the estimate and the force
loop are helpers (:func:`afc_estimate`, :func:`afc_torque`), so a variant that changes
one of them (a filtered estimate, say) reuses the rest.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.laws.linalg import jitable
from mm_pin.laws.rac import RAC, RACGains, RACLaw, check_gain_vector, resolved_acceleration, saturate
from mm_pin.model.robot import MobileManipulator
from mm_pin.references.base import TaskReference
from mm_pin.validation import FloatArray


@jitable
def afc_estimate(y: Any, IN: FloatArray) -> FloatArray:
    """``Q_hat = tau_m - IN a_m`` (n,) in [N m] (eq. 18b), from the measurement view ``y``."""
    return y.tau - IN * y.nu_dot


@jitable
def afc_torque(nu_dot_ref: FloatArray, Q_hat: FloatArray, IN: FloatArray, limit: FloatArray) -> FloatArray:
    """``tau = IN nu_dot_ref + Q_hat`` (eq. 19), clipped to ``limit``."""
    return saturate(IN * nu_dot_ref + Q_hat, limit)


def rac_afc_step(
    t: float, y: Any, mq: Any, ref: Any, x: FloatArray, p: Any
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """RAC-AFC (eqs. 18-19)."""
    nu_dot_ref, error = resolved_acceleration(y, mq, ref, p.Kp, p.Kd, p.w, p.angle)
    Q_hat = afc_estimate(y, p.IN)
    tau = afc_torque(nu_dot_ref, Q_hat, p.IN, p.limit)
    return tau, x, np.concatenate((nu_dot_ref, error, Q_hat))


def rac_piafc_step(
    t: float, y: Any, mq: Any, ref: Any, x: FloatArray, p: Any
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """RAC-PIAFC (eq. 21); x = sigma (n)."""
    nu_dot_ref, error = resolved_acceleration(y, mq, ref, p.Kp, p.Kd, p.w, p.angle)
    tau_m, a_m = y.tau, y.nu_dot
    e = nu_dot_ref - a_m
    sigma = x + p.Ts * e
    command = tau_m + p.IN_P * e + p.IN_I * sigma
    tau = saturate(command, p.limit)
    pushing = (command != tau) & (np.sign(e) == np.sign(command))
    sigma = np.where(pushing, x, sigma)
    return tau, sigma, np.concatenate((nu_dot_ref, error, tau_m - p.IN_P * a_m, sigma))


class RACAFC(RAC):
    """RAC with active force control, ``tau = IN nu_dot_ref + tau_m - IN a_m``.

    Parameters are those of :class:`~mm_pin.laws.rac.RAC` (and so are its parameter
    blocks); ``IN`` (n,) is the fixed inertia estimate in [kg m^2], actuator order.
    """

    name = "rac-afc"
    signal_sizes = {"nu_dot_ref": "actuator", "task_error": "task", "Q_hat": "actuator"}
    step = staticmethod(rac_afc_step)


class RACPIAFC(RACLaw):
    """RAC with proportional-integral active force control (eq. 21).

    Parameters
    ----------
    robot, reference, gains, torque_limit
        As for :class:`~mm_pin.laws.rac.RAC`.
    IN_P : array_like, shape (n,)
        Proportional inertia estimate in [kg m^2], actuator order.
    IN_I : array_like, shape (n,)
        Integral gain in [kg m^2/s], actuator order (>= 0).
    Ts : float
        Control period in [s] (the integration step of the estimator).
    """

    name = "rac-piafc"
    parameters = {**RACLaw.parameters, "IN_P": "actuator", "IN_I": "actuator", "Ts": 1}
    state = {"sigma": "actuator"}
    signal_sizes = {"nu_dot_ref": "actuator", "task_error": "task", "Q_hat": "actuator", "integral": "actuator"}
    step = staticmethod(rac_piafc_step)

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
        super().__init__(robot, reference, gains, torque_limit)
        self.IN_P = self._actuator_vector(IN_P, "IN_P", positive=True)
        self.IN_I = self._actuator_vector(IN_I, "IN_I", positive=False)
        self.Ts = float(check_gain_vector([Ts], 1, "Ts", ("Ts",), positive=True)[0])

    @property
    def IN(self) -> FloatArray:
        """The proportional estimate IN_P (RAC-AFC's IN when IN_I = 0)."""
        return self.IN_P

    def control_period(self) -> float | None:
        return self.Ts

    def params(self) -> dict[str, Any]:
        return {**self._rac_params(), "IN_P": self.IN_P, "IN_I": self.IN_I, "Ts": self.Ts}
