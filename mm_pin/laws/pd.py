"""A plain decentralised baseline: resolved-rate kinematics and a PD-like velocity loop.

Each actuator runs its own loop, ``tau_i = Kv_i (nu_cmd,i - nu_i)``, on a velocity command
resolved from the task as in industrial practice:
``nu_cmd = argmin || W^(1/2) (J nu - (p_dot_ref + Kp (p_ref - p))) ||^2`` (the
proportional task gain makes it a PD on position). No model and no acceleration feedback.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.laws.linalg import weighted_resolution_into
from mm_pin.laws.protocol import Law, check_reference
from mm_pin.laws.rac import check_gain_vector, task_error_into, task_weights
from mm_pin.model.robot import MobileManipulator
from mm_pin.references.base import TaskReference
from mm_pin.validation import FloatArray


def pd_step(t: float, y: Any, mq: Any, ref: Any, x: FloatArray, p: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Resolved rate + velocity loop, into the workspace."""
    n = y.nu.shape[0]
    nu_cmd, error = p.sig[:n], p.sig[n:]
    task_error_into(mq, ref, p.angle, error)
    for i in range(error.shape[0]):
        p.b[i] = ref.velocity[i] + p.Kp[i] * error[i]
    weighted_resolution_into(mq.J, p.w, p.b, nu_cmd, p.normal)
    for i in range(n):
        p.tau[i] = p.Kv[i] * (nu_cmd[i] - y.nu[i])
    return p.tau, x, p.sig


class DecentralisedPD(Law):
    """Resolved-rate command and per-actuator velocity feedback.

    Parameters
    ----------
    robot : MobileManipulator
        Kinematic model.
    reference : TaskReference
        Task reference.
    Kp : array_like, shape (n_task,)
        Task-space position gains in [1/s].
    Kv : array_like, shape (n,)
        Actuator velocity gains in [N m s/rad].
    heading_weight : float, optional
        Weight of the heading row in the resolution.
    posture_weight : float, optional
        Weight of posture rows in the resolution.
    """

    name = "pd"
    needs = frozenset({"task_position", "J"})
    parameters = {"Kp": "task", "w": "task", "angle": "task", "Kv": "actuator"}
    signal_sizes = {"nu_cmd": "actuator", "task_error": "task"}
    workspace = {"tau": "actuator", "sig": "signals", "b": "task", "normal": ("actuator", "actuator")}
    step = staticmethod(pd_step)

    def __init__(
        self,
        robot: MobileManipulator,
        reference: TaskReference,
        Kp: ArrayLike,
        Kv: ArrayLike,
        heading_weight: float = 1e-3,
        posture_weight: float = 1e-3,
    ) -> None:
        layout = robot.layout
        check_reference(reference, layout, self.name)
        self.model = robot
        self.robot = robot
        self.reference = reference
        self.Kp = check_gain_vector(Kp, layout.n_task, "Kp", layout.task_names)
        self.Kv = check_gain_vector(Kv, layout.n, "Kv", layout.actuator_names, positive=True)
        w = check_gain_vector([heading_weight, posture_weight], 2, "weights", ("heading", "posture"))
        self._w = task_weights(layout.task, float(w[0]), float(w[1]))
        self.reset()

    def params(self) -> dict[str, Any]:
        angle = np.array(self.robot.layout.task.angles, dtype=np.float64)
        return {"Kp": self.Kp, "w": self._w, "angle": angle, "Kv": self.Kv}
