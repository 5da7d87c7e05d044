"""Reproduce the paper's figures 7-10 and its metrics table on the physically correct robot.

The same comparison as ``make run``'s second one (``mm-pin compare --no-limits --out``): RAC,
RAC-AFC, RAC-PIAFC and computed torque, without disturbance, with vibration and with impacts,
tuned gains by default, from the paper's start without actuator limits, as the paper ran it.
Writes PNG figures, ``metrics.md`` and every run (``.npz``) into ``--out``.

    python analysis/paper_figures.py [--out out/paper] [--gains tuned|paper] [--quick] [--force]
"""

from __future__ import annotations

import argparse
import dataclasses

from mm_pin.experiments.compare import compare
from mm_pin.experiments.scenarios import GAIN_SETS, PAPER_SCENARIOS, paper_reference
from mm_pin.model.robot import MobileManipulator
from mm_pin.viz.report import write_report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/paper")
    parser.add_argument("--gains", default="tuned", choices=sorted(GAIN_SETS))
    parser.add_argument("--quick", action="store_true", help="3 s runs with 1 s settling (for CI)")
    parser.add_argument("--force", action="store_true", help="overwrite existing files in --out")
    args = parser.parse_args()
    scenarios = [dataclasses.replace(s, limits=False) for s in PAPER_SCENARIOS.values()]
    if args.quick:
        scenarios = [dataclasses.replace(s, duration=3.0, settle=1.0) for s in scenarios]
    robot = MobileManipulator.from_urdf()
    table = compare(
        scenarios=scenarios, robot=robot, gains=GAIN_SETS[args.gains], out_dir=args.out, overwrite=args.force
    )
    print(table.to_markdown())
    for path in write_report(table, robot, paper_reference(), args.out, overwrite=args.force):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
