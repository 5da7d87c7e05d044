"""A straight-line task: F at constant speed along a line, the tip at a fixed offset."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mm_pin.references.base import TaskReference, TaskSample
from mm_pin.validation import FloatArray, as_vector


@dataclass(frozen=True)
class LineReference(TaskReference):
    """F moves from ``start`` along ``direction`` at ``speed``; heading along the line.

    The tip reference is F plus ``tip_offset`` expressed in the line's frame (x along the
    line, y to its left), so it moves rigidly with F.

    Attributes
    ----------
    start : ndarray, shape (2,)
        F at t = 0 in [m].
    direction : float
        Direction of the line in [rad]; also the heading reference.
    speed : float
        Speed of F in [m/s] (may be zero or negative).
    tip_offset : ndarray, shape (2,)
        Tip relative to F in the line's frame, in [m].
    """

    start: FloatArray = field(default_factory=lambda: np.zeros(2))
    direction: float = 0.0
    speed: float = 0.2
    tip_offset: FloatArray = field(default_factory=lambda: np.array([0.35, -0.4]))
    name: str = "line"

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", as_vector(self.start, 2, "LineReference.start"))
        object.__setattr__(self, "tip_offset", as_vector(self.tip_offset, 2, "LineReference.tip_offset"))
        as_vector([self.direction, self.speed], 2, "LineReference (direction, speed)")

    def sample(self, t: float) -> TaskSample:
        c, s = np.cos(self.direction), np.sin(self.direction)
        F = self.start + self.speed * t * np.array([c, s])
        ox, oy = self.tip_offset
        E = F + np.array([c * ox - s * oy, s * ox + c * oy])
        v = self.speed * np.array([c, s])
        position = np.array([F[0], F[1], self.direction, E[0], E[1]])
        velocity = np.array([v[0], v[1], 0.0, v[0], v[1]])
        return TaskSample(position, velocity, np.zeros(5))
