"""The compiled closed loop: when it applies, and how :meth:`Simulator.run` hands a run to it.

The extension ``mm_pin._closed_loop`` (``csrc/closed_loop.cpp``) is the loop of
:meth:`mm_pin.sim.simulator.Simulator.run`, plant RK4, sensors, model quantities and logs,
written on Pinocchio's C++ algorithms, so that a step costs a few microseconds instead of
about a hundred calls from Python into Pinocchio and NumPy (``.notes/native.md``). It runs:

* any control law of the law protocol (:class:`~mm_pin.laws.protocol.Law`, the
  package's five and a user's alike): compiled by numba from its Python step and called
  through a C function pointer without the GIL, or, for a law that is not compiled
  (``jit = False``, or numba unavailable), its plain Python step called at each control
  sample with the GIL taken. The loop knows the protocol only, never a law's class;
* sensors :class:`~mm_pin.sensors.IdealSensors` and :class:`~mm_pin.sensors.ActuatorSensors`
  with any :class:`~mm_pin.sensors.SensorSpec` (noise, range, quantisation, accelerometer or
  encoder, filter, delay; the noise is the same generator's draws);
* any task reference and any disturbance, which are functions of time: they are sampled
  here, at the very times the Python loop evaluates them, into arrays the loop reads
  (:meth:`Disturbance.samples`, :meth:`TaskReference.samples`), :data:`INPUT_CHUNK` steps at a
  time, so that a long run's inputs never fill the memory;
* any robot whose model the extension can rebuild (planar root, revolute joints).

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
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from mm_pin.disturbances.base import Disturbance
from mm_pin.laws import compile as _compile
from mm_pin.laws.controller import Controller
from mm_pin.laws.protocol import MQ_SIZE, REF_SIZE, Y_SIZE, Law, is_law, split_signals
from mm_pin.references.base import TaskReference
from mm_pin.sensors import ActuatorSensors, IdealSensors, Sensors
from mm_pin.validation import FloatArray

if TYPE_CHECKING:  # pragma: no cover
    from mm_pin.model.robot import MobileManipulator
    from mm_pin.plants.slip import SlipPlant

try:
    from mm_pin import _closed_loop as _ext  # type: ignore[attr-defined]

    _IMPORT_ERROR = ""
except ImportError as exc:  # pragma: no cover - depends on the build
    _ext = None
    _IMPORT_ERROR = f"the extension mm_pin._closed_loop is not built ({exc})"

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
    return _ext is not None


def unavailable_reason() -> str:
    """Why the compiled loop cannot be imported (empty when it can)."""
    return _IMPORT_ERROR


def joint_tuples(model: pin.Model) -> list[tuple[Any, ...]]:
    """Every joint of ``model`` as the extension rebuilds it: (kind, parent, placement, mass, lever, inertia, axis)."""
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
    return joints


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
    joints = joint_tuples(model)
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


def slip_model(plant: SlipPlant) -> Any:
    """The extension's copy of a slip plant (:class:`mm_pin.plants.slip.SlipPlant`): its loads' free-flyer model,
    the slip rows ``A``, the actuation ``B``, the loads' distribution and the friction law.

    Raises
    ------
    ValueError
        The extension is not built, or cannot rebuild the free-flyer model.
    """
    if _ext is None:
        raise ValueError(_IMPORT_ERROR)
    loads, robot = plant.loads, plant.robot
    ff = loads._ff
    return _ext.SlipPlantModel(
        joint_tuples(ff),
        np.asarray(ff.armature, dtype=np.float64),
        np.asarray(ff.gravity.vector, dtype=np.float64),
        robot._A_pin,
        robot._B_pin,
        [int(i) for i in robot._v_perm],
        loads._distribute,
        [int(i) for i in loads._iq],
        [int(i) for i in loads._iv],
        float(robot.geometry.r),
        float(plant.model.mu),
        float(plant.model.stiffness),
    )


@dataclass(frozen=True)
class Plan:
    """Whether the compiled loop can run a simulation, and the models it would run on.

    Attributes
    ----------
    reason : str
        Why it cannot (empty when it can).
    models : tuple or None
        The extension's models of the plant and of the law's model, when it can.
    """

    reason: str
    models: tuple[Any, Any] | None = None


def plan(controller: Controller, sensors: Sensors, plant: MobileManipulator) -> Plan:
    """Whether the compiled loop can run ``controller`` with ``sensors`` on ``plant``."""
    if _ext is None:
        return Plan(_IMPORT_ERROR)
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
    own = law.model if law.model is not None else plant
    models = []
    for which, model in (("plant", plant), ("law's", own)):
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
        One of ``COMPLETED``, ``BOUND``, ``TAU_NOT_FINITE``, ``STATE_NOT_FINITE``, ``LAW_BAD_OUTPUT``.
    k : int
        The step at which the loop stopped (``n - 1`` when completed).
    bad_tau : ndarray, shape (4,)
        The non-finite law output (``TAU_NOT_FINITE``).
    signals : dict of str to ndarray
        The law's logged signals, each (n_log, k).
    states : ndarray, shape (n_log, n_x)
        The law's state held after each logged step.
    mode : str
        ``"compiled"`` (numba, no GIL) or ``"python"`` (plain step, GIL per sample).
    last_state : ndarray, shape (11,)
        (q, nu) at step ``k``, logged or not: the state that left its bounds (``BOUND``).
    plant_signals : dict of str to ndarray
        The slip plant's own logs ``v_platform`` (n_log, 3), ``slip`` (n_log, 3), ``N``
        (n_log, n_contacts); empty for the rolling plant.
    """

    status: int
    k: int
    bad_tau: FloatArray
    signals: Mapping[str, FloatArray]
    states: FloatArray
    mode: str
    last_state: FloatArray
    plant_signals: Mapping[str, FloatArray]


def _sensor_config(sensors: Sensors) -> tuple[dict[str, Any], Callable[[int], FloatArray]]:
    """The loop's sensor settings, and ``draw(rows)``: the next rows of the sensors' noise draws."""
    if type(sensors) is IdealSensors:
        return {"sensors": 0}, lambda rows: np.zeros((rows, 0))
    assert isinstance(sensors, ActuatorSensors)
    spec = sensors.spec
    noisy_current = spec.current_noise_A > 0
    noisy_accel = spec.acceleration == "accelerometer" and spec.accel_noise > 0
    per_sample = 4 * int(noisy_current) + 4 * int(noisy_accel)
    # The draws ActuatorSensors makes, in its order (current, then acceleration, per sample):
    # Generator.normal(0, s, 4) is 0 + s z with z the generator's next standard normals.
    # Drawn chunk by chunk from one generator: the same numbers as drawn at once.
    rng = np.random.default_rng(spec.seed)

    def draw(rows: int) -> FloatArray:
        return rng.standard_normal((rows, per_sample)) if per_sample else np.zeros((rows, 0))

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
    return config, draw


def _reference_samples(reference: TaskReference | None, times: list[float], ratio: int) -> FloatArray:
    """The reference at every control instant, rows (position, velocity, acceleration); zeros without one."""
    sample_times = times[::ratio]
    if reference is None:
        return np.zeros((len(sample_times), REF_SIZE))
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


def law_mode(law: Law) -> tuple[str, Any]:
    """How the compiled loop calls ``law``: ``("compiled", CompiledStep)`` or ``("python", None)``."""
    spec = law.spec
    if spec.jit is False:
        return "python", None
    compiled = _compile.compiled_step(type(law).step, spec.name, required=spec.jit is True)
    return ("python", None) if compiled is None else ("compiled", compiled)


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


def run(
    models: tuple[Any, Any],
    law: Law,
    sensors: Sensors,
    disturbance: Callable[[float], Any] | None,
    *,
    q_pin0: FloatArray,
    q0: FloatArray,
    nu0: FloatArray,
    x0: FloatArray,
    n: int,
    dt: float,
    ratio: int,
    nu_max: float,
    limits: tuple[tuple[float, float], ...] | None,
    tau_d0: FloatArray,
    checked: Callable[[Any, float], FloatArray],
    actuators: Any = None,
    logs: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    log_every: int = 1,
    callback: Callable[[float, FloatArray, FloatArray], None] | None = None,
    callback_every: int = 1,
    slip: Any = None,
) -> NativeRun:
    """Run :meth:`Simulator.run`'s loop in the extension on ``models`` (:attr:`Plan.models`), writing into ``logs``.

    ``logs`` are the simulator's (t, q, nu, nu_dot, tau, tau_d) arrays of
    :func:`log_rows` ``(n, log_every)`` rows; ``x0`` the law's initial state; ``checked``
    validates a logged disturbance sample as the Python loop does (a sample it refuses
    stops the run with its error at the same step as there); ``callback(t, q, nu)`` is
    called every ``callback_every`` steps, as by the Python loop. The reference, the
    disturbance and the sensor noise are sampled :func:`input_chunk` steps at a time.
    ``actuators`` (:class:`mm_pin.model.actuators.ActuatorLimits` or None) clips the law's torque.
    ``slip`` (:func:`slip_model`, or None for the rolling plant) makes the plant the slip plant:
    its semi-implicit step instead of RK4, the disturbance held over each step as there.
    """
    assert _ext is not None
    spec = law.spec
    mode, compiled = law_mode(law)
    chunk = input_chunk(n, ratio)
    sensor_config, draw = _sensor_config(sensors)
    per_sample = int(sensor_config.get("z_per_sample", 0))
    ref = np.zeros((chunk // ratio, REF_SIZE))
    noise = np.zeros((chunk // ratio, per_sample))
    d_mid, d_end, d_log = np.zeros((chunk, 4)), np.zeros((chunk, 4)), np.zeros((chunk + 1, 4))
    bad: list[tuple[int, Any]] = []  # the first logged disturbance sample the Python loop refuses

    def fill(k0: int, tau_d_k0: FloatArray) -> int:
        """Write the inputs of steps k0 .. k0 + chunk - 1; return where the run must end (n, or a bad sample)."""
        k1 = min(k0 + chunk, n)  # steps of this chunk: k0 .. k1 - 1
        times = [k * dt for k in range(k0, min(k1 + 1, n))]  # = numpy.arange(n) * dt, as the Python loop
        rows = (k1 - 1 - k0) // ratio + 1
        ref[:rows] = _reference_samples(law.reference, times[: k1 - k0], ratio)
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
        "limits": [limits[0][0], limits[0][1], limits[1][0], limits[1][1]] if limits is not None else [0.0] * 4,
        "clip_torque": actuators is not None,
        "effort": [float("inf")] * 4 if actuators is None else [float(v) for v in actuators.effort],
        "speed": [float("inf")] * 4 if actuators is None else [float(v) for v in actuators.speed],
        "needs_kinematics": spec.needs_kinematics,
        "needs_dynamics": spec.needs_dynamics,
        "callback_every": callback_every,
        **sensor_config,
    }
    n_sig, n_x = spec.n_signals, spec.n_state
    n_log = config["n_log"]
    sig = np.zeros((n_log, n_sig))
    states = np.zeros((n_log, n_x))
    buffers = [np.zeros(Y_SIZE), np.zeros(MQ_SIZE), np.zeros(REF_SIZE), np.array(x0, dtype=np.float64)]
    p = np.array(law.params(), dtype=np.float64).ravel()
    # The loop refills y, mq and ref before each call and copies x_next into x after it: a plain Python
    # step may write into them (as it may into the fresh arrays of the Python loop) without effect.
    bad_tau = np.zeros(4)
    last_state = np.zeros(11)
    last_sig = np.zeros(n_sig)
    t_log, q_log, nu_log, nu_dot_log, tau_log, tau_d_log = logs
    n_contacts = 0 if slip is None else slip.contacts
    plant_logs = {"v_platform": np.zeros((n_log, 3)), "slip": np.zeros((n_log, 3)), "N": np.zeros((n_log, n_contacts))}
    status, k = _ext.run_loop(
        models[0],
        models[1],
        config,
        callback,
        0 if compiled is None else compiled.address,
        type(law).step if compiled is None else None,
        *buffers,
        p,
        t_log,
        q_pin0,
        q0,
        nu0,
        ref,
        d_mid,
        d_end,
        d_log,
        noise,
        refill if chunk < n else None,
        q_log,
        nu_log,
        nu_dot_log,
        tau_log,
        tau_d_log,
        sig,
        states,
        bad_tau,
        last_state,
        last_sig,
        slip,
        plant_logs["v_platform"],
        plant_logs["slip"],
        plant_logs["N"],
    )
    if bad and status == COMPLETED:
        checked(bad[0][1], bad[0][0] * dt)  # raises, as the Python loop does after step bad - 1
    # Leave the law as the Python loop leaves it: its last state and signals.
    law._x = buffers[3].copy()
    law._last_signals = split_signals(spec, last_sig) if n_sig else {}
    return NativeRun(
        int(status),
        int(k),
        bad_tau,
        split_signals(spec, sig),
        states,
        mode,
        last_state,
        plant_logs if slip is not None else {},
    )
