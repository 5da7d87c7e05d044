"""The certified AFC inertia of the packaged robot next to the tuned and the paper's IN (README table).

    python analysis/afc_inertia_design.py

Designs IN with :func:`mm_pin.design.afc_inertia` (joint box x payload 0-2 kg x +/-20 %
inertia, 33 x 33 grid corners) and, for it, the tuned IN and the paper's IN, prints the
worst estimator radius rho(I - M_r^-1 IN) over 59 x 53 arm angles: on the nominal robot,
and at the two extremes of the set (0.8 M_r; 1.2 M_r plus a 2 kg payload), which bind.
Then the same for RAC-PIAFC (:func:`mm_pin.design.piafc_inertia`, with the full loop's
upper boundary for Kd = 260): the designed IN_P, IN_I next to the tuned and the paper's, on
the PIAFC estimator's radius, and the full linear loop of each design where it is tightest.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np

from mm_pin.design import afc_inertia, estimator_radius, mass_matrix_model, piafc_estimator_matrix, piafc_inertia
from mm_pin.disturbances import with_inertia_scale, with_payload
from mm_pin.experiments.scenarios import PAPER_GAINS, TUNED_GAINS, make_controller
from mm_pin.model.robot import MobileManipulator
from mm_pin.references import PointToPointReference
from mm_pin.stability import linearise


def main() -> None:
    robot = MobileManipulator.from_urdf()
    design = afc_inertia(robot, grid=33)
    alone = afc_inertia(robot, grid=33, payload_kg=0.0, inertia_error=0.0)
    nominal, loaded = mass_matrix_model(robot), mass_matrix_model(with_payload(robot, 2.0))
    (lo1, hi1), (lo2, hi2) = robot.arm_joint_limits
    angles = list(itertools.product(np.linspace(lo1, hi1, 59), np.linspace(lo2, hi2, 53)))
    print(f"certified gamma {design.gamma:.4f} (grid corners {design.gamma_grid:.4f}), margin {design.cell_margin:.4f}")
    print(f"nominal robot alone: certified gamma {alone.gamma:.4f} with IN {np.round(alone.IN, 5).tolist()}")
    print("| IN | max rho, nominal | max rho, whole set |")
    print("|---|---|---|")
    for name, IN in (("designed", design.IN), ("tuned", TUNED_GAINS.IN), ("paper", PAPER_GAINS.IN)):
        at_nominal = max(estimator_radius(nominal(t), IN) for t in angles)
        at_extremes = max(
            max(estimator_radius(0.8 * nominal(t), IN), estimator_radius(1.2 * nominal(t) + loaded(t) - nominal(t), IN))
            for t in angles
        )
        print(f"| {name} {np.round(np.asarray(IN), 4).tolist()} | {at_nominal:.4f} | {at_extremes:.4f} |")
    print(design.toml())
    # The full linear loop (RAC-AFC held at rest) where the certificate is tightest, on the 0.8-scaled plant.
    low = mass_matrix_model(robot)
    corners = list(itertools.product(*(np.linspace(lo, hi, 33) for lo, hi in robot.arm_joint_limits)))
    lam = [float(np.max(np.linalg.eigvals(np.linalg.solve(0.8 * low(t), np.diag(design.IN))).real)) for t in corners]
    theta = corners[int(np.argmax(lam))]
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, theta[0], theta[1] + 0.05])  # theta_2 = 0 is the RAC's singularity
    task = robot.task_position(q)
    law = make_controller(
        "rac-afc", robot, PointToPointReference(task, task, 1.0), replace(TUNED_GAINS, IN=design.IN), 1e-3
    )
    loop = linearise(with_inertia_scale(robot, 0.8), law)
    print(
        f"full loop at the tightest corner theta = ({theta[0]:.3f}, {theta[1] + 0.05:.3f}) on the 0.8-scaled plant: "
        f"growth radius {loop.growth_radius():.5f}, stable {loop.is_stable()}"
    )
    piafc_table(robot)


def piafc_table(robot: MobileManipulator) -> None:
    """The PIAFC estimator's worst radius: designed, tuned and paper's (IN_P, IN_I); the design's full loop."""
    design = piafc_inertia(robot, grid=33, Kd=260.0)
    nominal, loaded = mass_matrix_model(robot), mass_matrix_model(with_payload(robot, 2.0))
    (lo1, hi1), (lo2, hi2) = robot.arm_joint_limits
    angles = list(itertools.product(np.linspace(lo1, hi1, 59), np.linspace(lo2, hi2, 53)))

    def radius(M: np.ndarray, IN_P: np.ndarray, IN_I: np.ndarray) -> float:
        return float(np.abs(np.linalg.eigvals(piafc_estimator_matrix(M, IN_P, IN_I, 1e-3))).max())

    print(f"PIAFC: certified radius {design.gamma:.4f} (grid corners {design.gamma_grid:.4f})")
    print("| IN_P; IN_I | max radius, nominal | max radius, whole set |")
    print("|---|---|---|")
    cases = (
        ("designed", design.IN, design.IN_I),
        ("tuned", TUNED_GAINS.IN_P, TUNED_GAINS.IN_I),
        ("paper", PAPER_GAINS.IN_P, PAPER_GAINS.IN_I),
    )
    for name, IN_P, IN_I in cases:
        at_nominal = max(radius(nominal(t), IN_P, IN_I) for t in angles)
        at_extremes = max(
            max(radius(0.8 * nominal(t), IN_P, IN_I), radius(1.2 * nominal(t) + loaded(t) - nominal(t), IN_P, IN_I))
            for t in angles
        )
        print(
            f"| {name} {np.round(np.asarray(IN_P), 4).tolist()}; {np.round(np.asarray(IN_I), 4).tolist()} "
            f"| {at_nominal:.4f} | {at_extremes:.4f} |"
        )
    print(design.toml())
    worst, where = 0.0, None
    gains = replace(TUNED_GAINS, IN_P=design.IN, IN_I=design.IN_I)
    for theta in itertools.product(np.linspace(lo1, hi1, 9), np.linspace(lo2, hi2, 10)):  # theta_2 never 0
        q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, *theta])
        task = robot.task_position(q)
        law = make_controller("rac-piafc", robot, PointToPointReference(task, task, 1.0), gains, 1e-3)
        for scale in (0.8, 1.2):
            growth = linearise(with_inertia_scale(robot, scale), law, elbow=1 if theta[1] > 0 else -1).growth_radius()
            if growth > worst:
                worst, where = growth, (theta, scale)
    print(
        f"PIAFC design, full linear loop held at rest on 9 x 10 angles x (0.8, 1.2) inertia: worst growth radius "
        f"{worst:.5f} at theta = ({where[0][0]:.3f}, {where[0][1]:.3f}), scale {where[1]}"
    )


if __name__ == "__main__":
    main()
