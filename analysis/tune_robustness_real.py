"""Why a certified diagonal IN leaves a real robot's full loop with a small disk margin (docs/design.md).

For a robot of ``examples/`` (default the LoCoBot px100), RAC-AFC with the run file's gains, linearised on
its task circle, and the IN that ``afc_inertia`` certifies around the task's start posture (the options of
docs/design.md's examples: no payload, +/-20 % inertia, a grid of 5 corners per coordinate, +/-0.2 per
arm coordinate, ``Kd = 260``):

1. that IN scaled by 0.5 ... 3: the disk margin against the certified gain margin to the loop's fast
   boundary (above 1 the estimator is certified over the set);
2. the RAC gains scaled (Kp by f^2, Kd by f, the design redone for that Kd) at IN x 1 and x 2;
3. a random search over IN's shape, each candidate scaled onto the certified boundary (gain margin 1):
   the best disk margin a certified diagonal IN reaches there.

    python analysis/tune_robustness_real.py [examples/locobot_px100_kobuki.toml] [--samples 30]
"""

from __future__ import annotations

import argparse
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

import mm_pin as mp
from mm_pin.design import afc_inertia
from mm_pin.design.certificate import certified_set
from mm_pin.design.mass_model import joint_box
from mm_pin.design.programs import full_loop_ceiling, pair_gamma, with_margins
from mm_pin.errors import URDFWarning
from mm_pin.experiments.config import load_config
from mm_pin.experiments.margins import margins_table

ROOT = Path(__file__).resolve().parents[1]
KD, TS, HALF, GRID = 260.0, 1e-3, 0.2, 5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", default=str(ROOT / "examples" / "locobot_px100_kobuki.toml"))
    parser.add_argument("--samples", type=int, default=30, help="random IN shapes tried (default 30)")
    args = parser.parse_args()
    warnings.simplefilter("ignore", URDFWarning)
    config = load_config(args.config)
    robot = mp.MobileManipulator.from_urdf(config.urdf, **config.robot_options)
    assert config.task is not None
    q0, _ = config.task.start(robot)
    box = [
        (max(lo, float(x) - HALF), min(hi, float(x) + HALF))
        for x, (lo, hi) in zip(q0[robot.layout.arm_q], joint_box(robot), strict=True)
    ]
    gains = config.gain_set(None, robot)
    reference = config.task.circle(robot)

    def design(Kd: float) -> Any:
        return afc_inertia(robot, payload_kg=0.0, grid=GRID, method="grid", box=box, Kd=Kd, Ts=TS)

    def disk(IN: np.ndarray, rac: Any = None) -> str:
        g = replace(gains, IN=IN, name="here", rac=gains.rac if rac is None else rac)
        record = margins_table(robot, ["rac-afc"], [g], Ts=TS, reference=reference)[0]
        if not record["stable"]:
            return "not stable"
        peak, loop = record["sensitivity_peak"], record["critical_loop"]
        return f"disk margin {record['disk_margin']:.4f}, |S|max {peak:.3g} ({loop})"

    base = design(KD)
    print(f"{robot.source}: certified IN {np.round(base.IN, 6).tolist()}, gamma {base.gamma:.4f}")
    print("1. IN scaled (certified gain margin to the fast boundary; the estimator is certified while it is >= 1):")
    for scale in (0.5, 1.0, 1.5, 2.0, 3.0):
        print(f"   x {scale:g}: gain margin {base.gain_margin / scale:.3f}, {disk(scale * base.IN)}")
    print("2. RAC gains scaled, Kp by f^2 and Kd by f (the design redone for that Kd):")
    for f in (0.5, 1.5, 2.0):
        rac = replace(gains.rac, Kp=gains.rac.Kp * f * f, Kd=gains.rac.Kd * f)
        d = design(KD * f)
        print(f"   f {f:g}: IN x 1 {disk(d.IN, rac)}; IN x 2 {disk(2.0 * d.IN, rac)}")
    corners = certified_set(robot, payload_kg=0.0, inertia_error=0.2, grid=GRID, box=box)
    lo, hi = with_margins(corners.M_lo, corners.M_hi, [corners.margin] * len(corners.M_lo))
    lo_a, hi_a = np.array(lo), np.array(hi)
    ceiling = full_loop_ceiling(KD, TS)

    def on_boundary(IN: np.ndarray) -> np.ndarray:
        top = float(pair_gamma(IN, lo_a, hi_a)[1].max())
        return IN * ceiling / top

    rng = np.random.default_rng(0)
    best_IN = on_boundary(base.IN)
    best = margins_table(robot, ["rac-afc"], [replace(gains, IN=best_IN, name="b")], Ts=TS, reference=reference)[0]
    best_margin = float(best["disk_margin"]) if best["stable"] else 0.0
    start = best_margin
    for _ in range(args.samples):
        IN = on_boundary(best_IN * np.exp(rng.normal(0.0, 0.5, best_IN.size)))
        if float(pair_gamma(IN, lo_a, hi_a)[0].max()) >= 1.0:
            continue
        record = margins_table(robot, ["rac-afc"], [replace(gains, IN=IN, name="r")], Ts=TS, reference=reference)[0]
        if record["stable"] and record["disk_margin"] > best_margin:
            best_margin, best_IN = float(record["disk_margin"]), IN
    M_r = robot.reduced_dynamics(q0, np.zeros(robot.layout.n))[0]
    print(
        f"3. {args.samples} random shapes on the certified boundary: best disk margin {best_margin:.4f} "
        f"(the least-gamma shape there: {start:.4f}), IN / least-gamma IN {np.round(best_IN / base.IN, 2).tolist()}"
    )
    r = 1.0 / np.sqrt(base.IN)
    mu = np.linalg.eigvalsh(M_r * np.outer(r, r))  # of IN^-1/2 M_r IN^-1/2: the estimator's 1/eig(M_r^-1 IN)
    print(
        f"   M_r at the start: its diagonal / IN {np.round(np.diag(M_r) / base.IN, 1).tolist()}, but the eigenvalues "
        f"of IN^-1/2 M_r IN^-1/2 span [{mu[0]:.3g}, {mu[-1]:.3g}]: the coupled direction bounds a diagonal IN"
    )


if __name__ == "__main__":
    main()
