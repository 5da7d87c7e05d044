"""A plain decentralised baseline: resolved-rate kinematics and a PD-like velocity loop.

Each actuator runs its own loop, ``tau_i = Kv_i (nu_cmd,i - nu_i)``, on a velocity command
resolved from the task as in industrial practice:
``nu_cmd = argmin || W^(1/2) (J nu - (p_dot_ref + Kp (p_ref - p))) ||^2`` (the
proportional task gain makes it a PD on position). No model and no acceleration feedback.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from mm_pin._validation import FloatArray
from mm_pin.controllers.base import Controller
from mm_pin.controllers.rac import check_gain_vector, task_error
from mm_pin.references.base import TaskReference
from mm_pin.robot import ACTUATOR_NAMES, TASK_NAMES, MobileManipulator
from mm_pin.sensors import Measurement


class DecentralisedPD(Controller):
    """Resolved-rate command and per-actuator velocity feedback.

    Parameters
    ----------
    robot : MobileManipulator
        Kinematic model.
    reference : TaskReference
        Task reference.
    Kp : array_like, shape (5,)
        Task-space position gains in [1/s].
    Kv : array_like, shape (4,)
        Actuator velocity gains in [N m s/rad].
    heading_weight : float, optional
        Weight of the heading row in the resolution.
    """

    name = "pd"

    def __init__(
        self,
        robot: MobileManipulator,
        reference: TaskReference,
        Kp: ArrayLike,
        Kv: ArrayLike,
        heading_weight: float = 1e-3,
    ) -> None:
        self.robot = robot
        self.reference = reference
        self.Kp = check_gain_vector(Kp, 5, "Kp", TASK_NAMES)
        self.Kv = check_gain_vector(Kv, 4, "Kv", ACTUATOR_NAMES, positive=True)
        self._w = np.array(
            [1.0, 1.0, float(check_gain_vector([heading_weight], 1, "heading_weight", ("phi",))[0]), 1.0, 1.0]
        )
        self._signals: dict[str, FloatArray] = {}

    def compute(self, t: float, y: Measurement) -> FloatArray:
        ref = self.reference.sample(t)
        p, J, _ = self.robot._task_kinematics(y.q, y.nu)
        error = task_error(ref.position, p)
        JW = J.T * self._w
        nu_cmd = np.linalg.solve(JW @ J, JW @ (ref.velocity + self.Kp * error))
        self._signals = {"nu_cmd": nu_cmd, "task_error": error}
        return self.Kv * (nu_cmd - y.nu)

    def signals(self) -> Mapping[str, FloatArray]:
        return self._signals
