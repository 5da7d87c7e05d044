"""A user's law against the built-in laws, side by side in one run: µs per simulated ms.

The paper's vibration scenario (RAC-family tuned gains, ideal ActuatorSensors, 1 ms step
and period, the paper's start and circle), 3 s runs of ``Simulator.run``, best of
``--repeats`` on the process's CPU clock, in one process after a warm-up run of each law
(so numba's compilation is not timed). Rows:

* the built-in RAC-AFC, RAC-PIAFC, computed torque and PD on the compiled loop (laws
  compiled by numba from their Python step);
* the README's sliding-mode law (``examples/sliding_mode.py``), compiled, and the same
  law as plain Python (``jit = False``: the compiled loop calls its step with the GIL);
* the built-in RAC-AFC on the Python loop (``backend="python"``), for reference;
* Pinocchio's own work per closed-loop step called from C++ (``floor_step_seconds``).

    python bench/bench_user_law.py [--json bench/results/user_law-DATE.json] [--repeats 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "examples"))

from _protocol import environment, render, write_json  # noqa: E402
from sliding_mode import SlidingMode  # noqa: E402

import mm_pin as mp  # noqa: E402
from mm_pin.plants import compiled  # noqa: E402


class PlainSlidingMode(SlidingMode):
    name = "sliding-mode (plain Python)"
    jit = False


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers as JSON here")
    parser.add_argument("--repeats", type=int, default=5, help="runs per law (default 5)")
    parser.add_argument("--duration", type=float, default=3.0, help="simulated seconds per run (default 3)")
    args = parser.parse_args()
    robot = mp.MobileManipulator.from_urdf()
    ref, g = mp.paper_reference(), mp.TUNED_GAINS
    q0, nu0 = mp.paper_initial_state(robot)
    laws = {
        "rac-afc (built-in)": (mp.RACAFC(robot, ref, g.rac, g.IN), "auto"),
        "rac-piafc (built-in)": (mp.RACPIAFC(robot, ref, g.rac, g.IN_P, g.IN_I, 1e-3), "auto"),
        "computed-torque (built-in)": (mp.ComputedTorque(robot, ref, g.rac), "auto"),
        "pd (built-in)": (mp.CONTROLLERS["pd"](robot, ref, g, 1e-3), "auto"),
        "sliding-mode (user, compiled)": (SlidingMode(robot, ref), "auto"),
        "sliding-mode (user, plain Python)": (PlainSlidingMode(robot, ref), "auto"),
        "rac-afc (built-in, Python loop)": (mp.RACAFC(robot, ref, g.rac, g.IN), "python"),
    }
    sim = mp.Simulator(robot)
    per_ms: dict[str, float] = {}
    modes: dict[str, str] = {}
    for name, (law, backend) in laws.items():
        sim.run(law, q0, nu0, 0.05, backend=backend)  # compile (numba) and warm up
        best = float("inf")
        for _ in range(args.repeats):
            sensors = mp.ActuatorSensors(mp.SensorSpec.ideal(), 1e-3)
            t0 = time.process_time()
            res = sim.run(
                law, q0, nu0, args.duration, disturbance=mp.Vibration.paper(), sensors=sensors, backend=backend
            )
            best = min(best, time.process_time() - t0)
        per_ms[name] = 1e6 * best / (1e3 * args.duration)
        modes[name] = f"{res.metadata['backend']} loop, law {res.metadata['law_mode']}"
    floor = min(compiled.floor_step_seconds(robot, q0, nu0, 2000) for _ in range(50)) * 1e6
    base = per_ms["rac-afc (built-in)"]
    rows = [(name, f"{value:7.2f} µs/ms  {value / base:5.2f}x  ({modes[name]})") for name, value in per_ms.items()]
    rows.append(("Pinocchio's work per step, from C++", f"{floor:7.2f} µs"))
    rows.append(("built-in RAC-AFC / Pinocchio floor", f"{base / floor:7.2f}"))
    print(render(rows))
    write_json(
        args.json,
        {
            **environment(),
            "duration_s": args.duration,
            "repeats": args.repeats,
            "us_per_simulated_ms": per_ms,
            "ratio_to_builtin_rac_afc": {k: v / base for k, v in per_ms.items()},
            "modes": modes,
            "pinocchio_floor_us": floor,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
