"""Margins along a run: the sampled closed loop linearised at chosen times of a saved run (frozen time).

At a time ``t_k`` of a run the loop's state is the logged plant state ``(q_k, nu_k)``, what
the sensors read (the torque held over the previous period and the acceleration at its
end), the law's logged state and the torque applied from ``t_k`` on. The one-control-period
map is linearised there exactly as at an equilibrium (:func:`mm_pin.stability.linearise.closed_loop`:
Pinocchio's analytic derivatives with the exact ZOH for the plant, central differences of
the law's one step) with time frozen at ``t_k``: the reference is sampled at ``t_k`` and the
state is expressed in the reference's moving frame (the circle's rotating frame, the
line's translating one, the world at rest otherwise). On a relative equilibrium this is
the LTI model; elsewhere it is the local linear model of the loop, whose drift
``f0`` (the plant's acceleration and the law's torque step there) is reported, because away
from an equilibrium the linearisation describes how small deviations *from the run*
evolve over one period, not a steady state.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from mm_pin.errors import InvalidInputError
from mm_pin.laws.protocol import Law, ModelQuantitiesKernel, first_state, is_law
from mm_pin.model.robot import MobileManipulator
from mm_pin.references.circle import CircleReference
from mm_pin.references.line import LineReference
from mm_pin.sensors import SensorSpec
from mm_pin.sim.result import SimResult
from mm_pin.stability.linearise import OperatingPoint, closed_loop, frame_motion, linear_plant, moving_state
from mm_pin.stability.margins import analyse
from mm_pin.validation import as_positive


@dataclass(frozen=True)
class MarginsAt:
    """The linearised loop at one time of a run.

    Attributes
    ----------
    t : float
        Time in [s].
    stable : bool
        Every non-structural pole of the frozen-time model inside the unit circle.
    spectral_radius : float
        Largest ``|z|`` of the non-structural poles.
    disk_margin, disk_gain_margin, disk_phase_margin_deg : float
        Disk margins at the plant input (NaN where unstable).
    critical_loop : str
        The loop broken at one actuator with the smallest distance to -1 ("" where unstable).
    gain_interval : tuple of float
        That loop's gain interval.
    drift_nu_dot : float
        ``|nu_dot|`` in [rad/s^2] at the point (0 at an equilibrium).
    drift_tau : float
        ``|tau_cmd - tau_m|`` in [N m]: how far the law's command is from the measured torque.
    """

    t: float
    stable: bool
    spectral_radius: float
    disk_margin: float
    disk_gain_margin: float
    disk_phase_margin_deg: float
    critical_loop: str
    gain_interval: tuple[float, float]
    drift_nu_dot: float
    drift_tau: float

    def as_dict(self) -> dict[str, object]:
        out = asdict(self)
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in out.items()}


def point_of_run(run: SimResult, k: int, law: Law, robot: MobileManipulator, ratio: int = 1) -> OperatingPoint:
    """The frozen-time point at step ``k`` (a control sample) of ``run`` for ``law``; ``ratio`` = Ts / dt."""
    t = float(run.t[k])
    ref = law.reference
    # The moving frame of a circle or a line; any other reference is frozen in the world's frame.
    rate, velocity = frame_motion(ref, t) if isinstance(ref, (CircleReference, LineReference)) else (0.0, (0.0, 0.0))
    q, nu = run.q[k], run.nu[k]
    tau = run.tau[k]
    tau_before = run.tau[k - 1] if k > 0 else np.zeros(robot.layout.n)
    a_m = robot.forward_dynamics(q, nu, tau_before + run.tau_d[k])
    spec = law.spec_for(robot.layout)
    n_x = spec.n_state
    # The state the law reads at sample k is the one it left at the previous sample (its initial state at 0).
    if n_x and k >= ratio and "law_state" in run.signals:
        x = run.signals["law_state"][k - ratio]
    elif n_x:
        y0 = np.concatenate((q, nu, a_m, tau_before))
        kernel = ModelQuantitiesKernel(law.model if law.model is not None else robot)
        x = first_state(law, spec, t, y0, kernel=kernel)
    else:
        x = np.zeros(0)
    return OperatingPoint(
        s=moving_state(q, nu, rate, t, velocity),
        tau=np.asarray(tau + run.tau_d[k], dtype=float),  # the plant's total torque over the period
        rate=rate,
        t0=t,
        residual=float("nan"),
        x=np.asarray(x, dtype=float),
        law=spec.name,
        velocity=velocity,
        a_m=a_m,
        tau_m=np.asarray(tau_before, dtype=float),
        wheels=(float(q[3]), float(q[4])),
    )


#: Most linearisations one call of :func:`margins_along` makes (each takes tens of milliseconds).
MAX_POINTS = 100_000


def margins_along(
    run: SimResult,
    law: Law,
    robot: MobileManipulator | None = None,
    *,
    every: float = 0.1,
    times: Sequence[float] | None = None,
    sensors: SensorSpec | None = None,
) -> list[MarginsAt]:
    """Stability and margins of the frozen-time linearisation at times of ``run``.

    Parameters
    ----------
    run : SimResult
        A run of ``law`` (its logged state is used).
    law : Law
        The law the run was made with (a law of the protocol).
    robot : MobileManipulator, optional
        The plant (default: the law's model).
    every : float
        Spacing of the times in [s] (from 0), used when ``times`` is not given.
    times : sequence of float, optional
        Explicit times in [s] (the nearest control samples are used).
    sensors : SensorSpec, optional
        The measurement model the run used (its filter and delays), default ideal.
    """
    if not is_law(law):
        raise InvalidInputError("margins_along needs a law of the law protocol (mm_pin.Law), with its state declared")
    robot = law.model if robot is None else robot
    if robot is None:
        raise InvalidInputError("margins_along needs the plant: pass robot=")
    plant = run.metadata.get("plant", "rolling")
    if plant != "rolling":
        raise InvalidInputError(
            f"the run is of the {plant} plant, and the linear model is the rolling plant's (no slip): its margins "
            "along this run would describe another robot; simulate it with the rolling plant to analyse it"
        )
    if int(run.metadata.get("log_every", 1)) != 1:
        raise InvalidInputError(
            f"the run was logged every {run.metadata['log_every']} steps; the linearisation along a run needs every "
            "step (the torque held before each sample and the law state): simulate it again without --log-every"
        )
    Ts = float(run.metadata.get("Ts", 1e-3))
    dt = float(run.metadata.get("dt", Ts))
    ratio = max(1, round(Ts / dt))
    if len(run) == 0:
        raise InvalidInputError("the run has no samples: there is nothing to linearise along")
    if times is None:
        every = as_positive(every, "every")
        count = float(run.t[-1]) / every + 1
        if count > MAX_POINTS:
            raise InvalidInputError(
                f"every = {every:g} s gives {count:.3g} points along a run of {float(run.t[-1]):g} s; "
                f"expected at most {MAX_POINTS} (a larger spacing)"
            )
        times = list(np.arange(0.0, float(run.t[-1]) + 1e-12, every))
    out = []
    for t in times:
        k = round(float(t) / Ts) * ratio
        if not 0 <= k < len(run):
            raise InvalidInputError(f"time {t:g} s is outside the run [0, {float(run.t[-1]):g}] s")
        point = point_of_run(run, k, law, robot, ratio)
        model = closed_loop(linear_plant(robot, point), law, Ts=Ts, sensors=sensors)
        _, tau_m = point.measured()
        drift_nu_dot = float(np.linalg.norm(robot.forward_dynamics(run.q[k], run.nu[k], run.tau[k] + run.tau_d[k])))
        drift_tau = float(np.linalg.norm(run.tau[k] - tau_m))  # the law's step away from the measured torque
        if model.is_stable():
            report = analyse(model)
            crit = report.critical_loop
            out.append(
                MarginsAt(
                    float(run.t[k]),
                    True,
                    report.spectral_radius,
                    report.disk_margin,
                    report.disk_gain_margin,
                    report.disk_phase_margin_deg,
                    crit.actuator,
                    crit.gain_interval,
                    drift_nu_dot,
                    drift_tau,
                )
            )
        else:
            nan = float("nan")
            out.append(
                MarginsAt(
                    float(run.t[k]),
                    False,
                    model.growth_radius(),
                    nan,
                    nan,
                    nan,
                    "",
                    (nan, nan),
                    drift_nu_dot,
                    drift_tau,
                )
            )
    return out


def along_markdown(rows: Sequence[MarginsAt]) -> str:
    """A Markdown table of :func:`margins_along`."""
    lines = [
        "| t [s] | stable | max\\|z\\| | disk margin | disk GM (factor) | disk PM [deg] | critical loop "
        "| its gain interval | \\|nu_dot\\| [rad/s^2] | \\|tau - tau_m\\| [N m] |",
        "|" + "---|" * 10,
    ]
    for r in rows:
        lo, hi = r.gain_interval
        lines.append(
            f"| {r.t:.3f} | {'yes' if r.stable else '**no**'} | {r.spectral_radius:.6f} | {r.disk_margin:.3g} "
            f"| {r.disk_gain_margin:.3g} | {r.disk_phase_margin_deg:.3g} | {r.critical_loop or '—'} "
            f"| [{lo:.3g}, {hi:.3g}] | {r.drift_nu_dot:.3g} | {r.drift_tau:.3g} |"
        )
    return "\n".join(lines)
