"""Stability maps over a grid of two parameters, with the margin as the colour.

At each grid point the margin is the *gain-scaling margin* of the mapped actuator
group: the largest factor k (capped at ``k_max``) by which that group's estimator gains
(IN, or IN_P and IN_I) can be multiplied with the closed loop staying stable, found by
bisection on the closed-loop poles; 0 where the point itself is unstable. The map also
keeps the growth radius ``max |z|`` of the non-structural poles. Each map linearises
the plant once and rebuilds only the sampled loop per grid point.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mm_pin._validation import FloatArray
from mm_pin.errors import InvalidInputError
from mm_pin.scenarios import GainSet
from mm_pin.sensors import SensorSpec
from mm_pin.stability.linearise import LinearPlant, closed_loop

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
        Gain-scaling margin of the group (> 1 stable with margin; 0 unstable).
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
        """Share of the grid where the loop is stable."""
        return float(np.mean(self.values < 1.0))


def _group(group: str) -> tuple[int, ...]:
    if group not in GROUPS:
        raise InvalidInputError(f"unknown actuator group {group!r}; choose from {sorted(GROUPS)}")
    return GROUPS[group]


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


def inertia_filter_map(
    plant: LinearPlant,
    gains: GainSet,
    group: str,
    ratios: FloatArray,
    cutoffs_hz: FloatArray,
    law: str = "rac-afc",
    Ts: float = 1e-3,
    k_max: float = 10.0,
) -> StabilityMap:
    """Map over (IN / true inertia of the group, estimator filter cut-off).

    IN of the group's actuators is ``ratio * diag(M_r)``; the other actuators keep
    ``gains``. The filter is :class:`SensorSpec`'s first-order filter on both AFC
    measurements; a cut-off of ``inf`` means no filter.
    """
    idx = _group(group)
    D = np.diag(plant.M_r)
    values = np.zeros((len(cutoffs_hz), len(ratios)))
    margin = np.zeros_like(values)
    for i, fc in enumerate(cutoffs_hz):
        spec = SensorSpec(filter_cutoff_hz=None if not np.isfinite(fc) else float(fc))
        for j, ratio in enumerate(ratios):

            def gains_at(k: float, ratio: float = ratio) -> GainSet:
                IN = np.array(gains.IN, dtype=float)
                IN[list(idx)] = k * ratio * D[list(idx)]
                return dataclasses.replace(gains, IN=IN, IN_P=IN)

            values[i, j] = closed_loop(plant, law, gains_at(1.0), Ts, spec).growth_radius()

            def stable_at(k: float, spec: SensorSpec = spec, gains_at: Callable[[float], GainSet] = gains_at) -> bool:
                return closed_loop(plant, law, gains_at(k), Ts, spec).is_stable()

            margin[i, j] = _scale_margin(stable_at, k_max)
    return StabilityMap(
        np.asarray(ratios, float),
        np.asarray(cutoffs_hz, float),
        values,
        margin,
        f"IN / diag(M_r) of the {group}",
        "filter cut-off [Hz]",
        f"{law}: gain-scaling margin, {group}",
    )


def piafc_map(
    plant: LinearPlant,
    gains: GainSet,
    group: str,
    IN_P_ratios: FloatArray,
    IN_I_values: FloatArray,
    Ts: float = 1e-3,
    sensors: SensorSpec | None = None,
    k_max: float = 10.0,
) -> StabilityMap:
    """Map over (IN_P / true inertia, IN_I) of one actuator group for RAC-PIAFC."""
    idx = list(_group(group))
    D = np.diag(plant.M_r)
    values = np.zeros((len(IN_I_values), len(IN_P_ratios)))
    margin = np.zeros_like(values)
    for i, k_i in enumerate(IN_I_values):
        for j, ratio in enumerate(IN_P_ratios):

            def gains_at(k: float, ratio: float = ratio, k_i: float = k_i) -> GainSet:
                IN_P = np.array(gains.IN_P, dtype=float)
                IN_I = np.array(gains.IN_I, dtype=float)
                IN_P[idx] = k * ratio * D[idx]
                IN_I[idx] = k * k_i
                return dataclasses.replace(gains, IN_P=IN_P, IN_I=IN_I)

            values[i, j] = closed_loop(plant, "rac-piafc", gains_at(1.0), Ts, sensors).growth_radius()
            margin[i, j] = _scale_margin(
                lambda k: closed_loop(plant, "rac-piafc", gains_at(k), Ts, sensors).is_stable(), k_max
            )
    return StabilityMap(
        np.asarray(IN_P_ratios, float),
        np.asarray(IN_I_values, float),
        values,
        margin,
        f"IN_P / diag(M_r) of the {group}",
        "IN_I [kg m^2/s]",
        f"rac-piafc: gain-scaling margin, {group}",
    )
