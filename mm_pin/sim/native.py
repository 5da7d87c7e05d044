"""The compiled closed loop: when it applies, and how :meth:`Simulator.run` hands a run to it.

The extension ``mm_pin._closed_loop`` (``csrc/closed_loop.cpp``) is the loop of
:meth:`mm_pin.sim.simulator.Simulator.run`, written on Pinocchio's C++ algorithms, so that
a step costs a few microseconds instead of about a hundred calls from Python into
Pinocchio and NumPy (``.notes/native.md``). It runs:

* any plant of :mod:`mm_pin.plants` through its compiled twin (:meth:`Plant.native`): the
  same loop, sampling, sensors, law calls, drive limits, bounds, callbacks and logs for
  each, sized by the robot's layout at run time;
* any control law of the law protocol (:class:`~mm_pin.laws.protocol.Law`, the package's
  and a user's alike): compiled by numba from its Python step and called through a C
  function pointer without the GIL, or, for a law that is not compiled (``jit = False``,
  or numba unavailable), its plain Python step called at each control sample with the
  GIL taken. The loop knows the protocol only, never a law's class;
* sensors :class:`~mm_pin.sensors.IdealSensors` and :class:`~mm_pin.sensors.ActuatorSensors`
  with any :class:`~mm_pin.sensors.SensorSpec` (noise, range, quantisation, accelerometer or
  encoder, filter, delay; the noise is the same generator's draws);
* any task reference and any disturbance, which are functions of time: they are sampled
  here, at the very times the Python loop evaluates them, into arrays the loop reads
  (:meth:`Disturbance.samples`, :meth:`TaskReference.samples`), :data:`INPUT_CHUNK` steps at a
  time, so that a long run's inputs never fill the memory.

Anything else (a controller written against ``Controller.compute``, other sensors) runs
the Python loop. A per-step callback (progress bars, the live viewer) is called from the
compiled loop at the same steps. Both loops agree to 1e-12 (``tests/test_native_loop.py``);
they differ in the last bits because Eigen's LU and products and glibc's ``atan2`` round
differently from LAPACK's, NumPy's and NumPy's. The loop releases the GIL, so runs in
threads proceed in parallel.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from mm_pin.disturbances.base import Disturbance
from mm_pin.errors import LawStepError, MMPinError
from mm_pin.laws import compile as law_compile
from mm_pin.laws.controller import Controller
from mm_pin.laws.protocol import Law, LawSpec, check_outputs, is_law, param_view, split_signals, views
from mm_pin.model.layout import Layout
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants import compiled
from mm_pin.plants.base import Plant
from mm_pin.references.base import TaskReference
from mm_pin.sensors import ActuatorSensors, IdealSensors, Sensors
from mm_pin.validation import FloatArray

#: The values of ``Simulator.run(backend=...)``.
BACKENDS: tuple[str, ...] = ("auto", "native", "python")

_ACCEL_KINDS = {"true": 0, "accelerometer": 1, "encoder": 2}

#: Codes of the loop's return status.
COMPLETED, BOUND, TAU_NOT_FINITE, STATE_NOT_FINITE, LAW_BAD_OUTPUT = 0, 1, 2, 3, 4
#: Steps of reference, disturbance and noise samples the compiled loop holds at once (a longer
#: run is fed chunk by chunk, so its inputs take about 30 MB however long it is).
INPUT_CHUNK = 1 << 17


def available() -> bool:
    """True when the compiled loop is built and importable."""
    return compiled.available()


def unavailable_reason() -> str:
    """Why the compiled loop cannot be imported (empty when it can)."""
    return compiled.IMPORT_ERROR


@dataclass(frozen=True)
class Plan:
    """Whether the compiled loop can run a simulation, and the models it would run on.

    Attributes
    ----------
    reason : str
        Why it cannot (empty when it can).
    models : tuple or None
        The plant's compiled twin and the extension's model of the law's robot, when it can.
    """

    reason: str
    models: tuple[Any, Any] | None = None


def plan(controller: Controller, sensors: Sensors, plant: Plant) -> Plan:
    """Whether the compiled loop can run ``controller`` with ``sensors`` on ``plant``."""
    if not compiled.available():
        return Plan(compiled.IMPORT_ERROR)
    if not is_law(controller):
        return Plan(
            f"controller {controller.name!r} ({type(controller).__name__}) is written against Controller.compute, "
            "not the law protocol (mm_pin.Law)"
        )
    if "step" in vars(controller):
        return Plan(f"law {controller.name!r} has a step set on the instance (set it on its class)")
    if type(sensors) not in (IdealSensors, ActuatorSensors):
        return Plan(f"sensors {type(sensors).__name__} are not IdealSensors or ActuatorSensors")
    law: Law = controller  # type: ignore[assignment]
    own: MobileManipulator = law.model if law.model is not None else plant.robot
    try:
        twin = plant.native()
    except ValueError as exc:
        return Plan(f"the plant's model cannot be rebuilt: {exc}")
    try:
        law_model = compiled.robot_model(own)
    except ValueError as exc:
        return Plan(f"the law's model cannot be rebuilt: {exc}")
    return Plan("", (twin, law_model))


@dataclass(frozen=True)
class NativeRun:
    """What the compiled loop returns to :meth:`Simulator.run`.

    Attributes
    ----------
    status : int
        One of ``COMPLETED``, ``BOUND``, ``TAU_NOT_FINITE``, ``STATE_NOT_FINITE``, ``LAW_BAD_OUTPUT``.
    k : int
        The step at which the loop stopped (``n - 1`` when completed).
    bad_tau : ndarray, shape (n,)
        The non-finite law output (``TAU_NOT_FINITE``).
    signals : dict of str to ndarray
        The law's logged signals, each (n_log, k).
    states : ndarray, shape (n_log, n_x)
        The law's state held after each logged step.
    mode : str
        ``"compiled"`` (numba, no GIL) or ``"python"`` (plain step, GIL per sample).
    last_state : ndarray, shape (nq + n,)
        (q, nu) at step ``k``, logged or not: the state that left its bounds (``BOUND``).
    plant_signals : dict of str to ndarray
        The plant's own logs (:meth:`Plant.signal_sizes`), each (n_log, k).
    """

    status: int
    k: int
    bad_tau: FloatArray
    signals: Mapping[str, FloatArray]
    states: FloatArray
    mode: str
    last_state: FloatArray
    plant_signals: Mapping[str, FloatArray]


def _sensor_config(sensors: Sensors, n: int) -> tuple[dict[str, Any], Callable[[int], FloatArray]]:
    """The loop's sensor settings, and ``draw(rows)``: the next rows of the sensors' noise draws."""
    if type(sensors) is IdealSensors:
        return {"sensors": 0}, lambda rows: np.zeros((rows, 0))
    assert isinstance(sensors, ActuatorSensors)
    spec = sensors.spec
    noisy_current = spec.current_noise_A > 0
    noisy_accel = spec.acceleration == "accelerometer" and spec.accel_noise > 0
    per_sample = n * int(noisy_current) + n * int(noisy_accel)
    # The draws ActuatorSensors makes, in its order (current, then acceleration, per sample):
    # Generator.normal(0, s, n) is 0 + s z with z the generator's next standard normals.
    # Drawn chunk by chunk from one generator: the same numbers as drawn at once.
    rng = np.random.default_rng(spec.seed)

    def draw(rows: int) -> FloatArray:
        return rng.standard_normal((rows, per_sample)) if per_sample else np.zeros((rows, 0))

    config = {
        "sensors": 1,
        "k": spec.Ktn * spec.gear_ratio,
        "alpha": sensors.alpha,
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
    return config, draw


def _reference_samples(reference: TaskReference | None, times: list[float], ratio: int, layout: Layout) -> FloatArray:
    """The reference at every control instant, rows (position, velocity, acceleration); zeros without one."""
    sample_times = times[::ratio]
    if reference is None:
        return np.zeros((len(sample_times), layout.ref_size))
    return np.ascontiguousarray(np.hstack(reference.samples(sample_times)))


def _disturbance_samples(
    disturbance: Callable[[float], Any] | None, times: list[float], h: float, tau_d0: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, tuple[int, Any] | None]:
    """The disturbance at every time the Python loop evaluates it: mid-step, end of step, at each step.

    A :class:`Disturbance` is sampled at all times at once, any other callable once per
    time. The last item is ``(k, value)`` for the first sample at a step that is not
    finite or not of the right size (the Python loop stops with an error there), else None.
    """
    n_times = len(times)
    n = tau_d0.shape[0]
    d_log = np.zeros((n_times, n))
    d_log[0] = tau_d0
    if disturbance is None:
        zeros = np.zeros((n_times - 1, n))
        return zeros, zeros, d_log, None
    if isinstance(disturbance, Disturbance) and disturbance.size in (None, n):
        t = np.array(times[:-1])
        t_next = np.array(times[1:])
        t_end = t + h
        d_mid = disturbance.samples(t + 0.5 * h).reshape(-1, n)
        d_end = disturbance.samples(t_end).reshape(-1, n)
        d_log[1:] = d_end
        other = t_end != t_next
        if other.any():
            d_log[1:][other] = disturbance.samples(t_next[other]).reshape(-1, n)
        finite = np.isfinite(d_log).all(axis=1)
        if finite.all():
            return d_mid, d_end, d_log, None
        k = int(np.flatnonzero(~finite)[0])
        return d_mid, d_end, d_log, (k, disturbance(times[k]))
    d_mid = np.zeros((n_times - 1, n))
    d_end = np.zeros((n_times - 1, n))
    for k in range(n_times - 1):
        t_k, t_k1 = times[k], times[k + 1]
        mid, end = disturbance(t_k + 0.5 * h), disturbance(t_k + h)
        value = end if t_k + h == t_k1 else disturbance(t_k1)
        try:
            d_mid[k], d_end[k], d_log[k + 1] = mid, end, value
        except (TypeError, ValueError):  # not a vector of n: the Python loop's check words it
            return d_mid, d_end, d_log, (k + 1, value)
        if not (np.isfinite(d_log[k + 1]).all() and np.isfinite(d_mid[k]).all() and np.isfinite(d_end[k]).all()):
            return d_mid, d_end, d_log, (k + 1, value)
    return d_mid, d_end, d_log, None


def law_mode(law: Law, spec: LawSpec) -> tuple[str, Any]:
    """How the compiled loop calls ``law``: ``("compiled", CompiledStep)`` or ``("python", None)``."""
    if spec.jit is False:
        return "python", None
    compiled_step = law_compile.compiled_step(type(law).step, spec, required=spec.jit is True)
    return ("python", None) if compiled_step is None else ("compiled", compiled_step)


def log_rows(n: int, log_every: int) -> int:
    """Rows of a run's logs: every ``log_every``-th of its ``n`` steps, and the last one."""
    return (n - 1) // log_every + 1 + int((n - 1) % log_every != 0)


def rows_through(last: int, n: int, log_every: int) -> int:
    """How many log rows hold steps ``0 .. last`` (``last = -1``: none)."""
    if last < 0:
        return 0
    return last // log_every + 1 + int(last == n - 1 and (n - 1) % log_every != 0)


def input_chunk(n: int, ratio: int) -> int:
    """Steps of inputs the compiled loop holds at once: the whole run, or :data:`INPUT_CHUNK` for a long one."""
    steps = min(n, INPUT_CHUNK)
    return -(-steps // ratio) * ratio


def _python_step(law: Law, spec: LawSpec, buffers: dict[str, Any]) -> Callable[..., Any]:
    """The law's plain step on the loop's flat buffers: its views are made once (the loop refills the buffers)."""
    layout = spec.layout
    yv, mqv, refv = views(layout, buffers["y"], buffers["mq"], buffers["ref"])
    pv = param_view(spec, buffers["p"])
    step = type(law).step

    def call(t: float, y: FloatArray, mq: FloatArray, ref: FloatArray, x: FloatArray, p: FloatArray) -> Any:
        try:
            out = step(t, yv, mqv, refv, x, pv)
        except MMPinError:
            raise
        except Exception as exc:  # the law's own failure: named, with its time (its traceback kept)
            raise LawStepError.from_exception(spec.name, t, exc) from exc
        if isinstance(out, tuple) and len(out) == 3 and any(np.iscomplexobj(v) for v in out):
            check_outputs(spec, *out)  # refuses it, where the loop's float cast would drop the imaginary part
        return out

    return call


def run(
    models: tuple[Any, Any],
    plant: Plant,
    law: Law,
    spec: LawSpec,
    sensors: Sensors,
    disturbance: Callable[[float], Any] | None,
    *,
    q0: FloatArray,
    nu0: FloatArray,
    x0: FloatArray,
    p: FloatArray,
    n: int,
    dt: float,
    ratio: int,
    nu_max: float,
    limits: tuple[tuple[float, float], ...] | None,
    tau_d0: FloatArray,
    checked: Callable[[Any, float], FloatArray],
    actuators: Any = None,
    logs: Mapping[str, FloatArray],
    signal_logs: tuple[FloatArray, FloatArray, FloatArray],
    log_every: int = 1,
    callback: Callable[[float, FloatArray, FloatArray], None] | None = None,
    callback_every: int = 1,
) -> NativeRun:
    """Run :meth:`Simulator.run`'s loop in the extension on ``models`` (:attr:`Plan.models`), writing into ``logs``.

    ``logs`` are the simulator's arrays ``t``, ``q``, ``nu``, ``nu_dot``, ``tau``, ``tau_d``
    of :func:`log_rows` ``(n, log_every)`` rows, and ``signal_logs`` those of the law's signals
    (n_sig), its state (n_x) and the plant's signals, flat; ``x0`` the
    law's initial state and ``p`` its parameters; ``checked`` validates a disturbance sample as the Python loop does (a
    sample it refuses stops the run with its error at the same step as there);
    ``callback(t, q, nu)`` is called every ``callback_every`` steps, as by the Python loop.
    The reference, the disturbance and the sensor noise are sampled :func:`input_chunk`
    steps at a time. ``actuators`` (:class:`mm_pin.model.actuators.ActuatorLimits` or None)
    clips the law's torque.
    """
    twin, law_model = models
    layout = spec.layout
    n_act = layout.n
    mode, compiled_step = law_mode(law, spec)
    chunk = input_chunk(n, ratio)
    sensor_config, draw = _sensor_config(sensors, n_act)
    per_sample = int(sensor_config.get("z_per_sample", 0))
    ref = np.zeros((chunk // ratio, layout.ref_size))
    noise = np.zeros((chunk // ratio, per_sample))
    d_mid, d_end, d_log = np.zeros((chunk, n_act)), np.zeros((chunk, n_act)), np.zeros((chunk + 1, n_act))
    bad: list[tuple[int, Any]] = []  # the first disturbance sample the Python loop refuses

    def fill(k0: int, tau_d_k0: FloatArray) -> int:
        """Write the inputs of steps k0 .. k0 + chunk - 1; return where the run must end (n, or a bad sample)."""
        k1 = min(k0 + chunk, n)  # steps of this chunk: k0 .. k1 - 1
        times = [k * dt for k in range(k0, min(k1 + 1, n))]  # = numpy.arange(n) * dt, as the Python loop
        rows = (k1 - 1 - k0) // ratio + 1
        ref[:rows] = _reference_samples(law.reference, times[: k1 - k0], ratio, layout)
        noise[:rows] = draw(rows)
        mid, end, logged, first_bad = _disturbance_samples(disturbance, times, dt, tau_d_k0)
        d_mid[: len(mid)], d_end[: len(end)], d_log[: len(logged)] = mid, end, logged
        if first_bad is None:
            return n
        bad.append((k0 + first_bad[0], first_bad[1]))
        return k0 + first_bad[0]  # the Python loop raises when it reaches that sample

    def refill(k0: int) -> int:
        return fill(k0, d_log[chunk].copy())

    n_run = fill(0, tau_d0)
    n_arm = layout.n_arm
    config: dict[str, Any] = {
        "n": n_run,
        "n_total": n,
        "chunk": chunk,
        "log_every": log_every,
        "n_log": log_rows(n, log_every),
        "ratio": ratio,
        "dt": dt,
        "nu_max": nu_max,
        "check_limits": limits is not None,
        "limits": [v for pair in limits for v in pair] if limits is not None else [0.0] * (2 * n_arm),
        "clip_torque": actuators is not None,
        "effort": [float("inf")] * n_act if actuators is None else [float(v) for v in actuators.effort],
        "speed": [float("inf")] * n_act if actuators is None else [float(v) for v in actuators.speed],
        "needs_kinematics": spec.needs_kinematics,
        "needs_dynamics": spec.needs_dynamics,
        "callback_every": callback_every,
        "q0": np.asarray(q0, dtype=np.float64),
        "nu0": np.asarray(nu0, dtype=np.float64),
        **sensor_config,
    }
    n_sig, n_x = spec.n_signals, spec.n_state
    n_log = config["n_log"]
    plant_sizes = dict(plant.signal_sizes())
    n_plant = sum(plant_sizes.values())
    sig, states, plant_log = signal_logs
    if sig.shape != (n_log, n_sig) or states.shape != (n_log, n_x) or plant_log.shape != (n_log, n_plant):
        raise ValueError(f"signal logs of shapes {[a.shape for a in signal_logs]}, expected {n_log} rows")
    buffers: dict[str, Any] = {
        "y": np.zeros(layout.y_size),
        "mq": np.zeros(layout.mq_size),
        "ref": np.zeros(layout.ref_size),
        "x": np.array(x0, dtype=np.float64),
        "p": np.array(p, dtype=np.float64),
        "n_sig": n_sig,
    }
    # The loop refills y, mq and ref before each call and copies x_next into x after it: a plain Python
    # step may write into them (as it may into the fresh arrays of the Python loop) without effect.
    buffers["address"] = 0 if compiled_step is None else compiled_step.address
    buffers["step"] = _python_step(law, spec, buffers) if compiled_step is None else None
    extra = {
        "sig": sig,
        "x": states,
        "plant": plant_log,
        "bad_tau": np.zeros(n_act),
        "last_state": np.zeros(layout.nq + n_act),
        "last_sig": np.zeros(n_sig),
    }
    inputs: dict[str, Any] = {"ref": ref, "d_mid": d_mid, "d_end": d_end, "d_log": d_log, "noise": noise}
    inputs["refill"] = refill if chunk < n else None
    status, k = compiled.extension.run_loop(twin, law_model, config, buffers, inputs, {**logs, **extra}, callback)
    if status == LAW_BAD_OUTPUT and compiled_step is not None:
        # The compiled step raised or returned other sizes: the plain step on the same inputs (the loop left
        # them in the buffers) raises LawStepError with the exception's own message, or the sizes are checked.
        out = _python_step(law, spec, buffers)(float(k * dt), *(buffers[key] for key in ("y", "mq", "ref", "x", "p")))
        if isinstance(out, tuple) and len(out) == 3:
            check_outputs(spec, *out)
    if bad and status == COMPLETED:
        checked(bad[0][1], bad[0][0] * dt)  # raises, as the Python loop does after step bad - 1
    # Leave the law as the Python loop leaves it: its last state and signals.
    law.keep(buffers["x"], split_signals(spec, extra["last_sig"]) if n_sig else {})
    plant_signals, start = {}, 0
    for key, size in plant_sizes.items():
        plant_signals[key] = extra["plant"][:, start : start + size]
        start += size
    return NativeRun(
        int(status),
        int(k),
        extra["bad_tau"],
        split_signals(spec, sig),
        states,
        mode,
        extra["last_state"],
        plant_signals,
    )
