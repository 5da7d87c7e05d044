"""How far round-off carries in a disturbed skid: why the two slip loops are compared undisturbed there.

    python analysis/slip_roundoff.py [--duration 0.3]

RAC-PIAFC from the paper's start (the wheels skid) under the paper's vibration, with the
drives' limits, on the slip plant (k = 1e5 N s/m, dt = 0.1 ms). Prints the largest
difference in the actuator speeds ``nu`` over the run between: the compiled loop and the
compiled loop with one wheel's initial speed moved by 1e-15 rad/s; the compiled loop and
the Python loop (which differ in round-off only: Eigen's LU against LAPACK's). When the
two are alike, the loops' difference is round-off amplified by the run itself.
"""

from __future__ import annotations

import argparse

import numpy as np

import mm_pin as mp
from mm_pin.experiments.scenarios import (
    PAPER_SCENARIOS,
    TUNED_GAINS,
    make_controller,
    paper_initial_state,
    scenario_reference,
)
from mm_pin.model.actuators import ActuatorLimits
from mm_pin.plants.slip import SlipPlant
from mm_pin.sensors import ActuatorSensors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=0.3, help="simulated seconds (default 0.3)")
    args = parser.parse_args()
    robot = mp.MobileManipulator.from_urdf()
    q0, nu0 = paper_initial_state(robot)
    scenario = PAPER_SCENARIOS["vibration"]

    def run(nu: np.ndarray, backend: str) -> mp.SimResult:
        law = make_controller("rac-piafc", robot, scenario_reference(robot, scenario), TUNED_GAINS, scenario.Ts)
        sim = mp.Simulator(SlipPlant(robot), dt=1e-4, Ts=scenario.Ts, actuators=ActuatorLimits.from_robot(robot))
        return sim.run(
            law,
            q0,
            nu,
            args.duration,
            disturbance=scenario.disturbance,
            sensors=ActuatorSensors(scenario.sensors, scenario.Ts),
            backend=backend,
        )

    native = run(nu0, "native")
    moved = run(nu0 + np.array([1e-15, 0.0, 0.0, 0.0]), "native")
    python = run(nu0, "python")
    print(f"over {args.duration:g} s, largest |nu| difference [rad/s]:")
    print(f"  compiled loop, nu0 moved by 1e-15:  {np.abs(native.nu - moved.nu).max():.3g}")
    print(f"  compiled loop against Python loop:  {np.abs(native.nu - python.nu).max():.3g}")


if __name__ == "__main__":
    main()
