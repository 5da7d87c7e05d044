"""How the certified AFC inertia trades against the full loop's margins (docs/design.md).

For the packaged robot, on the paper's circle with the tuned RAC gains:

1. the least-gamma IN of ``afc_inertia(robot, grid=25, Kd=260)`` scaled by 1, 2, 4, 6, 8:
   the disk margin of the linearised RAC-AFC loop grows with IN until the loop's fast
   boundary, where it turns unstable;
2. the least-gamma design over smaller sets (no payload; no payload and exact inertias),
   with and without a certified gain margin of 1.35;
3. the hand-tuned IN (0.3, 0.3, 0.08, 0.01) for comparison.

    python analysis/tune_robustness.py      # about 30 s
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np

from mm_pin.design import afc_inertia
from mm_pin.experiments.margins import margins_table
from mm_pin.experiments.scenarios import TUNED_GAINS, task_reference
from mm_pin.model.robot import MobileManipulator


def disk(robot: MobileManipulator, IN: np.ndarray) -> str:
    record = margins_table(
        robot, ["rac-afc"], [replace(TUNED_GAINS, IN=IN, name="scaled")], reference=task_reference(robot)
    )[0]
    if not record["stable"]:
        return "not stable"
    return f"disk margin {record['disk_margin']:.3f}, |S|max {record['sensitivity_peak']:.3g}"


def main() -> None:
    warnings.simplefilter("ignore", FutureWarning)
    robot = MobileManipulator.from_urdf()
    design = afc_inertia(robot, grid=25, Kd=260.0)
    print(
        f"least-gamma IN (payload 0-2 kg, inertia +/-20 %): {np.round(design.IN, 4).tolist()}, "
        f"gamma {design.gamma:.4f}, certified gain margin {design.gain_margin:.3f}"
    )
    for scale in (1, 2, 4, 6, 8):
        print(f"  x {scale}: {disk(robot, scale * design.IN)}")
    for payload, error in ((0.0, 0.2), (0.0, 0.0)):
        for target in (None, 1.35):
            d = afc_inertia(robot, grid=25, Kd=260.0, payload_kg=payload, inertia_error=error, gain_margin=target)
            print(
                f"payload 0-{payload:g} kg, inertia +/-{100 * error:g} %, gain margin target {target}: "
                f"IN {np.round(d.IN, 4).tolist()}, gamma {d.gamma:.4f}, certified gain margin {d.gain_margin:.3f}; "
                f"{disk(robot, d.IN)}"
            )
    print(f"hand-tuned IN {TUNED_GAINS.IN.tolist()}: {disk(robot, TUNED_GAINS.IN)}")


if __name__ == "__main__":
    main()
