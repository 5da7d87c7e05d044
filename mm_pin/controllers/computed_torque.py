"""Computed-torque control on the reduced model: ``tau = M_r nu_dot_ref + h_r``.

The model-based baseline. With the plant's own model and no disturbance the task error
obeys ``e_ddot + Kd e_dot + Kp e = 0`` exactly (up to sampling). A mismatched model is
obtained by passing another robot (e.g. :func:`mm_pin.disturbances.with_payload`) or an
``inertia_scale`` != 1 (the model's M_r and h_r scaled by that factor, i.e. every mass
and inertia wrong by the same percentage).
"""

from __future__ import annotations

from collections.abc import Mapping

from numpy.typing import ArrayLike

from mm_pin._validation import FloatArray, as_positive
from mm_pin.controllers.base import Controller
from mm_pin.controllers.rac import RACGains, ResolvedAcceleration, check_gain_vector
from mm_pin.references.base import TaskReference
from mm_pin.robot import ACTUATOR_NAMES, MobileManipulator
from mm_pin.sensors import Measurement


class ComputedTorque(Controller):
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
    torque_limit : array_like, shape (4,), optional
        Saturation in [N m].
    """

    name = "computed-torque"

    def __init__(
        self,
        model: MobileManipulator,
        reference: TaskReference,
        gains: RACGains,
        inertia_scale: float = 1.0,
        torque_limit: ArrayLike | None = None,
    ) -> None:
        self.model = model
        self.law = ResolvedAcceleration(model, reference, gains)
        self.inertia_scale = as_positive(inertia_scale, "inertia_scale")
        self.torque_limit = (
            None
            if torque_limit is None
            else check_gain_vector(torque_limit, 4, "torque_limit", ACTUATOR_NAMES, positive=True)
        )
        self._signals: dict[str, FloatArray] = {}

    def compute(self, t: float, y: Measurement) -> FloatArray:
        nu_dot_ref, error = self.law(t, y)
        M_r, h_r = self.model.reduced_dynamics(y.q, y.nu)
        tau = self.inertia_scale * (M_r @ nu_dot_ref + h_r)
        if self.torque_limit is not None:
            tau = tau.clip(-self.torque_limit, self.torque_limit)
        self._signals = {"nu_dot_ref": nu_dot_ref, "task_error": error}
        return tau

    def signals(self) -> Mapping[str, FloatArray]:
        return self._signals
