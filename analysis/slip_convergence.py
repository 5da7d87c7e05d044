"""The slip plant converges to the rolling plant as its stiffness grows (README table).

    python analysis/slip_convergence.py [--duration 5] [--controller rac]

The ramped start (the paper's circle entered at rest over 3 s: friction use below 0.3 on the
rolling plant, so rolling is possible throughout) on the rolling plant at dt = 0.1 ms (RK4),
and on the slip plant for k = 1e3 .. 1e7 N s/m at dt = 0.1 ms and 0.05 ms (semi-implicit
Euler). The gap is the largest distance between the two runs' F (the arm's base) and tip over
the run; the order is -d log(gap) / d log(k) between neighbouring stiffnesses.
"""

from __future__ import annotations

import argparse

import numpy as np

import mm_pin as mp
from mm_pin.experiments.scenarios import TUNED_GAINS, Scenario, make_controller, paper_initial_state, scenario_reference
from mm_pin.plants.slip import SlipModel, SlipPlant

STIFFNESS = (1e3, 1e4, 1e5, 1e6, 1e7)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--controller", default="rac")
    args = parser.parse_args()
    robot = mp.MobileManipulator.from_urdf()
    scenario = Scenario("none", duration=max(args.duration, 1.0), settle=0.5, start="ramped")
    reference = scenario_reference(robot, scenario)
    q0, nu0 = paper_initial_state(robot)

    def law():  # type: ignore[no-untyped-def]
        return make_controller(args.controller, robot, reference, TUNED_GAINS, 1e-3)

    rolling = mp.Simulator(robot, dt=5e-5, Ts=1e-3).run(law(), q0, nu0, args.duration)
    ref_task = robot.task_positions(rolling.q)
    print(f"{args.controller}, ramped start, {args.duration:g} s; rolling plant RK4 at dt = 0.05 ms")
    print("| k [N s/m] | gap, dt = 0.1 ms [m] | order | gap, dt = 0.05 ms [m] | order | max slip [m/s] |")
    print("|---|---|---|---|---|---|")
    previous: dict[float, float] = {}
    for k in STIFFNESS:
        cells = []
        slip = 0.0
        for dt in (1e-4, 5e-5):
            sim = mp.Simulator(SlipPlant(robot, SlipModel(stiffness=k)), dt=dt, Ts=1e-3)
            run = sim.run(law(), q0, nu0, args.duration, raise_on_divergence=False)
            if run.metadata["status"] != "completed":
                cells += [f"diverged at {run.t[-1]:.3f} s", "—"]
                continue
            step = round(dt / 5e-5)
            task = robot.task_positions(run.q)
            ours = ref_task[::step][: len(task)]
            gap = float(max(np.abs(task[:, 0:2] - ours[:, 0:2]).max(), np.abs(task[:, 3:5] - ours[:, 3:5]).max()))
            order = "—" if dt not in previous else f"{-np.log10(gap / previous[dt]):.2f}"
            previous[dt] = gap
            cells += [f"{gap:.3g}", order]
            slip = max(slip, float(np.abs(run.signals["slip"]).max()))
        print(f"| {k:.0e} | " + " | ".join(cells) + f" | {slip:.3g} |", flush=True)


if __name__ == "__main__":
    main()
