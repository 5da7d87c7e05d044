"""The reference interface: task position, velocity and acceleration at a time.

The task of the paper's RAC (eqs. 12-16) is ``(x_F, y_F, phi, x_E, y_E)``: point F (the
arm's base on the platform) and the tip E in the world plane in [m], and the heading phi
in [rad]. A reference gives all three derivatives analytically.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.validation import FloatArray


@dataclass(frozen=True)
class TaskSample:
    """Reference of the task (x_F, y_F, phi, x_E, y_E) at one time.

    Attributes
    ----------
    position : ndarray, shape (5,)
        In [m] and [rad].
    velocity : ndarray, shape (5,)
        In [m/s] and [rad/s].
    acceleration : ndarray, shape (5,)
        In [m/s^2] and [rad/s^2].
    """

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray


class TaskReference(ABC):
    """Base class of task references."""

    #: Short identifier for tables.
    name: str = "reference"

    @abstractmethod
    def sample(self, t: float) -> TaskSample:
        """The reference at time ``t`` in [s]."""

    def samples(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Positions, velocities and accelerations (K, 5) each at the times ``t`` (K,).

        Row i is ``self.sample(t[i])``; the circle computes all rows at once (the compiled
        loop samples a run's reference this way, ahead of the run: a reference must be a
        function of time). This default samples each time; so does the circle when a
        subclass overrides ``sample`` only.
        """
        times = np.asarray(t, dtype=np.float64).reshape(-1).tolist()
        out = np.empty((3, len(times), 5))
        for i, ti in enumerate(times):
            ref = self.sample(ti)
            out[0, i], out[1, i], out[2, i] = ref.position, ref.velocity, ref.acceleration
        return out[0], out[1], out[2]

    def path(self, t: FloatArray) -> FloatArray:
        """Reference positions at the times ``t`` (K,), shape (K, 5)."""
        return np.array([self.sample(float(ti)).position for ti in np.asarray(t)])
