"""Benchmark of the closed loop: floor, plant step, controller step, closed-loop step, real-time factor.

A plain script, not a test: nothing here is asserted. Protocol (as ``bench/bench_plant.py``,
with shorter and more repeats, because this 2-core machine is shared): each timed quantity
is ``--repeats`` repeats of ``--calls`` back-to-back calls in a Python loop, and the
*minimum* over the repeats of the mean time per call is reported (microseconds); many
short repeats let the minimum find the moments when no other process competes for the
core. Everything is measured in one process run, so that the ratios compare like with like.
The clock is this process's CPU time by default (``--clock cpu``: the time the process
was not running, descheduled in favour of another, is not counted), or ``--clock wall``;
the real-time factor is given on both clocks.

* floor of one closed-loop step: what Pinocchio itself must compute per plant step with
  a controller sampled at every step (Ts = dt), i.e. four ``crba`` + ``nonLinearEffects``
  pairs (the four RK4 stages) plus the controller's task kinematics, one
  ``forwardKinematics`` (with velocity and zero acceleration) + ``computeJointJacobians``
  + ``updateFramePlacements`` + two frame Jacobians and two frame classical
  accelerations (F and the tip E);
* plant step (Python loop): ``PlantKernel.step`` (three stages) + ``PlantKernel.accel`` (the
  fourth, which the rolling plant evaluates after each step), with the paper's vibration;
* controller step (Python loop): RAC-PIAFC (tuned gains) on
  ``ActuatorSensors(SensorSpec.ideal(), Ts)``, ``controller.compute(t, sensors.measure(truth))``
  plus ``controller.signals()``;
* floor called from C++: the same Pinocchio calls made by the compiled extension in a C++
  loop (:func:`mm_pin.plants.compiled.floor_step_seconds`, wall clock): Pinocchio's work alone;
* closed-loop step: ``Simulator.run`` of the paper's RAC-PIAFC run (dt = Ts = 1 ms,
  tuned gains, the paper's initial state and circle reference, vibration, ideal
  ActuatorSensors) divided by its number of steps: plant + controller + sensors +
  logging, and for the compiled loop the sampling of reference and disturbance too; on
  the compiled loop (``backend="native"``) and on the Python loop (``"python"``); its
  real-time factor is simulated seconds per wall second (best of ``--run-repeats``).
  The same run through :func:`mm_pin.experiments.compare.run_one` (which adds the metrics) is timed
  once as well.

* sweep speed-up (``--sweep-points N``, 0 to skip): N points of :func:`mm_pin.experiments.sweep.simulate_point`
  (RAC-PIAFC, vibration, 10 s, ``IN_wheel`` from 0.1 to 0.45 kg m^2) through
  :func:`mm_pin.experiments.sweep.timed_sweep` on ``--workers`` processes and on 1 (wall clock; the rows must
  be identical).

Usage::

    .venv/bin/python bench/bench_closed_loop.py [--json PATH] [--repeats 7] [--duration 20] [--sweep-points 24]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from _protocol import CLOCKS, min_per_call, render, write_json

from mm_pin.disturbances import Vibration
from mm_pin.experiments.compare import run_one
from mm_pin.experiments.scenarios import TUNED_GAINS, Scenario, make_controller, paper_initial_state, paper_reference
from mm_pin.experiments.sweep import default_workers, grid, simulate_point, timed_sweep
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants import compiled
from mm_pin.plants.kernels import PlantKernel
from mm_pin.sensors import ActuatorSensors, Measurement, SensorSpec
from mm_pin.sim.simulator import Simulator

DT = 1e-3


_clock = CLOCKS["cpu"]


def _min_per_call(fn: Callable[[], object], n: int, repeats: int) -> float:
    """:func:`min_per_call` on the clock selected by ``--clock``."""
    return min_per_call(fn, n, repeats, _clock)


def _mid_run_state(robot: MobileManipulator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """q, nu, nu_dot, tau at t = 1 s of the paper's RAC-PIAFC vibration run (a typical state)."""
    controller = make_controller("rac-piafc", robot, paper_reference(), TUNED_GAINS, DT)
    q0, nu0 = paper_initial_state(robot)
    res = Simulator(robot, dt=DT, Ts=DT).run(
        controller, q0, nu0, 1.0, disturbance=Vibration.paper(), sensors=ActuatorSensors(SensorSpec.ideal(), DT)
    )
    return res.q[-1].copy(), res.nu[-1].copy(), res.nu_dot[-1].copy(), res.tau[-1].copy(), float(res.t[-1])


def measure(repeats: int = 200, n: int = 250, duration: float = 20.0, run_repeats: int = 5) -> dict[str, Any]:
    """Run every benchmark and return the numbers (times in microseconds)."""
    robot = MobileManipulator.from_urdf()
    model = robot.model
    data = model.createData()
    q, nu, nu_dot, tau, t = _mid_run_state(robot)
    q_pin = robot.q_to_pinocchio(q)
    v_pin = robot.S_pin @ nu
    a_zero = np.zeros(model.nv)
    fid_F, fid_E = robot.task_frames
    crba, nle = pin.crba, pin.nonLinearEffects
    fk, jac, frames = pin.forwardKinematics, pin.computeJointJacobians, pin.updateFramePlacements
    frame_jac, frame_acc, lwa = pin.getFrameJacobian, pin.getFrameClassicalAcceleration, pin.LOCAL_WORLD_ALIGNED

    def four_pairs() -> None:
        crba(model, data, q_pin)
        nle(model, data, q_pin, v_pin)
        crba(model, data, q_pin)
        nle(model, data, q_pin, v_pin)
        crba(model, data, q_pin)
        nle(model, data, q_pin, v_pin)
        crba(model, data, q_pin)
        nle(model, data, q_pin, v_pin)

    def kinematics() -> None:
        fk(model, data, q_pin, v_pin, a_zero)
        jac(model, data, q_pin)
        frames(model, data)
        frame_jac(model, data, fid_F, lwa)
        frame_jac(model, data, fid_E, lwa)
        frame_acc(model, data, fid_F, lwa)
        frame_acc(model, data, fid_E, lwa)

    def floor_step() -> None:
        four_pairs()
        kinematics()

    vibration = Vibration.paper()
    kernel = PlantKernel(model, model.createData(), robot.S_pin, DT)
    tau_d = vibration(t)
    a1, _ = kernel.accel(q_pin, nu, tau + tau_d)

    def plant_step() -> None:
        q2, nu2 = kernel.step(q_pin, nu, a1, tau + vibration(t + 0.5 * DT), tau + vibration(t + DT))
        kernel.accel(q2, nu2, tau + tau_d)

    controller = make_controller("rac-piafc", robot, paper_reference(), TUNED_GAINS, DT)
    sensors = ActuatorSensors(SensorSpec.ideal(), DT)
    controller.reset()
    sensors.reset()

    def controller_step() -> None:
        truth = Measurement(t, q, nu, nu_dot, tau)
        controller.compute(t, sensors.measure(truth))
        controller.signals()

    us = 1e6
    r: dict[str, float] = {
        "floor_pairs_us": us * _min_per_call(four_pairs, n, repeats),
        "floor_kinematics_us": us * _min_per_call(kinematics, n, repeats),
        "floor_step_us": us * _min_per_call(floor_step, n, repeats),
        "plant_step_us": us * _min_per_call(plant_step, n, repeats),
        "controller_step_us": us * _min_per_call(controller_step, n, repeats),
    }

    # Pinocchio's work per closed-loop step called from C++ (no Python call overhead).
    if compiled.available():
        r["floor_native_step_us"] = us * min(compiled.floor_step_seconds(robot, q, nu, n) for _ in range(repeats))

    # The paper's run, as run_one sets it up (without the metrics), timed alone, on each loop.
    scenario = Scenario("vibration", Vibration.paper(), duration=duration, settle=min(5.0, duration / 2))
    q0, nu0 = paper_initial_state(robot)
    run_sim = Simulator(robot, dt=scenario.dt, Ts=scenario.Ts)
    run_controller = make_controller("rac-piafc", robot, paper_reference(), TUNED_GAINS, scenario.Ts)
    run_sensors = ActuatorSensors(scenario.sensors, scenario.Ts)
    statuses: list[str] = []
    n_steps = round(duration / DT)
    backends = ["native", "python"] if compiled.available() else ["python"]
    for backend in backends:

        def paper_run(backend: str = backend) -> None:
            res = run_sim.run(
                run_controller,
                q0,
                nu0,
                duration,
                disturbance=scenario.disturbance,
                sensors=run_sensors,
                backend=backend,
            )
            statuses.append(f"{res.metadata['backend']}: {res.metadata['status']}")

        best_wall = best_cpu = float("inf")
        paper_run()  # warm-up
        for _ in range(run_repeats):
            w0, c0 = time.perf_counter(), time.process_time()
            paper_run()
            best_wall = min(best_wall, time.perf_counter() - w0)
            best_cpu = min(best_cpu, time.process_time() - c0)
        per_run = best_cpu if _clock is CLOCKS["cpu"] else best_wall
        suffix = "" if backend == backends[0] else "_python"
        r[f"closed_loop_step{suffix}_us"] = us * per_run / n_steps
        r[f"run{suffix}_wall_s"] = best_wall
        r[f"run{suffix}_cpu_s"] = best_cpu
        r[f"real_time_factor{suffix}"] = duration / best_wall
        r[f"real_time_factor{suffix}_cpu"] = duration / best_cpu
        r[f"ratio_closed_loop{suffix}_to_floor_step"] = r[f"closed_loop_step{suffix}_us"] / r["floor_step_us"]
    w0, c0 = time.perf_counter(), time.process_time()
    outcome = run_one(robot, "rac-piafc", scenario)
    wall_run_one, cpu_run_one = time.perf_counter() - w0, time.process_time() - c0
    r["run_one_wall_s"] = wall_run_one
    r["run_one_real_time_factor"] = duration / wall_run_one
    r["run_one_real_time_factor_cpu"] = duration / cpu_run_one
    r["ratio_plant_to_floor_pairs"] = r["plant_step_us"] / r["floor_pairs_us"]
    r["ratio_controller_to_floor_kinematics"] = r["controller_step_us"] / r["floor_kinematics_us"]
    if "floor_native_step_us" in r:
        r["ratio_closed_loop_to_native_floor"] = r["closed_loop_step_us"] / r["floor_native_step_us"]
    return {
        "results": r,
        "run": {
            "status": sorted(set(statuses)),
            "backends": backends,
            "tip_error_mean_m": outcome.metrics.tip_error_mean_m,
            "diverged": outcome.metrics.diverged,
        },
        "protocol": {
            "repeats": repeats,
            "calls_per_repeat": n,
            "run": {"duration_s": duration, "dt_s": DT, "Ts_s": DT, "repeats": run_repeats},
            "controller": "rac-piafc (tuned gains, ActuatorSensors(SensorSpec.ideal(), Ts))",
            "disturbance": "vibration (paper)",
            "statistic": "min over repeats of the mean per call",
            "clock": "process CPU time" if _clock is CLOCKS["cpu"] else "wall (perf_counter)",
            "state": {"t": t, "q": q.tolist(), "nu": nu.tolist()},
        },
        "environment": {
            "python": sys.version.split()[0],
            "numpy": np.__version__,
            "pinocchio": pin.__version__,
            "machine": platform.machine(),
            "platform": platform.platform(),
            "load_average": list(os.getloadavg()),
        },
    }


def measure_sweep(points: int, workers: int) -> dict[str, Any]:
    """Wall time of a sweep of ``points`` 10 s runs on ``workers`` processes and on 1."""
    items = grid(IN_wheel=np.linspace(0.1, 0.45, points).tolist(), duration=[10.0], settle=[5.0])
    timing = timed_sweep(simulate_point, items, workers, speedup=True)
    return {
        "points": points,
        "run_s": 10.0,
        "workers": workers,
        "wall_s": timing.wall_s,
        "wall_1_worker_s": timing.wall_1_worker_s,
        "speedup": timing.speedup,
        "efficiency": (timing.speedup or 0.0) / workers,
    }


def table(report: dict[str, Any]) -> str:
    """The numbers as a fixed-width text table."""
    r = report["results"]
    d = report["protocol"]["run"]["duration_s"]
    rows = [
        ("floor: 4 x (crba + nonLinearEffects)", f"{r['floor_pairs_us']:10.2f} us"),
        ("floor: task kinematics (FK + Jacobians + 2 frames)", f"{r['floor_kinematics_us']:10.2f} us"),
        ("floor: closed-loop step (both)", f"{r['floor_step_us']:10.2f} us"),
    ]
    if "floor_native_step_us" in r:
        rows.append(("floor called from C++ (no call overhead)", f"{r['floor_native_step_us']:10.2f} us"))
    rows += [
        ("Python loop: plant step (kernel step + accel)", f"{r['plant_step_us']:10.2f} us"),
        ("Python loop: controller step (sensors + RAC-PIAFC)", f"{r['controller_step_us']:10.2f} us"),
        ("ratio Python plant / floor pairs", f"{r['ratio_plant_to_floor_pairs']:10.2f}"),
        ("ratio Python controller / floor kinematics", f"{r['ratio_controller_to_floor_kinematics']:10.2f}"),
    ]
    for suffix, label in (("", report["run"]["backends"][0]), ("_python", "python")):
        if f"closed_loop_step{suffix}_us" not in r or (suffix and label == report["run"]["backends"][0]):
            continue
        rows += [
            (f"{label} loop: closed-loop step (run / steps)", f"{r[f'closed_loop_step{suffix}_us']:10.2f} us"),
            (f"{label} loop: ratio closed loop / floor step", f"{r[f'ratio_closed_loop{suffix}_to_floor_step']:10.2f}"),
            (
                f"{label} loop: paper run {d:g} s, wall / CPU",
                f"{r[f'run{suffix}_wall_s']:7.3f} / {r[f'run{suffix}_cpu_s']:.3f} s",
            ),
            (
                f"{label} loop: real-time factor, wall (CPU)",
                f"{r[f'real_time_factor{suffix}']:10.2f} ({r[f'real_time_factor{suffix}_cpu']:.2f})",
            ),
        ]
    if "ratio_closed_loop_to_native_floor" in r:
        rows.append(
            ("native loop: ratio closed loop / floor from C++", f"{r['ratio_closed_loop_to_native_floor']:10.2f}")
        )
    rows.append(
        (
            "real-time factor via run_one (+ metrics), wall (CPU)",
            f"{r['run_one_real_time_factor']:10.2f} ({r['run_one_real_time_factor_cpu']:.2f})",
        )
    )
    sweep_report = report.get("sweep")
    if sweep_report:
        k = sweep_report["workers"]
        rows.append(
            (
                f"sweep of {sweep_report['points']} x 10 s runs: 1 / {k} workers",
                f"{sweep_report['wall_1_worker_s']:7.2f} / {sweep_report['wall_s']:.2f} s",
            )
        )
        rows.append((f"sweep speed-up on {k} workers (target >= {0.8 * k:g})", f"{sweep_report['speedup']:10.2f}"))
    return render(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="also write the numbers as JSON to this path")
    parser.add_argument("--repeats", type=int, default=200, help="repeats of each timing (default 200)")
    parser.add_argument("--calls", type=int, default=250, help="calls per repeat for the per-step items (default 250)")
    parser.add_argument("--duration", type=float, default=20.0, help="simulated seconds of the paper run (default 20)")
    parser.add_argument("--run-repeats", type=int, default=5, help="repeats of the whole run (default 5)")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="cpu", help="timing clock (default: cpu)")
    parser.add_argument("--sweep-points", type=int, default=24, help="points of the sweep timing (0: skip)")
    parser.add_argument("--workers", type=int, default=default_workers(), help="workers of the sweep (default: CPUs)")
    args = parser.parse_args(argv)
    global _clock
    _clock = CLOCKS[args.clock]
    report = measure(args.repeats, args.calls, args.duration, args.run_repeats)
    if args.sweep_points > 0:
        report["sweep"] = measure_sweep(args.sweep_points, args.workers)
    print(table(report))
    write_json(args.json, report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
