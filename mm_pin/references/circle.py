"""The paper's task: F on a circle, the tip on a concentric circle beside the platform.

Section 4 of the paper: point F moves counter-clockwise on a circle of radius 10 m
centred at the origin at 0.2 m/s (angular rate 0.02 rad/s), from (10, 0), with the
heading reference ``phi = 0.02 t + pi/2.4``; the tip "follows a specified curve track at
the right-hand side of the platform starting from (10.41, 0.35)". The paper does not give
that curve. We take the circle concentric with F's, through (10.41, 0.35), at the same
angular rate: radius ``sqrt(10.41^2 + 0.35^2) = 10.4159 m``, phase
``atan2(0.35, 10.41) = 0.0336 rad`` ahead of F. Seen from the platform it is a fixed
point 0.41 m outward and 0.35 m ahead of F, on the right of a platform driving
counter-clockwise.

Note on the heading reference: with F on the circle, the nonholonomic platform's heading
is fixed by F's velocity, ``phi = 0.02 t + pi/2 - atan(d*0.02 / v_G)``, i.e. about
``0.02 t + 1.5408`` here, not ``0.02 t + pi/2.4 = 0.02 t + 1.3090``. The paper's heading
reference is therefore not realisable together with F's path; its tiny heading gains
(Kp = 0.004, Kd = 0.001) keep it from fighting the position tasks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError
from mm_pin.references.base import PLANAR_ROWS, TaskReference, TaskSample, assemble
from mm_pin.validation import FloatArray, as_positive, as_vector


@dataclass(frozen=True)
class CircleReference(TaskReference):
    """F on a circle about the origin, tip on a concentric circle, heading at a constant rate.

    Attributes
    ----------
    radius_F : float
        Radius of F's circle in [m].
    rate : float
        Angular rate in [rad/s] (positive: counter-clockwise).
    phase_F : float
        F's polar angle at t = 0 in [rad].
    radius_E : float
        Radius of the tip's circle in [m].
    phase_E : float
        The tip's polar angle at t = 0 in [rad].
    heading0 : float
        Heading reference at t = 0 in [rad]; the heading reference is ``heading0 + rate t``.
    task_rows : tuple of str
        The task's rows (default the paper's five); rows other than those (``z_E``,
        posture rows) are held at ``held``, in their order.
    held : tuple of float
        Values of the held rows.
    """

    radius_F: float = 10.0
    rate: float = 0.02
    phase_F: float = 0.0
    radius_E: float = float(np.hypot(10.41, 0.35))
    phase_E: float = float(np.arctan2(0.35, 10.41))
    heading0: float = np.pi / 2.4
    name: str = "circle"
    task_rows: tuple[str, ...] = PLANAR_ROWS
    held: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        as_positive(self.radius_F, "radius_F")
        as_positive(self.radius_E, "radius_E")
        for field_name in ("rate", "phase_F", "phase_E", "heading0"):
            value = getattr(self, field_name)
            if not np.isfinite(value):
                raise InvalidInputError(f"CircleReference.{field_name} = {value!r}, expected a finite number")
        rows = tuple(self.task_rows)
        missing = [r for r in PLANAR_ROWS if r not in rows]
        if missing:
            raise InvalidInputError(f"CircleReference.task_rows {list(rows)} lack {missing}")
        extra = len(rows) - len(PLANAR_ROWS)
        held = tuple(float(v) for v in as_vector(list(self.held), extra, "CircleReference.held"))
        object.__setattr__(self, "task_rows", rows)
        object.__setattr__(self, "held", held)

    @property
    def rows(self) -> tuple[str, ...]:
        return self.task_rows

    @classmethod
    def through(
        cls, rows: tuple[str, ...], start: ArrayLike, rate: float = 0.02, name: str = "circle"
    ) -> CircleReference:
        """The task rotating rigidly about the origin at ``rate`` from the task position ``start``.

        F and E move on circles about the origin through their positions in ``start``, the
        heading turns at ``rate`` from its value there, and every other row is held: for
        any robot, the paper's task seen from its own start (the paper's tip circle is the
        one through (10.41, 0.35)).
        """
        p0 = as_vector(start, len(rows), "start", rows)
        at = {r: float(v) for r, v in zip(rows, p0, strict=True)}
        return cls(
            radius_F=float(np.hypot(at["x_F"], at["y_F"])),
            rate=rate,
            phase_F=float(np.arctan2(at["y_F"], at["x_F"])),
            radius_E=float(np.hypot(at["x_E"], at["y_E"])),
            phase_E=float(np.arctan2(at["y_E"], at["x_E"])),
            heading0=at["phi"],
            name=name,
            task_rows=tuple(rows),
            held=tuple(at[r] for r in rows if r not in PLANAR_ROWS),
        )

    @classmethod
    def paper(cls) -> CircleReference:
        """The paper's task (section 4; docs/parameters.md)."""
        return cls()

    def sample(self, t: float) -> TaskSample:
        w = self.rate
        aF, aE = self.phase_F + w * t, self.phase_E + w * t
        RF, RE = self.radius_F, self.radius_E
        cF, sF, cE, sE = np.cos(aF), np.sin(aF), np.cos(aE), np.sin(aE)
        position = np.array([RF * cF, RF * sF, self.heading0 + w * t, RE * cE, RE * sE])
        velocity = np.array([-RF * w * sF, RF * w * cF, w, -RE * w * sE, RE * w * cE])
        acceleration = np.array([-RF * w * w * cF, -RF * w * w * sF, 0.0, -RE * w * w * cE, -RE * w * w * sE])
        rows, held = self.task_rows, np.array(self.held)
        return TaskSample(
            assemble(rows, position, held),
            assemble(rows, velocity, held, True),
            assemble(rows, acceleration, held, True),
        )

    def samples(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        # sample()'s expressions, evaluated in the same order on arrays.
        if type(self).sample is not CircleReference.sample:  # a subclass's own sample decides
            return super().samples(t)
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        w = self.rate
        aF, aE = self.phase_F + w * t, self.phase_E + w * t
        RF, RE = self.radius_F, self.radius_E
        cF, sF, cE, sE = np.cos(aF), np.sin(aF), np.cos(aE), np.sin(aE)
        position = np.column_stack([RF * cF, RF * sF, self.heading0 + w * t, RE * cE, RE * sE])
        velocity = np.column_stack([-RF * w * sF, RF * w * cF, np.full_like(t, w), -RE * w * sE, RE * w * cE])
        zero = np.zeros_like(t)
        acceleration = np.column_stack([-RF * w * w * cF, -RF * w * w * sF, zero, -RE * w * w * cE, -RE * w * w * sE])
        rows, held = self.task_rows, np.array(self.held)
        return (
            assemble(rows, position, held),
            assemble(rows, velocity, held, True),
            assemble(rows, acceleration, held, True),
        )

    def path(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        aF, aE = self.phase_F + self.rate * t, self.phase_E + self.rate * t
        planar = np.column_stack(
            [
                self.radius_F * np.cos(aF),
                self.radius_F * np.sin(aF),
                self.heading0 + self.rate * t,
                self.radius_E * np.cos(aE),
                self.radius_E * np.sin(aE),
            ]
        )
        return assemble(self.task_rows, planar, np.array(self.held))
