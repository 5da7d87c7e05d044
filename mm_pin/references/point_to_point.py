"""Point-to-point task: a minimum-jerk (quintic) move of every task coordinate."""

from __future__ import annotations

from dataclasses import dataclass

from mm_pin.model.robot import TASK_NAMES
from mm_pin.references.base import TaskReference, TaskSample
from mm_pin.validation import FloatArray, as_positive, as_vector


@dataclass(frozen=True)
class PointToPointReference(TaskReference):
    """Move the task from ``start`` to ``goal`` in ``duration`` seconds, then hold.

    Each coordinate follows ``start + (goal - start) s(t / duration)`` with the
    minimum-jerk profile ``s(u) = 10 u^3 - 15 u^4 + 6 u^5`` (zero velocity and
    acceleration at both ends). Choose start and goal consistent with the platform's
    nonholonomy (F cannot move sideways): the heading should point along F's motion.

    Attributes
    ----------
    start, goal : ndarray, shape (5,)
        Task (x_F, y_F, phi, x_E, y_E) at the ends, [m] and [rad].
    duration : float
        Time of the move in [s].
    """

    start: FloatArray
    goal: FloatArray
    duration: float
    name: str = "point-to-point"

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", as_vector(self.start, 5, "start", TASK_NAMES))
        object.__setattr__(self, "goal", as_vector(self.goal, 5, "goal", TASK_NAMES))
        object.__setattr__(self, "duration", as_positive(self.duration, "duration"))

    def sample(self, t: float) -> TaskSample:
        T = self.duration
        u = min(max(t / T, 0.0), 1.0)
        s = u**3 * (10 - 15 * u + 6 * u * u)
        ds = 30 * u * u * (1 - u) ** 2 / T if 0.0 < u < 1.0 else 0.0
        dds = 60 * u * (1 - u) * (1 - 2 * u) / T**2 if 0.0 < u < 1.0 else 0.0
        delta = self.goal - self.start
        return TaskSample(self.start + s * delta, ds * delta, dds * delta)
