"""Benchmark of the plant's hot path: floor, forward dynamics, one RK4 step, a whole run.

A plain script, not a test: nothing here is asserted. Protocol: each timed quantity is
``--repeats`` repeats of ``N`` back-to-back calls in a Python loop, and the *minimum*
per-call time over the repeats is reported (in microseconds), which is the least noisy
estimate of the cost on an otherwise idle machine. Everything is measured in one process
run, on one state:

* floor: one ``pin.crba`` + one ``pin.nonLinearEffects`` pair on this model (the two
  Pinocchio calls every forward-dynamics evaluation needs), and four such pairs, the
  floor of one RK4 step (four stages);
* ``robot.forward_dynamics``: the public, validated path;
* ``PlantKernel.accel``: the rolling plant's forward dynamics (:mod:`mm_pin.plants.kernels`);
* ``PlantKernel.step``: one commutator-free RK4 plant step;
* ``Simulator.run``: a whole open-loop run (``ZeroTorque``), its time per plant step and
  its real-time factor (simulated seconds per wall second).

Usage::

    .venv/bin/python bench/bench_plant.py [--json PATH] [--repeats 7] [--duration 20]

The run is made with ``Bounds(joint_limits=False)``: from this initial state the free arm
reaches its URDF limit of joint 1 after about 18 s, and a benchmark must not stop early.
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from _protocol import min_per_call, render, write_json

from mm_pin.laws.controller import ZeroTorque
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants.kernels import PlantKernel
from mm_pin.sim.simulator import Bounds, Simulator

Q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 1.2])
NU0 = np.array([2.0, 1.5, 0.2, -0.2])
TAU0 = np.zeros(4)
DT = 1e-3


def measure(repeats: int = 7, n: int = 20000, duration: float = 20.0, run_repeats: int = 3) -> dict[str, Any]:
    """Run every benchmark and return the numbers (times in microseconds)."""
    robot = MobileManipulator.from_urdf()
    model = robot.model
    data = model.createData()
    sim = Simulator(robot, dt=DT, bounds=Bounds(joint_limits=False))
    kernel = PlantKernel(model, model.createData(), robot.S_pin, DT)
    q_pin = robot.q_to_pinocchio(Q0)
    v_pin = robot.S_pin @ NU0
    crba, nle = pin.crba, pin.nonLinearEffects

    def pair() -> None:
        crba(model, data, q_pin)
        nle(model, data, q_pin, v_pin)

    def four_pairs() -> None:
        crba(model, data, q_pin)
        nle(model, data, q_pin, v_pin)
        crba(model, data, q_pin)
        nle(model, data, q_pin, v_pin)
        crba(model, data, q_pin)
        nle(model, data, q_pin, v_pin)
        crba(model, data, q_pin)
        nle(model, data, q_pin, v_pin)

    a1, _ = kernel.accel(q_pin, NU0, TAU0)
    us = 1e6
    results: dict[str, float] = {
        "floor_pair_us": us * min_per_call(pair, n, repeats),
        "floor_step_us": us * min_per_call(four_pairs, n // 4, repeats),
        "forward_dynamics_us": us * min_per_call(lambda: robot.forward_dynamics(Q0, NU0, TAU0), n, repeats),
        "accel_us": us * min_per_call(lambda: kernel.accel(q_pin, NU0, TAU0), n, repeats),
        "step_us": us * min_per_call(lambda: kernel.step(q_pin, NU0, a1, TAU0, TAU0), n // 4, repeats),
    }
    controller = ZeroTorque()
    wall = min_per_call(lambda: sim.run(controller, Q0, NU0, duration), 1, run_repeats)
    n_steps = round(duration / DT)
    results["run_wall_s"] = wall
    results["run_per_step_us"] = us * wall / n_steps
    results["real_time_factor"] = duration / wall
    results["ratio_accel_to_floor_pair"] = results["accel_us"] / results["floor_pair_us"]
    results["ratio_step_to_floor_step"] = results["step_us"] / results["floor_step_us"]
    results["ratio_run_step_to_floor_step"] = results["run_per_step_us"] / results["floor_step_us"]
    return {
        "results": results,
        "protocol": {
            "repeats": repeats,
            "calls_per_repeat": {"pair": n, "four_pairs": n // 4, "fd": n, "accel": n, "step": n // 4},
            "run": {"duration_s": duration, "dt_s": DT, "repeats": run_repeats, "controller": controller.name},
            "statistic": "min over repeats of the mean per call",
            "q0": Q0.tolist(),
            "nu0": NU0.tolist(),
        },
        "environment": {
            "python": sys.version.split()[0],
            "numpy": np.__version__,
            "pinocchio": pin.__version__,
            "machine": platform.machine(),
            "processor": platform.processor(),
            "platform": platform.platform(),
        },
    }


def table(report: dict[str, Any]) -> str:
    """The numbers as a fixed-width text table."""
    r = report["results"]
    rows = [
        ("floor: crba + nonLinearEffects (1 pair)", f"{r['floor_pair_us']:10.2f} us"),
        ("floor: one RK4 step (4 pairs)", f"{r['floor_step_us']:10.2f} us"),
        ("robot.forward_dynamics (public)", f"{r['forward_dynamics_us']:10.2f} us"),
        ("PlantKernel.accel", f"{r['accel_us']:10.2f} us"),
        ("PlantKernel.step (RK4)", f"{r['step_us']:10.2f} us"),
        (f"Simulator.run {report['protocol']['run']['duration_s']:g} s, per step", f"{r['run_per_step_us']:10.2f} us"),
        ("Simulator.run wall time", f"{r['run_wall_s']:10.3f} s"),
        ("real-time factor (sim s / wall s)", f"{r['real_time_factor']:10.2f}"),
        ("ratio accel / floor pair", f"{r['ratio_accel_to_floor_pair']:10.2f}"),
        ("ratio step / floor step", f"{r['ratio_step_to_floor_step']:10.2f}"),
        ("ratio run step / floor step", f"{r['ratio_run_step_to_floor_step']:10.2f}"),
    ]
    return render(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="also write the numbers as JSON to this path")
    parser.add_argument("--repeats", type=int, default=7, help="repeats of each timing (default 7)")
    parser.add_argument("--calls", type=int, default=20000, help="calls per repeat for the fast items")
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds of the run (default 20)")
    parser.add_argument("--run-repeats", type=int, default=3, help="repeats of the whole run (default 3)")
    args = parser.parse_args(argv)
    report = measure(args.repeats, args.calls, args.duration, args.run_repeats)
    print(table(report))
    write_json(args.json, report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
