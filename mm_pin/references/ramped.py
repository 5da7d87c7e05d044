"""A reference that starts where the robot is, at rest, and blends into another one.

The paper's task starts the tip 0.14 m from its reference and F at the circle's speed
while the robot stands still. No drive can follow that: the RAC turns the step into a
demand of 174 N m per wheel in the first milliseconds. :class:`RampedReference` is the
same task entered smoothly:

    x_r(t) = x_b(tau(t)) + (1 - s(t / T)) (x_0 - x_b(0))

with ``s`` the quintic smooth step (``s(0) = 0``, ``s(1) = 1``, first and second
derivatives zero at both ends), ``tau`` the base reference's time run at the rate
``s(t / T)`` (so it starts at rest: ``tau' = s``) and ``x_0`` the task position of the
robot's initial state. At ``t = 0`` the reference equals the robot's task position with
zero velocity; from ``t = T`` it is the base reference delayed by ``T / 2``. Velocity and
acceleration are exact (chain rule), as the RAC needs them.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.references.base import TaskReference, TaskSample
from mm_pin.validation import FloatArray, as_positive, as_vector


def smooth_step(x: float) -> tuple[float, float, float]:
    """The quintic ``s = 10x^3 - 15x^4 + 6x^5`` on [0, 1] (0 before, 1 after), with ``s'`` and ``s''``."""
    if x <= 0.0:
        return 0.0, 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0, 0.0
    return (
        x**3 * (10.0 - 15.0 * x + 6.0 * x**2),
        30.0 * x**2 * (1.0 - x) ** 2,
        60.0 * x * (1.0 - x) * (1.0 - 2.0 * x),
    )


class RampedReference(TaskReference):
    """``base`` entered from ``start`` at rest over ``ramp_time`` seconds (module docstring).

    Parameters
    ----------
    base : TaskReference
        The task to blend into (the paper's circle).
    start : array_like, shape (n_task,)
        The task position of the robot's initial state (the base's rows), [m], [rad].
    ramp_time : float
        T in [s], > 0.
    """

    name = "ramped"

    def __init__(self, base: TaskReference, start: ArrayLike, ramp_time: float) -> None:
        self.base = base
        at_zero = base.sample(0.0).position
        self.start = as_vector(start, np.size(at_zero), "start", base.rows)
        self.ramp_time = as_positive(ramp_time, "ramp_time")
        self._offset = self.start - at_zero

    @property
    def rows(self) -> tuple[str, ...] | None:
        return self.base.rows

    def _time(self, t: float) -> tuple[float, float, float]:
        """``tau(t)``, ``tau'`` and ``tau''`` of the base's time."""
        T = self.ramp_time
        x = t / T
        if x >= 1.0:
            return t - 0.5 * T, 1.0, 0.0
        if x <= 0.0:
            return 0.0, 0.0, 0.0
        s, ds, _ = smooth_step(x)
        return T * x**4 * (2.5 - 3.0 * x + x**2), s, ds / T

    def sample(self, t: float) -> TaskSample:
        tau, rate, rate_dot = self._time(float(t))
        base = self.base.sample(tau)
        s, ds, dds = smooth_step(float(t) / self.ramp_time)
        T = self.ramp_time
        position = base.position + (1.0 - s) * self._offset
        velocity = base.velocity * rate - (ds / T) * self._offset
        acceleration = base.acceleration * rate**2 + base.velocity * rate_dot - (dds / T**2) * self._offset
        return TaskSample(np.asarray(position), np.asarray(velocity), np.asarray(acceleration))

    def path(self, t: FloatArray) -> FloatArray:
        return np.array([self.sample(float(ti)).position for ti in np.asarray(t)])
