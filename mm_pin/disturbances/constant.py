"""A constant load torque on the actuators."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.disturbances.base import Disturbance
from mm_pin.model.robot import ACTUATOR_NAMES
from mm_pin.validation import FloatArray, as_vector


@dataclass(frozen=True)
class ConstantLoad(Disturbance):
    """``tau_d(t) = torque`` from ``t_on`` on (before it, zero).

    Attributes
    ----------
    torque : ndarray, shape (4,)
        In [N m], actuator order.
    t_on : float
        Onset time in [s].
    """

    torque: FloatArray = field(default_factory=lambda: np.zeros(4))
    t_on: float = 0.0
    name: str = "constant"

    def __post_init__(self) -> None:
        object.__setattr__(self, "torque", as_vector(self.torque, 4, "ConstantLoad.torque", ACTUATOR_NAMES))

    def __call__(self, t: float) -> FloatArray:
        return self.torque.copy() if t >= self.t_on else np.zeros(4)

    def samples(self, t: ArrayLike) -> FloatArray:
        if type(self).__call__ is not ConstantLoad.__call__:  # a subclass's own __call__ decides
            return super().samples(t)
        on = np.asarray(t, dtype=np.float64).reshape(-1, 1) >= self.t_on
        return np.where(on, self.torque, 0.0)
