"""The simulator: one loop for any plant and any law, sampled control, bounds, callbacks and logs.

A run integrates a plant (:mod:`mm_pin.plants`: the rolling plant by default, the plant
that can slip on request) at the step ``dt`` while the law is sampled every ``Ts`` (an
integer multiple of ``dt``) and its torque held between samples (zero-order hold). At each
control instant the sensors read the plant (:mod:`mm_pin.sensors`), the law computes a
torque (:mod:`mm_pin.laws.protocol`), the drives clip it (:mod:`mm_pin.model.actuators`) and
the plant takes it; the disturbance ``tau_d(t)`` adds to it (the plant decides where it
evaluates it). A state that leaves its :class:`Bounds` or stops being finite ends the run
as diverged.

This module's loop is the reference, and the fallback where no compiler exists; the
compiled loop (:mod:`mm_pin.sim.native`, ``csrc/closed_loop.cpp``) is the same loop on
Pinocchio's C++ algorithms and runs whenever it applies. Neither names a plant or a law:
they know the :class:`~mm_pin.plants.base.Plant` interface and the law protocol only.
"""

from __future__ import annotations

import dataclasses
import math
import operator
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.disturbances.base import Disturbance, NoDisturbance
from mm_pin.errors import InvalidInputError, LawStepError, MMPinError, RunWarning, SimulationDivergedError
from mm_pin.laws.controller import Controller
from mm_pin.laws.protocol import (
    MODEL_QUANTITIES,
    Law,
    LawSpec,
    ModelQuantitiesKernel,
    call_step,
    check_reference,
    first_state,
    flat_params,
    is_law,
    measurement_vector,
    split_signals,
)
from mm_pin.model.actuators import ActuatorLimits
from mm_pin.model.layout import Layout
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants.base import Plant
from mm_pin.plants.rolling import RollingPlant
from mm_pin.sensors import IdealSensors, Measurement, Sensors
from mm_pin.sim import native
from mm_pin.sim.result import SimResult, freeze, log_arrays, urdf_sha256
from mm_pin.system import available_memory
from mm_pin.validation import FloatArray, as_positive, as_vector

#: A disturbance: time in [s] to torques (n,) in [N m], actuator order.
DisturbanceFn = Callable[[float], FloatArray]
#: A per-step observer: ``callback(t, q, nu)``.
StepCallback = Callable[[float, FloatArray, FloatArray], None]

#: Most plant steps of one run (far beyond any run that fits in memory, even thinned).
MAX_STEPS = 2.0**53


@dataclass(frozen=True)
class Bounds:
    """Admissible region of the state; leaving it stops a run as diverged.

    Attributes
    ----------
    nu_max : float
        Largest admissible ``|nu_i|`` in [rad/s].
    joint_limits : bool
        Stop when an arm joint leaves its URDF position limits (the model has no
        mechanical stops, so the run would no longer be physical).
    """

    nu_max: float = 100.0
    joint_limits: bool = True

    def __post_init__(self) -> None:
        as_positive(self.nu_max, "Bounds.nu_max")


class Simulator:
    """Fixed-step simulator of a plant under sampled control.

    Parameters
    ----------
    robot : MobileManipulator or Plant
        The robot (its rolling plant, :class:`~mm_pin.plants.rolling.RollingPlant`), or a
        plant of it (:class:`~mm_pin.plants.slip.SlipPlant`).
    dt : float, optional
        Plant integration step in [s] (default 1e-3).
    Ts : float, optional
        Control period in [s], an integer multiple of ``dt`` (default: ``dt``).
    bounds : Bounds, optional
        Admissible state region.
    actuators : ActuatorLimits, optional
        What the drives deliver (:mod:`mm_pin.model.actuators`): the law's torque is clipped to
        it at every control instant. None (default): the torque is applied as commanded.
    """

    def __init__(
        self,
        robot: MobileManipulator | Plant,
        dt: float = 1e-3,
        Ts: float | None = None,
        bounds: Bounds | None = None,
        actuators: ActuatorLimits | None = None,
    ) -> None:
        self.plant: Plant = robot if isinstance(robot, Plant) else RollingPlant(robot)
        self.robot = self.plant.robot
        self.actuators = actuators
        self.dt = as_positive(dt, "dt")
        self.plant.check_dt(self.dt)
        self.Ts = self.dt if Ts is None else as_positive(Ts, "Ts")
        ratio = self.Ts / self.dt
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise InvalidInputError(f"Ts = {self.Ts} s must be an integer multiple of dt = {self.dt} s")
        self._ratio = round(ratio)
        self.bounds = Bounds() if bounds is None else bounds
        if actuators is not None and actuators.effort.size != self.robot.layout.n:
            raise InvalidInputError(
                f"actuators have {actuators.effort.size} drives, expected {self.robot.layout.n} "
                f"({', '.join(self.robot.layout.actuator_names)})"
            )

    # ---------------------------------------------------------------- run
    def run(
        self,
        controller: Controller,
        q0: ArrayLike,
        nu0: ArrayLike,
        duration: float,
        *,
        disturbance: DisturbanceFn | None = None,
        sensors: Sensors | None = None,
        metadata: Mapping[str, Any] | None = None,
        raise_on_divergence: bool = True,
        callback: StepCallback | None = None,
        callback_every: int = 1,
        backend: str = "auto",
        law_state0: ArrayLike | None = None,
        log_every: int = 1,
    ) -> SimResult:
        """Simulate ``duration`` seconds from ``(q0, nu0)``.

        Parameters
        ----------
        controller : Law or Controller
            Called every ``Ts`` with the sensors' measurement; its torque is held. A
            :class:`~mm_pin.laws.protocol.Law` (the package's laws and a user's) runs on
            the compiled loop, compiled by numba or as plain Python; a controller written
            against ``Controller.compute`` runs on the Python loop.
        q0 : array_like, shape (nq,)
            Initial physical configuration.
        nu0 : array_like, shape (n,)
            Initial reduced velocity in [rad/s] (the slip plant starts rolling at it).
        duration : float
            Simulated time in [s] (rounded to a whole number of plant steps).
        disturbance : callable, optional
            ``tau_d(t)`` in [N m], actuator order, added to the actuator torque.
        sensors : Sensors, optional
            Measurement model (default: ideal).
        metadata : mapping, optional
            Extra JSON-serialisable facts stored with the result.
        raise_on_divergence : bool, optional
            If True (default), a divergence raises :class:`SimulationDivergedError`
            carrying the partial result; if False the partial result is returned with
            ``metadata["status"] == "diverged"``.
        callback : callable, optional
            Called as ``callback(t, q, nu)`` (time in [s], physical q (nq,), nu (n,),
            copies) every ``callback_every`` plant steps, after the sample is
            recorded: for live viewers and progress bars. It must not raise.
        callback_every : int, optional
            Calling period in plant steps (>= 1).
        backend : {"auto", "native", "python"}, optional
            Which loop runs: ``"native"`` the compiled loop (:mod:`mm_pin.sim.native`:
            laws of the protocol, the package's sensors; about 12 times faster),
            ``"python"`` this module's loop, ``"auto"`` (default) the compiled one
            whenever it applies. Both give the same run to round-off (1e-12 on the
            package's runs; a run that saturates hard amplifies round-off as it would a
            1e-15 change of ``nu0``); ``metadata["backend"]`` says which ran and
            ``metadata["law_mode"]`` how the law was called (``"compiled"`` or ``"python"``).
        law_state0 : array_like, shape (n_x,), optional
            The law's initial state (default: its :meth:`~Law.initial_state`): to resume a
            saved run from its ``signals["law_state"]``.
        log_every : int, optional
            Log every ``log_every``-th plant step and the last one (default 1: every step),
            for runs too long to log in full. The run itself is the same; only the logs
            are thinned (``metadata["log_every"]``). A diverged run keeps the logged steps
            up to its last admissible state.

        Raises
        ------
        SimulationDivergedError
            The state became non-finite or left :attr:`bounds`.
        InvalidInputError
            Bad initial state, duration or controller output.
        """
        robot, plant = self.robot, self.plant
        layout = robot.layout
        q = robot.check_q(q0)
        nu = robot.check_nu(nu0, "nu0")
        duration = as_positive(duration, "duration")
        steps = duration / self.dt
        if not steps < MAX_STEPS:
            raise InvalidInputError(
                f"duration = {duration:g} s is {steps:.3g} plant steps of dt = {self.dt:g} s; "
                f"expected at most {MAX_STEPS:.3g} steps"
            )
        n_steps = round(steps)
        if n_steps < 1:
            raise InvalidInputError(f"duration = {duration} s is shorter than one plant step dt = {self.dt} s")
        sensors = IdealSensors() if sensors is None else sensors
        if isinstance(callback_every, bool) or not isinstance(callback_every, int) or callback_every < 1:
            raise InvalidInputError(f"callback_every = {callback_every!r}, expected an integer >= 1")
        if backend not in native.BACKENDS:
            raise InvalidInputError(f"backend = {backend!r}, expected one of {', '.join(native.BACKENDS)}")
        disturbance = _sized_disturbance(disturbance, layout)
        law: Law | None = controller if is_law(controller) else None  # type: ignore[assignment]
        spec = None if law is None else law.spec_for(layout)
        if spec is not None and spec.Ts is not None and abs(spec.Ts - self.Ts) > 1e-12 * self.Ts:
            raise InvalidInputError(
                f"law {spec.name!r} is built for Ts = {spec.Ts:g} s but the simulator samples at Ts = {self.Ts:g} s"
            )
        if law is not None:
            check_reference(law.reference, layout, law.name)
        if law is None and law_state0 is not None:
            raise InvalidInputError(f"law_state0 is given but controller {controller.name!r} is not a Law")
        plan = native.Plan("the Python loop was asked for")
        if backend != "python":
            plan = native.plan(controller, sensors, plant)
        if backend == "native" and plan.models is None:
            raise InvalidInputError(f"backend 'native' cannot run this simulation: {plan.reason}")
        is_native = plan.models is not None
        n = n_steps + 1
        try:
            every = operator.index(log_every) if not isinstance(log_every, bool) else 0
        except TypeError:
            every = 0
        if every < 1:
            raise InvalidInputError(f"log_every = {log_every!r}, expected an integer >= 1 (1 logs every step)")
        log_every = min(every, n)  # any larger value logs the first and the last step, as n does
        n_log = native.log_rows(n, log_every)
        plant_sizes = dict(plant.signal_sizes())
        clash = [] if spec is None else sorted(set(plant_sizes) & set(spec.signals))
        if spec is not None and clash:  # a plant of the user's may log what RESERVED_SIGNALS does not know
            raise InvalidInputError(
                f"law {spec.name!r} declares the signal(s) {clash}, which the {plant.name} plant logs; rename them"
            )
        n_sig = sum(plant_sizes.values()) + (0 if spec is None else spec.n_signals + spec.n_state)
        check_memory(
            run_bytes(
                n_log,
                n_sig,
                layout,
                native=is_native,
                chunk=native.input_chunk(n, self._ratio),
                ratio=self._ratio,
            ),
            f"a run of {duration:g} s at dt = {self.dt:g} s logging every {log_every} step(s)",
        )
        controller.reset()
        sensors.reset()
        widths: dict[str, int | None] = {"t": None, **_log_sizes(layout)}
        widths["law_state"] = 0 if spec is None else spec.n_state
        if is_native:  # the compiled loop's signal logs, flat: the law's, then the plant's
            widths.update(sig=0 if spec is None else spec.n_signals, plant=sum(plant_sizes.values()))
        block = log_arrays(n_log, widths)
        logs = {key: block[key] for key in ("t", *_log_sizes(layout))}
        state_log = block["law_state"]
        limits = robot.arm_joint_limits if self.bounds.joint_limits else None
        nu_max = self.bounds.nu_max
        problem = check_state(q, nu, nu_max, limits, layout)
        if problem:
            raise InvalidInputError(f"initial state is not admissible: {problem}")
        tau_d0 = np.zeros(layout.n) if disturbance is None else checked(disturbance(0.0), 0.0, layout)
        x = np.zeros(0)
        p = np.zeros(0)
        kernel = None
        if law is not None and spec is not None:
            kernel = ModelQuantitiesKernel(law.model if law.model is not None else robot)
            p = flat_params(law, spec)
            if law_state0 is None:
                plant.start(q, nu, np.zeros(layout.n), tau_d0, self.dt)
                y0 = measurement_vector(Measurement(0.0, q, nu, plant.measured_acceleration(), np.zeros(layout.n)))
                x = first_state(law, spec, 0.0, y0, kernel=kernel)
            else:
                x = as_vector(law_state0, spec.n_state, f"initial state of law {spec.name!r}", spec.state_names)
        sig_log: dict[str, FloatArray] = {}
        plant_log: dict[str, FloatArray] = {}
        mode = "python"
        if plan.models is not None:
            assert law is not None and spec is not None
            outcome = native.run(
                plan.models,
                plant,
                law,
                spec,
                sensors,
                disturbance,
                q0=q,
                nu0=nu,
                x0=x,
                p=p,
                n=n,
                dt=self.dt,
                ratio=self._ratio,
                nu_max=nu_max,
                limits=limits,
                actuators=self.actuators,
                tau_d0=tau_d0,
                checked=lambda value, t: checked(value, t, layout),
                logs=logs,
                signal_logs=(block["sig"], state_log, block["plant"]),
                log_every=log_every,
                callback=callback,
                callback_every=callback_every,
            )
            status, reason, last = native_stop(outcome, spec, self.dt, nu_max, limits, layout)
            sig_log = dict(outcome.signals) if last >= 0 else {}
            plant_log = dict(outcome.plant_signals)
            state_log = outcome.states
            mode = outcome.mode
        else:
            status, reason, last, sig_log, plant_log = self._python_loop(
                controller, law, spec, kernel, sensors, disturbance, q, nu, x, p, n, log_every, n_log,
                logs, state_log, plant_sizes, tau_d0, limits, callback, callback_every,
            )  # fmt: skip
        keep = slice(0, native.rows_through(last, n, log_every))
        if state_log.shape[1] and last >= 0:
            sig_log["law_state"] = state_log
        sig_log.update(plant_log)
        meta = run_metadata(
            controller.name, robot, self.dt, self.Ts, duration, status, reason, disturbance, sensors, self.actuators
        )
        meta.update(plant.metadata())
        meta.update(
            {
                "log_every": log_every,
                "backend": "native" if is_native else "python",
                "law_mode": mode if law is not None else "controller",
                "law_state_names": list(spec.state_names) if spec is not None else [],
            }
        )
        meta.update(dict(metadata or {}))
        freeze({**logs, "law_state": state_log, **sig_log})  # the result keeps the logs without copying
        result = SimResult(
            t=logs["t"][keep],
            q=logs["q"][keep],
            nu=logs["nu"][keep],
            nu_dot=logs["nu_dot"][keep],
            tau=logs["tau"][keep],
            tau_d=logs["tau_d"][keep],
            signals={key: array[keep] for key, array in sig_log.items()},
            metadata=meta,
            robot_urdf=robot.urdf_xml,
        )
        _warn_of_bad_signals(result, controller.name, set(plant_log))
        if status == "diverged" and raise_on_divergence:
            t_last = max(last, 0) * self.dt
            on = "" if plant.name == "rolling" else f" on the {plant.name} plant"
            raise SimulationDivergedError(
                f"simulation with controller {controller.name!r}{on} diverged: {reason} "
                f"(last admissible state at t = {t_last:.4f} s; partial result on .result)",
                t=t_last,
                reason=reason,
                result=result,
            )
        return result

    def _python_loop(
        self,
        controller: Controller,
        law: Law | None,
        spec: LawSpec | None,
        kernel: ModelQuantitiesKernel | None,
        sensors: Sensors,
        disturbance: DisturbanceFn | None,
        q: FloatArray,
        nu: FloatArray,
        x: FloatArray,
        p: FloatArray,
        n: int,
        log_every: int,
        n_log: int,
        logs: dict[str, FloatArray],
        state_log: FloatArray,
        plant_sizes: dict[str, int],
        tau_d: FloatArray,
        limits: tuple[tuple[float, float], ...] | None,
        callback: StepCallback | None,
        callback_every: int,
    ) -> tuple[str, str, int, dict[str, FloatArray], dict[str, FloatArray]]:
        """The reference loop; returns ``(status, reason, last admissible step, law signals, plant signals)``."""
        plant, layout = self.plant, self.robot.layout
        n_act = layout.n
        h, ratio, nu_max, actuators = self.dt, self._ratio, self.bounds.nu_max, self.actuators
        t_log, q_log, nu_log = logs["t"], logs["q"], logs["nu"]
        nu_dot_log, tau_log, tau_d_log = logs["nu_dot"], logs["tau"], logs["tau_d"]
        sig_log: dict[str, FloatArray] = {}
        if spec is not None:
            sig_log = {key: np.zeros((n_log, size)) for key, size in spec.signals.items()}
        plant_log = {key: np.zeros((n_log, size)) for key, size in plant_sizes.items()}
        signals: Mapping[str, FloatArray] = {}
        tau = np.zeros(n_act)
        plant.start(q, nu, tau, tau_d, h)
        last_step = n - 1
        status, reason, last = "completed", "", n - 1
        for k in range(n):
            t = k * h  # = numpy.arange(n) * dt
            # Record the state (every log_every-th step and the last); check bounds.
            row = k // log_every if k % log_every == 0 else (n_log - 1 if k == last_step else -1)
            values = plant.configuration()
            nu = plant.velocity()
            if row >= 0:
                t_log[row] = t
                q_log[row] = values
                nu_log[row] = nu
            if _outside(values, nu, nu_max, limits):
                problem = check_state(np.array(values), nu, nu_max, limits, layout)
                if problem:
                    status, reason, last = "diverged", problem, k - 1
                    break
            if callback is not None and k % callback_every == 0:
                callback(t, np.array(values), nu.copy())
            if k % ratio == 0:
                truth = Measurement(t, np.array(values), nu.copy(), plant.measured_acceleration().copy(), tau.copy())
                if law is not None and spec is not None:
                    y = measurement_vector(sensors.measure(truth))
                    try:
                        new_tau, x_next, sig = call_step(law, spec, t, y, x, p, kernel=kernel)
                    except MMPinError:
                        raise
                    except Exception as exc:  # the law's own failure: named, with its time (its traceback kept)
                        raise LawStepError.from_exception(spec.name, t, exc) from exc
                else:
                    new_tau = controller.compute(t, sensors.measure(truth))
                if type(new_tau) is not np.ndarray or new_tau.dtype != np.float64:
                    new_tau = np.asarray(new_tau, dtype=np.float64)
                if new_tau.shape != (n_act,):
                    raise InvalidInputError(
                        f"controller {controller.name!r} returned tau of shape {new_tau.shape}, expected ({n_act},)"
                    )
                if not math.isfinite(new_tau.dot(new_tau)) and not np.all(np.isfinite(new_tau)):
                    hint = needs_hint(spec) if spec is not None else ""
                    status, reason, last = "diverged", f"controller output tau = {new_tau} is not finite{hint}", k - 1
                    break
                if actuators is not None:
                    new_tau = actuators.apply(new_tau, nu)
                if law is not None and spec is not None:
                    x = x_next
                    signals = split_signals(spec, sig)
                else:
                    signals = controller.signals()
                    if k == 0:
                        sig_log = {key: np.zeros((n_log, np.size(val))) for key, val in signals.items()}
                plant.command(tau, new_tau)
                tau = new_tau
            is_last = k == last_step
            a_log, plant_signals = plant.advance(tau, tau_d, t, disturbance, is_last)
            if row >= 0:
                tau_log[row] = tau
                tau_d_log[row] = tau_d
                nu_dot_log[row] = a_log
                if state_log.shape[1]:
                    state_log[row] = x
                for key, array in sig_log.items():
                    value = signals.get(key, np.nan)
                    try:
                        array[row] = value
                    except (ValueError, TypeError):
                        array[row] = np.ravel(value)
                for key, array in plant_log.items():
                    array[row] = plant_signals[key]
            if is_last:
                break
            t_next = (k + 1) * h
            if disturbance is not None:
                tau_d = checked(disturbance(t_next), t_next, layout)
            if not plant.finite():
                status, reason, last = "diverged", f"state became non-finite after t = {t:.6g} s", k
                break
            plant.settle(tau + tau_d)
        if law is not None:
            law.keep(x, signals)
        return status, reason, last, sig_log, plant_log


def _sized_disturbance(disturbance: DisturbanceFn | None, layout: Layout) -> DisturbanceFn | None:
    """None for no disturbance; a :class:`Disturbance` of another size than the layout's is refused."""
    if disturbance is None or (isinstance(disturbance, NoDisturbance) and disturbance.size in (None, layout.n)):
        return None
    if isinstance(disturbance, Disturbance) and disturbance.size not in (None, layout.n):
        raise InvalidInputError(
            f"disturbance {disturbance.name!r} acts on {disturbance.size} actuators, expected {layout.n} "
            f"({', '.join(layout.actuator_names)}); carry it with disturbance.for_layout(robot.layout)"
        )
    return disturbance


def _log_sizes(layout: Layout) -> dict[str, int]:
    n = layout.n
    return {"q": layout.nq, "nu": n, "nu_dot": n, "tau": n, "tau_d": n}


def _outside(
    values: list[float], nu: FloatArray, nu_max: float, limits: tuple[tuple[float, float], ...] | None
) -> bool:
    """A quick test that the state may be out of its bounds (:func:`check_state` words it)."""
    for v in nu.tolist():
        if v > nu_max or v < -nu_max:
            return True
    if limits is not None:
        for (lo, hi), value in zip(limits, values[5:], strict=True):
            if not lo <= value <= hi:
                return True
    return False


def needs_hint(spec: LawSpec) -> str:
    """What to tell the user of a law whose torque is not finite and that does not declare every model quantity."""
    missing = [name for name in MODEL_QUANTITIES if name not in spec.needs]
    if not missing:
        return ""
    declared = ", ".join(sorted(spec.needs)) or "nothing"
    return (
        f" (law {spec.name!r} declares needs = {{{declared}}}: a model quantity it reads and did not declare, "
        f"one of {missing}, is NaN)"
    )


def native_stop(
    outcome: native.NativeRun,
    spec: LawSpec,
    dt: float,
    nu_max: float,
    limits: tuple[tuple[float, float], ...] | None,
    layout: Layout,
) -> tuple[str, str, int]:
    """``(status, reason, last)`` of a compiled run (any plant), worded as the Python loop words it.

    ``last`` is the last admissible step. Raises :class:`InvalidInputError` when the law
    returned outputs of other sizes than it declares.
    """
    k = outcome.k
    if outcome.status == native.BOUND:
        stopped = outcome.last_state
        return "diverged", check_state(stopped[: layout.nq], stopped[layout.nq :], nu_max, limits, layout), k - 1
    if outcome.status == native.TAU_NOT_FINITE:
        return "diverged", f"controller output tau = {outcome.bad_tau} is not finite{needs_hint(spec)}", k - 1
    if outcome.status == native.STATE_NOT_FINITE:
        return "diverged", f"state became non-finite after t = {k * dt:.6g} s", k
    if outcome.status == native.LAW_BAD_OUTPUT:
        raise InvalidInputError(
            f"law {spec.name!r} returned outputs of other sizes than it declares: tau ({spec.n_tau},), "
            f"x_next ({spec.n_state},), sig ({spec.n_signals},) at t = {k * dt:.6g} s"
        )
    return "completed", "", outcome.k


def run_metadata(
    controller: str,
    robot: MobileManipulator,
    dt: float,
    Ts: float,
    duration: float,
    status: str,
    reason: str,
    disturbance: Any,
    sensors: Any,
    actuators: ActuatorLimits | None,
) -> dict[str, Any]:
    """The facts every run stores (any plant): what ran, on which robot, how it ended."""
    layout = robot.layout
    options = robot.options
    return {
        "controller": controller,
        "dt": dt,
        "Ts": Ts,
        "duration": duration,
        "log_every": 1,
        "status": status,
        "reason": reason,
        "robot_source": robot.source,
        "robot_sha256": urdf_sha256(robot.urdf_xml),
        "robot_options": {
            "wheels": list(layout.wheels),
            "arm": [j.name for j in layout.arm],
            "end_effector": options.end_effector,
            "task": list(layout.task_names),
            "casters": list(robot.casters),
            "locked": dict(robot.locked),
            "wheel_radius": None if options.wheel_radius is None else list(options.wheel_radius),
            "platform_point": None if options.platform_point is None else list(options.platform_point),
        },
        "disturbance": getattr(disturbance, "name", None if disturbance is None else type(disturbance).__name__),
        "sensors": type(sensors).__name__,
        "sensor_spec": _sensor_spec(sensors),
        "backend": "python",
        "q_names": list(layout.q_names),
        "actuator_names": list(layout.actuator_names),
        "actuator_limits": None
        if actuators is None
        else {"effort": [float(v) for v in actuators.effort], "speed": [float(v) for v in actuators.speed]},
    }


def _sensor_spec(sensors: Any) -> dict[str, Any] | None:
    """The sensors' specification as plain data (ActuatorSensors' SensorSpec and Ts), None for ideal sensors."""
    spec = getattr(sensors, "spec", None)
    if spec is None or not dataclasses.is_dataclass(spec) or isinstance(spec, type):
        return None
    fields = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in dataclasses.asdict(spec).items()}
    return {**fields, "Ts": float(getattr(sensors, "Ts", float("nan")))}


def _warn_of_bad_signals(result: SimResult, law: str, plant_keys: set[str]) -> None:
    """One :class:`RunWarning` per law signal that is not finite somewhere in the run (the plant's are its own)."""
    for key, array in result.signals.items():
        if key in plant_keys or key == "law_state" or array.size == 0 or np.isfinite(array).all():
            continue
        first = int(np.flatnonzero(~np.isfinite(array).all(axis=tuple(range(1, array.ndim))))[0])
        warnings.warn(
            f"law {law!r} logged its signal {key!r} not finite from t = {result.t[first]:.6g} s on (sample {first}); "
            "the torque stayed finite, so the run went on: check the step's arithmetic for that signal",
            RunWarning,
            stacklevel=3,
        )


def run_bytes(n_rows: int, n_signals: int, layout: Layout, *, native: bool, chunk: int = 0, ratio: int = 1) -> int:
    """Peak memory in [bytes] of a run that logs ``n_rows`` rows: logs, their copy into the result, inputs.

    Per row: the logged numbers (t, q, nu, nu_dot, tau, tau_d) and the signals, twice (the
    loop's logs and the result's read-only copies). The compiled loop also holds one chunk
    of ``chunk`` steps of inputs (:data:`mm_pin.sim.native.INPUT_CHUNK`): the disturbance at
    three times per step and the reference and sensor noise at each control sample. For a
    300 s RAC-PIAFC run of the packaged robot (21 signal columns, every step logged) this
    gives 842 bytes per row where ``tracemalloc`` measured a peak of 720
    (``tests/test_bad_input.py`` bounds the ratio).
    """
    logged = 1 + layout.nq + 4 * layout.n
    per_row = 2 * 8 * (logged + n_signals)
    inputs = 8 * (3 * layout.n * chunk + (layout.ref_size + 2 * layout.n) * (chunk // max(ratio, 1))) if native else 0
    return n_rows * per_row + inputs


#: Logs smaller than this are not checked against the memory left (reading it costs about 0.07 ms, a tenth
#: of a short run's fixed cost): 16 MiB, a small part of what ``import mm_pin`` itself takes.
UNCHECKED_BYTES = 16 * 2**20


def check_memory(needed: int, what: str) -> None:
    """Refuse, before allocating, a run whose logs need more memory than is available.

    Logs of less than :data:`UNCHECKED_BYTES` are not checked.

    Raises
    ------
    InvalidInputError
        ``needed`` exceeds :func:`available_memory`, with both figures and the remedy.
    """
    if needed < UNCHECKED_BYTES:
        return
    available = available_memory()
    if available is not None and needed > available:
        raise InvalidInputError(
            f"{what} needs about {needed / 1e9:.3g} GB of memory for its logs but {available / 1e9:.3g} GB "
            "are available; log fewer steps (log_every, --log-every N), shorten the duration or raise dt"
        )


def checked(value: Any, t: float, layout: Layout) -> FloatArray:
    """``as_vector(value, n, ...)`` of a disturbance sample; a finite float (n,) array passes as it is."""
    n = layout.n
    if (
        type(value) is np.ndarray
        and value.dtype == np.float64
        and value.shape == (n,)
        and math.isfinite(value.dot(value))
    ):
        return value
    return as_vector(value, n, f"disturbance({t:g})", layout.actuator_names)


def check_state(
    q: FloatArray, nu: FloatArray, nu_max: float, limits: tuple[tuple[float, float], ...] | None, layout: Layout
) -> str:
    """Empty string when the state is admissible, else what is wrong."""
    big = np.abs(nu) > nu_max
    if big.any():
        i = int(np.flatnonzero(big)[0])
        return f"nu[{layout.actuator_names[i]}] = {nu[i]:.4g} rad/s exceeds nu_max = {nu_max:g} rad/s"
    if limits is not None:
        names = layout.q_names[layout.arm_q]
        for j, (value, (lo, hi)) in enumerate(zip(q[layout.arm_q], limits, strict=True)):
            if not lo <= value <= hi:
                unit = "rad" if layout.arm[j].kind == "revolute" else "m"
                return f"q[{names[j]}] = {value:.4g} {unit} left its URDF limits [{lo:g}, {hi:g}]"
    return ""
