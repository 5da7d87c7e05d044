"""Which runs a real robot could make: every controller on the paper's start and on the ramped one (README table).

    python analysis/feasibility.py [--disturbance vibration] [--plants rolling slip] [--quick]

For each controller (``rac rac-afc rac-piafc computed-torque pd``) and plant (rolling; slip,
k = 1e5 N s/m at dt = 0.1 ms, :mod:`mm_pin.plants.slip`) three runs of the paper's task under one
disturbance:

* ``paper, unlimited``: the paper's start without actuator limits (``--no-limits``), as the paper ran it;
* ``paper, limited``: the same with the drives' limits (the default);
* ``ramped``: the circle entered from the robot's pose at rest over 3 s, with the limits (``--start ramped``).

Each row gives the mean tip error after the settling window, the share of the run that is
valid (every contact loaded, both wheels within friction), the largest friction use, the
least normal load and the longest saturation of a drive.
"""

from __future__ import annotations

import argparse
import dataclasses

from mm_pin.experiments.compare import run_one
from mm_pin.experiments.scenarios import PAPER_SCENARIOS
from mm_pin.model.robot import MobileManipulator

CONTROLLERS = ("rac", "rac-afc", "rac-piafc", "computed-torque", "pd")
STARTS = (("paper, unlimited", {"limits": False}), ("paper, limited", {}), ("ramped", {"start": "ramped"}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--disturbance", default="vibration", choices=sorted(PAPER_SCENARIOS))
    parser.add_argument("--plants", nargs="+", default=["rolling", "slip"], choices=["rolling", "slip"])
    parser.add_argument("--quick", action="store_true", help="4 s runs (3.5 s settling), for smoke tests")
    args = parser.parse_args()
    robot = MobileManipulator.from_urdf()
    base = PAPER_SCENARIOS[args.disturbance]
    if args.quick:
        base = dataclasses.replace(base, duration=4.0, settle=3.5)
    print(f"disturbance: {args.disturbance}; {base.duration:g} s runs, errors after {base.settle:g} s")
    print(
        "| controller | plant | start | tip mean [mm] | valid [%] | friction use max | least load [N] | saturated [s] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name in CONTROLLERS:
        for plant in args.plants:
            extra = {"plant": "slip", "dt": 1e-4} if plant == "slip" else {}
            for label, changes in STARTS:
                m = run_one(robot, name, dataclasses.replace(base, **changes, **extra)).metrics
                tip = "diverged" if m.diverged else f"{1e3 * m.tip_error_mean_m:.4g}"
                valid = "—" if m.diverged else f"{100 * m.valid_fraction:.1f}"
                use = "—" if m.diverged else f"{m.friction_ratio_max:.3g}"
                load = "—" if m.diverged else f"{min(m.normal_load_min_N):.4g}"
                saturated = max(m.saturation_s, default=0.0)
                print(
                    f"| {name} | {plant} | {label} | {tip} | {valid} | {use} | {load} | {saturated:.3g} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
