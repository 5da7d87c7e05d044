"""Impact pulses on each actuator (paper, section 5 and fig. 6c)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.disturbances.base import Disturbance, from_paper_order
from mm_pin.model.robot import ACTUATOR_NAMES
from mm_pin.validation import FloatArray, as_positive, as_vector


@dataclass(frozen=True)
class Impact(Disturbance):
    """A pulse of ``+A`` for ``width`` seconds then ``-A/2`` for ``width`` seconds.

    Attributes
    ----------
    amplitude : ndarray, shape (4,)
        Pulse height A in [N m], actuator order.
    start : ndarray, shape (4,)
        Onset time of each actuator's pulse in [s].
    width : float
        Duration of each half of the pulse in [s].
    """

    amplitude: FloatArray = field(default_factory=lambda: np.zeros(4))
    start: FloatArray = field(default_factory=lambda: np.zeros(4))
    width: float = 0.3
    name: str = "impact"

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", as_vector(self.amplitude, 4, "Impact.amplitude", ACTUATOR_NAMES))
        object.__setattr__(self, "start", as_vector(self.start, 4, "Impact.start", ACTUATOR_NAMES))
        object.__setattr__(self, "width", as_positive(self.width, "Impact.width"))

    @classmethod
    def paper(cls) -> Impact:
        """A = 0.9 N m at the joints and 5 N m at the wheels, at 8.5 s (joint 1),
        9.5 s (joint 2), 10 s (wheel L) and 11 s (wheel R), halves of 0.3 s."""
        return cls(
            amplitude=from_paper_order([0.9, 0.9, 5.0, 5.0], "amplitude"),
            start=from_paper_order([8.5, 9.5, 10.0, 11.0], "start"),
        )

    def __call__(self, t: float) -> FloatArray:
        return self._at(t - self.start)

    def samples(self, t: ArrayLike) -> FloatArray:
        if type(self).__call__ is not Impact.__call__:  # a subclass's own __call__ decides
            return super().samples(t)
        return self._at(np.asarray(t, dtype=np.float64).reshape(-1, 1) - self.start)

    def _at(self, u: FloatArray) -> FloatArray:
        """The pulse at times ``u`` since each actuator's onset."""
        w = self.width
        return np.where(
            (u >= 0) & (u < w), self.amplitude, np.where((u >= w) & (u < 2 * w), -0.5 * self.amplitude, 0.0)
        )
