"""Benchmark of the slip plant's closed loop: the compiled loop against the Python loop, per plant step.

A plain script, not a test: nothing here is asserted. The run is the feasibility table's
hardest slip case (``analysis/feasibility.py``): RAC-PIAFC (tuned gains) from the paper's
start, the paper's vibration (``PAPER_SCENARIOS["vibration"]``: its disturbance and its ideal
actuator sensors), drive limits, k = 1e5 N s/m, dt = 0.1 ms,
Ts = 1 ms. Each backend runs it ``--repeats`` times and the best time per plant step is
reported (CPU clock of this process by default, or ``--clock wall``), with the real-time
factor (simulated seconds per second). The law is compiled by numba before the timing
(its first run is not timed), so the compiled loop's figure is the loop's, not numba's.

Usage::

    .venv/bin/python bench/bench_slip.py [--duration 1] [--repeats 5] [--json PATH]
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _protocol import CLOCKS, render, write_json  # noqa: E402

import mm_pin as mp  # noqa: E402
from mm_pin.experiments.scenarios import (  # noqa: E402
    PAPER_SCENARIOS,
    TUNED_GAINS,
    make_controller,
    paper_initial_state,
    scenario_reference,
)
from mm_pin.model.actuators import ActuatorLimits  # noqa: E402
from mm_pin.plants import compiled  # noqa: E402
from mm_pin.plants.slip import SlipModel, SlipPlant  # noqa: E402
from mm_pin.sensors import ActuatorSensors  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.0, help="simulated seconds per run (default 1)")
    parser.add_argument("--repeats", type=int, default=5, help="runs per backend; the best counts (default 5)")
    parser.add_argument("--clock", choices=tuple(CLOCKS), default="cpu")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    clock = CLOCKS[args.clock]
    robot = mp.MobileManipulator.from_urdf()
    scenario = dataclasses.replace(PAPER_SCENARIOS["vibration"], duration=args.duration, settle=0.5)
    q0, nu0 = paper_initial_state(robot)
    dt = 1e-4
    steps = round(args.duration / dt)

    def run(backend: str) -> float:
        law = make_controller("rac-piafc", robot, scenario_reference(robot, scenario), TUNED_GAINS, 1e-3)
        t0 = clock()
        sim = mp.Simulator(
            SlipPlant(robot, SlipModel(stiffness=1e5)), dt=dt, Ts=1e-3, actuators=ActuatorLimits.from_robot(robot)
        )
        result = sim.run(
            law,
            q0,
            nu0,
            args.duration,
            disturbance=scenario.disturbance,
            sensors=ActuatorSensors(scenario.sensors, 1e-3),
            backend=backend,
        )
        elapsed = clock() - t0
        assert result.metadata["backend"] == backend
        return elapsed

    backends = ["python"] + (["native"] if compiled.available() else [])
    report: dict[str, object] = {"python": platform.python_version(), "clock": args.clock, "steps": steps}
    rows = [("steps per run", f"{steps} (dt = 0.1 ms, {args.duration:g} s)")]
    for backend in backends:
        run(backend)  # warm-up: numba's compilation, first-touch allocations
        best = min(run(backend) for _ in range(args.repeats))
        report[f"{backend}_us_per_step"] = 1e6 * best / steps
        report[f"{backend}_realtime_factor"] = args.duration / best
        rows.append(
            (f"{backend} loop", f"{1e6 * best / steps:8.2f} us/step   real-time factor {args.duration / best:6.2f}")
        )
    if len(backends) == 2:
        ratio = float(report["python_us_per_step"]) / float(report["native_us_per_step"])  # type: ignore[arg-type]
        report["speedup"] = ratio
        rows.append(("speed-up", f"{ratio:.1f} x"))
    print(render(rows))
    write_json(args.json, report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
