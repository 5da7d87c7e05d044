"""The certified AFC inertia of the packaged robot next to the tuned and the paper's IN (README table).

    python analysis/afc_inertia_design.py

Designs IN with :func:`mm_pin.design.afc_inertia` (joint box x payload 0-2 kg x +/-20 %
inertia, 33 x 33 grid corners) and, for it, the tuned IN and the paper's IN, prints the
worst estimator radius rho(I - M_r^-1 IN) over 59 x 53 arm angles: on the nominal robot,
and at the two extremes of the set (0.8 M_r; 1.2 M_r plus a 2 kg payload), which bind.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np

from mm_pin.design import afc_inertia, estimator_radius, mass_matrix_model
from mm_pin.disturbances import with_inertia_scale, with_payload
from mm_pin.references import PointToPointReference
from mm_pin.robot import MobileManipulator
from mm_pin.scenarios import PAPER_GAINS, TUNED_GAINS, make_controller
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


if __name__ == "__main__":
    main()
