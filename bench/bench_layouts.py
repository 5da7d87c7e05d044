"""The compiled closed-loop step on arms of 2 to 8 joints, each against its robot's own Pinocchio floor.

A plain script, not a test: nothing here is asserted. For each robot (the packaged one,
the packaged base carrying a generated arm, :mod:`mm_pin.model.generated`, and the real
robots of ``examples/`` at their task's start), each
built-in law and the sliding-mode example hold the robot's start for 3 s under the paper's
vibration carried to the robot's actuators, with ideal ActuatorSensors at dt = Ts = 1 ms,
on the compiled loop; the best of ``--repeats`` runs on the process's CPU clock, after a
warm-up run (numba's compilation is not timed), in microseconds per simulated millisecond
(one step per ms). A law that does not hold the start under the vibration (the default
gains of a generated arm are not tuned: RAC, with no disturbance estimate, leaves a small
tip link at 100 rad/s) is timed without the disturbance; one that diverges even then is
reported as diverged, with no time (a run that stops early times its fixed costs only).

The floor is Pinocchio's own work per closed-loop step timed in C++
(:func:`mm_pin.plants.compiled.floor_step_seconds`: four ``crba`` + ``nonLinearEffects``
pairs and the task kinematics, at that robot's start), so the ratio says what the loop
and the law add on top of the physics, robot by robot.

    python bench/bench_layouts.py [--json bench/results/layouts-DATE.json] [--repeats 5] [--robots real]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
EXAMPLES = HERE.parent / "examples"
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "examples"))

from _protocol import environment, render, write_json  # noqa: E402
from sliding_mode import SlidingMode  # noqa: E402

import mm_pin as mp  # noqa: E402
from mm_pin.errors import URDFWarning  # noqa: E402
from mm_pin.experiments.config import RunConfig, load_config  # noqa: E402
from mm_pin.experiments.scenarios import CONTROLLERS, default_gains, make_controller, paper_initial_state  # noqa: E402
from mm_pin.model.generated import ArmLink, generated_robot, planar_arm, spatial_arm  # noqa: E402
from mm_pin.plants import compiled  # noqa: E402
from mm_pin.references import PointToPointReference  # noqa: E402

#: The laws timed on every robot (CONTROLLERS' names; computed-torque-120 is computed torque again).
LAWS = ("rac", "rac-afc", "rac-piafc", "computed-torque", "pd")


def seven_joint_arm() -> list[ArmLink]:
    """Yaw, pitch, yaw, pitch, yaw, pitch, yaw: a 7-joint spatial arm of the Panda's pattern, sizes rounded."""
    axes = ("yaw", "pitch", "yaw", "pitch", "yaw", "pitch", "yaw")
    lengths = (0.05, 0.3, 0.05, 0.3, 0.05, 0.1, 0.05)
    masses = (0.6, 0.5, 0.4, 0.4, 0.3, 0.2, 0.1)
    return [
        ArmLink(a, length, mass, rise=0.05 if k == 1 else 0.0, lower=-2.8, upper=2.8)
        for k, (a, length, mass) in enumerate(zip(axes, lengths, masses, strict=True))
    ]


def robots(which: str = "generated") -> dict[str, tuple[mp.MobileManipulator, np.ndarray, np.ndarray]]:
    """Each robot with the start it is timed at: the paper's (generated arms), the example's task start (real ones)."""
    out: dict[str, tuple[mp.MobileManipulator, np.ndarray, np.ndarray]] = {}
    if which in ("generated", "all"):
        for label, robot in {
            "packaged (2 joints)": mp.MobileManipulator.from_urdf(),
            "planar 3 joints": generated_robot(planar_arm(3)),
            "planar 4 joints": generated_robot(planar_arm(4)),
            "spatial 4 joints": generated_robot(spatial_arm()),
            "spatial 7 joints": generated_robot(seven_joint_arm()),
        }.items():
            out[label] = (robot, *paper_initial_state(robot))
    if which in ("real", "all"):
        for stem, (robot, config) in example_robots().items():
            assert config.task is not None
            out[f"{stem} (examples/)"] = (robot, *config.task.start(robot))
    return out


def example_robots() -> dict[str, tuple[mp.MobileManipulator, RunConfig]]:
    """The real robots of ``examples/*.toml`` (their URDF warnings silenced), each with its run file, by file stem."""
    out = {}
    for path in sorted(EXAMPLES.glob("*.toml")):
        config = load_config(path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", URDFWarning)
            out[path.stem] = (mp.MobileManipulator.from_urdf(config.urdf, **config.robot_options), config)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers as JSON here")
    parser.add_argument("--repeats", type=int, default=5, help="runs per law (default 5)")
    parser.add_argument("--duration", type=float, default=3.0, help="simulated seconds per run (default 3)")
    parser.add_argument(
        "--robots",
        choices=("generated", "real", "all"),
        default="all",
        help="the packaged and generated arms, the real robots of examples/ (at their task's start), or both",
    )
    args = parser.parse_args()
    if not compiled.available():
        print(f"the compiled loop is not built: {compiled.IMPORT_ERROR}", file=sys.stderr)
        return 1
    report: dict[str, dict[str, object]] = {}
    rows: list[tuple[str, str]] = []
    for label, (robot, q0, nu0) in robots(args.robots).items():
        layout = robot.layout
        gains = default_gains(robot)
        task = robot.task_position(q0)
        reference = PointToPointReference(task, task, 1.0)
        vibration = mp.Vibration.paper().for_layout(layout)
        floor = min(compiled.floor_step_seconds(robot, q0, nu0, 2000) for _ in range(50)) * 1e6
        laws = {name: make_controller(name, robot, reference, gains, 1e-3) for name in LAWS}
        assert set(LAWS) <= set(CONTROLLERS)
        laws["sliding-mode (example)"] = SlidingMode(robot, reference, gains, 1e-3)
        sim = mp.Simulator(robot)
        per_ms: dict[str, float | None] = {}
        status: dict[str, str] = {}
        for name, law in laws.items():
            sim.run(law, q0, nu0, 0.05, raise_on_divergence=False)  # compile and warm up
            condition = "vibration"
            for disturbance in (vibration, None):
                condition = "vibration" if disturbance is not None else "no disturbance"
                best = float("inf")
                for _ in range(args.repeats):
                    sensors = mp.ActuatorSensors(mp.SensorSpec.ideal(), 1e-3)
                    t0 = time.process_time()
                    res = sim.run(
                        law, q0, nu0, args.duration, disturbance=disturbance, sensors=sensors, raise_on_divergence=False
                    )
                    best = min(best, time.process_time() - t0)
                    if res.metadata["status"] != "completed":
                        break
                if res.metadata["status"] == "completed":
                    break
            done = res.metadata["status"] == "completed"
            per_ms[name] = 1e6 * best / (len(res) - 1) if done else None
            status[name] = f"{res.metadata['backend']} loop, law {res.metadata['law_mode']}, " + (
                condition if done else f"diverged at {res.t[-1]:.3f} s: {res.metadata.get('reason', '')}"
            )
        report[label] = {
            "n_arm": layout.n_arm,
            "n": layout.n,
            "n_task": layout.n_task,
            "task": list(layout.task_names),
            "pinocchio_floor_us": floor,
            "us_per_step": per_ms,
            "ratio_to_floor": {k: (None if v is None else v / floor) for k, v in per_ms.items()},
            "status": status,
        }
        rows.append((f"{label}: n = {layout.n}, n_task = {layout.n_task}", f"floor {floor:6.2f} µs"))
        for name, value in per_ms.items():
            timing = f"{'—':>7}{'':22}" if value is None else f"{value:7.2f} µs/step  {value / floor:5.2f}x floor"
            rows.append((f"  {name}", f"{timing}  ({status[name]})"))
    print(render(rows))
    write_json(
        args.json,
        {
            **environment(),
            "duration_s": args.duration,
            "repeats": args.repeats,
            "clock": "process CPU time",
            "robots": report,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
