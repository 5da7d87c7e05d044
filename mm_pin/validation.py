"""Input checks shared by the public API (internal).

Each check returns a fresh float64 array so that callers never alias user memory, and
raises :class:`~mm_pin.errors.InvalidInputError` naming the argument, the bad value and
what was expected.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mm_pin.errors import InvalidInputError

FloatArray = NDArray[np.float64]
#: Index arrays (permutations, selections).
IntArray = NDArray[np.intp]


def as_vector(
    value: ArrayLike,
    size: int,
    name: str,
    labels: Sequence[str] | None = None,
    error: type[InvalidInputError] = InvalidInputError,
) -> FloatArray:
    """Return ``value`` as a finite float vector of shape ``(size,)``.

    Parameters
    ----------
    value : array_like
        The user's input.
    size : int
        Expected length.
    name : str
        The argument's name, used in the message.
    labels : sequence of str, optional
        Names of the entries, so that a NaN is reported by its meaning.
    error : type, optional
        Exception class raised on failure (a subclass of ``InvalidInputError``).
    """
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise error(f"{name} must be a numeric vector of length {size}, got {value!r}") from exc
    if array.shape != (size,):
        raise error(f"{name} has shape {array.shape}, expected ({size},)")
    bad = ~np.isfinite(array)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        label = f" ({labels[i]})" if labels is not None else ""
        raise error(f"{name}[{i}]{label} is {array[i]}, expected a finite number")
    return array


def as_positive(value: Any, name: str, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite float that is > 0 (or >= 0 with ``allow_zero``)."""
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a number, got {value!r}") from exc
    if not np.isfinite(number) or number < 0 or (number == 0 and not allow_zero):
        expected = ">= 0" if allow_zero else "> 0"
        raise InvalidInputError(f"{name} = {value!r}, expected a finite number {expected}")
    return number


def check_overflow(function: str, result: Any, inputs: Sequence[tuple[str, Any, int]]) -> None:
    """Raise :class:`InvalidInputError` when ``result`` is not finite although every input is.

    Parameters
    ----------
    function : str
        The computation's name, for the message (``"forward_dynamics"``).
    result : array_like or tuple of array_like
        What it returned.
    inputs : sequence of (name, value, degree)
        The inputs that can overflow it and the power they enter with (velocities enter
        the bias forces squared): the message names the one whose ``max|value|**degree``
        is largest, i.e. the one that overflowed.
    """
    parts = result if isinstance(result, tuple) else (result,)
    if all(np.all(np.isfinite(part)) for part in parts):
        return
    worst, size = "", -np.inf
    for name, value, degree in inputs:
        largest = float(np.max(np.abs(value), initial=0.0))
        score = degree * np.log10(largest) if largest > 0 else -np.inf
        if score > size:
            worst, size, peak = name, score, largest
    raise InvalidInputError(
        f"{function} overflowed (its result is not finite) for finite inputs: {worst} reaches "
        f"{peak:.3g}, far beyond any physical value; expected magnitudes that keep the result "
        f"below {np.finfo(np.float64).max:.3g}"
    )
