"""Metrics of a run: track errors of E and F, energy, peak torque, wheel slip margin.

All errors are Euclidean distances in the world plane, in [m]. Means, RMS and maxima
are taken after a settling window (``settle`` seconds, default 5 s) so that the initial
transient (the paper starts the tip 0.14 m from its reference) does not dominate; the
window is stated in every table.

Slip: the rigid model assumes rolling without slip; the constraint forces (lateral
and longitudinal ground forces, :meth:`MobileManipulator.constraint_forces`) show
whether friction could provide them. Normal loads are the static ones (weight shared by
the two wheels and the caster, from the centre of mass; dynamic load transfer is
ignored), the lateral force is split between the wheels in proportion to their loads,
and a wheel slips when ``sqrt(F_long^2 + F_lat^2) > mu N``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pinocchio as pin

from mm_pin import dynamics
from mm_pin._validation import FloatArray, as_positive
from mm_pin.errors import InvalidInputError
from mm_pin.references.base import TaskReference
from mm_pin.robot import MobileManipulator
from mm_pin.simulator import SimResult

GRAVITY = 9.81


@dataclass(frozen=True)
class TrackErrors:
    """Euclidean track errors over time.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Time in [s].
    tip : ndarray, shape (N,)
        |E - E_ref| in [m].
    F : ndarray, shape (N,)
        |F - F_ref| in [m].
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
    t = result.t[::stride]
    q = result.q[::stride]
    ref = reference.path(t)
    pos = robot.task_positions(q) if len(q) else np.zeros((0, 5))
    tip = np.linalg.norm(pos[:, 3:5] - ref[:, 3:5], axis=1)
    F = np.linalg.norm(pos[:, 0:2] - ref[:, 0:2], axis=1)
    heading = (ref[:, 2] - pos[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return TrackErrors(t, tip, F, heading)


def static_normal_forces(robot: MobileManipulator, q: FloatArray) -> FloatArray:
    """Static normal loads (N_left, N_right, N_caster) in [N] at configuration ``q``."""
    return _NormalLoads(robot)(robot.check_q(q))


class _NormalLoads:
    """:func:`static_normal_forces` of one robot, with its data and constants kept between calls."""

    def __init__(self, robot: MobileManipulator) -> None:
        model = robot.model
        caster_id = model.getFrameId("caster")
        if caster_id >= len(model.frames):
            raise InvalidInputError(f"{robot.source}: no 'caster' frame; cannot compute normal loads")
        self._robot = robot
        self._data = model.createData()
        self._x_caster = model.frames[caster_id].placement.translation[0]
        self._weight = pin.computeTotalMass(model) * GRAVITY

    def __call__(self, q: FloatArray) -> FloatArray:
        robot = self._robot
        q_pin = robot._q_to_pin(np.concatenate([[0.0, 0.0, 0.0], q[3:]]))  # platform frame = world
        com = pin.centerOfMass(robot.model, self._data, q_pin)
        weight = self._weight
        N_c = weight * com[0] / self._x_caster
        N_w = weight - N_c
        N_L = 0.5 * N_w + 0.5 * weight * com[1] / robot.geometry.b
        return np.array([N_L, N_w - N_L, N_c])


def friction_ratio(robot: MobileManipulator, result: SimResult, mu: float = 0.6, stride: int = 10) -> FloatArray:
    """Per-sample max over the wheels of |ground force| / (mu N), every ``stride`` samples.

    Above 1, the rolling-without-slip assumption is violated.
    """
    mu = as_positive(mu, "mu")
    normal_loads = _NormalLoads(robot)
    model, data = robot.model, robot.model.createData()
    S, A, B = robot._S_pin, robot._A_pin, robot._B_pin
    out = []
    for k in range(0, len(result), stride):
        q, nu = result.q[k], result.nu[k]  # a SimResult holds finite float arrays of these shapes
        total = result.tau[k] + result.tau_d[k]
        lateral, long_L, long_R = dynamics.constraint_forces(model, data, S, A, B, robot._q_to_pin(q), nu, total)
        N_L, N_R, _ = normal_loads(q)
        if N_L <= 0 or N_R <= 0:
            out.append(np.inf)
            continue
        lat_L = lateral * N_L / (N_L + N_R)
        ratio = max(np.hypot(long_L, lat_L) / (mu * N_L), np.hypot(long_R, lateral - lat_L) / (mu * N_R))
        out.append(ratio)
    return np.array(out)


@dataclass(frozen=True)
class RunMetrics:
    """Summary numbers of one run, SI units (the keys of ``mm-pin compare --json``).

    ``energy_J`` is the net mechanical work of the actuators, the integral of tau . nu:
    negative when the disturbances feed energy in. A diverged run has NaN errors and
    ``slip = None`` (unknown).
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
    """
    settle = as_positive(settle, "settle", allow_zero=True)
    controller = controller or str(result.metadata.get("controller", "?"))
    disturbance = disturbance or str(result.metadata.get("disturbance") or "none")
    power = np.einsum("ij,ij->i", result.tau, result.nu)
    energy = float(np.trapezoid(power, result.t)) if len(result) > 1 else 0.0
    peak = float(np.abs(result.tau).max(initial=0.0))
    if result.diverged:
        nan = float("nan")
        return RunMetrics(
            controller, disturbance, True, settle, nan, nan, nan, nan, nan, nan, nan, energy, peak, nan, nan, None
        )
    errors = track_errors(robot, result, reference)
    window = errors.t >= settle
    if not window.any():
        raise InvalidInputError(f"settle = {settle} s leaves no sample of a run of {result.t[-1]:.3f} s")
    tip, F = errors.tip[window], errors.F[window]
    stride = 10
    ratios = friction_ratio(robot, result, mu, stride=stride)
    settled = ratios[result.t[::stride][: len(ratios)] >= settle]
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
    )
