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

Each law is a pure step (:mod:`mm_pin.laws.protocol`) that writes into its workspace and
allocates nothing; the estimate and the force loop are helpers, per actuator
(:func:`afc_estimate_entry`, :func:`afc_torque_entry`) and per vector (:func:`afc_estimate`,
:func:`afc_torque`), so a variant that changes one of them (a filtered estimate, say) reuses
the rest.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.laws.linalg import jitable, saturated
from mm_pin.laws.rac import (
    RAC,
    RAC_WORKSPACE,
    RACGains,
    RACLaw,
    check_gain_vector,
    rac_signals,
    resolved_acceleration_into,
)
from mm_pin.model.robot import MobileManipulator
from mm_pin.references.base import TaskReference
from mm_pin.validation import FloatArray


@jitable
def afc_estimate_entry(tau_m: float, a_m: float, IN: float) -> float:
    """``Q_hat = tau_m - IN a_m`` in [N m] (eq. 18b), for one actuator."""
    return tau_m - IN * a_m


@jitable
def afc_torque_entry(nu_dot_ref: float, Q_hat: float, IN: float, limit: float) -> float:
    """``tau = IN nu_dot_ref + Q_hat`` (eq. 19), clipped to ``limit``, for one actuator."""
    return saturated(IN * nu_dot_ref + Q_hat, limit)


@jitable
def afc_estimate(y: Any, IN: FloatArray) -> FloatArray:
    """``Q_hat = tau_m - IN a_m`` (n,) in [N m] (eq. 18b), from the measurement view ``y``."""
    out = np.empty(IN.shape[0])
    for i in range(IN.shape[0]):
        out[i] = afc_estimate_entry(y.tau[i], y.nu_dot[i], IN[i])
    return out


@jitable
def afc_torque(nu_dot_ref: FloatArray, Q_hat: FloatArray, IN: FloatArray, limit: FloatArray) -> FloatArray:
    """``tau = IN nu_dot_ref + Q_hat`` (n,) (eq. 19), clipped to ``limit``."""
    out = np.empty(IN.shape[0])
    for i in range(IN.shape[0]):
        out[i] = afc_torque_entry(nu_dot_ref[i], Q_hat[i], IN[i], limit[i])
    return out


def rac_afc_step(
    t: float, y: Any, mq: Any, ref: Any, x: FloatArray, p: Any
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """RAC-AFC (eqs. 18-19), into the workspace."""
    nu_dot_ref, error, Q_hat = rac_signals(y, ref, p)
    resolved_acceleration_into(y, mq, ref, p.Kp, p.Kd, p.w, p.angle, nu_dot_ref, error, p.a, p.normal)
    for i in range(p.tau.shape[0]):
        Q_hat[i] = afc_estimate_entry(y.tau[i], y.nu_dot[i], p.IN[i])
        p.tau[i] = afc_torque_entry(nu_dot_ref[i], Q_hat[i], p.IN[i], p.limit[i])
    return p.tau, x, p.sig


def rac_piafc_step(
    t: float, y: Any, mq: Any, ref: Any, x: FloatArray, p: Any
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """RAC-PIAFC (eq. 21); x = sigma (n), the integral of the acceleration error.

    ``tau = tau_m + IN_P e + IN_I sigma`` with ``e = nu_dot_ref - a_m`` and ``sigma_k =
    sigma_(k-1) + Ts e``; the integral holds (conditional integration) while the torque is
    clipped and ``e`` pushes it further into the limit.
    """
    nu_dot_ref, error, rest = rac_signals(y, ref, p)
    resolved_acceleration_into(y, mq, ref, p.Kp, p.Kd, p.w, p.angle, nu_dot_ref, error, p.a, p.normal)
    n = p.tau.shape[0]
    for i in range(n):
        tau_m, a_m = y.tau[i], y.nu_dot[i]
        e = nu_dot_ref[i] - a_m
        sigma = x[i] + p.Ts * e
        command = tau_m + p.IN_P[i] * e + p.IN_I[i] * sigma
        p.tau[i] = saturated(command, p.limit[i])
        if command != p.tau[i] and np.sign(e) == np.sign(command):  # pushing into the limit: hold
            sigma = x[i]
        p.sigma[i] = sigma
        rest[i] = afc_estimate_entry(tau_m, a_m, p.IN_P[i])  # the signal Q_hat
        rest[n + i] = sigma  # the signal integral
    return p.tau, p.sigma, p.sig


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
    workspace = {**RAC_WORKSPACE, "sigma": "actuator"}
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
