"""Stability maps over a grid of two parameters, with the margin as the colour, for any law.

At each grid point ``(x, y)`` the margin is the *gain-scaling margin*: the largest factor
k (capped at ``k_max``) for which the law ``law_at(x, y, k)`` (the caller's choice of
which gains k scales) keeps the closed loop stable, found by bisection on the closed-loop
poles; 0 where the point itself is unstable. The map also keeps the growth radius
``max |z|`` of the non-structural poles. The plant is linearised once; each grid point
rebuilds only the law's linearisation (its model quantities are kept by the plant) and
the sampled loop.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mm_pin.laws.protocol import Law
from mm_pin.sensors import SensorSpec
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
) -> StabilityMap:
    """Growth radius and gain-scaling margin of ``law_at(x, y, k)`` over the grid ``xs`` x ``ys``.

    ``sensors_at(x, y)`` gives the sensor model at a grid point (default: ideal).
    """
    values = np.zeros((len(ys), len(xs)))
    margin = np.zeros_like(values)
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            spec = None if sensors_at is None else sensors_at(float(x), float(y))

            def stable_at(k: float, x: float = float(x), y: float = float(y), spec: SensorSpec | None = spec) -> bool:
                # the margin's edge is where a pole crosses |z| = 1 itself
                return closed_loop(plant, law_at(x, y, k), Ts=Ts, sensors=spec).growth_radius() < 1.0

            values[i, j] = closed_loop(plant, law_at(float(x), float(y), 1.0), Ts=Ts, sensors=spec).growth_radius()
            margin[i, j] = _scale_margin(stable_at, k_max)
    return StabilityMap(np.asarray(xs, float), np.asarray(ys, float), values, margin, x_label, y_label, title)
