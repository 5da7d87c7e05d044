"""The compiled closed-loop run in this checkout against another, side by side: microseconds per simulated ms.

A plain script, not a test. The paper's run (``--duration`` s of the circle under the paper's
vibration, tuned gains, 1 ms step and period, ideal sensors) of each built-in law, on the
rolling plant without and with its support loads logged (``RollingPlant(robot, loads=True)``,
what a sweep point runs), timed on the process's CPU clock in this checkout and in
``--baseline CHECKOUT`` (its own compiled extension built in place), the two alternating run by
run so that both see the same machine; the minimum over ``--repeats`` is kept. The baseline
runs in a child process with the same interpreter; its commit is recorded.

    python bench/bench_run_ab.py --baseline CHECKOUT [--duration 10] [--repeats 9]
                                 [--json bench/results/run_ab-DATE.json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _protocol import environment, render, write_json  # noqa: E402

#: The runs timed, as (law, loads): each law of the RAC family and computed torque, both plants.
CASES = [(law, loads) for law in ("rac-afc", "rac-piafc", "computed-torque") for loads in (False, True)]

#: Run in each checkout: builds the runs, then times the one named on each line read from stdin.
CHILD = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
import mm_pin as mp
from mm_pin.experiments.scenarios import TUNED_GAINS, make_controller
from mm_pin.plants.rolling import RollingPlant
assert mp.__file__.startswith(sys.argv[1]), mp.__file__
duration = float(sys.argv[2])
robot = mp.MobileManipulator.from_urdf()
q0, nu0 = mp.paper_initial_state(robot)
laws = {}
def run(law, loads):
    if law not in laws:
        laws[law] = make_controller(law, robot, mp.paper_reference(), TUNED_GAINS, 1e-3)
    sim = mp.Simulator(RollingPlant(robot, loads=loads))
    res = sim.run(laws[law], q0, nu0, duration, disturbance=mp.Vibration.paper())
    assert res.metadata["law_mode"] == "compiled" and res.metadata["status"] == "completed", res.metadata
for case in json.loads(sys.argv[3]):
    run(*case)
print("ready", flush=True)
for line in sys.stdin:
    law, loads = json.loads(line)
    t0 = time.process_time()
    run(law, loads)
    print(time.process_time() - t0, flush=True)
"""


def _child(root: Path, duration: float) -> subprocess.Popen[str]:
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(root.resolve()), str(duration), json.dumps(CASES)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert child.stdout is not None
    if child.stdout.readline().strip() != "ready":
        raise SystemExit(f"bench_run_ab.py: the checkout at {root} failed:\n{child.communicate()[1]}")
    return child


def _time(child: subprocess.Popen[str], case: tuple[str, bool]) -> float:
    assert child.stdin is not None and child.stdout is not None
    child.stdin.write(json.dumps(case) + "\n")
    child.stdin.flush()
    return float(child.stdout.readline())


def _commit(root: Path) -> str:
    out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip() or "unknown"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, required=True, help="the other checkout (extension built in place)")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run (default 10)")
    parser.add_argument("--repeats", type=int, default=9, help="runs per case and checkout, the minimum kept")
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers as JSON here")
    args = parser.parse_args()
    here, there = HERE.parent, args.baseline
    children = {"this": _child(here, args.duration), "baseline": _child(there, args.duration)}
    best: dict[str, dict[str, float]] = {key: {} for key in children}
    for _ in range(args.repeats):
        for case in CASES:
            label = f"{case[0]}{' + loads' if case[1] else ''}"
            for key, child in children.items():
                seconds = _time(child, case)
                best[key][label] = min(best[key].get(label, float("inf")), seconds)
    for child in children.values():
        child.communicate()
    per_ms = {key: {label: 1e6 * s / (args.duration * 1000) for label, s in runs.items()} for key, runs in best.items()}
    rows = []
    for label in per_ms["this"]:
        a, b = per_ms["baseline"][label], per_ms["this"][label]
        rows.append((label, f"{a:7.3f} -> {b:7.3f} us per simulated ms  ({a / b:4.2f}x)"))
    print(render(rows))
    report: dict[str, Any] = {
        "environment": environment(),
        "protocol": {"duration_s": args.duration, "repeats": args.repeats, "clock": "process CPU, minimum"},
        "commit": _commit(here),
        "baseline_commit": _commit(there),
        "us_per_simulated_ms": per_ms,
    }
    if args.json is not None:
        write_json(args.json, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
