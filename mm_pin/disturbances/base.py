"""The disturbance interface: time in, torques (4,) in actuator order out.

Actuator order everywhere in mm_pin: (wheel L, wheel R, joint 1, joint 2). The paper's
section 5 lists its disturbances and diagonals in the order (joint 1, joint 2, wheel L,
wheel R); :func:`from_paper_order` converts such vectors once, where the paper's values
are loaded.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.model.robot import ACTUATOR_NAMES
from mm_pin.validation import FloatArray, as_vector

#: The paper's order of per-actuator values (section 5, PARAMETERS.md).
PAPER_ORDER: tuple[str, ...] = ("arm_joint_1", "arm_joint_2", "wheel_left", "wheel_right")


def from_paper_order(values: ArrayLike, name: str = "values") -> FloatArray:
    """Reorder a per-actuator vector from the paper's (j1, j2, wL, wR) to (wL, wR, j1, j2)."""
    v = as_vector(values, 4, name, PAPER_ORDER)
    return np.array([v[2], v[3], v[0], v[1]])


class Disturbance(ABC):
    """Base class: an additive torque disturbance ``tau_d(t)`` in [N m], actuator order."""

    #: Short identifier for tables (``"vibration"``).
    name: str = "disturbance"

    @abstractmethod
    def __call__(self, t: float) -> FloatArray:
        """Disturbance torque (4,) in [N m] at time ``t`` in [s]."""

    def samples(self, t: ArrayLike) -> FloatArray:
        """Disturbance torques (K, 4) in [N m] at the times ``t`` (K,) in [s].

        Row i is ``self(t[i])``; the package's disturbances compute all rows at once
        (the compiled loop samples a run's disturbance this way, ahead of the run: a
        disturbance must be a function of time, as its interface says, not draw random
        numbers per call). This default calls the disturbance at each time; so do the
        package's classes when a subclass overrides ``__call__`` only.
        """
        times = np.asarray(t, dtype=np.float64).reshape(-1)
        out = np.empty((times.shape[0], 4))
        for i, ti in enumerate(times.tolist()):
            out[i] = self(ti)
        return out

    def __add__(self, other: Disturbance) -> SumOfDisturbances:
        if not isinstance(other, Disturbance):
            return NotImplemented
        return SumOfDisturbances((self, other))


class NoDisturbance(Disturbance):
    """No disturbance at all."""

    name = "none"

    def __call__(self, t: float) -> FloatArray:
        return np.zeros(4)

    def samples(self, t: ArrayLike) -> FloatArray:
        if type(self).__call__ is not NoDisturbance.__call__:  # a subclass's own __call__ decides
            return super().samples(t)
        return np.zeros((np.asarray(t).reshape(-1).shape[0], 4))


class SumOfDisturbances(Disturbance):
    """The sum of several disturbances."""

    def __init__(self, parts: Sequence[Disturbance]) -> None:
        flat: list[Disturbance] = []
        for part in parts:
            flat.extend(part.parts if isinstance(part, SumOfDisturbances) else [part])
        self.parts: tuple[Disturbance, ...] = tuple(flat)
        self.name = "+".join(p.name for p in self.parts)

    def __call__(self, t: float) -> FloatArray:
        total = np.zeros(4)
        for part in self.parts:
            total += part(t)
        return total

    def samples(self, t: ArrayLike) -> FloatArray:
        if type(self).__call__ is not SumOfDisturbances.__call__:  # a subclass's own __call__ decides
            return super().samples(t)
        total = np.zeros((np.asarray(t).reshape(-1).shape[0], 4))
        for part in self.parts:
            total += part.samples(t)
        return total


__all__ = ["ACTUATOR_NAMES", "PAPER_ORDER", "Disturbance", "NoDisturbance", "SumOfDisturbances", "from_paper_order"]
