"""The disturbance interface: time in, torques (n,) in actuator order out.

Actuator order everywhere in mm_pin: the wheels (L, R), then the arm joints from the base
(:class:`mm_pin.model.layout.Layout`); for the packaged robot (wheel L, wheel R, joint 1,
joint 2). The paper's section 5 lists its disturbances and diagonals in the order
(joint 1, joint 2, wheel L, wheel R); :func:`from_paper_order` converts such vectors once,
where the paper's values are loaded.

A disturbance acts on a fixed number of actuators (:attr:`Disturbance.size`). The paper's
are given for its robot's four; :meth:`Disturbance.for_layout` carries one to another
layout *by kind* (:func:`carried`): the wheels' values to the wheels, joint 1's to the
first arm joint and joint 2's to every further one.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError
from mm_pin.model.layout import Layout
from mm_pin.validation import FloatArray, as_vector

#: The paper's order of per-actuator values (section 5; docs/parameters.md).
PAPER_ORDER: tuple[str, ...] = ("arm_joint_1", "arm_joint_2", "wheel_left", "wheel_right")
#: The paper's robot's actuators (wheel L, wheel R, joint 1, joint 2): the size of the paper's values.
PAPER_ACTUATORS: tuple[str, ...] = ("wheel_left", "wheel_right", "arm_joint_1", "arm_joint_2")


def from_paper_order(values: ArrayLike, name: str = "values") -> FloatArray:
    """Reorder a per-actuator vector from the paper's (j1, j2, wL, wR) to (wL, wR, j1, j2)."""
    v = as_vector(values, 4, name, PAPER_ORDER)
    return np.array([v[2], v[3], v[0], v[1]])


def carried(values: ArrayLike, layout: Layout, name: str = "values") -> FloatArray:
    """A vector of the paper's robot's four actuators (wL, wR, j1, j2), carried to ``layout``'s actuators by kind.

    The wheels keep their values, the first arm joint takes joint 1's and every further
    arm joint joint 2's. A vector of ``layout.n`` values is returned as it is.
    """
    v = np.array(values, dtype=np.float64).reshape(-1)
    if v.size == layout.n:
        return v
    v = as_vector(v, len(PAPER_ACTUATORS), name, PAPER_ACTUATORS)
    return np.concatenate((v[:3], np.full(layout.n_arm - 1, v[3])))


def per_actuator(value: ArrayLike, name: str) -> FloatArray:
    """A finite vector of one value per actuator (its length is checked against the robot where it runs)."""
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a numeric vector, one value per actuator, got {value!r}") from exc
    if array.ndim != 1 or array.size < 1:
        raise InvalidInputError(f"{name} has shape {array.shape}, expected (n,): one value per actuator")
    return as_vector(array, array.size, name)


class Disturbance(ABC):
    """Base class: an additive torque disturbance ``tau_d(t)`` in [N m], actuator order."""

    #: Short identifier for tables (``"vibration"``).
    name: str = "disturbance"

    @property
    def size(self) -> int | None:
        """The number of actuators it acts on (None: any, as :class:`NoDisturbance`)."""
        return None

    def for_layout(self, layout: Layout) -> Disturbance:
        """This disturbance on ``layout``'s actuators: itself when it has their number (module docstring).

        Raises
        ------
        InvalidInputError
            It acts on another number of actuators than ``layout``'s and than the paper's four.
        """
        if self.size is None or self.size == layout.n:
            return self
        raise InvalidInputError(
            f"disturbance {self.name!r} acts on {self.size} actuators, expected {layout.n} "
            f"({', '.join(layout.actuator_names)})"
        )

    @abstractmethod
    def __call__(self, t: float) -> FloatArray:
        """Disturbance torque (n,) in [N m] at time ``t`` in [s]."""

    def samples(self, t: ArrayLike) -> FloatArray:
        """Disturbance torques (K, n) in [N m] at the times ``t`` (K,) in [s].

        Row i is ``self(t[i])``; the package's disturbances compute all rows at once
        (the compiled loop samples a run's disturbance this way, ahead of the run: a
        disturbance must be a function of time, as its interface says, not draw random
        numbers per call). This default calls the disturbance at each time; so do the
        package's classes when a subclass overrides ``__call__`` only.
        """
        times = np.asarray(t, dtype=np.float64).reshape(-1)
        rows = [np.asarray(self(ti), dtype=np.float64) for ti in times.tolist()]
        return np.array(rows).reshape(times.shape[0], -1) if rows else np.zeros((0, self.size or 0))

    def __add__(self, other: Disturbance) -> SumOfDisturbances:
        if not isinstance(other, Disturbance):
            return NotImplemented
        return SumOfDisturbances((self, other))


class NoDisturbance(Disturbance):
    """No disturbance at all, on any number of actuators (``n``: 4, the paper's, until sized by :meth:`for_layout`)."""

    name = "none"

    def __init__(self, n: int | None = None) -> None:
        self.n = n

    @property
    def size(self) -> int | None:
        return self.n

    def for_layout(self, layout: Layout) -> Disturbance:
        return self if self.n == layout.n else NoDisturbance(layout.n)

    def __call__(self, t: float) -> FloatArray:
        return np.zeros(4 if self.n is None else self.n)

    def samples(self, t: ArrayLike) -> FloatArray:
        if type(self).__call__ is not NoDisturbance.__call__:  # a subclass's own __call__ decides
            return super().samples(t)
        return np.zeros((np.asarray(t).reshape(-1).shape[0], 4 if self.n is None else self.n))


class SumOfDisturbances(Disturbance):
    """The sum of several disturbances."""

    def __init__(self, parts: Sequence[Disturbance]) -> None:
        flat: list[Disturbance] = []
        for part in parts:
            flat.extend(part.parts if isinstance(part, SumOfDisturbances) else [part])
        self.parts: tuple[Disturbance, ...] = tuple(flat)
        self.name = "+".join(p.name for p in self.parts)
        sizes = {p.size for p in self.parts if p.size is not None}
        if len(sizes) > 1:
            raise InvalidInputError(f"disturbances {self.name!r} act on different numbers of actuators {sorted(sizes)}")
        self._size = sizes.pop() if sizes else None

    @property
    def size(self) -> int | None:
        return self._size

    def for_layout(self, layout: Layout) -> Disturbance:
        if self.size is None or self.size == layout.n:
            return self
        return SumOfDisturbances([p.for_layout(layout) for p in self.parts])

    def __call__(self, t: float) -> FloatArray:
        total = np.zeros(4 if self._size is None else self._size)
        for part in self.parts:
            total += part(t)
        return total

    def samples(self, t: ArrayLike) -> FloatArray:
        if type(self).__call__ is not SumOfDisturbances.__call__:  # a subclass's own __call__ decides
            return super().samples(t)
        total = np.zeros((np.asarray(t).reshape(-1).shape[0], 4 if self._size is None else self._size))
        for part in self.parts:
            total += part.samples(t)
        return total


__all__ = [
    "PAPER_ACTUATORS",
    "PAPER_ORDER",
    "Disturbance",
    "NoDisturbance",
    "SumOfDisturbances",
    "carried",
    "from_paper_order",
    "per_actuator",
]
