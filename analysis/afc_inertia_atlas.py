"""The stability atlas of the AFC's inertia over the arm's joint box (README figure).

    python analysis/afc_inertia_atlas.py [--out docs/afc_inertia_atlas.png] [--grid 25] [--force]

For the certified IN (mm_pin.design.afc_inertia), the tuned IN and the paper's IN, over
the (theta_1, theta_2) box of the URDF's limits on the nominal robot:

* top row: the estimator's spectral radius rho(I - M_r^-1 IN) (stable below 1);
* bottom row: the full linear loop's growth radius max|z| (RAC-AFC held at rest there,
  mm_pin.stability.linearise; stable below 1).

theta_2 = 0 (the stretched arm) is the RAC's singularity: the grid avoids it. Each point's
equilibrium is sought on its own elbow branch (``elbow`` = the sign of theta_2): a tip
position is reached by two arm configurations, and from the other branch's start the solve
lands on the mirrored one, which near theta_1 + theta_2 = -pi lies outside joint 1's limits
(the white band of 25 points of an earlier version of this figure).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mm_pin.design import afc_inertia, estimator_radius, mass_matrix_model
from mm_pin.errors import InvalidInputError
from mm_pin.experiments.scenarios import PAPER_GAINS, TUNED_GAINS, make_controller
from mm_pin.files import output_path, refuse_existing
from mm_pin.model.robot import MobileManipulator
from mm_pin.references import PointToPointReference
from mm_pin.stability import linearise
from mm_pin.viz.report import save_figure


def full_loop_radius(robot: MobileManipulator, theta: tuple[float, float], IN: np.ndarray) -> float:
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, theta[0], theta[1]])
    task = robot.task_position(q)
    law = make_controller("rac-afc", robot, PointToPointReference(task, task, 1.0), replace(TUNED_GAINS, IN=IN), 1e-3)
    try:
        return float(linearise(robot, law, elbow=1 if theta[1] > 0 else -1).growth_radius())
    except InvalidInputError:  # the law's equilibrium there lies outside the joint limits
        return float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/afc_inertia_atlas.png")
    parser.add_argument("--grid", type=int, default=25)
    parser.add_argument("--force", action="store_true")
    args = parser.parse_args()
    out = output_path(args.out, (".png",))
    refuse_existing(out, args.force, "pass --force")
    robot = MobileManipulator.from_urdf()
    design = afc_inertia(robot, grid=33)
    model = mass_matrix_model(robot)
    (lo1, hi1), (lo2, hi2) = robot.arm_joint_limits
    th1 = np.linspace(lo1, hi1, args.grid)
    th2 = np.linspace(lo2, hi2, args.grid + 1)  # an even count: no point on theta_2 = 0
    cases = (("certified", design.IN), ("tuned", np.asarray(TUNED_GAINS.IN)), ("paper", np.asarray(PAPER_GAINS.IN)))
    fig, axes = plt.subplots(2, 3, figsize=(13, 7.5), constrained_layout=True)
    for col, (name, IN) in enumerate(cases):
        est = np.array([[estimator_radius(model((a, b)), IN) for a in th1] for b in th2])
        full = np.array([[full_loop_radius(robot, (a, b), IN) for a in th1] for b in th2])
        for row, (values, what) in enumerate(((est, "estimator rho"), (full, "full loop max|z|"))):
            ax = axes[row, col]
            image = ax.pcolormesh(th1, th2, np.minimum(values, 3.0), shading="nearest", cmap="viridis", vmin=0, vmax=3)
            if np.nanmin(values) < 1 < np.nanmax(values):
                ax.contour(th1, th2, values, levels=[1.0], colors="red", linewidths=1.5)
            ax.set_title(f"{name} IN: {what}, max {np.nanmax(values):.3g}")
            ax.set_xlabel("theta_1 [rad]")
            ax.set_ylabel("theta_2 [rad]")
            fig.colorbar(image, ax=ax, shrink=0.8)
            print(
                f"{name:9s} {what:17s} max {np.nanmax(values):.4f}, "
                f"unstable on {100 * (values >= 1).mean():.1f} % of the box, "
                f"no equilibrium within the limits at {int(np.isnan(values).sum())} points"
            )
    fig.suptitle("AFC inertia over the joint box (red: radius 1, the stability boundary; colour capped at 3)")
    save_figure(fig, Path(out), overwrite=args.force, dpi=90)
    print(f"saved {out}")


if __name__ == "__main__":
    main()
