"""Metrics of a run: track errors of E and F, energy, peak torque, support loads, friction, saturation.

All errors are Euclidean distances in the world, in [m] (in the plane, and in 3-D for the
end effector of a spatial arm, whose task holds ``z_E``). Means, RMS and maxima
are taken after a settling window (``settle`` seconds, default 5 s) so that the initial
transient (the paper starts the tip 0.14 m from its reference) does not dominate; the
window is stated in every table.

Whether a real robot could make the run (:mod:`mm_pin.experiments.support`): the normal force at every
ground contact from the 3-D Newton-Euler equations at the run's motion (load transfer
included), the tip-over margin of the centre of pressure, and each wheel's friction use
``sqrt(F_long^2 + F_lat^2) / (mu N)`` with those dynamic loads; the run is *valid* while
every contact is loaded and both wheels stay within friction. Saturation time is the time
an actuator's torque is at or beyond its URDF ``effort`` limit.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from mm_pin.errors import InvalidInputError
from mm_pin.experiments.support import load_history, logged_loads, support_loads
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants.loads import SupportLoads
from mm_pin.references.base import TaskReference
from mm_pin.sim.result import SimResult
from mm_pin.validation import FloatArray, as_positive

GRAVITY = 9.81
#: Every how many logged samples the support loads and the validity are evaluated.
LOAD_STRIDE = 10
#: The run's metadata keys a :class:`RunMetrics` repeats as its ``conditions``.
_CONDITIONS = (
    "dt",
    "Ts",
    "start",
    "task",
    "plant",
    "limits",
    "actuator_limits",
    "payload_kg",
    "log_every",
    "gains",
    "sensor_spec",
    "slip_stiffness",
    "load_stiffness",
    "robot_sha256",
)


@dataclass(frozen=True)
class TrackErrors:
    """Euclidean track errors over time.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Time in [s].
    tip : ndarray, shape (N,)
        ``|E - E_ref|`` in [m].
    F : ndarray, shape (N,)
        ``|F - F_ref|`` in [m].
    heading : ndarray, shape (N,)
        phi_ref - phi in [rad], wrapped to (-pi, pi].
    """

    t: FloatArray
    tip: FloatArray
    F: FloatArray
    heading: FloatArray


def track_errors(robot: MobileManipulator, result: SimResult, reference: TaskReference, stride: int = 1) -> TrackErrors:
    """Track errors of a run against its reference, every ``stride`` samples."""
    if stride < 1:
        raise InvalidInputError(f"stride = {stride}, expected an integer >= 1")
    task = robot.layout.task
    t = result.t[::stride]
    q = result.q[::stride]
    ref = reference.path(t)
    pos = _task_positions(robot, q) if len(q) else np.zeros((0, task.size))
    E = [task.index(r) for r in ("x_E", "y_E", "z_E") if r in task.rows]
    F_rows = [task.index("x_F"), task.index("y_F")]
    phi = task.index("phi")
    tip = np.linalg.norm(pos[:, E] - ref[:, E], axis=1)
    F = np.linalg.norm(pos[:, F_rows] - ref[:, F_rows], axis=1)
    heading = (ref[:, phi] - pos[:, phi] + np.pi) % (2 * np.pi) - np.pi
    return TrackErrors(t, tip, F, heading)


def _task_positions(robot: MobileManipulator, q: FloatArray) -> FloatArray:
    """The task positions of the rows of ``q``: the compiled loop's in one call where it is built, else Python's."""
    from mm_pin.plants import compiled

    if compiled.available() and q.ndim == 2 and q.shape[1] == robot.layout.nq and np.isfinite(q).all():
        return compiled.task_positions(robot, q)
    return robot.task_positions(q)  # the reference, and what refuses (naming a bad row)


def static_normal_forces(robot: MobileManipulator, q: FloatArray) -> FloatArray:
    """Normal loads at rest in [N] at ``q``, one per contact (:class:`mm_pin.plants.loads.SupportLoads`)."""
    zero = np.zeros(robot.layout.n)
    return SupportLoads(robot).normal_forces(robot.check_q(q), zero, zero)


def friction_ratio(
    robot: MobileManipulator, result: SimResult, mu: float = 0.6, stride: int = LOAD_STRIDE
) -> FloatArray:
    """Per-sample max over the wheels of ``|ground force| / (mu N)``, every ``stride`` samples, with dynamic N.

    Above 1, the rolling-without-slip assumption is violated (inf: a wheel unloaded).
    """
    return support_loads(robot, result, mu=mu, stride=stride).friction_use.max(axis=1)


def saturation_time(robot: MobileManipulator, result: SimResult, longest: bool = False) -> FloatArray:
    """Per actuator, the total time in [s] its torque is at or beyond the URDF ``effort`` limit, shape (n,).

    ``longest``: the longest single stretch instead of the total.
    """
    if len(result) < 2:
        return np.zeros(robot.layout.n)
    return _time_on(np.abs(result.tau) >= robot.effort_limits * (1.0 - 1e-9), result.t, longest)


def _time_on(flags: np.ndarray, t: FloatArray, longest: bool = False) -> FloatArray:
    """Per column of ``flags`` (N, n), the time [s] it holds, each sample counting until the next.

    The total, or with ``longest`` the longest stretch of consecutive samples.
    """
    dt = np.diff(t)
    if not longest:
        return (flags[:-1] * dt[:, None]).sum(axis=0)
    out = np.zeros(flags.shape[1])
    for j in range(flags.shape[1]):
        on = flags[:-1, j]
        # cumulative time, restarted at every sample where the flag is off
        run = np.cumsum(np.where(on, dt, 0.0))
        base = np.maximum.accumulate(np.where(on, 0.0, run))
        out[j] = float((run - base).max(initial=0.0))
    return out


def drive_limited_time(result: SimResult, longest: bool = False) -> FloatArray:
    """Per actuator, the total time in [s] its torque sits on what its drive can give, shape (n,).

    On the effort limit or on the torque-speed line at the logged speed
    (:meth:`mm_pin.model.actuators.ActuatorLimits.bounds`), with the drives the run was made
    with (its ``actuator_limits``); zeros for a run without limits. This counts what
    :func:`saturation_time` misses: a drive near its no-load speed gives far less than its
    effort, and a start that rides the torque-speed line is limited all along it. ``longest``:
    the longest single stretch instead of the total.
    """
    from mm_pin.model.actuators import ActuatorLimits

    n = result.tau.shape[1]
    drives = result.metadata.get("actuator_limits")
    if len(result) < 2 or not drives:
        return np.zeros(n)
    lo, hi = ActuatorLimits(drives["effort"], drives["speed"]).bounds(result.nu)
    tol = 1e-9 * np.maximum(1.0, np.abs(result.tau))
    return _time_on((result.tau >= hi - tol) | (result.tau <= lo + tol), result.t, longest)


@dataclass(frozen=True)
class RunMetrics:
    """Summary numbers of one run, SI units (the keys of ``mm-pin compare --json``).

    ``energy_J`` is the net mechanical work of the actuators, the integral of tau . nu:
    negative when the disturbances feed energy in. A diverged run has NaN errors and
    ``slip = None`` (unknown). The support metrics (module docstring) are per contact
    (``contacts``) and per actuator (wheel L, wheel R, joint 1, joint 2);
    ``valid_intervals`` are the ``(start, end)`` times in [s] where the run is valid.
    ``physical_until_s`` is the time of the first sample that is not valid (the last
    evaluated sample's if there is none; samples every ``load_stride``-th logged step): the run
    is a trajectory the robot can make only up to there. What follows an invalid sample (a
    contact lifting, a wheel skidding) is the rolling model's, not the robot's, however
    valid its later samples look. ``saturation_s`` is, per
    actuator, the total time its torque is at or beyond its URDF effort;
    ``drive_limited_s`` the total time it is on its drive's bound, the effort or the
    torque-speed line (:func:`drive_limited_time`); ``saturation_longest_s`` and
    ``drive_limited_longest_s`` the longest single stretch of each. ``conditions`` says what was run
    and how it was judged: the run's dt, Ts, start, task, plant, limits (and the drives'
    values), payload, log stride, gain set, sensors (their specification; None for sensors without one),
    the slip plant's friction stiffness, the support loads' contact stiffness and the
    robot's URDF digest from its metadata, and the friction coefficient ``mu`` and the
    stride ``load_stride`` the support loads were evaluated at.
    """

    controller: str
    disturbance: str
    diverged: bool
    settle_s: float
    tip_error_mean_m: float
    tip_error_rms_m: float
    tip_error_max_m: float
    F_error_mean_m: float
    F_error_rms_m: float
    F_error_max_m: float
    heading_error_mean_rad: float
    energy_J: float
    peak_torque_Nm: float
    friction_ratio_max: float
    friction_ratio_settled_max: float
    slip: bool | None
    contacts: tuple[str, ...] = ()
    normal_load_min_N: tuple[float, ...] = ()
    tip_margin_min_m: float = float("nan")
    saturation_s: tuple[float, ...] = ()
    valid_fraction: float = float("nan")
    valid_intervals: tuple[tuple[float, float], ...] = ()
    physical_until_s: float = float("nan")
    drive_limited_s: tuple[float, ...] = ()
    conditions: dict[str, Any] = field(default_factory=dict)
    saturation_longest_s: tuple[float, ...] = ()
    drive_limited_longest_s: tuple[float, ...] = ()

    @property
    def physical(self) -> bool:
        """Whether every evaluated sample was valid: the run is a trajectory the robot can make throughout."""
        return bool(self.valid_intervals) and self.valid_fraction == 1.0

    def as_dict(self) -> dict[str, object]:
        """A JSON-ready record."""
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in asdict(self).items()}


def compute_metrics(
    robot: MobileManipulator,
    result: SimResult,
    reference: TaskReference,
    *,
    controller: str | None = None,
    disturbance: str | None = None,
    settle: float = 5.0,
    mu: float = 0.6,
    load_stride: int | None = None,
) -> RunMetrics:
    """Metrics of ``result`` after ``settle`` seconds; a diverged run gives NaN errors.

    Parameters
    ----------
    robot : MobileManipulator
        The plant the run was simulated on.
    result : SimResult
        The run.
    reference : TaskReference
        Its task reference.
    controller, disturbance : str, optional
        Labels (default: from the result's metadata).
    settle : float
        Settling window in [s] excluded from the error statistics.
    mu : float
        Friction coefficient of the wheels on the ground (0.6: rubber on concrete).
    load_stride : int, optional
        Evaluate the support loads and the validity at every ``load_stride``-th logged
        sample. Default: every sample of a run that logged its loads (a rolling plant with
        ``loads``, or the slip plant: no cost), every :data:`LOAD_STRIDE`-th of any other
        (each recomputed sample costs about 0.1 ms).
    """
    settle = as_positive(settle, "settle", allow_zero=True)
    support = SupportLoads(robot)
    if load_stride is None:
        load_stride = 1 if logged_loads(support, result) else LOAD_STRIDE
    elif isinstance(load_stride, bool) or not isinstance(load_stride, int) or load_stride < 1:
        raise InvalidInputError(f"load_stride = {load_stride!r}, expected an integer >= 1 (1: every logged sample)")
    conditions = {key: result.metadata.get(key) for key in _CONDITIONS}
    conditions.update(mu=float(mu), load_stride=load_stride)
    controller = controller or str(result.metadata.get("controller", "?"))
    disturbance = disturbance or str(result.metadata.get("disturbance") or "none")
    power = np.einsum("ij,ij->i", result.tau, result.nu)
    energy = float(np.trapezoid(power, result.t)) if len(result) > 1 else 0.0
    peak = float(np.abs(result.tau).max(initial=0.0))
    saturated = tuple(float(x) for x in saturation_time(robot, result))
    limited = tuple(float(x) for x in drive_limited_time(result))
    saturated_longest = tuple(float(x) for x in saturation_time(robot, result, longest=True))
    limited_longest = tuple(float(x) for x in drive_limited_time(result, longest=True))
    if result.diverged:
        nan = float("nan")
        return RunMetrics(
            controller,
            disturbance,
            True,
            settle,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            energy,
            peak,
            nan,
            nan,
            None,
            saturation_s=saturated,
            drive_limited_s=limited,
            conditions=conditions,
            saturation_longest_s=saturated_longest,
            drive_limited_longest_s=limited_longest,
        )
    errors = track_errors(robot, result, reference)
    window = errors.t >= settle
    if not window.any():
        raise InvalidInputError(f"settle = {settle} s leaves no sample of a run of {result.t[-1]:.3f} s")
    tip, F = errors.tip[window], errors.F[window]
    loads = load_history(support, result, mu=mu, stride=load_stride)
    ratios = loads.friction_use.max(axis=1)
    settled = ratios[loads.t >= settle]
    return RunMetrics(
        controller=controller,
        disturbance=disturbance,
        diverged=False,
        settle_s=settle,
        tip_error_mean_m=float(tip.mean()),
        tip_error_rms_m=float(np.sqrt(np.mean(tip**2))),
        tip_error_max_m=float(tip.max()),
        F_error_mean_m=float(F.mean()),
        F_error_rms_m=float(np.sqrt(np.mean(F**2))),
        F_error_max_m=float(F.max()),
        heading_error_mean_rad=float(errors.heading[window].mean()),
        energy_J=energy,
        peak_torque_Nm=peak,
        friction_ratio_max=float(ratios.max()),
        friction_ratio_settled_max=float(settled.max()) if settled.size else float("nan"),
        slip=bool(ratios.max() > 1.0),
        contacts=loads.contacts,
        normal_load_min_N=tuple(float(x) for x in loads.N.min(axis=0)),
        tip_margin_min_m=float(loads.tip_margin.min()),
        saturation_s=saturated,
        valid_fraction=float(loads.valid.mean()),
        valid_intervals=tuple(loads.valid_intervals()),
        physical_until_s=loads.physical_until(),
        drive_limited_s=limited,
        conditions=conditions,
        saturation_longest_s=saturated_longest,
        drive_limited_longest_s=limited_longest,
    )
