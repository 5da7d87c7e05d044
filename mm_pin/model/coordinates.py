"""The map between the physical configuration and Pinocchio's configuration vector.

Pinocchio stores the planar root as ``(x, y, cos phi, sin phi)``, each continuous joint
(the wheels; an unbounded arm joint) as ``(cos theta, sin theta)`` and a revolute or
prismatic joint as its coordinate, in its own joint order. The physical configuration
``q`` of :mod:`mm_pin.model.layout` has one real coordinate per degree of freedom, in the
layout's order. :class:`Coordinates` holds, for each physical coordinate, where Pinocchio
keeps it: one entry (a *linear* slot) or a (cos, sin) pair (an *angle* slot), and the
permutation of the velocities. Angles read back from Pinocchio lie in (-pi, pi];
:meth:`Coordinates.unwrap` continues them from a previous configuration, as the loops do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from mm_pin.validation import FloatArray


@dataclass(frozen=True)
class Coordinates:
    """Where each physical coordinate lives in Pinocchio's q and v (module docstring).

    Attributes
    ----------
    nq_pin, nv : int
        Sizes of Pinocchio's configuration and velocity vectors.
    linear : tuple of (int, int)
        ``(physical index, Pinocchio q index)`` of the coordinates stored as themselves.
    angles : tuple of (int, int)
        ``(physical index, Pinocchio q index of the cos)`` of the coordinates stored as
        (cos, sin); the sin follows the cos.
    v_perm : tuple of int
        Pinocchio's velocity index of each physical velocity coordinate: ``v_pin[v_perm[i]] = v[i]``.
    """

    nq_pin: int
    nv: int
    linear: tuple[tuple[int, int], ...]
    angles: tuple[tuple[int, int], ...]
    v_perm: tuple[int, ...]

    @cached_property
    def _angle_rows(self) -> tuple[list[int], list[int]]:
        """Pinocchio's q indices of the angles' cos and sin (computed once; the loops unwrap at every step)."""
        return [k for _, k in self.angles], [k + 1 for _, k in self.angles]

    @property
    def nq(self) -> int:
        """Physical configuration coordinates."""
        return len(self.linear) + len(self.angles)

    def to_pin(self, q: FloatArray) -> FloatArray:
        """Physical ``q`` (nq,) to Pinocchio's configuration (nq_pin,)."""
        out = np.empty(self.nq_pin)
        for i, k in self.linear:
            out[k] = q[i]
        for i, k in self.angles:
            out[k] = np.cos(q[i])
            out[k + 1] = np.sin(q[i])
        return out

    def to_pin_rows(self, q: FloatArray) -> FloatArray:
        """:meth:`to_pin` of every row of ``q`` (N, nq): shape (N, nq_pin)."""
        out = np.empty((q.shape[0], self.nq_pin))
        for i, k in self.linear:
            out[:, k] = q[:, i]
        for i, k in self.angles:
            out[:, k] = np.cos(q[:, i])
            out[:, k + 1] = np.sin(q[:, i])
        return out

    def from_pin(self, q_pin: FloatArray) -> FloatArray:
        """Pinocchio's configuration to the physical ``q``; angles in (-pi, pi]."""
        out = np.empty(self.nq)
        for i, k in self.linear:
            out[i] = q_pin[k]
        for i, k in self.angles:
            out[i] = np.arctan2(q_pin[k + 1], q_pin[k])
        return out

    def unwrap(self, previous: list[float], q_pin: FloatArray) -> list[float]:
        """The physical configuration at ``q_pin`` with its angles continued from ``previous`` (lists of floats).

        Each angle is ``p + ((w - p + pi) mod 2 pi) - pi`` with ``w`` Pinocchio's angle in
        (-pi, pi] and ``p`` the previous value (Python's float modulo, as the compiled loop).
        """
        cos_idx, sin_idx = self._angle_rows
        wrapped = np.arctan2(q_pin.take(sin_idx), q_pin.take(cos_idx)).tolist()
        qp = q_pin.tolist()
        out = list(previous)
        for i, k in self.linear:
            out[i] = qp[k]
        pi, two_pi = math.pi, 2.0 * math.pi
        for (i, _), w in zip(self.angles, wrapped, strict=True):
            p = previous[i]
            out[i] = p + (w - p + pi) % two_pi - pi
        return out
