"""Stability maps: (IN / true inertia, filter cut-off) and (IN_P, IN_I), per actuator group.

RAC-AFC / RAC-PIAFC linearised on the paper's circle; the colour is the gain-scaling
margin of the group (see mm_pin.stability.maps), the red line the stability boundary,
the paper's and our tuned gains are marked. Writes PNGs.

    python analysis/stability_map.py [--out out/maps] [--quick] [--workers K]
"""

from __future__ import annotations

import argparse

import matplotlib.pyplot as plt
import numpy as np

from mm_pin.errors import MMPinError
from mm_pin.experiments.scenarios import PAPER_GAINS, TUNED_GAINS, paper_reference
from mm_pin.experiments.sweep import default_workers
from mm_pin.laws import RACAFC, RACPIAFC
from mm_pin.model.robot import MobileManipulator
from mm_pin.sensors import SensorSpec
from mm_pin.stability.linearise import LinearPlant, linear_plant, operating_point
from mm_pin.stability.maps import GROUPS, StabilityMap, stability_map
from mm_pin.viz.plots import stability_map_figure
from mm_pin.viz.report import claim_output_dir

Ts = 1e-3


def inertia_filter_map(
    plant: LinearPlant, group: str, ratios: np.ndarray, cutoffs_hz: np.ndarray, workers: int = 1
) -> StabilityMap:
    """RAC-AFC over (IN / diag(M_r) of the group, filter cut-off); k scales the group's IN."""
    idx = list(GROUPS[group])
    D = np.diag(plant.M_r)
    ref = paper_reference()

    def law_at(ratio: float, cutoff: float, k: float) -> RACAFC:
        IN = np.array(TUNED_GAINS.IN, dtype=float)
        IN[idx] = k * ratio * D[idx]
        return RACAFC(plant.robot, ref, TUNED_GAINS.rac, IN)

    def sensors_at(ratio: float, cutoff: float) -> SensorSpec:
        return SensorSpec(filter_cutoff_hz=None if not np.isfinite(cutoff) else cutoff)

    return stability_map(
        plant,
        law_at,
        ratios,
        cutoffs_hz,
        sensors_at=sensors_at,
        Ts=Ts,
        x_label=f"IN / diag(M_r) of the {group}",
        y_label="filter cut-off [Hz]",
        title=f"rac-afc: gain-scaling margin, {group}",
        workers=workers,
    )


def piafc_map(
    plant: LinearPlant, group: str, IN_P_ratios: np.ndarray, IN_I_values: np.ndarray, workers: int = 1
) -> StabilityMap:
    """RAC-PIAFC over (IN_P / diag(M_r), IN_I) of the group; k scales both."""
    idx = list(GROUPS[group])
    D = np.diag(plant.M_r)
    ref = paper_reference()

    def law_at(ratio: float, k_i: float, k: float) -> RACPIAFC:
        IN_P = np.array(TUNED_GAINS.IN_P, dtype=float)
        IN_I = np.array(TUNED_GAINS.IN_I, dtype=float)
        IN_P[idx] = k * ratio * D[idx]
        IN_I[idx] = k * k_i
        return RACPIAFC(plant.robot, ref, TUNED_GAINS.rac, IN_P, IN_I, Ts)

    return stability_map(
        plant,
        law_at,
        IN_P_ratios,
        IN_I_values,
        Ts=Ts,
        x_label=f"IN_P / diag(M_r) of the {group}",
        y_label="IN_I [kg m^2/s]",
        title=f"rac-piafc: gain-scaling margin, {group}",
        workers=workers,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/maps")
    parser.add_argument("--quick", action="store_true", help="coarse grids (for CI)")
    parser.add_argument("--force", action="store_true", help="overwrite results already in --out")
    parser.add_argument(
        "--workers", type=int, default=default_workers(), help="processes for the rows (default: all cores)"
    )
    args = parser.parse_args()
    if args.workers < 1:
        parser.error(f"--workers {args.workers}, expected an integer >= 1")
    n = 6 if args.quick else 24
    robot = MobileManipulator.from_urdf()
    ref = paper_reference()
    plant = linear_plant(robot, operating_point(robot, ref, RACAFC(robot, ref, TUNED_GAINS.rac, TUNED_GAINS.IN)))
    D = np.diag(plant.M_r)
    try:
        out = claim_output_dir(args.out, args.force)
    except MMPinError as exc:
        raise SystemExit(f"stability_map.py: error: {exc}") from None
    ratios = np.linspace(0.05, 7.0, n)
    cutoffs = np.geomspace(2.0, 500.0, n)
    for group, idx in GROUPS.items():
        idx = list(idx)
        m = inertia_filter_map(plant, group, ratios, cutoffs, args.workers)
        marks = {
            "paper (no filter)": (float(np.mean(PAPER_GAINS.IN[idx] / D[idx])), cutoffs[-1]),
            "tuned (no filter)": (float(np.mean(TUNED_GAINS.IN[idx] / D[idx])), cutoffs[-1]),
            "tuned, 30 Hz": (float(np.mean(TUNED_GAINS.IN[idx] / D[idx])), 30.0),
        }
        fig = stability_map_figure(m, marks)
        fig.savefig(out / f"map_inertia_filter_{group}.png", dpi=100)
        plt.close(fig)
        print(f"{group}: stable on {100 * m.stable_fraction():.1f} % of the (IN, cut-off) grid")
        p = piafc_map(plant, group, np.linspace(0.05, 3.0, n), np.geomspace(1e-3, 1e3, n), args.workers)
        marks = {
            "paper": (float(np.mean(PAPER_GAINS.IN_P[idx] / D[idx])), float(np.mean(PAPER_GAINS.IN_I[idx]))),
            "tuned": (float(np.mean(TUNED_GAINS.IN_P[idx] / D[idx])), float(np.mean(TUNED_GAINS.IN_I[idx]))),
        }
        fig = stability_map_figure(p, marks)
        fig.savefig(out / f"map_piafc_{group}.png", dpi=100)
        plt.close(fig)
        print(f"{group}: stable on {100 * p.stable_fraction():.1f} % of the (IN_P, IN_I) grid")
    print(f"wrote {out}/map_*.png")


if __name__ == "__main__":
    main()
