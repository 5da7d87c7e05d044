"""The rolling plant: the constraint projected out, the reduced dynamics integrated by a commutator-free RK4.

The plant state is ``(q, nu)``: the configuration on its manifold (Pinocchio's
representation, SE(2) for the platform and circles for the wheels) and the reduced
velocity. It is integrated with the fourth-order *commutator-free* Runge-Kutta method of
Celledoni, Marthinsen and Owren (2003), which is classical RK4 on the velocity and takes
every configuration update through ``pinocchio.integrate`` (the exponential map), so q
stays on the manifold and the method keeps order 4 on the non-commutative SE(2):

    Y2 = Y ⊕ h/2 F1,  Y3 = Y ⊕ h/2 F2,  Y4 = Y2 ⊕ h (F3 - F1/2),
    Y' = Y ⊕ h/12 (3 F1 + 2 F2 + 2 F3 - F4) ⊕ h/12 (-F1 + 2 F2 + 2 F3 + 3 F4),

with ``F = (S nu, nu_dot)``. On the velocity (a vector space) these reduce to the
textbook RK4 weights 1/6, 1/3, 1/3, 1/6. The torque is held over the step; the
disturbance ``tau_d(t)`` is evaluated at every stage time (the middle two share t + h/2).
The first stage's acceleration is known at the step's start: ``nu_dot`` under the torque
held before, corrected by ``M_r^-1 (tau_new - tau_old)`` when the law changes it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from mm_pin.errors import InvalidInputError
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants import compiled
from mm_pin.plants.base import DisturbanceFn, Plant
from mm_pin.plants.kernels import PlantKernel, solve
from mm_pin.plants.loads import SupportLoads
from mm_pin.validation import FloatArray


class RollingPlant(Plant):
    """The rolling plant of one robot (module docstring): exact while friction suffices.

    Parameters
    ----------
    robot : MobileManipulator
        The robot.
    loads : SupportLoads or bool, optional
        Log, at every step, the support loads ``N`` (n_contacts,) in [N] of these
        :class:`~mm_pin.plants.loads.SupportLoads` (True: the robot's, with equal contact
        stiffness) and the rolling constraint's forces ``lambda`` (3,) in [N]: lateral, long
        left, long right (:func:`mm_pin.model.dynamics.constraint_forces`), at the step's state
        under its total torque ``tau + tau_d``. :func:`mm_pin.experiments.support.load_history`
        then reads them instead of recomputing them. Default False: nothing logged.
    """

    name = "rolling"

    def __init__(self, robot: MobileManipulator, loads: SupportLoads | bool = False) -> None:
        super().__init__(robot)
        self._data = robot.model.createData()
        self._kernel: PlantKernel | None = None
        self._empty: Mapping[str, FloatArray] = {}
        if loads is True:
            loads = SupportLoads(robot)
        elif loads is not False and not isinstance(loads, SupportLoads):
            raise InvalidInputError(f"loads = {loads!r}, expected True, False or a SupportLoads")
        elif isinstance(loads, SupportLoads) and loads.robot is not robot:
            raise InvalidInputError(f"loads are of the robot {loads.robot.source}, not of the plant's {robot.source}")
        self.loads: SupportLoads | None = loads or None

    def signal_sizes(self) -> Mapping[str, int]:
        if self.loads is None:
            return {}
        return {"N": len(self.loads.contacts), "lambda": 3}

    def metadata(self) -> dict[str, Any]:
        if self.loads is None:
            return {"plant": self.name}
        return {"plant": self.name, "load_stiffness": self.loads.stiffness.tolist()}

    def start(self, q: FloatArray, nu: FloatArray, tau: FloatArray, tau_d: FloatArray, dt: float) -> None:
        robot = self.robot
        kernel = self._kernel
        if kernel is None or kernel.dt != dt:
            kernel = self._kernel = PlantKernel(robot.model, self._data, robot.S_pin, dt)
        self._accel, self._step = kernel.accel, kernel.step
        self._coordinates = robot.coordinates
        self._q_pin = robot.coordinates.to_pin(q)
        self._q = q.tolist()
        self._nu = np.array(nu, dtype=np.float64)
        self._dt = dt
        self._nu_dot, self._M_r = self._accel(self._q_pin, self._nu, tau + tau_d)
        self._a1: FloatArray | None = None

    def configuration(self) -> list[float]:
        return self._q

    def velocity(self) -> FloatArray:
        return self._nu

    def measured_acceleration(self) -> FloatArray:
        return self._nu_dot

    def command(self, tau_old: FloatArray, tau_new: FloatArray) -> None:
        self._a1 = self._nu_dot + solve(self._M_r, tau_new - tau_old)

    def advance(
        self, tau: FloatArray, tau_d: FloatArray, t: float, disturbance: DisturbanceFn | None, last: bool
    ) -> tuple[FloatArray, Mapping[str, FloatArray]]:
        a1 = self._nu_dot if self._a1 is None else self._a1
        self._a1 = None
        signals = self._empty if self.loads is None else self._load_signals(a1, tau + tau_d)
        if not last:
            h = self._dt
            if disturbance is None:
                self._next = self._step(self._q_pin, self._nu, a1, tau, tau)
            else:
                d_mid = disturbance(t + 0.5 * h)
                d_end = disturbance(t + h)
                self._next = self._step(self._q_pin, self._nu, a1, tau + d_mid, tau + d_end)
        return a1, signals

    def _load_signals(self, nu_dot: FloatArray, total: FloatArray) -> Mapping[str, FloatArray]:
        """The logged ``N`` and ``lambda`` at the current state, acceleration ``nu_dot`` and torque ``total``."""
        assert self.loads is not None
        N, lam = self.loads.rolling_signals(self._q, self._nu, nu_dot, total)
        return {"N": N, "lambda": lam}

    def finite(self) -> bool:
        q_pin, nu = self._next
        return bool(np.isfinite(nu).all() and np.isfinite(q_pin).all())

    def settle(self, total: FloatArray) -> None:
        self._q_pin, self._nu = self._next
        self._q = self._coordinates.unwrap(self._q, self._q_pin)
        self._nu_dot, self._M_r = self._accel(self._q_pin, self._nu, total)

    def native(self) -> Any:
        model = compiled.robot_model(self.robot)  # raises when the extension is not built
        if self.loads is None:
            return compiled.extension.RollingPlant(model)
        return compiled.extension.RollingPlant(model, *compiled.loads_arguments(self.robot, self.loads))
