"""What the controller sees: the measurement record and sensor models.

The simulator hands the sensors the true plant sample at each control instant; a sensor
model turns it into what a real controller would read. :class:`IdealSensors` passes the
truth through unchanged.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

from mm_pin._validation import FloatArray


@dataclass(frozen=True)
class Measurement:
    """A sample of the robot's state, true or as measured.

    Attributes
    ----------
    t : float
        Time in [s].
    q : ndarray, shape (7,)
        Physical configuration (x, y, phi, theta_L, theta_R, theta_1, theta_2), [m], [rad].
    nu : ndarray, shape (4,)
        Reduced velocity in [rad/s], actuator order.
    nu_dot : ndarray, shape (4,)
        Reduced acceleration in [rad/s^2] just before ``t`` (produced by the torque held
        over the previous period).
    tau : ndarray, shape (4,)
        Actuator torque in [N m] applied just before ``t`` (what a current sensor reads).
    """

    t: float
    q: FloatArray
    nu: FloatArray
    nu_dot: FloatArray
    tau: FloatArray


class Sensors(ABC):
    """Base class of sensor models: truth in, measurement out, once per control period."""

    def reset(self) -> None:
        """Clear internal state (delay lines, filters, noise generators) before a run."""

    @abstractmethod
    def measure(self, truth: Measurement) -> Measurement:
        """Return what the controller reads at ``truth.t``."""


class IdealSensors(Sensors):
    """Perfect, instantaneous sensors: the controller reads the truth."""

    def measure(self, truth: Measurement) -> Measurement:
        return truth
