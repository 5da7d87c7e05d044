"""The reference interface: task position, velocity and acceleration at a time.

The task of the paper's RAC (eqs. 12-16) is ``(x_F, y_F, phi, x_E, y_E)``: point F (the
arm's base on the platform) and the tip E in the world plane in [m], and the heading phi
in [rad]. A reference gives all three derivatives analytically.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from mm_pin._validation import FloatArray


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

    def path(self, t: FloatArray) -> FloatArray:
        """Reference positions at the times ``t`` (K,), shape (K, 5)."""
        return np.array([self.sample(float(ti)).position for ti in np.asarray(t)])
