"""Computed-torque control on the reduced model: ``tau = M_r nu_dot_ref + h_r``.

The model-based baseline. With the plant's own model and no disturbance the task error
obeys ``e_ddot + Kd e_dot + Kp e = 0`` exactly (up to sampling). A mismatched model is
obtained by passing another robot (e.g. :func:`mm_pin.model.payload.with_payload`) or an
``inertia_scale`` != 1 (the model's M_r and h_r scaled by that factor, i.e. every mass
and inertia wrong by the same percentage). M_r and h_r come to the step as model
quantities of the law's own model, computed by the loop.
"""

from __future__ import annotations

from typing import Any

from numpy.typing import ArrayLike

from mm_pin.laws.linalg import saturated
from mm_pin.laws.protocol import DYNAMIC_QUANTITIES, KINEMATIC_QUANTITIES
from mm_pin.laws.rac import RACGains, RACLaw, rac_signals, resolved_acceleration_into
from mm_pin.model.robot import MobileManipulator
from mm_pin.references.base import TaskReference
from mm_pin.validation import FloatArray, as_positive


def computed_torque_step(
    t: float, y: Any, mq: Any, ref: Any, x: FloatArray, p: Any
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``tau = s (M_r nu_dot_ref + h_r)`` with s the model's inertia scale, into the workspace."""
    nu_dot_ref, error, _ = rac_signals(y, ref, p)
    resolved_acceleration_into(y, mq, ref, p.Kp, p.Kd, p.w, p.angle, nu_dot_ref, error, p.a, p.normal)
    M_r = mq.M_r
    for i in range(p.tau.shape[0]):
        acc = 0.0  # (M_r nu_dot_ref)_i
        for j in range(M_r.shape[1]):
            acc += M_r[i, j] * nu_dot_ref[j]
        p.tau[i] = saturated(p.inertia_scale * (acc + mq.h_r[i]), p.limit[i])
    return p.tau, x, p.sig


class ComputedTorque(RACLaw):
    """Computed torque with the reduced dynamics of ``model``.

    Parameters
    ----------
    model : MobileManipulator
        The controller's model of the robot (the plant itself, or a mismatched one).
    reference : TaskReference
        Task reference.
    gains : RACGains
        Gains of the outer RAC loop that gives ``nu_dot_ref``.
    inertia_scale : float, optional
        Factor applied to the model's M_r and h_r (1.2 = 20 % too heavy).
    torque_limit : array_like, shape (n,), optional
        Saturation in [N m].
    """

    name = "computed-torque"
    needs = KINEMATIC_QUANTITIES | DYNAMIC_QUANTITIES
    parameters = {**RACLaw.parameters, "inertia_scale": 1}
    step = staticmethod(computed_torque_step)

    def __init__(
        self,
        model: MobileManipulator,
        reference: TaskReference,
        gains: RACGains,
        inertia_scale: float = 1.0,
        torque_limit: ArrayLike | None = None,
    ) -> None:
        super().__init__(model, reference, gains, torque_limit)
        self.inertia_scale = as_positive(inertia_scale, "inertia_scale")

    def params(self) -> dict[str, Any]:
        return {**self._rac_params(), "inertia_scale": self.inertia_scale}
