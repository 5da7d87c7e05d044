"""Stability margins of RAC, RAC-AFC, RAC-PIAFC and computed torque, paper and tuned gains.

Linearised on the paper's circle at each law's relative equilibrium (1 ms sampling,
ideal sensors unless --prototype-sensors). Prints a Markdown table (or JSON) and says
which actuator group makes the paper's gains unstable.

    python analysis/margins.py [--json] [--prototype-sensors] [--out out/margins]
"""

from __future__ import annotations

import argparse
import json
import warnings

import numpy as np

from mm_pin.errors import MMPinError
from mm_pin.experiments.margins import margins_table
from mm_pin.experiments.scenarios import PAPER_GAINS, TUNED_GAINS, paper_reference
from mm_pin.laws import RACAFC
from mm_pin.model.robot import MobileManipulator
from mm_pin.sensors import SensorSpec
from mm_pin.stability.linearise import closed_loop, linear_plant, operating_point, stability_boundary
from mm_pin.stability.margins import loop_at, margins_markdown
from mm_pin.viz.report import claim_output_dir


def paper_groups(robot: MobileManipulator) -> list[str]:
    """Which of the paper's IN values alone break the RAC-AFC loop (the others tuned)."""
    ref = paper_reference()

    def afc(IN: np.ndarray) -> RACAFC:
        return RACAFC(robot, ref, TUNED_GAINS.rac, IN)

    plant = linear_plant(robot, operating_point(robot, ref, afc(TUNED_GAINS.IN)))
    lines = []
    D = np.diag(plant.M_r)
    for group, idx in (("wheels", [0, 1]), ("joints", [2, 3])):
        IN = TUNED_GAINS.IN.copy()
        IN[idx] = PAPER_GAINS.IN[idx]
        model = closed_loop(plant, afc(IN))
        lines.append(
            f"paper IN of the {group} {PAPER_GAINS.IN[idx].tolist()} (IN/diag(M_r) = "
            f"{np.round(PAPER_GAINS.IN[idx] / D[idx], 2).tolist()}), the rest tuned: "
            f"{'stable' if model.is_stable() else 'UNSTABLE'}, max|z| = {model.growth_radius():.4g}"
        )
    c_b = stability_boundary(plant, lambda c: afc(c * TUNED_GAINS.IN), 0.5, 3.0)
    lines.append(f"tuned IN scaled by c stays stable up to c = {c_b:.4f} (RAC-AFC, ideal sensors)")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON records instead of tables")
    parser.add_argument("--prototype-sensors", action="store_true", help="the 30 Hz filter of SensorSpec.prototype()")
    parser.add_argument("--out", default=None, help="also write margins.md and Bode/Nyquist PNGs there")
    parser.add_argument("--force", action="store_true", help="overwrite results already in --out")
    args = parser.parse_args()
    warnings.simplefilter("ignore", FutureWarning)
    robot = MobileManipulator.from_urdf()
    sensors = SensorSpec.prototype() if args.prototype_sensors else None
    records = margins_table(robot, sensors=sensors)
    if args.json:
        print(json.dumps(records, indent=1))
        return
    table = margins_markdown(records)
    notes = paper_groups(robot)
    print(table)
    print()
    print("\n".join(notes))
    if args.out:
        from mm_pin.stability.margins import frequency_grid
        from mm_pin.viz.plots import loop_figure

        try:
            out = claim_output_dir(args.out, args.force)
        except MMPinError as exc:
            raise SystemExit(f"margins.py: error: {exc}") from None
        (out / "margins.md").write_text(table + "\n\n" + "\n".join(f"- {n}" for n in notes) + "\n")
        ref = paper_reference()
        law = RACAFC(robot, ref, TUNED_GAINS.rac, TUNED_GAINS.IN)
        model = closed_loop(linear_plant(robot, operating_point(robot, ref, law)), law, sensors=sensors)
        for i, name in enumerate(("wheel_left", "wheel_right", "arm_joint_1", "arm_joint_2")):
            fig = loop_figure(loop_at(model, i), frequency_grid(1e-3), f"RAC-AFC (tuned), loop broken at {name}")
            fig.savefig(out / f"loop_rac-afc_{name}.png", dpi=100)
        print(f"wrote {out}/margins.md and loop_rac-afc_*.png")


if __name__ == "__main__":
    main()
