"""A constant load torque on the actuators."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.disturbances.base import Disturbance, carried, per_actuator
from mm_pin.model.layout import Layout
from mm_pin.validation import FloatArray


@dataclass(frozen=True)
class ConstantLoad(Disturbance):
    """``tau_d(t) = torque`` from ``t_on`` on (before it, zero).

    Attributes
    ----------
    torque : ndarray, shape (n,)
        In [N m], actuator order.
    t_on : float
        Onset time in [s].
    """

    torque: FloatArray = field(default_factory=lambda: np.zeros(4))
    t_on: float = 0.0
    name: str = "constant"

    def __post_init__(self) -> None:
        object.__setattr__(self, "torque", per_actuator(self.torque, "ConstantLoad.torque"))

    @property
    def size(self) -> int:
        return int(self.torque.size)

    def for_layout(self, layout: Layout) -> ConstantLoad:
        if self.size == layout.n:
            return self
        return ConstantLoad(carried(self.torque, layout, "ConstantLoad.torque"), self.t_on, self.name)

    def __call__(self, t: float) -> FloatArray:
        return self.torque.copy() if t >= self.t_on else np.zeros(self.torque.size)

    def samples(self, t: ArrayLike) -> FloatArray:
        if type(self).__call__ is not ConstantLoad.__call__:  # a subclass's own __call__ decides
            return super().samples(t)
        on = np.asarray(t, dtype=np.float64).reshape(-1, 1) >= self.t_on
        return np.where(on, self.torque, 0.0)
