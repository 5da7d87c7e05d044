"""Sinusoidal vibration on each actuator (paper, section 5 and fig. 6a-b)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.disturbances.base import Disturbance, carried, from_paper_order, per_actuator
from mm_pin.errors import InvalidInputError
from mm_pin.model.layout import Layout
from mm_pin.validation import FloatArray, as_vector


@dataclass(frozen=True)
class Vibration(Disturbance):
    """``tau_d,i(t) = amplitude_i sin(omega_i t + phase_i)``, actuator order.

    Attributes
    ----------
    amplitude : ndarray, shape (n,)
        In [N m] (signed: a negative amplitude is the paper's "opposite sign").
    omega : ndarray, shape (n,)
        Angular frequencies in [rad/s].
    phase : ndarray, shape (n,)
        Phases in [rad].
    """

    amplitude: FloatArray = field(default_factory=lambda: np.zeros(4))
    omega: FloatArray = field(default_factory=lambda: np.zeros(4))
    phase: FloatArray = field(default_factory=lambda: np.zeros(4))
    name: str = "vibration"

    def __post_init__(self) -> None:
        for attr in ("amplitude", "omega", "phase"):
            object.__setattr__(self, attr, per_actuator(getattr(self, attr), f"Vibration.{attr}"))
        sizes = {self.amplitude.size, self.omega.size, self.phase.size}
        if len(sizes) != 1:
            raise InvalidInputError(
                f"Vibration's amplitude, omega and phase have {self.amplitude.size}, {self.omega.size} and "
                f"{self.phase.size} values, expected one per actuator each"
            )

    @property
    def size(self) -> int:
        return int(self.amplitude.size)

    def for_layout(self, layout: Layout) -> Vibration:
        if self.size == layout.n:
            return self
        return Vibration(
            carried(self.amplitude, layout, "Vibration.amplitude"),
            carried(self.omega, layout, "Vibration.omega"),
            carried(self.phase, layout, "Vibration.phase"),
            self.name,
        )

    @classmethod
    def paper(cls, phase_shift: FloatArray | None = None) -> Vibration:
        """The paper's vibration, as entered in the original Simulink models.

        Joint 1: 0.3 sin(20 t); joint 2: -0.3 sin(18 t + 0.5); wheel L: 2 sin(14 t);
        wheel R: -2 sin(14 t + 0.5) (frequencies in rad/s: 3.18, 2.86, 2.23 Hz).
        ``phase_shift`` (4,), actuator order, adds to the phases (for Monte Carlo).
        Another robot's layout takes it by kind (:meth:`for_layout`).
        """
        amplitude = from_paper_order([0.3, -0.3, 2.0, -2.0], "amplitude")
        omega = from_paper_order([20.0, 18.0, 14.0, 14.0], "omega")
        phase = from_paper_order([0.0, 0.5, 0.0, 0.5], "phase")
        if phase_shift is not None:
            phase = phase + as_vector(phase_shift, 4, "phase_shift")
        return cls(amplitude, omega, phase)

    def __call__(self, t: float) -> FloatArray:
        return self.amplitude * np.sin(self.omega * t + self.phase)

    def samples(self, t: ArrayLike) -> FloatArray:
        if type(self).__call__ is not Vibration.__call__:  # a subclass's own __call__ decides
            return super().samples(t)
        times = np.asarray(t, dtype=np.float64).reshape(-1, 1)
        return self.amplitude * np.sin(self.omega * times + self.phase)
