"""Where a sweep point's time goes: the compiled run, its support-load history and its track errors.

A plain script, not a test. One point of :func:`mm_pin.experiments.sweep.simulate_point`
(RAC-PIAFC, tuned gains, the paper's vibration, ``--duration`` seconds), and its parts timed
alone on the process's CPU clock (minimum over ``--repeats``): the run as a sweep point runs it
(``Simulator.run`` on ``RollingPlant(robot, loads=True)``, compiled loop: the support loads and
constraint forces logged at every step), :func:`mm_pin.experiments.support.support_loads` read
from that run (every sample), the same recomputed in Python at the old stride (every 10th
sample, what a point cost before the loads were logged) and
:func:`mm_pin.experiments.metrics.track_errors`.

``--baseline CHECKOUT`` also times ``simulate_point`` of the same point in another checkout
(its own compiled extension built in place), alternating point by point with this one's, and compares the
rows: every field must be equal but those judged from the support loads, which are now
judged at every sample instead of every 10th (those are reported, and compared at stride 10).

    python bench/bench_sweep_point.py [--duration 10] [--repeats 5] [--baseline CHECKOUT]
                                      [--json bench/results/sweep_point-DATE.json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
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
from mm_pin.experiments.support import load_history, support_loads  # noqa: E402
from mm_pin.experiments.sweep import simulate_point  # noqa: E402
from mm_pin.plants.loads import SupportLoads  # noqa: E402
from mm_pin.plants.rolling import RollingPlant  # noqa: E402

#: The fields of a sweep row judged from the support loads (the rest must not change).
LOAD_FIELDS = (
    "friction_ratio_max",
    "friction_ratio_settled_max",
    "slip",
    "normal_load_min_N",
    "tip_margin_min_m",
    "valid_fraction",
    "valid_intervals",
    "physical_until_s",
    "conditions",
)

#: Run in the baseline checkout: ``simulate_point`` of the point once per line read from stdin, its process CPU
#: time printed for each (so that the two checkouts' points interleave); the row last, as JSON.
BASELINE = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
from mm_pin.experiments.sweep import simulate_point
point = json.loads(sys.argv[2])
row = simulate_point(point)
print("ready", flush=True)
for line in sys.stdin:
    if line.strip() == "row":
        print(json.dumps(row, default=str), flush=True)
        break
    t0 = time.process_time()
    row = simulate_point(point)
    print(time.process_time() - t0, flush=True)
"""


def interleaved(
    root: Path, point: dict[str, Any], repeats: int, here: Callable[[], Any]
) -> tuple[list[float], list[float], dict[str, Any]]:
    """CPU times of ``repeats`` points in the checkout at ``root`` and of ``here()``, alternating; its row."""
    child = subprocess.Popen(
        [sys.executable, "-c", BASELINE, str(root.resolve()), json.dumps(point)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert child.stdin is not None and child.stdout is not None
    if child.stdout.readline().strip() != "ready":
        raise SystemExit(f"bench_sweep_point.py: the baseline at {root} failed:\n{child.communicate()[1]}")
    before, now = [], []
    for _ in range(repeats):
        child.stdin.write("go\n")
        child.stdin.flush()
        before.append(float(child.stdout.readline()))
        t0 = time.process_time()
        here()
        now.append(time.process_time() - t0)
    child.stdin.write("row\n")
    child.stdin.flush()
    row = json.loads(child.stdout.readline())
    child.communicate()
    return before, now, row


def same_rows(now: dict[str, Any], before: dict[str, Any]) -> list[str]:
    """The fields other than :data:`LOAD_FIELDS` where the rows differ (both as JSON)."""
    a, b = json.loads(json.dumps(now, default=str)), json.loads(json.dumps(before, default=str))
    return sorted(k for k in set(a) | set(b) if k not in LOAD_FIELDS and a.get(k) != b.get(k))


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
    parser.add_argument("--baseline", type=Path, default=None, help="another checkout to time the same point in")
    args = parser.parse_args()
    robot = mp.MobileManipulator.from_urdf()
    q0, nu0 = mp.paper_initial_state(robot)
    reference, g = mp.paper_reference(), mp.TUNED_GAINS
    law = mp.RACPIAFC(robot, reference, g.rac, g.IN_P, g.IN_I, 1e-3)

    def run() -> mp.SimResult:
        plant = RollingPlant(robot, loads=True)
        return mp.Simulator(plant).run(law, q0, nu0, args.duration, disturbance=mp.Vibration.paper())

    point = {"controller": "rac-piafc", "disturbance": "vibration", "duration": args.duration}
    result = run()
    row = simulate_point(point)  # compile (or load) outside the timing
    unlogged = mp.Simulator(robot).run(law, q0, nu0, args.duration, disturbance=mp.Vibration.paper())
    loads = SupportLoads(robot)
    times = {
        "simulate_point_s": best(lambda: simulate_point(point), args.repeats),
        "run_s": best(run, args.repeats),
        "support_loads_s": best(lambda: support_loads(robot, result), args.repeats),
        "recomputed_loads_s": best(lambda: load_history(loads, unlogged, stride=LOAD_STRIDE), args.repeats),
        "track_errors_s": best(lambda: track_errors(robot, result, reference), args.repeats),
    }
    rows = [
        ("sweep point (simulate_point)", f"{times['simulate_point_s']:.3f} s"),
        ("  the compiled run, loads logged at every step", f"{times['run_s']:.3f} s"),
        (f"  support loads read at {len(result)} samples", f"{times['support_loads_s']:.4f} s"),
        (
            f"  (recomputed at {len(range(0, len(result), LOAD_STRIDE))} samples, as before)",
            f"{times['recomputed_loads_s']:.3f} s",
        ),
        ("  track errors", f"{times['track_errors_s']:.3f} s"),
    ]
    report: dict[str, Any] = {
        **environment(),
        "clock": "process CPU time, minimum over repeats",
        "repeats": args.repeats,
        "duration_s": args.duration,
        "samples": len(result),
        **times,
    }
    if args.baseline is not None:
        before_times, now_times, before_row = interleaved(
            args.baseline, point, args.repeats, lambda: simulate_point(point)
        )
        before_s, now_s = min(before_times), min(now_times)
        differing = same_rows(row, before_row)
        commit = subprocess.run(
            ["git", "-C", str(args.baseline), "rev-parse", "HEAD"], capture_output=True, text=True, check=False
        ).stdout.strip()
        report["baseline"] = {
            "checkout": str(args.baseline),
            "commit": commit or None,
            "clock": "process CPU time, minimum over repeats, the two checkouts' points alternating",
            "simulate_point_s": before_s,
            "simulate_point_here_s": now_s,
            "speed_up": before_s / now_s,
            "fields_differing_but_the_loads": differing,
            "load_fields_now": {k: row.get(k) for k in LOAD_FIELDS if k in row},
            "load_fields_before": {k: before_row.get(k) for k in LOAD_FIELDS if k in before_row},
        }
        rows += [
            (f"baseline {args.baseline}: simulate_point", f"{before_s:.3f} s"),
            ("  this checkout, alternating with it", f"{now_s:.3f} s"),
            ("  speed-up", f"{before_s / now_s:.2f}x"),
            ("  fields that differ (but the loads')", ", ".join(differing) or "none"),
        ]
    print(render(rows))
    write_json(args.json, report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
