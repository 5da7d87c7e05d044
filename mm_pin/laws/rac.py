"""Resolved acceleration control (paper, eqs. 12-16), and "RAC only".

For each task row ``p`` (the paper's ``(x_F, y_F, phi, x_E, y_E)``, or another robot's
task: :class:`mm_pin.model.layout.TaskSpec`) the RAC forms the commanded task acceleration

    a_p = p_ddot_ref + Kd_p (p_dot_ref - p_dot) + Kp_p (p_ref - p)        (eqs. 12-16)

and resolves it into actuator accelerations through the task Jacobian (``p_dot = J nu``,
``p_ddot = J nu_dot + J_dot nu``, :meth:`MobileManipulator.task_kinematics`):

    nu_dot_ref = argmin || W^(1/2) (J nu_dot + J_dot nu - a) ||^2.

Five tasks, four actuators on the packaged robot: the heading is not independent of F's
motion (the platform is nonholonomic; F's velocity fixes the two wheel rates, and with
them omega). The paper leaves this implicit; here the heading enters the weighted least
squares with weight ``heading_weight`` and the paper's very small heading gains
(Kp = 0.004, Kd = 0.001), so that it biases the solution only slightly. The tip rows are
met exactly by the arm joints away from arm singularities. An arm with more joints than
E has coordinates adds its coordinates as posture rows, weighted ``posture_weight``
(small): they pick, among the resolutions that meet the task, the one that keeps the arm
near its posture reference.

"RAC only" (paper, section 3.1, "directly connected to the actuators") applies
``tau = IN nu_dot_ref``, a fixed diagonal inertia times the resolved acceleration, with
no disturbance compensation.

The arithmetic is written once, in :func:`resolved_acceleration` (a helper any law may
call, from Python or compiled), and the laws of this family are pure steps on the law
protocol (:mod:`mm_pin.laws.protocol`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidGainsError
from mm_pin.laws.linalg import jitable, saturated, weighted_resolution_into, wrap_angle
from mm_pin.laws.protocol import (
    KINEMATIC_QUANTITIES,
    Law,
    ModelQuantitiesKernel,
    Size,
    check_reference,
    measurement_vector,
    reference_sample,
    views,
)
from mm_pin.model.layout import Layout, TaskSpec
from mm_pin.model.robot import MobileManipulator
from mm_pin.references.base import TaskReference
from mm_pin.sensors import Measurement
from mm_pin.validation import FloatArray, as_vector

#: The paper's task rows (x_F, y_F, phi, x_E, y_E).
PAPER_ROWS: tuple[str, ...] = TaskSpec.planar().rows
#: The paper's RAC gains per kind of task row (section 5): (Kp [1/s^2], Kd [1/s]).
PAPER_ROW_GAINS: dict[str, tuple[float, float]] = {"F": (450.0, 320.0), "phi": (0.004, 0.001), "E": (325.0, 260.0)}
#: Gains of a posture row (an arm coordinate held as a task row): slow, critically damped.
POSTURE_GAINS: tuple[float, float] = (4.0, 4.0)


def check_gain_vector(
    value: ArrayLike,
    size: int | None,
    name: str,
    labels: tuple[str, ...] | None = None,
    *,
    positive: bool = False,
    unbounded: bool = False,
) -> FloatArray:
    """Validate a diagonal gain: shape (size,) (any length >= 1 for None), finite, >= 0 (> 0 with ``positive``).

    With ``unbounded``, +inf is accepted too (a limit that is not there).
    """
    if size is None:
        size = int(np.size(value)) if np.ndim(value) == 1 and np.size(value) >= 1 else -1
        if size < 1:
            raise InvalidGainsError(f"{name} has shape {np.shape(value)}, expected a vector of one value per entry")
    infinite: np.ndarray | None = None
    if unbounded:
        try:
            raw = np.array(value, dtype=np.float64)
        except (TypeError, ValueError):
            raw = None  # as_vector says what is wrong with it
        if raw is not None:
            infinite = np.isposinf(raw)
            value = np.where(np.isposinf(raw), 1.0, raw)
    array = as_vector(value, size, name, labels, error=InvalidGainsError)
    if infinite is not None:
        array[infinite] = np.inf
    bad = array <= 0 if positive else array < 0
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        expected = "> 0" if positive else ">= 0"
        label = f" ({labels[i]})" if labels is not None else ""
        raise InvalidGainsError(f"{name}[{i}]{label} = {array[i]:g}, expected {expected}")
    array.setflags(write=False)
    return array


def _row_kind(row: str) -> str:
    return "F" if row.endswith("_F") else ("phi" if row == "phi" else ("E" if row.endswith("_E") else "posture"))


def task_weights(task: TaskSpec, heading_weight: float, posture_weight: float) -> FloatArray:
    """W's diagonal (n_task,): 1 for points, ``heading_weight`` for phi, ``posture_weight`` for posture rows."""
    by_kind = {"phi": heading_weight, "posture": posture_weight}
    return np.array([by_kind.get(_row_kind(r), 1.0) for r in task.rows])


@dataclass(frozen=True)
class RACGains:
    """Gains of the resolved acceleration control, one per task row (the paper's order (x_F, y_F, phi, x_E, y_E)).

    Attributes
    ----------
    Kp : ndarray, shape (n_task,)
        Proportional gains in [1/s^2].
    Kd : ndarray, shape (n_task,)
        Derivative gains in [1/s].
    heading_weight : float
        Weight of the heading row in the least-squares resolution (>= 0; 0 ignores it).
    posture_weight : float
        Weight of posture rows (arm coordinates held as task rows), >= 0.
    rows : tuple of str, optional
        The task rows the gains are for (:attr:`mm_pin.model.layout.Layout.task_names`):
        checked against a robot's task, and named in messages. Without it, five gains
        are named as the paper's rows in messages and any task of their size takes them.
    """

    Kp: FloatArray
    Kd: FloatArray
    heading_weight: float = 1.0
    posture_weight: float = 1e-3
    rows: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        rows = None if self.rows is None else tuple(str(r) for r in self.rows)
        object.__setattr__(self, "rows", rows)
        size = None if rows is None else len(rows)
        labels = rows
        if labels is None and np.ndim(self.Kp) == 1 and np.size(self.Kp) == len(PAPER_ROWS):
            labels = PAPER_ROWS
        object.__setattr__(self, "Kp", check_gain_vector(self.Kp, size, "Kp", labels))
        object.__setattr__(self, "Kd", check_gain_vector(self.Kd, self.Kp.size, "Kd", labels))
        for name in ("heading_weight", "posture_weight"):
            value = getattr(self, name)
            try:
                w = float(value)
            except (TypeError, ValueError):
                w = float("nan")
            if not (np.isfinite(w) and w >= 0):
                raise InvalidGainsError(f"{name} = {value!r}, expected a finite number >= 0")
            object.__setattr__(self, name, w)

    @classmethod
    def paper(cls) -> RACGains:
        """Section 5: Kp = diag(450, 450, 0.004, 325, 325), Kd = diag(320, 320, 0.001, 260, 260)."""
        return cls(Kp=np.array([450.0, 450.0, 0.004, 325.0, 325.0]), Kd=np.array([320.0, 320.0, 0.001, 260.0, 260.0]))

    @classmethod
    def for_task(cls, task: TaskSpec) -> RACGains:
        """The paper's gains carried to any task by the kind of each row (F, heading, E; posture rows slow)."""
        gains = [PAPER_ROW_GAINS.get(_row_kind(r), POSTURE_GAINS) for r in task.rows]
        return cls(Kp=np.array([g[0] for g in gains]), Kd=np.array([g[1] for g in gains]), rows=task.rows)

    def weights(self, task: TaskSpec | None = None) -> FloatArray:
        """W's diagonal (n_task,): 1 for points, ``heading_weight`` for phi, ``posture_weight`` for posture rows."""
        return task_weights(TaskSpec.planar() if task is None else task, self.heading_weight, self.posture_weight)

    def check(self, layout: Layout) -> None:
        """Refuse gains for another task than ``layout``'s (other rows, or another size)."""
        if self.rows is not None and self.rows != layout.task_names:
            raise InvalidGainsError(
                f"the gains are for the task rows ({', '.join(self.rows)}), the robot's are "
                f"({', '.join(layout.task_names)}); RACGains.for_task(robot.layout.task) gives the paper's gains for it"
            )
        if self.Kp.size != layout.n_task:
            raise InvalidGainsError(
                f"Kp and Kd have {self.Kp.size} values, expected {layout.n_task} ({', '.join(layout.task_names)}); "
                "RACGains.for_task(robot.layout.task) gives the paper's gains for any task"
            )


# ----------------------------------------------------------------------------- the arithmetic, once
# Each helper writes into arrays it is given (a law's workspace, :attr:`Law.workspace`), so that a
# compiled step allocates nothing; the allocating forms (weighted_resolution, task_error,
# resolved_acceleration, saturate) are these with fresh arrays, for laws written with NumPy expressions.
@jitable
def weighted_resolution(J: FloatArray, w: FloatArray, b: FloatArray) -> FloatArray:
    """``argmin || W^(1/2) (J x - b) ||^2`` (n,) by the normal equations ``J^T W J x = J^T W b``."""
    n = J.shape[1]
    out = np.empty(n)
    weighted_resolution_into(J, w, b, out, np.empty((n, n)))
    return out


@jitable
def task_error_into(mq: Any, ref: Any, angle: FloatArray, error: FloatArray) -> None:
    """``error = p_ref - p`` (n_task,), its angle rows wrapped to [-pi, pi) (``angle``: 1 on those rows)."""
    for i in range(error.shape[0]):
        e = ref.position[i] - mq.task_position[i]
        error[i] = wrap_angle(e) if angle[i] != 0.0 else e


@jitable
def task_error(mq: Any, ref: Any, angle: FloatArray) -> FloatArray:
    """``p_ref - p`` (n_task,), its angle rows wrapped to [-pi, pi) (``angle``: 1 on those rows)."""
    error = np.empty(ref.position.shape[0])
    task_error_into(mq, ref, angle, error)
    return error


@jitable
def resolved_acceleration_into(
    y: Any,
    mq: Any,
    ref: Any,
    Kp: FloatArray,
    Kd: FloatArray,
    w: FloatArray,
    angle: FloatArray,
    nu_dot_ref: FloatArray,
    error: FloatArray,
    a: FloatArray,
    A: FloatArray,
) -> None:
    """``nu_dot_ref`` (n,) in [rad/s^2] and the task error ``p_ref - p`` (n_task,) of eqs. 12-16, in place.

    ``y``, ``mq`` and ``ref`` are the law protocol's views (needs task_position, J,
    Jdot_nu); ``Kp``, ``Kd`` (n_task,) the task gains, ``w`` (n_task,) the diagonal of W,
    ``angle`` (n_task,) 1 on the rows whose error wraps. ``a`` (n_task,) and ``A`` (n, n)
    are scratch: ``a`` is left holding ``a_p - J_dot nu``.
    """
    J = mq.J
    task_error_into(mq, ref, angle, error)
    for i in range(error.shape[0]):
        p_dot = 0.0  # (J nu)_i
        for j in range(J.shape[1]):
            p_dot += J[i, j] * y.nu[j]
        a_p = ref.acceleration[i] + Kd[i] * (ref.velocity[i] - p_dot) + Kp[i] * error[i]  # eqs. 12-16
        a[i] = a_p - mq.Jdot_nu[i]
    weighted_resolution_into(J, w, a, nu_dot_ref, A)


@jitable
def resolved_acceleration(
    y: Any, mq: Any, ref: Any, Kp: FloatArray, Kd: FloatArray, w: FloatArray, angle: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``nu_dot_ref`` (n,) in [rad/s^2] and the task error ``p_ref - p`` (n_task,) of eqs. 12-16.

    As :func:`resolved_acceleration_into`, into fresh arrays.
    """
    n, n_task = y.nu.shape[0], ref.position.shape[0]
    nu_dot_ref, error = np.empty(n), np.empty(n_task)
    resolved_acceleration_into(y, mq, ref, Kp, Kd, w, angle, nu_dot_ref, error, np.empty(n_task), np.empty((n, n)))
    return nu_dot_ref, error


@jitable
def saturate(tau: FloatArray, limit: FloatArray) -> FloatArray:
    """``tau`` clipped to ``[-limit, limit]`` entry by entry (:func:`~mm_pin.laws.linalg.saturated`)."""
    out = np.empty(tau.shape[0])
    for i in range(tau.shape[0]):
        out[i] = saturated(tau[i], limit[i])
    return out


#: The workspace of the RAC family's steps (:attr:`Law.workspace`): the torque, the signal vector
#: (nu_dot_ref and the task error are its first blocks), the resolution's right side and matrix.
RAC_WORKSPACE: Mapping[str, Size | tuple[Size, ...]] = {
    "tau": "actuator",
    "sig": "signals",
    "a": "task",
    "normal": ("actuator", "actuator"),
}


@jitable
def rac_signals(y: Any, ref: Any, p: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(nu_dot_ref, error, rest)``: views of the workspace's signal vector ``p.sig`` by block."""
    n, n_task = y.nu.shape[0], ref.position.shape[0]
    return p.sig[:n], p.sig[n : n + n_task], p.sig[n + n_task :]


def rac_step(t: float, y: Any, mq: Any, ref: Any, x: FloatArray, p: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    """RAC only: ``tau = IN nu_dot_ref``, clipped to the torque limit."""
    nu_dot_ref, error, _ = rac_signals(y, ref, p)
    resolved_acceleration_into(y, mq, ref, p.Kp, p.Kd, p.w, p.angle, nu_dot_ref, error, p.a, p.normal)
    for i in range(p.tau.shape[0]):
        p.tau[i] = saturated(p.IN[i] * nu_dot_ref[i], p.limit[i])
    return p.tau, x, p.sig


def limit_vector(torque_limit: FloatArray | None, n: int) -> FloatArray:
    """The torque limit as a parameter block (n,): infinite where there is none."""
    return np.full(n, np.inf) if torque_limit is None else np.asarray(torque_limit, dtype=np.float64)


class ResolvedAcceleration:
    """The RAC law of eqs. 12-16 as a callable: measurement and time in, ``nu_dot_ref`` out.

    A convenience over :func:`resolved_acceleration` with model quantities computed on
    ``robot`` in Python (laws get them from the loop instead).

    Parameters
    ----------
    robot : MobileManipulator
        The controller's kinematic model (its URDF dimensions).
    reference : TaskReference
        The task reference.
    gains : RACGains
        PD gains and weights.
    """

    def __init__(self, robot: MobileManipulator, reference: TaskReference, gains: RACGains) -> None:
        gains.check(robot.layout)
        self.robot = robot
        self.reference = reference
        self.gains = gains
        self._kernel = ModelQuantitiesKernel(robot)

    def __call__(self, t: float, y: Measurement) -> tuple[FloatArray, FloatArray]:
        """``nu_dot_ref`` (n,) in [rad/s^2] and the task error ``p_ref - p`` (n_task,)."""
        layout = self.robot.layout
        yy = measurement_vector(y)
        mq = self._kernel(yy, KINEMATIC_QUANTITIES)
        yv, mqv, refv = views(layout, yy, mq, reference_sample(self.reference, t, layout))
        g = self.gains
        angle = np.array(layout.task.angles, dtype=np.float64)
        return resolved_acceleration(yv, mqv, refv, g.Kp, g.Kd, g.weights(layout.task), angle)


class RACLaw(Law):
    """Common part of the RAC family: robot, reference, task gains and torque limit.

    Parameters
    ----------
    robot : MobileManipulator
        The controller's model (kinematics, and dynamics for computed torque).
    reference : TaskReference
        Task reference (its rows are the robot's task rows).
    gains : RACGains
        RAC gains, one per task row.
    torque_limit : array_like, shape (n,), optional
        Saturation ``|tau_i| <= limit_i`` in [N m].
    """

    needs = KINEMATIC_QUANTITIES
    parameters: ClassVar[Mapping[str, Size]] = {
        "Kp": "task",
        "Kd": "task",
        "w": "task",
        "angle": "task",
        "limit": "actuator",
    }
    signal_sizes = {"nu_dot_ref": "actuator", "task_error": "task"}
    workspace = RAC_WORKSPACE

    def __init__(
        self,
        robot: MobileManipulator,
        reference: TaskReference,
        gains: RACGains,
        torque_limit: ArrayLike | None = None,
    ) -> None:
        layout = robot.layout
        gains.check(layout)
        check_reference(reference, layout, self.name)
        self.model = robot
        self.reference = reference
        self.gains = gains
        self.torque_limit = (
            None
            if torque_limit is None
            else check_gain_vector(
                torque_limit, layout.n, "torque_limit", layout.actuator_names, positive=True, unbounded=True
            )
        )
        self.reset()

    @property
    def robot(self) -> MobileManipulator:
        """The controller's model (the same as :attr:`model`)."""
        assert self.model is not None
        return self.model

    def _actuator_vector(self, value: ArrayLike, name: str, *, positive: bool) -> FloatArray:
        layout = self.robot.layout
        return check_gain_vector(value, layout.n, name, layout.actuator_names, positive=positive)

    def _rac_params(self) -> dict[str, FloatArray]:
        g, task = self.gains, self.robot.layout.task
        return {
            "Kp": g.Kp,
            "Kd": g.Kd,
            "w": g.weights(task),
            "angle": np.array(task.angles, dtype=np.float64),
            "limit": limit_vector(self.torque_limit, self.robot.layout.n),
        }

    def is_smooth(self) -> bool:
        return self.torque_limit is None


class RAC(RACLaw):
    """RAC only: ``tau = IN nu_dot_ref`` with a fixed diagonal inertia IN.

    Parameters
    ----------
    robot : MobileManipulator
        The controller's kinematic model.
    reference : TaskReference
        Task reference.
    gains : RACGains
        RAC gains.
    IN : array_like, shape (n,)
        Diagonal inertia in [kg m^2], actuator order (for the packaged robot wheel L,
        wheel R, joint 1, joint 2).
    torque_limit : array_like, shape (n,), optional
        Saturation ``|tau_i| <= limit_i`` in [N m].
    """

    name = "rac"
    parameters = {**RACLaw.parameters, "IN": "actuator"}
    step = staticmethod(rac_step)

    def __init__(
        self,
        robot: MobileManipulator,
        reference: TaskReference,
        gains: RACGains,
        IN: ArrayLike,
        torque_limit: ArrayLike | None = None,
    ) -> None:
        super().__init__(robot, reference, gains, torque_limit)
        self.IN = self._actuator_vector(IN, "IN", positive=True)

    def params(self) -> dict[str, FloatArray]:
        return {**self._rac_params(), "IN": self.IN}
