"""What the drives can deliver: a torque limit and a torque-speed line per actuator.

Each actuator is a DC drive with a current limit and a supply voltage: at rest it delivers
up to ``effort`` either way; at full voltage its torque falls linearly with speed, through
zero at the no-load speed ``speed`` (and brakes beyond it, as a motor whose back-EMF exceeds
the supply does); the current limit caps it at ``effort`` both ways:

    hi = effort * clip(1 - nu / speed, -1, 1),    lo = -effort * clip(1 + nu / speed, -1, 1)

so a drive cannot push its joint beyond ``speed``, and one driven past it brakes. The values come from the URDF's
``<limit effort velocity>`` (:meth:`ActuatorLimits.from_robot`); the packaged robot's
are stated in its URDF and README. The simulator applies this clip to the law's torque at
every control instant, on both loops (``csrc/closed_loop.cpp`` holds the same formula:
the plant's loop is the one accepted pair); what is applied is what the current sensor
measures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError
from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import FloatArray

__all__ = ["ActuatorLimits"]


@dataclass(frozen=True)
class ActuatorLimits:
    """Torque limits and no-load speeds of the drives, actuator order.

    Attributes
    ----------
    effort : ndarray, shape (n,)
        Peak torque in [N m], > 0 (inf: unlimited).
    speed : ndarray, shape (n,)
        No-load speed in [rad/s], > 0 (inf: no torque-speed line).
    names : tuple of str, optional
        The actuators' names, for messages (default: their indices).
    """

    effort: FloatArray
    speed: FloatArray
    names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        names = self.names
        if names is None and np.size(self.effort) == 0:
            raise InvalidInputError("actuator effort is empty, expected one value per actuator")
        expected = len(names) if names is not None else np.size(self.effort)
        for name in ("effort", "speed"):
            value = np.array(getattr(self, name), dtype=np.float64).reshape(-1)
            value[value > 1e300] = np.inf  # Pinocchio's "no limit"
            if value.size != expected:
                raise InvalidInputError(
                    f"actuator {name} has {value.size} values, expected {expected}"
                    + (f" ({', '.join(names)})" if names is not None else " (one per actuator, as many as effort)")
                )
            bad = [i for i, v in enumerate(value.tolist()) if not v > 0]
            if bad:
                which = ", ".join(
                    f"{name}[{i}]" + (f" ({names[i]})" if names is not None else "") + f" = {value[i]:g}" for i in bad
                )
                raise InvalidInputError(f"actuator {which}, expected > 0 (inf for none)")
            object.__setattr__(self, name, value)
        if names is not None:
            object.__setattr__(self, "names", tuple(names))

    @classmethod
    def from_robot(cls, robot: MobileManipulator) -> ActuatorLimits:
        """The URDF's ``effort`` and ``velocity`` of the actuated joints."""
        return cls(robot.effort_limits, robot.velocity_limits, robot.layout.actuator_names)

    def bounds(self, nu: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The least and the largest torque (n,) each in [N m] the drives give at the speeds ``nu`` (n,)."""
        w = np.asarray(nu, dtype=np.float64) / self.speed
        hi = self.effort * np.minimum(1.0, np.maximum(-1.0, 1.0 - w))
        lo = -self.effort * np.minimum(1.0, np.maximum(-1.0, 1.0 + w))
        return lo, hi

    def apply(self, tau: FloatArray, nu: ArrayLike) -> FloatArray:
        """``tau`` clipped to :meth:`bounds` at ``nu``, shape (n,)."""
        lo, hi = self.bounds(nu)
        return np.minimum(np.maximum(tau, lo), hi)
