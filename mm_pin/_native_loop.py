"""The compiled closed loop: when it applies, and how :meth:`Simulator.run` hands a run to it.

The extension ``mm_pin._closed_loop`` (``csrc/closed_loop.cpp``) is the loop of
:meth:`mm_pin.simulator.Simulator.run`, plant RK4, controller, sensors and logs, written on
Pinocchio's C++ algorithms, so that a step costs a few microseconds instead of about a
hundred calls from Python into Pinocchio and NumPy (``.notes/native.md``). It covers:

* the package's controllers, exactly these classes: :class:`~mm_pin.controllers.rac.RAC`,
  :class:`~mm_pin.controllers.afc.RACAFC`, :class:`~mm_pin.controllers.afc.RACPIAFC` (on
  their RAC law), :class:`~mm_pin.controllers.computed_torque.ComputedTorque` (exact or
  mismatched model) and :class:`~mm_pin.controllers.pd.DecentralisedPD`; a subclass, which
  may change ``compute``, runs in Python;
* sensors :class:`~mm_pin.sensors.IdealSensors` and :class:`~mm_pin.sensors.ActuatorSensors`
  with any :class:`~mm_pin.sensors.SensorSpec` (noise, range, quantisation, accelerometer or
  encoder, filter, delay; the noise is the same generator's draws);
* any task reference and any disturbance, which are functions of time: they are sampled
  here, at the very times the Python loop evaluates them, into arrays the loop reads
  (:meth:`Disturbance.samples`, :meth:`TaskReference.samples`);
* any robot whose model the extension can rebuild (planar root, revolute joints).

Anything else (a user's controller or sensors) runs the Python loop. A per-step callback
(progress bars, the live viewer) is called from the compiled loop at the same steps.
Both loops agree to 1e-12 (``tests/test_native_loop.py``); they differ in the last bits
because Eigen's LU and products and glibc's ``atan2`` round differently from LAPACK's,
NumPy's and NumPy's. The loop releases the GIL, so runs in threads proceed in parallel.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from mm_pin._validation import FloatArray
from mm_pin.controllers.afc import RACAFC, RACPIAFC
from mm_pin.controllers.base import Controller
from mm_pin.controllers.computed_torque import ComputedTorque
from mm_pin.controllers.pd import DecentralisedPD
from mm_pin.controllers.rac import RAC, ResolvedAcceleration
from mm_pin.disturbances.base import Disturbance
from mm_pin.references.base import TaskReference
from mm_pin.sensors import ActuatorSensors, IdealSensors, Sensors

if TYPE_CHECKING:  # pragma: no cover
    from mm_pin.robot import MobileManipulator

try:
    from mm_pin import _closed_loop as _ext  # type: ignore[attr-defined]

    _IMPORT_ERROR = ""
except ImportError as exc:  # pragma: no cover - depends on the build
    _ext = None
    _IMPORT_ERROR = f"the extension mm_pin._closed_loop is not built ({exc})"

#: The values of ``Simulator.run(backend=...)``.
BACKENDS: tuple[str, ...] = ("auto", "native", "python")

_KINDS: dict[type, int] = {RAC: 0, RACAFC: 1, RACPIAFC: 2, ComputedTorque: 3, DecentralisedPD: 4}
_SIGNALS: dict[int, tuple[tuple[str, int], ...]] = {
    0: (("nu_dot_ref", 4), ("task_error", 5)),
    1: (("nu_dot_ref", 4), ("task_error", 5), ("Q_hat", 4)),
    2: (("nu_dot_ref", 4), ("task_error", 5), ("Q_hat", 4), ("integral", 4)),
    3: (("nu_dot_ref", 4), ("task_error", 5)),
    4: (("nu_cmd", 4), ("task_error", 5)),
}
_ACCEL_KINDS = {"true": 0, "accelerometer": 1, "encoder": 2}

#: Codes of the loop's return status.
COMPLETED, BOUND, TAU_NOT_FINITE, STATE_NOT_FINITE = 0, 1, 2, 3


def available() -> bool:
    """True when the compiled loop is built and importable."""
    return _ext is not None


def unavailable_reason() -> str:
    """Why the compiled loop cannot be imported (empty when it can)."""
    return _IMPORT_ERROR


def kinematic_model(robot: MobileManipulator) -> Any:
    """The extension's copy of ``robot``'s model: the same joints, placements and inertias.

    Raises
    ------
    ValueError
        A joint type the extension does not rebuild (the loop then does not apply).
    """
    if _ext is None:
        raise ValueError(_IMPORT_ERROR)
    model = robot.model
    neutral = pin.neutral(model)
    joints = []
    for i in range(1, model.njoints):
        joint = model.joints[i]
        kind = joint.shortname()
        axis = np.zeros(3)
        if "Unaligned" in kind:  # the axis is the angular part of the joint's motion subspace
            jdata = joint.createData()
            joint.calc(jdata, neutral[joint.idx_q : joint.idx_q + joint.nq])
            axis = np.array(np.asarray(jdata.S).reshape(6, -1)[3:, 0], dtype=np.float64)
        Y = model.inertias[i]
        joints.append(
            (
                kind,
                int(model.parents[i]),
                np.asarray(model.jointPlacements[i].homogeneous),
                float(Y.mass),
                np.asarray(Y.lever),
                np.asarray(Y.inertia),
                axis,
            )
        )
    frames = []
    for fid in (robot._fid_F, robot._fid_E):
        frame = model.frames[fid]
        frames.append((int(frame.parentJoint), np.asarray(frame.placement.homogeneous)))
    return _ext.KinematicModel(
        joints,
        frames[0],
        frames[1],
        robot._S_pin,
        int(robot._iq_root),
        [int(i) for i in robot._iq],
        robot._S[2],
        np.asarray(model.armature, dtype=np.float64),
        np.asarray(model.gravity.vector, dtype=np.float64),
    )


#: Methods of a controller that the compiled loop replaces: an instance that sets its own runs in Python.
_METHODS = ("compute", "signals", "reset", "saturate")


@dataclass(frozen=True)
class Plan:
    """Whether the compiled loop can run a simulation, and the models it would run on.

    Attributes
    ----------
    reason : str
        Why it cannot (empty when it can).
    models : tuple or None
        The extension's models of the plant and of the controller's robot, when it can.
    """

    reason: str
    models: tuple[Any, Any] | None = None


def plan(controller: Controller, sensors: Sensors, plant: MobileManipulator) -> Plan:
    """Whether the compiled loop can run ``controller`` with ``sensors`` on ``plant``."""
    if _ext is None:
        return Plan(_IMPORT_ERROR)
    if type(controller) not in _KINDS:
        names = ", ".join(kind.__name__ for kind in _KINDS)
        return Plan(f"controller {type(controller).__name__} is not one of {names}")
    own = [name for name in _METHODS if name in vars(controller)]
    if own:
        return Plan(f"controller {controller.name!r} has its own {', '.join(own)} (set on the instance)")
    if type(controller) is not DecentralisedPD:
        law = getattr(controller, "law", None)
        if type(law) is not ResolvedAcceleration:
            return Plan(f"controller {controller.name!r} does not use the RAC law ResolvedAcceleration")
        if isinstance(controller, ComputedTorque) and controller.model is not law.robot:
            return Plan(f"controller {controller.name!r} has a dynamics model other than its RAC law's")
    if type(sensors) not in (IdealSensors, ActuatorSensors):
        return Plan(f"sensors {type(sensors).__name__} are not IdealSensors or ActuatorSensors")
    robot = controller.robot if isinstance(controller, DecentralisedPD) else controller.law.robot  # type: ignore[attr-defined]
    models = []
    for which, model in (("plant", plant), ("controller", robot)):
        try:
            models.append(kinematic_model(model))
        except ValueError as exc:
            return Plan(f"the {which} model cannot be rebuilt: {exc}")
    return Plan("", (models[0], models[1]))


def unsupported(controller: Controller, sensors: Sensors, plant: MobileManipulator) -> str:
    """Why the compiled loop cannot run this configuration (empty when it can)."""
    return plan(controller, sensors, plant).reason


@dataclass(frozen=True)
class NativeRun:
    """What the compiled loop returns to :meth:`Simulator.run`.

    Attributes
    ----------
    status : int
        One of ``COMPLETED``, ``BOUND``, ``TAU_NOT_FINITE``, ``STATE_NOT_FINITE``.
    k : int
        The step at which the loop stopped (``n - 1`` when completed).
    bad_tau : ndarray, shape (4,)
        The non-finite controller output (``TAU_NOT_FINITE``).
    signals : dict of str to ndarray
        The controller's logged signals, each (n, k).
    """

    status: int
    k: int
    bad_tau: FloatArray
    signals: Mapping[str, FloatArray]


def _sensor_config(sensors: Sensors, n_samples: int) -> tuple[dict[str, Any], FloatArray]:
    if type(sensors) is IdealSensors:
        return {"sensors": 0}, np.zeros((0, 0))
    assert isinstance(sensors, ActuatorSensors)
    spec = sensors.spec
    noisy_current = spec.current_noise_A > 0
    noisy_accel = spec.acceleration == "accelerometer" and spec.accel_noise > 0
    per_sample = 4 * int(noisy_current) + 4 * int(noisy_accel)
    # The draws ActuatorSensors makes, in its order (current, then acceleration, per sample):
    # Generator.normal(0, s, 4) is 0 + s z with z the generator's next standard normals.
    noise = np.zeros((0, 0))
    if per_sample:
        noise = np.random.default_rng(spec.seed).standard_normal((n_samples, per_sample))
    config = {
        "sensors": 1,
        "k": spec.Ktn * spec.gear_ratio,
        "alpha": float(sensors._alpha),
        "Ts_sensors": float(sensors.Ts),
        "current_noise": float(spec.current_noise_A),
        "current_lsb": float(spec.current_lsb_A),
        "current_range": -1.0 if spec.current_range_A is None else float(spec.current_range_A),
        "accel_kind": _ACCEL_KINDS[spec.acceleration],
        "accel_noise": float(spec.accel_noise),
        "encoder_step": 2.0 * np.pi / spec.encoder_counts_per_rev,
        "extra_delay": int(spec.extra_delay_samples),
        "z_per_sample": per_sample,
    }
    return config, noise


def _controller_config(controller: Controller) -> tuple[int, TaskReference, dict[str, Any]]:
    """The loop's controller kind, its reference and its parameters."""
    kind = _KINDS[type(controller)]
    zeros = [0.0] * 4
    config: dict[str, Any] = {
        "controller": kind,
        "IN": zeros,
        "IN_I": zeros,
        "Ts_controller": 0.0,
        "inertia_scale": 1.0,
        "Kv": zeros,
        "torque_limit": None,
    }
    if isinstance(controller, DecentralisedPD):
        config.update(Kp=controller.Kp.tolist(), Kd=[0.0] * 5, w=controller._w.tolist(), Kv=controller.Kv.tolist())
        return kind, controller.reference, config
    law: ResolvedAcceleration = controller.law  # type: ignore[attr-defined]
    config.update(Kp=law.gains.Kp.tolist(), Kd=law.gains.Kd.tolist(), w=law._w.tolist())
    limit = getattr(controller, "torque_limit", None)
    if limit is not None:
        config["torque_limit"] = np.asarray(limit, dtype=np.float64).tolist()
    if isinstance(controller, ComputedTorque):
        config["inertia_scale"] = float(controller.inertia_scale)
        return kind, law.reference, config
    assert isinstance(controller, RAC)
    IN = controller.IN_P if isinstance(controller, RACPIAFC) else controller.IN  # what each compute reads
    config["IN"] = np.asarray(IN, dtype=np.float64).tolist()
    if isinstance(controller, RACPIAFC):
        config.update(IN_I=np.asarray(controller.IN_I, dtype=np.float64).tolist(), Ts_controller=controller.Ts)
    return kind, law.reference, config


def _reference_samples(reference: TaskReference, times: list[float], ratio: int) -> FloatArray:
    """The reference at every control instant, rows (position, velocity, acceleration)."""
    sample_times = times[::ratio]
    if isinstance(reference, TaskReference):
        return np.ascontiguousarray(np.hstack(reference.samples(sample_times)))
    out = np.empty((len(sample_times), 15))  # pragma: no cover - any reference is a TaskReference
    for s, t in enumerate(sample_times):
        ref = reference.sample(t)
        out[s] = np.concatenate((ref.position, ref.velocity, ref.acceleration))
    return out


def _disturbance_samples(
    disturbance: Callable[[float], Any] | None, times: list[float], h: float, tau_d0: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, tuple[int, Any] | None]:
    """The disturbance at every time the Python loop evaluates it: mid-step, end of step, logged.

    The logged sample at t_(k+1) is the end-of-step one when ``t_k + h == t_(k+1)``
    (as in the Python loop). A :class:`Disturbance` is sampled at all times at once, any
    other callable once per time. The last item is ``(k, value)`` for the first logged
    sample that is not finite (the Python loop stops with an error there), else None.
    """
    n = len(times)
    d_log = np.zeros((n, 4))
    d_log[0] = tau_d0
    if disturbance is None:
        zeros = np.zeros((n - 1, 4))
        return zeros, zeros, d_log, None
    if isinstance(disturbance, Disturbance):
        t = np.array(times[:-1])
        t_next = np.array(times[1:])
        t_end = t + h
        d_mid = disturbance.samples(t + 0.5 * h)
        d_end = disturbance.samples(t_end)
        d_log[1:] = d_end
        other = t_end != t_next
        if other.any():
            d_log[1:][other] = disturbance.samples(t_next[other])
        finite = np.isfinite(d_log).all(axis=1)
        if finite.all():
            return d_mid, d_end, d_log, None
        k = int(np.flatnonzero(~finite)[0])
        return d_mid, d_end, d_log, (k, disturbance(times[k]))
    d_mid = np.zeros((n - 1, 4))
    d_end = np.zeros((n - 1, 4))
    for k in range(n - 1):
        t_k, t_k1 = times[k], times[k + 1]
        d_mid[k] = disturbance(t_k + 0.5 * h)
        end = disturbance(t_k + h)
        d_end[k] = end
        value = end if t_k + h == t_k1 else disturbance(t_k1)
        d_log[k + 1] = value
        if not np.isfinite(d_log[k + 1]).all():
            return d_mid, d_end, d_log, (k + 1, value)
    return d_mid, d_end, d_log, None


def run(
    models: tuple[Any, Any],
    controller: Controller,
    sensors: Sensors,
    disturbance: Callable[[float], Any] | None,
    *,
    q_pin0: FloatArray,
    q0: FloatArray,
    nu0: FloatArray,
    times: list[float],
    dt: float,
    ratio: int,
    nu_max: float,
    limits: tuple[tuple[float, float], ...] | None,
    tau_d0: FloatArray,
    checked: Callable[[Any, float], FloatArray],
    logs: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    callback: Callable[[float, FloatArray, FloatArray], None] | None = None,
    callback_every: int = 1,
) -> NativeRun:
    """Run :meth:`Simulator.run`'s loop in the extension on ``models`` (:attr:`Plan.models`), writing into ``logs``.

    ``logs`` are the simulator's (t, q, nu, nu_dot, tau, tau_d) arrays of n rows;
    ``checked`` validates a logged disturbance sample as the Python loop does (a sample it
    refuses stops the run with its error at the same step as there);
    ``callback(t, q, nu)`` is called every ``callback_every`` steps, as by the Python loop.
    """
    assert _ext is not None
    kind, reference, controller_config = _controller_config(controller)
    n = len(times)
    n_samples = (n - 1) // ratio + 1
    sensor_config, noise = _sensor_config(sensors, n_samples)
    ref = _reference_samples(reference, times, ratio)
    d_mid, d_end, d_log, bad = _disturbance_samples(disturbance, times, dt, tau_d0)
    config: dict[str, Any] = {
        "n": n if bad is None else bad[0],  # the Python loop raises when it reaches that sample
        "ratio": ratio,
        "dt": dt,
        "nu_max": nu_max,
        "check_limits": limits is not None,
        "limits": [limits[0][0], limits[0][1], limits[1][0], limits[1][1]] if limits is not None else [0.0] * 4,
        "n_signals": sum(size for _, size in _SIGNALS[kind]),
        "callback_every": callback_every,
        **controller_config,
        **sensor_config,
    }
    sig = np.zeros((n, config["n_signals"]))
    sigma = np.zeros(4)
    last_signals = np.zeros(config["n_signals"])
    t_log, q_log, nu_log, nu_dot_log, tau_log, tau_d_log = logs
    status, k, bad_tau = _ext.run_loop(
        models[0],
        models[1],
        config,
        callback,
        t_log,
        q_pin0,
        q0,
        nu0,
        ref,
        d_mid,
        d_end,
        d_log,
        noise,
        q_log,
        nu_log,
        nu_dot_log,
        tau_log,
        tau_d_log,
        sig,
        sigma,
        last_signals,
    )
    if bad is not None and status == COMPLETED:
        checked(bad[1], times[bad[0]])  # raises, as the Python loop does after step bad - 1
    signals: dict[str, FloatArray] = {}
    held: dict[str, FloatArray] = {}
    start = 0
    for name, size in _SIGNALS[kind]:
        signals[name] = sig[:, start : start + size]
        held[name] = last_signals[start : start + size].copy()
        start += size
    # Leave the controller as the Python loop leaves it: its last signals and integral.
    controller._signals = held  # type: ignore[attr-defined]
    if isinstance(controller, RACPIAFC):
        controller._sigma = sigma
    return NativeRun(int(status), int(k), np.asarray(bad_tau), signals)
