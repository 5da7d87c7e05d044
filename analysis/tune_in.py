"""The IN sweep that gives mm_pin's tuned AFC inertia (scenarios.TUNED_GAINS).

Like the paper's sweep (section 4), but scored by the linear stability of the AFC loop
with its one-sample delay: for each diagonal IN on a grid, the eigenvalues of
M_r^-1 IN at the paper's start; a choice is admissible when all of them lie in
(0, 1.5] (stability needs (0, 2)); among those, the one with the smallest spectral
radius of I - M_r^-1 IN (fastest estimator) wins.

    python analysis/tune_in.py
"""

from __future__ import annotations

import itertools

import numpy as np

from mm_pin.experiments.scenarios import PAPER_GAINS, paper_initial_state
from mm_pin.model.robot import MobileManipulator

WHEEL = np.arange(0.05, 0.801, 0.05)
JOINT_1 = np.arange(0.01, 0.301, 0.01)
JOINT_2 = np.arange(0.005, 0.0601, 0.005)


def main() -> None:
    robot = MobileManipulator.from_urdf()
    q0, _ = paper_initial_state(robot)
    M_r, _ = robot.reduced_dynamics(q0, np.zeros(4))
    print("M_r at the paper's start [kg m^2]:\n", np.array2string(M_r, precision=4))
    lam_paper = np.linalg.eigvals(np.linalg.solve(M_r, np.diag(PAPER_GAINS.IN)))
    print("eig(M_r^-1 IN_paper):", np.array2string(np.sort(lam_paper.real), precision=3), "(stable needs (0, 2))")
    D = np.diag(np.diag(M_r))
    lam_D = np.linalg.eigvals(np.linalg.solve(M_r, D)).real
    print(f"IN = c diag(M_r) is stable only for c < 2 / {lam_D.max():.4f} = {2 / lam_D.max():.4f}")
    best = None
    for w, j1, j2 in itertools.product(WHEEL, JOINT_1, JOINT_2):
        lam = np.linalg.eigvals(np.linalg.solve(M_r, np.diag([w, w, j1, j2])))
        if np.abs(lam.imag).max() > 1e-9 or lam.real.min() <= 0 or lam.real.max() > 1.5:
            continue
        rho = np.abs(1 - lam.real).max()
        if best is None or rho < best[0]:
            best = (rho, (w, w, j1, j2), np.sort(lam.real))
    assert best is not None
    rho, IN, lam = best
    print(
        f"tuned IN = {np.round(IN, 4).tolist()}  eig = {np.array2string(lam, precision=3)}  "
        f"rho(I - M^-1 IN) = {rho:.4f}"
    )


if __name__ == "__main__":
    main()
