"""Where a sweep point's time goes: the compiled run, its support-load history and its track errors.

A plain script, not a test. One point of :func:`mm_pin.experiments.sweep.simulate_point`
(RAC-PIAFC, tuned gains, the paper's vibration, ``--duration`` seconds), and its parts timed
alone on the process's CPU clock (minimum over ``--repeats``): the run (``Simulator.run``,
compiled loop), :func:`mm_pin.experiments.support.support_loads` at the metrics' stride, and
:func:`mm_pin.experiments.metrics.track_errors`.

    python bench/bench_sweep_point.py [--duration 10] [--repeats 5] [--json bench/results/sweep_point-DATE.json]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _protocol import environment, render, write_json  # noqa: E402

import mm_pin as mp  # noqa: E402
from mm_pin.experiments.metrics import LOAD_STRIDE, track_errors  # noqa: E402
from mm_pin.experiments.support import support_loads  # noqa: E402
from mm_pin.experiments.sweep import simulate_point  # noqa: E402


def best(fn: Callable[[], Any], repeats: int) -> float:
    """Least process CPU time of ``repeats`` calls of ``fn``, in [s]."""
    least = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        least = min(least, time.process_time() - t0)
    return least


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds (default 10)")
    parser.add_argument("--repeats", type=int, default=5, help="repeats, the minimum is kept (default 5)")
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers as JSON here")
    args = parser.parse_args()
    robot = mp.MobileManipulator.from_urdf()
    q0, nu0 = mp.paper_initial_state(robot)
    reference, g = mp.paper_reference(), mp.TUNED_GAINS
    law = mp.RACPIAFC(robot, reference, g.rac, g.IN_P, g.IN_I, 1e-3)

    def run() -> mp.SimResult:
        return mp.Simulator(robot).run(law, q0, nu0, args.duration, disturbance=mp.Vibration.paper())

    point = {"controller": "rac-piafc", "disturbance": "vibration", "duration": args.duration}
    result = run()
    simulate_point(point)  # compile (or load) outside the timing
    times = {
        "simulate_point_s": best(lambda: simulate_point(point), args.repeats),
        "run_s": best(run, args.repeats),
        "support_loads_s": best(lambda: support_loads(robot, result, stride=LOAD_STRIDE), args.repeats),
        "track_errors_s": best(lambda: track_errors(robot, result, reference), args.repeats),
    }
    samples = len(range(0, len(result), LOAD_STRIDE))
    print(
        render(
            [
                ("sweep point (simulate_point)", f"{times['simulate_point_s']:.3f} s"),
                ("  the compiled run", f"{times['run_s']:.3f} s"),
                (f"  support loads at {samples} samples", f"{times['support_loads_s']:.3f} s"),
                ("  track errors", f"{times['track_errors_s']:.3f} s"),
            ]
        )
    )
    write_json(
        args.json,
        {
            **environment(),
            "clock": "process CPU time, minimum over repeats",
            "repeats": args.repeats,
            "duration_s": args.duration,
            "load_samples": samples,
            **times,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
