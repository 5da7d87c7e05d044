"""Stability maps over a grid of two parameters, with the margin as the colour, for any law.

At each grid point ``(x, y)`` the margin is the *gain-scaling margin*: the largest factor
k (capped at ``k_max``) for which the law ``law_at(x, y, k)`` (the caller's choice of
which gains k scales) keeps the closed loop stable, found by bisection on the closed-loop
poles; 0 where the point itself is unstable. The map also keeps the growth radius
``max |z|`` of the non-structural poles. The plant is linearised once; each grid point
rebuilds only the law's linearisation (its model quantities and the sampled plant are
kept by the plant; the law's step is compiled once and differenced compiled) and the
sampled loop. ``workers > 1`` computes the rows in that many forked processes, with the
same numbers as one.
"""

from __future__ import annotations

import contextlib
import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from mm_pin.errors import InvalidInputError
from mm_pin.laws.protocol import Law
from mm_pin.sensors import SensorSpec
from mm_pin.sim.native import law_mode
from mm_pin.stability.linearise import LinearPlant, closed_loop
from mm_pin.stability.poles import POLE_TOL
from mm_pin.validation import FloatArray

#: Actuator groups of the maps (indices in actuator order).
GROUPS: dict[str, tuple[int, ...]] = {"wheels": (0, 1), "joints": (2, 3)}


@dataclass(frozen=True)
class StabilityMap:
    """Growth radius over a grid: ``values[i, j]`` at ``(x[j], y[i])``.

    Attributes
    ----------
    x, y : ndarray
        Grid axes.
    values : ndarray, shape (len(y), len(x))
        ``max |z|`` of the non-structural poles (< 1: stable).
    margin : ndarray, shape (len(y), len(x))
        Gain-scaling margin (> 1 stable with margin; 0 unstable).
    x_label, y_label : str
        Axis meanings with units.
    title : str
        What was mapped.
    """

    x: FloatArray
    y: FloatArray
    values: FloatArray
    margin: FloatArray
    x_label: str
    y_label: str
    title: str

    def stable_fraction(self) -> float:
        """Share of the grid where the loop is stable (growth radius below ``1 - POLE_TOL``)."""
        return float(np.mean(self.values < 1.0 - POLE_TOL))


def _scale_margin(stable_at: Callable[[float], bool], k_max: float, steps: int = 12) -> float:
    if not stable_at(1.0):
        return 0.0
    if stable_at(k_max):
        return k_max
    lo, hi = 1.0, k_max
    for _ in range(steps):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable_at(mid) else (lo, mid)
    return float(lo)


def stability_map(
    plant: LinearPlant,
    law_at: Callable[[float, float, float], Law],
    xs: FloatArray,
    ys: FloatArray,
    *,
    sensors_at: Callable[[float, float], SensorSpec | None] | None = None,
    Ts: float | None = None,
    k_max: float = 10.0,
    x_label: str = "x",
    y_label: str = "y",
    title: str = "gain-scaling margin",
    workers: int = 1,
) -> StabilityMap:
    """Growth radius and gain-scaling margin of ``law_at(x, y, k)`` over the grid ``xs`` x ``ys``.

    ``sensors_at(x, y)`` gives the sensor model at a grid point (default: ideal).
    ``workers`` rows are computed at once in forked processes (the callables are inherited,
    not pickled, so closures are fine); the result is the same as with one. As with any
    fork, a process that runs other threads at that moment (a meshcat server, a Dask
    client) should map with ``workers = 1``.

    Raises
    ------
    InvalidInputError
        ``workers`` is not an integer >= 1, or is > 1 where processes cannot be forked.
    """
    if not isinstance(workers, int | np.integer) or isinstance(workers, bool) or workers < 1:
        raise InvalidInputError(f"workers = {workers!r}, expected an integer >= 1")
    if workers > 1 and "fork" not in multiprocessing.get_all_start_methods():
        raise InvalidInputError(f"workers = {workers}: this platform cannot fork processes; use workers = 1")
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    if xs.size and ys.size:  # the law's step compiled (or loaded) once: every linearisation then differences it
        first = law_at(float(xs[0]), float(ys[0]), 1.0)
        with contextlib.suppress(InvalidInputError):  # jit = True and numba missing or failing: plain differences
            law_mode(first, first.spec_for(plant.layout))

    def row(i: int) -> tuple[FloatArray, FloatArray]:
        y = float(ys[i])
        values, margin = np.zeros(xs.size), np.zeros(xs.size)
        for j, x in enumerate(xs):
            spec = None if sensors_at is None else sensors_at(float(x), y)

            def stable_at(k: float, x: float = float(x), spec: SensorSpec | None = spec) -> bool:
                # the margin's edge is where a pole crosses |z| = 1 itself
                return closed_loop(plant, law_at(x, y, k), Ts=Ts, sensors=spec).growth_radius() < 1.0

            values[j] = closed_loop(plant, law_at(float(x), y, 1.0), Ts=Ts, sensors=spec).growth_radius()
            margin[j] = _scale_margin(stable_at, k_max)
        return values, margin

    if workers == 1 or ys.size < 2:
        rows = [row(i) for i in range(ys.size)]
    else:
        context = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(min(workers, ys.size), context, initializer=_adopt, initargs=(row,)) as pool:
            try:
                rows = list(pool.map(_run_row, range(ys.size)))
            except BaseException:
                pool.shutdown(wait=True, cancel_futures=True)  # the rows not started are not computed
                raise
    values = np.array([r[0] for r in rows]).reshape(ys.size, xs.size)
    margin = np.array([r[1] for r in rows]).reshape(ys.size, xs.size)
    return StabilityMap(xs, ys, values, margin, x_label, y_label, title)


#: The row function of the map a forked worker process computes (set once in that process, by the pool's initializer).
_ROW: list[Callable[[int], tuple[FloatArray, FloatArray]]] = []


def _adopt(row: Callable[[int], tuple[FloatArray, FloatArray]]) -> None:
    _ROW[:] = [row]


def _run_row(i: int) -> tuple[FloatArray, FloatArray]:
    return _ROW[0](i)
