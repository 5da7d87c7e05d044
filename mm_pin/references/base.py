"""The reference interface: task position, velocity and acceleration at a time.

The task of the paper's RAC (eqs. 12-16) is ``(x_F, y_F, phi, x_E, y_E)``: point F (the
arm's base on the platform) and the tip E in the world plane in [m], and the heading phi
in [rad]. Another robot's task may hold more rows (``z_E`` for a spatial arm, posture
rows: :class:`mm_pin.model.layout.TaskSpec`); a reference says which rows it gives
(:attr:`TaskReference.rows`) and gives all three derivatives analytically.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.model.layout import TaskSpec
from mm_pin.validation import FloatArray

#: The paper's task rows, what a reference gives unless it says otherwise.
PLANAR_ROWS: tuple[str, ...] = TaskSpec.planar().rows


@dataclass(frozen=True)
class TaskSample:
    """Reference of the task (rows :attr:`TaskReference.rows`) at one time.

    Attributes
    ----------
    position : ndarray, shape (n_task,)
        In [m] and [rad].
    velocity : ndarray, shape (n_task,)
        In [m/s] and [rad/s].
    acceleration : ndarray, shape (n_task,)
        In [m/s^2] and [rad/s^2].
    """

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray


class TaskReference(ABC):
    """Base class of task references."""

    #: Short identifier for tables.
    name: str = "reference"

    @property
    def rows(self) -> tuple[str, ...] | None:
        """The task rows it gives, in order (None: any task of its size). Default: the paper's."""
        return PLANAR_ROWS

    @abstractmethod
    def sample(self, t: float) -> TaskSample:
        """The reference at time ``t`` in [s]."""

    def samples(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Positions, velocities and accelerations (K, n_task) each at the times ``t`` (K,).

        Row i is ``self.sample(t[i])``; the circle computes all rows at once (the compiled
        loop samples a run's reference this way, ahead of the run: a reference must be a
        function of time). This default samples each time; so does the circle when a
        subclass overrides ``sample`` only.
        """
        times = np.asarray(t, dtype=np.float64).reshape(-1).tolist()
        out = None
        for i, ti in enumerate(times):
            ref = self.sample(ti)
            if out is None:
                out = np.empty((3, len(times), np.size(ref.position)))
            out[0, i], out[1, i], out[2, i] = ref.position, ref.velocity, ref.acceleration
        if out is None:
            out = np.empty((3, 0, len(self.rows or PLANAR_ROWS)))
        return out[0], out[1], out[2]

    def path(self, t: FloatArray) -> FloatArray:
        """Reference positions at the times ``t`` (K,), shape (K, n_task)."""
        return np.array([self.sample(float(ti)).position for ti in np.asarray(t)])


def assemble(rows: tuple[str, ...], planar: FloatArray, held: FloatArray, zero: bool = False) -> FloatArray:
    """The task vector of ``rows`` from the paper's five rows ``planar`` (..., 5) and the other rows' ``held`` values.

    Rows outside the paper's five (``z_E``, posture rows) take ``held`` in their order of
    appearance, or zero (``zero``: their velocity and acceleration, for rows held constant).
    """
    if rows == PLANAR_ROWS:
        return planar
    planar = np.asarray(planar)
    out = np.empty((*planar.shape[:-1], len(rows)))
    k = 0
    for i, row in enumerate(rows):
        if row in PLANAR_ROWS:
            out[..., i] = planar[..., PLANAR_ROWS.index(row)]
        else:
            out[..., i] = 0.0 if zero else held[k]
            k += 1
    return out
