"""How far round-off moves the poles at z = 1 of the packaged robot's loops, against ``POLE_TOL``.

At rest (and on the circle, in the moving frame) the loops broken at one actuator keep the
platform's pose integrators: a defective eigenvalue at z = 1 that LAPACK returns split
into poles ``1 ± delta``. This prints the largest ``||z| - 1|`` of every pole within 1e-7
of z = 1, over each margins case of the regression fixtures (circle / start, ideal /
prototype sensors), each law of ``MARGIN_LAWS`` with the paper's and the tuned gains, the
closed loop and its four single-actuator loops; and its ratio to
:data:`mm_pin.stability.poles.POLE_TOL`.

    python analysis/pole_roundoff.py
"""

from __future__ import annotations

import numpy as np

from mm_pin.experiments.scenarios import (
    MARGIN_LAWS,
    PAPER_GAINS,
    TUNED_GAINS,
    paper_initial_state,
    paper_reference,
    resolve_law,
)
from mm_pin.model.robot import MobileManipulator
from mm_pin.references import PointToPointReference
from mm_pin.sensors import SensorSpec
from mm_pin.stability.linearise import closed_loop, linear_plant, operating_point
from mm_pin.stability.margins import loop_at
from mm_pin.stability.poles import POLE_TOL


def main() -> None:
    robot = MobileManipulator.from_urdf()
    task = robot.task_position(paper_initial_state(robot)[0])
    references = {"circle": paper_reference(), "start": PointToPointReference(task, task, 1.0, name="start")}
    worst, where = 0.0, ""
    for at, reference in references.items():
        for sensors in (None, SensorSpec.prototype()):
            for name in MARGIN_LAWS:
                for gains in (PAPER_GAINS, TUNED_GAINS):
                    law = resolve_law(name, robot, reference, gains, 1e-3)
                    model = closed_loop(linear_plant(robot, operating_point(robot, reference, law)), law, 1e-3, sensors)
                    systems = [("closed loop", model.A_cl)]
                    systems += [(f"loop {i}", np.asarray(loop_at(model, i).A)) for i in range(4)]
                    for what, A in systems:
                        z = np.linalg.eigvals(A)
                        near = z[np.abs(z - 1.0) < 1e-7]
                        split = float(np.abs(np.abs(near) - 1.0).max(initial=0.0))
                        if split > worst:
                            sensed = "prototype" if sensors is not None else "ideal"
                            worst, where = split, f"{name}/{gains.name} at {at}, {sensed} sensors, {what}"
    print(f"largest ||z| - 1| of a pole within 1e-7 of z = 1: {worst:.3g} ({where})")
    print(f"POLE_TOL = {POLE_TOL:g}: {POLE_TOL / worst:.0f} times larger" if worst > 0 else "no split")


if __name__ == "__main__":
    main()
