"""A plain decentralised baseline: resolved-rate kinematics and a PD-like velocity loop.

Each actuator runs its own loop, ``tau_i = Kv_i (nu_cmd,i - nu_i)``, on a velocity command
resolved from the task as in industrial practice:
``nu_cmd = argmin || W^(1/2) (J nu - (p_dot_ref + Kp (p_ref - p))) ||^2`` (the
proportional task gain makes it a PD on position). No model and no acceleration feedback.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.laws.protocol import Law, task_jacobian, task_position, wrap_angle
from mm_pin.laws.rac import check_gain_vector, weighted_resolution
from mm_pin.model.robot import ACTUATOR_NAMES, TASK_NAMES, MobileManipulator
from mm_pin.references.base import TaskReference
from mm_pin.validation import FloatArray


def pd_step(
    t: float, y: FloatArray, mq: FloatArray, ref: FloatArray, x: FloatArray, p: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Resolved rate + velocity loop; p = (Kp (5), w (5), Kv (4))."""
    error = ref[0:5] - task_position(mq)
    error[2] = wrap_angle(error[2])
    nu_cmd = weighted_resolution(task_jacobian(mq), p[5:10], ref[5:10] + p[0:5] * error)
    return p[10:14] * (nu_cmd - y[7:11]), x, np.concatenate((nu_cmd, error))


class DecentralisedPD(Law):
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
    needs = frozenset({"task_position", "J"})
    signal_sizes = {"nu_cmd": 4, "task_error": 5}
    step = staticmethod(pd_step)

    def __init__(
        self,
        robot: MobileManipulator,
        reference: TaskReference,
        Kp: ArrayLike,
        Kv: ArrayLike,
        heading_weight: float = 1e-3,
    ) -> None:
        self.model = robot
        self.robot = robot
        self.reference = reference
        self.Kp = check_gain_vector(Kp, 5, "Kp", TASK_NAMES)
        self.Kv = check_gain_vector(Kv, 4, "Kv", ACTUATOR_NAMES, positive=True)
        w = float(check_gain_vector([heading_weight], 1, "heading_weight", ("phi",))[0])
        self._w = np.array([1.0, 1.0, w, 1.0, 1.0])
        self.reset()

    def params(self) -> FloatArray:
        return np.concatenate([self.Kp, self._w, self.Kv])

    def param_names(self) -> tuple[str, ...]:
        return (*(f"Kp_{n}" for n in TASK_NAMES), *(f"w_{n}" for n in TASK_NAMES), *(f"Kv_{a}" for a in ACTUATOR_NAMES))
