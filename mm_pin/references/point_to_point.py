"""Point-to-point task: a minimum-jerk (quintic) move of every task coordinate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError
from mm_pin.references.base import PLANAR_ROWS, TaskReference, TaskSample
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
    start, goal : ndarray, shape (n_task,)
        Task at the ends, [m] and [rad].
    duration : float
        Time of the move in [s].
    task_rows : tuple of str, optional
        The task's rows (default: the paper's five when start has five values, else any).
    """

    start: FloatArray
    goal: FloatArray
    duration: float
    name: str = "point-to-point"
    task_rows: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        size = len(self.task_rows) if self.task_rows else int(np.size(self.start))
        if size < 1:
            raise InvalidInputError("start has no values, expected one per task row")
        labels = self.task_rows or (PLANAR_ROWS if size == len(PLANAR_ROWS) else None)
        object.__setattr__(self, "start", as_vector(self.start, size, "start", labels))
        object.__setattr__(self, "goal", as_vector(self.goal, size, "goal", labels))
        object.__setattr__(self, "duration", as_positive(self.duration, "duration"))
        object.__setattr__(self, "task_rows", None if self.task_rows is None else tuple(self.task_rows))

    @property
    def rows(self) -> tuple[str, ...] | None:
        if self.task_rows is not None:
            return self.task_rows
        return PLANAR_ROWS if self.start.size == len(PLANAR_ROWS) else None

    def sample(self, t: float) -> TaskSample:
        T = self.duration
        u = min(max(t / T, 0.0), 1.0)
        s = u**3 * (10 - 15 * u + 6 * u * u)
        ds = 30 * u * u * (1 - u) ** 2 / T if 0.0 < u < 1.0 else 0.0
        dds = 60 * u * (1 - u) * (1 - 2 * u) / T**2 if 0.0 < u < 1.0 else 0.0
        delta = self.goal - self.start
        return TaskSample(self.start + s * delta, ds * delta, dds * delta)

    def samples(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        # sample()'s expressions, evaluated in the same order on arrays (one call per chunk of a run).
        if type(self).sample is not PointToPointReference.sample:  # a subclass's own sample decides
            return super().samples(t)
        T = self.duration
        u = np.minimum(np.maximum(np.asarray(t, dtype=np.float64).reshape(-1) / T, 0.0), 1.0)
        inside = (u > 0.0) & (u < 1.0)
        s = u**3 * (10 - 15 * u + 6 * u * u)
        ds = np.where(inside, 30 * u * u * (1 - u) ** 2 / T, 0.0)
        dds = np.where(inside, 60 * u * (1 - u) * (1 - 2 * u) / T**2, 0.0)
        delta = self.goal - self.start
        return self.start + s[:, None] * delta, ds[:, None] * delta, dds[:, None] * delta
