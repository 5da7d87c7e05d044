"""A plant that can slip: the platform a free planar body, the wheel-ground forces from a friction law.

The rolling plant projects the rolling constraint out (``v = S nu``). Here it is not
projected: the state is Pinocchio's full planar model, q (7) and v (7) = (v_x, v_y,
omega) of the platform frame, the two wheel spins and the two arm joints, and

    M(q) v_dot + h(q, v) = B (tau + tau_d) + A^T lambda

with ``A`` the rolling constraint's rows (:func:`mm_pin.model.constraints.constraint_matrix`):
``A v`` are now the slip velocities, lateral at the contact line and longitudinal at each
wheel's contact. ``lambda`` are the ground's forces along those rows, from a regularised
Coulomb law per wheel on the slip vector ``s_i = (s_long_i, s_lat)``::

    F_i = -mu N_i s_i / sqrt(|s_i|^2 + (mu N_i / k)^2)

linear with slope ``k`` [N s/m] (the slip stiffness) for small slip, saturating at
``mu N_i``. ``N_i`` are the dynamic normal loads of :mod:`mm_pin.plants.loads` at the state and
the previous step's acceleration (a one-step lag; exact as dt -> 0). As ``k`` grows, the
slip velocities vanish wherever friction suffices and the motion tends to the rolling
plant's (``tests/test_slip.py``, ``analysis/slip_convergence.py``).

**Integration** (``dt <= MAX_DT = 0.1 ms``). The friction force is stiff: its time constant is the effective mass at
the contact over ``k`` (about 4 kg / k, 40 us at k = 1e5). The step is therefore
linearly implicit in the friction (semi-implicit Euler): the velocity update solves
``(M - dt A^T D A) dv = dt (B tau - h + A^T lambda)`` with ``D = d lambda / d s``, which
is stable for any stiffness, and the configuration moves with the new velocity on the
planar joint's group (``pin.integrate``). It is first order in dt, where the rolling
plant's RK4 is fourth: compare the two at a step small enough for the question asked.

**The loop** is the one simulator's (:class:`mm_pin.sim.simulator.Simulator` with
``plant=SlipPlant(...)``): it samples the law every ``Ts`` (a multiple of ``dt``) and
holds its torque; the law sees what a robot's sensors see: the configuration, the
actuator speeds ``nu`` (wheels, then the arm joints), their acceleration (over the last
plant step) and the torque. Every law runs on it unchanged. The disturbance is held over
each plant step at its value at the step's start.

**Its compiled twin** is the same step in C++ (``csrc/closed_loop.cpp``), run by the same
compiled loop as the rolling plant's; ``tests/test_slip.py`` compares the two step for step.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants import compiled
from mm_pin.plants.base import DisturbanceFn, Plant
from mm_pin.plants.loads import SupportLoads
from mm_pin.validation import FloatArray, as_positive

__all__ = ["MAX_DT", "MAX_STIFFNESS", "SlipModel", "SlipPlant", "check_stiffness"]

#: The stiffest friction law accepted, in [N s/m]. Its regularisation ``mu N / k`` (6e-11 m/s at 100 N) stays
#: six orders of magnitude above the round-off of a slip velocity (about 1e-16 m/s): measured on the ramped
#: start (RAC, 1 s, dt = 0.1 ms), the gap to the rolling plant is 2.09 um from k = 1e7 to 1e18 and jumps to
#: 198 um at 1e19 and 497 um at 1e30, with no warning; at 1e300 the first step overflows. By 1e7 the plant has
#: converged onto the rolling plant (the limit k -> inf, ``analysis/slip_convergence.py``).
MAX_STIFFNESS = 1e12

#: The largest plant step of the slip plant in [s]. At 1 ms, RAC on the paper's start made the
#: wheel torque alternate +/-57.6 N m every sample; at 0.1 ms it is 0.22 N m, steady.
MAX_DT = 1e-4


def check_stiffness(k: float, name: str) -> float:
    """``k`` as a slip stiffness in (0, :data:`MAX_STIFFNESS`] N s/m, or InvalidInputError naming ``name``."""
    k = as_positive(k, name)
    if k > MAX_STIFFNESS:
        raise InvalidInputError(
            f"{name} = {k:g} N s/m, expected at most {MAX_STIFFNESS:g}: stiffer, the friction law's regularisation "
            "mu N / k nears the round-off of the slip velocities and the slip plant's runs go wrong without a "
            "warning (from about 1e19); it has converged onto the rolling plant by 1e7: for rolling without "
            'slip use plant = "rolling"'
        )
    return k


@dataclass(frozen=True)
class SlipModel:
    """The wheel-ground friction law (module docstring).

    Attributes
    ----------
    stiffness : float
        ``k``, the force per slip velocity at small slip in [N s/m], in (0, :data:`MAX_STIFFNESS`].
    mu : float
        Friction coefficient, > 0 (0.6: rubber on concrete, as the metrics).
    """

    stiffness: float = 1e5
    mu: float = 0.6

    def __post_init__(self) -> None:
        check_stiffness(self.stiffness, "stiffness")
        as_positive(self.mu, "mu")

    def wheel_force(self, s: FloatArray, N: float) -> tuple[FloatArray, FloatArray]:
        """The force (2,) [N] on a wheel at slip ``s`` (2,) [m/s] and load ``N`` [N], and its Jacobian (2, 2)."""
        if N <= 0.0:
            return np.zeros(2), np.zeros((2, 2))
        c = self.mu * N
        eps = c / self.stiffness
        rho = math.sqrt(float(s @ s) + eps * eps)
        force = -c * s / rho
        jac = -c * (np.eye(2) / rho - np.outer(s, s) / rho**3)
        return force, jac


class SlipPlant(Plant):
    """The slip plant of one robot: forces and one semi-implicit step (module docstring).

    Parameters
    ----------
    robot : MobileManipulator
        The robot.
    model : SlipModel, optional
        The friction law (default ``SlipModel()``).
    stiffness : array_like, optional
        The support loads' relative contact stiffness (:class:`mm_pin.plants.loads.SupportLoads`).
    """

    name = "slip"

    def __init__(self, robot: MobileManipulator, model: SlipModel | None = None, stiffness: ArrayLike | None = None):
        super().__init__(robot)
        self.model = SlipModel() if model is None else model
        self.loads = SupportLoads(robot, stiffness)
        self._data = robot.model.createData()
        self._perm = robot.v_perm  # physical index -> Pinocchio index
        self._A = robot.A_pin  # (3, nv): slip velocities (lateral, long L, long R) from v in Pinocchio's order
        self._B = robot.B_pin  # (nv, n)

    def check_dt(self, dt: float) -> None:
        if dt > MAX_DT:
            raise InvalidInputError(
                f"dt = {dt:g} s is too coarse for the slip plant: at 1 ms the wheel's own mode under the "
                f"sampled laws chatters at the torque limit (a step artefact); use dt <= {MAX_DT:g} s"
            )

    def signal_sizes(self) -> Mapping[str, int]:
        return {"v_platform": 3, "slip": 3, "N": len(self.loads.contacts)}

    def metadata(self) -> dict[str, Any]:
        return {
            "plant": "slip",
            "slip_stiffness": self.model.stiffness,
            "mu": self.model.mu,
            "contacts": list(self.loads.contacts),
        }

    # ------------------------------------------------------------------ the physics
    def physical(
        self, q_pin: FloatArray, v_pin: FloatArray, before: list[float] | None = None
    ) -> tuple[list[float], FloatArray]:
        """Physical q (nq, a list) and v (nv,) of Pinocchio's ``q_pin``, ``v_pin``.

        With ``before`` (the previous physical q), the angles continue from it instead of
        wrapping to (-pi, pi], as the rolling plant's logs do.
        """
        coordinates = self.robot.coordinates
        q = coordinates.unwrap(before, q_pin) if before is not None else coordinates.from_pin(q_pin).tolist()
        return q, v_pin[self._perm]

    def ground_forces(self, s: FloatArray, N: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``lambda`` (3,) along A's rows, ``D = d lambda / d s`` (3, 3), and each wheel's force (2, 2)."""
        F_L, J_L = self.model.wheel_force(np.array([s[1], s[0]]), float(N[0]))
        F_R, J_R = self.model.wheel_force(np.array([s[2], s[0]]), float(N[1]))
        lam = np.array([F_L[1] + F_R[1], F_L[0], F_R[0]])
        D = np.zeros((3, 3))
        # Wheel L: (long, lat) = (s1, s0); wheel R: (s2, s0).
        D[0, 0] = J_L[1, 1] + J_R[1, 1]
        D[0, 1], D[0, 2] = J_L[1, 0], J_R[1, 0]
        D[1, 0], D[1, 1] = J_L[0, 1], J_L[0, 0]
        D[2, 0], D[2, 2] = J_R[0, 1], J_R[0, 0]
        return lam, D, np.array([F_L, F_R])

    def normal_loads(self, q_pin: FloatArray, v_pin: FloatArray, a_pin: FloatArray) -> FloatArray:
        """The dynamic normal loads (n_contacts,) [N] at the state and acceleration (Pinocchio's order)."""
        q, v = self.physical(q_pin, v_pin)
        return self.loads.normal_forces_full(q, v, a_pin[self._perm])

    def step(
        self, q_pin: FloatArray, v_pin: FloatArray, tau_total: FloatArray, a_prev: FloatArray, dt: float
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """One semi-implicit step: ``q``, ``v`` after ``dt``, the acceleration, the slip (3,) and the loads."""
        model, data = self.robot.model, self._data
        M = pin.crba(model, data, q_pin)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(model, data, q_pin, v_pin)
        N = self.normal_loads(q_pin, v_pin, a_prev)
        s = self._A @ v_pin
        lam, D, _ = self.ground_forces(s, N[:2])
        A = self._A
        lhs = M - dt * (A.T @ D @ A)
        rhs = dt * (self._B @ tau_total - h + A.T @ lam)
        dv = np.linalg.solve(lhs, rhs)
        v_next = v_pin + dv
        q_next = pin.integrate(model, q_pin, v_next * dt)
        return q_next, v_next, dv / dt, s, N

    # ------------------------------------------------------------------ the Plant interface
    def start(self, q: FloatArray, nu: FloatArray, tau: FloatArray, tau_d: FloatArray, dt: float) -> None:
        robot = self.robot
        self._dt = dt
        self._q_pin = robot.coordinates.to_pin(q)
        self._v_pin = robot.S_pin @ nu  # a rolling start
        self._a_pin = np.zeros(robot.layout.nv)  # at rest acceleration
        self._q = q.tolist()
        self._v = self._v_pin[self._perm]

    def configuration(self) -> list[float]:
        return self._q

    def velocity(self) -> FloatArray:
        return self._v[3:]

    def measured_acceleration(self) -> FloatArray:
        return self._a_pin[self._perm][3:]

    def advance(
        self, tau: FloatArray, tau_d: FloatArray, t: float, disturbance: DisturbanceFn | None, last: bool
    ) -> tuple[FloatArray, Mapping[str, FloatArray]]:
        q_next, v_next, a_next, slip, N = self.step(self._q_pin, self._v_pin, tau + tau_d, self._a_pin, self._dt)
        self._next = (q_next, v_next, a_next)
        return a_next[self._perm][3:], {"v_platform": self._v[0:3], "slip": slip, "N": N}

    def finite(self) -> bool:
        q_next, v_next, _ = self._next
        return bool(np.isfinite(q_next).all() and np.isfinite(v_next).all())

    def settle(self, total: FloatArray) -> None:
        self._q_pin, self._v_pin, self._a_pin = self._next
        self._q, self._v = self.physical(self._q_pin, self._v_pin, self._q)

    def native(self) -> Any:
        model = compiled.robot_model(self.robot)  # raises when the extension is not built
        return compiled.extension.SlipPlant(
            model,
            *compiled.loads_arguments(self.robot, self.loads),
            float(self.model.mu),
            float(self.model.stiffness),
        )
