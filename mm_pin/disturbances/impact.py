"""Impact pulses on each actuator (paper, section 5 and fig. 6c)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.disturbances.base import Disturbance, carried, from_paper_order, per_actuator
from mm_pin.errors import InvalidInputError
from mm_pin.model.layout import Layout
from mm_pin.validation import FloatArray, as_positive


@dataclass(frozen=True)
class Impact(Disturbance):
    """A pulse of ``+A`` for ``width`` seconds then ``-A/2`` for ``width`` seconds.

    Attributes
    ----------
    amplitude : ndarray, shape (n,)
        Pulse height A in [N m], actuator order.
    start : ndarray, shape (n,)
        Onset time of each actuator's pulse in [s].
    width : float
        Duration of each half of the pulse in [s].
    """

    amplitude: FloatArray = field(default_factory=lambda: np.zeros(4))
    start: FloatArray = field(default_factory=lambda: np.zeros(4))
    width: float = 0.3
    name: str = "impact"

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", per_actuator(self.amplitude, "Impact.amplitude"))
        object.__setattr__(self, "start", per_actuator(self.start, "Impact.start"))
        object.__setattr__(self, "width", as_positive(self.width, "Impact.width"))
        if self.amplitude.size != self.start.size:
            raise InvalidInputError(
                f"Impact's amplitude and start have {self.amplitude.size} and {self.start.size} values, "
                "expected one per actuator each"
            )

    @property
    def size(self) -> int:
        return int(self.amplitude.size)

    def for_layout(self, layout: Layout) -> Impact:
        if self.size == layout.n:
            return self
        amplitude = carried(self.amplitude, layout, "Impact.amplitude")
        return Impact(amplitude, carried(self.start, layout, "Impact.start"), self.width, self.name)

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
