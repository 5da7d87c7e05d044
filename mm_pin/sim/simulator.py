"""Fixed-step simulation of the rolling robot under sampled control.

The plant state is ``(q, nu)``: the configuration on its manifold (Pinocchio's
representation, SE(2) for the platform and circles for the wheels) and the reduced
velocity. It is integrated with the fourth-order *commutator-free* Runge-Kutta method of
Celledoni, Marthinsen and Owren (2003), which is classical RK4 on the velocity and takes
every configuration update through ``pinocchio.integrate`` (the exponential map), so q
stays on the manifold and the method keeps order 4 on the non-commutative SE(2):

    Y2 = Y ⊕ h/2 F1,  Y3 = Y ⊕ h/2 F2,  Y4 = Y2 ⊕ h (F3 - F1/2),
    Y' = Y ⊕ h/12 (3 F1 + 2 F2 + 2 F3 - F4) ⊕ h/12 (-F1 + 2 F2 + 2 F3 + 3 F4),

with ``F = (S nu, nu_dot)``. On the velocity (a vector space) these reduce to the
textbook RK4 weights 1/6, 1/3, 1/3, 1/6.

Control is sampled every ``Ts`` (an integer multiple of the plant step ``dt``) and held
between samples; the disturbance ``tau_d(t)`` is evaluated at every stage time.
"""

from __future__ import annotations

import hashlib
import json
import math
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mm_pin import files as _files
from mm_pin.errors import InvalidInputError, ResultFileError, SimulationDivergedError, one_line
from mm_pin.laws.controller import Controller
from mm_pin.laws.protocol import Law, call_step, first_state, is_law, measurement_vector, split_signals
from mm_pin.model.actuators import ActuatorLimits
from mm_pin.model.robot import ACTUATOR_NAMES, Q_NAMES, MobileManipulator
from mm_pin.plants.kernels import PhysicalState, PlantKernel, solve
from mm_pin.sensors import IdealSensors, Measurement, Sensors
from mm_pin.sim import native as _native_loop
from mm_pin.system import available_memory
from mm_pin.validation import FloatArray, as_positive, as_vector

#: A disturbance: time in [s] to torques (4,) in [N m], actuator order.
DisturbanceFn = Callable[[float], FloatArray]
#: A per-step observer: ``callback(t, q, nu)``.
StepCallback = Callable[[float, FloatArray, FloatArray], None]

_isfinite = math.isfinite

_FORMAT = "mm_pin.SimResult/1"
#: Most plant steps of one run (far beyond any run that fits in memory, even thinned).
MAX_STEPS = 2.0**53
_ARRAYS = ("t", "q", "nu", "nu_dot", "tau", "tau_d")


def urdf_sha256(xml: str) -> str:
    """SHA-256 (hex) of a URDF text, as stored in ``SimResult.metadata["robot_sha256"]``."""
    return hashlib.sha256(xml.encode("utf-8")).hexdigest()


def _text_member(npz: Any, name: str, members: Mapping[str, tuple[tuple[int, ...], np.dtype[Any]]]) -> str:
    """A 0-d string array of a result file (its header or its URDF), checked before reading."""
    if name not in members:
        raise KeyError(f"no {name!r} entry")
    shape, dtype = members[name]
    if shape != () or dtype.kind != "U":
        raise ValueError(f"entry {name!r} has shape {shape} and dtype {dtype}, expected one text string")
    return str(npz[name])


def _readonly(array: FloatArray) -> FloatArray:
    out = np.array(array, dtype=np.float64)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class SimResult:
    """A simulated run, sampled at every plant step.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Time in [s].
    q : ndarray, shape (N, 7)
        Physical configuration; angles are continuous (unwrapped) in [rad].
    nu : ndarray, shape (N, 4)
        Reduced velocity in [rad/s].
    nu_dot : ndarray, shape (N, 4)
        Reduced acceleration in [rad/s^2] just after ``t`` (with ``tau[k]`` applied).
    tau : ndarray, shape (N, 4)
        Actuator torque in [N m] applied from ``t`` on.
    tau_d : ndarray, shape (N, 4)
        Disturbance torque in [N m] at ``t``.
    signals : dict of str to ndarray
        The controller's logged signals, each of shape (N, k), held between samples.
    metadata : dict
        JSON-serialisable facts about the run (dt, Ts, controller, status, ...).
    robot_urdf : str
        The URDF text of the robot that ran (``""`` when unknown); its SHA-256 is
        ``metadata["robot_sha256"]``. A replay rebuilds the robot from this text
        (:meth:`robot`), never from a path.
    """

    t: FloatArray
    q: FloatArray
    nu: FloatArray
    nu_dot: FloatArray
    tau: FloatArray
    tau_d: FloatArray
    signals: Mapping[str, FloatArray] = field(default_factory=dict)
    metadata: Mapping[str, Any] = field(default_factory=dict)
    robot_urdf: str = ""

    def __post_init__(self) -> None:
        n = np.shape(self.t)[0] if np.ndim(self.t) == 1 else -1
        shapes = {"t": (n,), "q": (n, 7), "nu": (n, 4), "nu_dot": (n, 4), "tau": (n, 4), "tau_d": (n, 4)}
        for name, shape in shapes.items():
            value = getattr(self, name)
            if n < 0 or np.shape(value) != shape:
                raise InvalidInputError(f"SimResult.{name} has shape {np.shape(value)}, expected {shape}")
            object.__setattr__(self, name, _readonly(value))
        for name in ("t", "q", "nu"):
            bad = ~np.isfinite(getattr(self, name))
            if bad.any():
                row = int(np.flatnonzero(bad.reshape(n, -1).any(axis=1))[0])
                raise InvalidInputError(f"SimResult.{name}[{row}] is not finite, expected a finite logged state")
        if n > 1 and not (np.diff(self.t) > 0).all():
            row = int(np.flatnonzero(np.diff(self.t) <= 0)[0]) + 1
            raise InvalidInputError(
                f"SimResult.t[{row}] = {self.t[row]:g} s does not follow t[{row - 1}] = {self.t[row - 1]:g} s; "
                "expected strictly increasing times"
            )
        signals = {}
        for key, value in self.signals.items():
            array = np.asarray(value, dtype=np.float64)
            if array.ndim == 1:
                array = array[:, None]
            if array.ndim != 2 or array.shape[0] != n:
                raise InvalidInputError(f"signal {key!r} has shape {array.shape}, expected ({n}, k)")
            signals[key] = _readonly(array)
        object.__setattr__(self, "signals", signals)
        try:
            metadata = json.loads(json.dumps(dict(self.metadata)))
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"SimResult.metadata must be JSON-serialisable: {exc}") from exc
        object.__setattr__(self, "metadata", metadata)
        for key in ("dt", "Ts"):
            if key in metadata:
                value = metadata[key]
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < 1e3:
                    raise InvalidInputError(
                        f"SimResult.metadata[{key!r}] = {value!r}, expected a period in (0, 1000) s"
                    )
        if "log_every" in metadata:
            value = metadata["log_every"]
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidInputError(f"SimResult.metadata['log_every'] = {value!r}, expected an integer >= 1")
        if not isinstance(self.robot_urdf, str):
            raise InvalidInputError(f"SimResult.robot_urdf must be a string, got {type(self.robot_urdf).__name__}")
        recorded = metadata.get("robot_sha256")
        if self.robot_urdf and recorded is not None and recorded != urdf_sha256(self.robot_urdf):
            raise InvalidInputError(
                f"SimResult.robot_urdf has SHA-256 {urdf_sha256(self.robot_urdf)[:12]}..., "
                f"but metadata records {str(recorded)[:12]}..."
            )

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def diverged(self) -> bool:
        """True when the run stopped early because the state left its bounds."""
        return bool(self.metadata.get("status") == "diverged")

    def save(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write the run to a compressed ``.npz`` file and return its path.

        Parameters
        ----------
        path : str or Path
            Destination; ``.npz`` is appended if missing.
        overwrite : bool, optional
            Replace an existing file. Without it an existing file is never touched.

        The file appears complete or not at all: it is written under a random temporary
        name in the same folder and then linked into place (:mod:`mm_pin.files`), so a
        symlink at the destination is never followed and two processes saving the same
        name cannot both succeed.

        Raises
        ------
        ResultExistsError
            The file exists (or appeared while writing) and ``overwrite`` is False.
        InvalidInputError
            The name is empty, is a folder, or its folder does not exist.
        """
        target = _files.output_path(path, (".npz",))
        _files.refuse_existing(target, overwrite)
        arrays = {name: getattr(self, name) for name in _ARRAYS}
        arrays.update({f"signal:{k}": v for k, v in self.signals.items()})
        header = {"format": _FORMAT, "metadata": self.metadata}
        entries: dict[str, Any] = {"__header__": np.array(json.dumps(header)), **arrays}
        if self.robot_urdf:
            entries["__robot_urdf__"] = np.array(self.robot_urdf)

        def write(handle: Any) -> None:
            np.savez_compressed(handle, **entries)

        _files.write_file(target, write, overwrite=overwrite)
        return target

    @classmethod
    def load(cls, path: str | Path) -> SimResult:
        """Read a run written by :meth:`save`.

        Raises
        ------
        ResultFileError
            The file is missing, not an ``.npz`` written by mm_pin, or corrupt.
        """
        source = Path(path)
        if not source.is_file():
            raise ResultFileError(f"result file {str(source)!r} {_files.not_a_file(source)}")
        try:
            members = _files.npz_members(source)
            with np.load(source, allow_pickle=False) as npz:
                header = json.loads(str(_text_member(npz, "__header__", members)))
                if not isinstance(header, dict):
                    raise ResultFileError(
                        f"{str(source)!r} has a header of type {type(header).__name__}, expected a JSON object"
                    )
                if header.get("format") != _FORMAT:
                    raise ResultFileError(f"{str(source)!r} has format {header.get('format')!r}, expected {_FORMAT!r}")
                metadata = header.get("metadata", {})
                if not isinstance(metadata, dict):
                    raise ResultFileError(
                        f"{str(source)!r} has metadata of type {type(metadata).__name__}, expected a JSON object"
                    )
                for name in (*_ARRAYS, *(k for k in members if k.startswith("signal:"))):
                    if name in members and members[name][1].kind != "f":
                        raise ResultFileError(
                            f"{str(source)!r}: array {name!r} has dtype {members[name][1]}, expected float64"
                        )
                arrays = {name: npz[name] for name in _ARRAYS}
                signals = {k.split(":", 1)[1]: npz[k] for k in npz.files if k.startswith("signal:")}
                urdf = str(_text_member(npz, "__robot_urdf__", members)) if "__robot_urdf__" in members else ""
        except ResultFileError:
            raise
        except Exception as exc:  # zipfile, zlib, the .npy reader, json (RecursionError, MemoryError): the file's fault
            raise ResultFileError(
                f"{str(source)!r} is not a readable mm_pin result ({type(exc).__name__}: {one_line(exc)})"
            ) from exc
        try:
            return cls(**arrays, signals=signals, metadata=metadata, robot_urdf=urdf)
        except InvalidInputError as exc:
            raise ResultFileError(f"{str(source)!r} is inconsistent: {exc}") from exc

    def robot(self) -> MobileManipulator:
        """The robot that ran, rebuilt from the URDF text stored in the run.

        Raises
        ------
        ResultFileError
            The run stores no robot (written by mm_pin before it stored one): replay it
            with an explicit robot (``--urdf``).
        URDFError
            The stored text no longer builds a robot (a file edited by hand).
        """
        if not self.robot_urdf:
            raise ResultFileError(
                "this run stores no robot description (it was saved by an older mm_pin); "
                "pass the robot explicitly (--urdf PATH, or the robot argument)"
            )
        digest = urdf_sha256(self.robot_urdf)
        return MobileManipulator.from_urdf_string(
            self.robot_urdf, source=f"<robot stored in the run, sha256 {digest[:12]}>"
        )

    def columns(self) -> dict[str, FloatArray]:
        """Every logged array as named 1-D columns (``q_x``, ``nu_wheel_left``, ``Q_hat_0``, ...)."""
        out: dict[str, FloatArray] = {"t": self.t}
        for name, labels in (
            ("q", Q_NAMES),
            ("nu", ACTUATOR_NAMES),
            ("nu_dot", ACTUATOR_NAMES),
            ("tau", ACTUATOR_NAMES),
            ("tau_d", ACTUATOR_NAMES),
        ):
            array = getattr(self, name)
            for j, label in enumerate(labels):
                out[f"{name}_{label}"] = array[:, j]
        for key, array in self.signals.items():
            for j in range(array.shape[1]):
                out[f"{key}_{j}"] = array[:, j]
        return out

    def to_pandas(self) -> Any:
        """The run as a :class:`pandas.DataFrame` indexed by time in [s] (needs pandas, which mm_pin does not require).

        Raises
        ------
        ImportError
            pandas is not installed.
        """
        try:
            import pandas as pd
        except ImportError as exc:
            raise ImportError("SimResult.to_pandas() needs pandas: pip install pandas") from exc
        columns = self.columns()
        t = columns.pop("t")
        return pd.DataFrame(columns, index=pd.Index(t, name="t"))

    def summary(self) -> str:
        """A few human-readable lines about the run."""
        status = self.metadata.get("status", "?")
        if len(self) == 0:
            lines = [f"controller {self.metadata.get('controller', '?')}: no samples, status {status}"]
            if self.diverged:
                lines.append(f"  diverged before the first sample: {self.metadata.get('reason')}")
            return "\n".join(lines)
        lines = [
            f"controller {self.metadata.get('controller', '?')}: {len(self)} samples, "
            f"t = {self.t[0]:.3f} .. {self.t[-1]:.3f} s, status {status}",
            f"  final q  = {np.array2string(self.q[-1], precision=4)}",
            f"  final nu = {np.array2string(self.nu[-1], precision=4)} rad/s",
            f"  peak |tau| = {np.abs(self.tau).max(initial=0.0):.4g} N m",
        ]
        if self.diverged:
            lines.append(f"  diverged: {self.metadata.get('reason')}")
        return "\n".join(lines)


@dataclass(frozen=True)
class Bounds:
    """Admissible region of the state; leaving it stops a run as diverged.

    Attributes
    ----------
    nu_max : float
        Largest admissible |nu_i| in [rad/s].
    joint_limits : bool
        Stop when an arm joint leaves its URDF position limits (the model has no
        mechanical stops, so the run would no longer be physical).
    """

    nu_max: float = 100.0
    joint_limits: bool = True

    def __post_init__(self) -> None:
        as_positive(self.nu_max, "Bounds.nu_max")


class Simulator:
    """Fixed-step simulator of a :class:`MobileManipulator` under sampled control.

    Parameters
    ----------
    robot : MobileManipulator
        The plant.
    dt : float, optional
        Plant integration step in [s], at most 1 ms by default choice (default 1e-3).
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
        robot: MobileManipulator,
        dt: float = 1e-3,
        Ts: float | None = None,
        bounds: Bounds | None = None,
        actuators: ActuatorLimits | None = None,
    ) -> None:
        self.robot = robot
        self.actuators = actuators
        self.dt = as_positive(dt, "dt")
        self.Ts = self.dt if Ts is None else as_positive(Ts, "Ts")
        ratio = self.Ts / self.dt
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise InvalidInputError(f"Ts = {self.Ts} s must be an integer multiple of dt = {self.dt} s")
        self._ratio = round(ratio)
        self.bounds = Bounds() if bounds is None else bounds
        self._model = robot.model
        self._data = robot.model.createData()
        self._S_pin = robot._S_pin

    # ---------------------------------------------------------------- plant
    def _accel(self, q_pin: FloatArray, nu: FloatArray, tau_total: FloatArray) -> tuple[FloatArray, FloatArray]:
        """nu_dot (4,) and M_r (4, 4) at a plant state (see :mod:`mm_pin.plants.kernels`)."""
        return self._kernel().accel(q_pin, nu, tau_total)

    def _kernel(self) -> PlantKernel:
        """The hot-path kernel for the current model, data, basis and dt (built on first use)."""
        kernel: PlantKernel | None = getattr(self, "_plant_kernel", None)
        if kernel is None or not kernel.matches(self._model, self._data, self._S_pin, self.dt):
            kernel = PlantKernel(self._model, self._data, self._S_pin, self.dt)
            self._plant_kernel = kernel
        return kernel

    def _step(
        self,
        q_pin: FloatArray,
        nu: FloatArray,
        a1: FloatArray,
        tau: FloatArray,
        t: float,
        disturbance: DisturbanceFn | None,
    ) -> tuple[FloatArray, FloatArray]:
        """One commutator-free RK4 step from (q_pin, nu) whose first stage a1 is known.

        ``tau`` is the held actuator torque; the disturbance is added at each stage time.
        """
        kernel = self._kernel()
        if disturbance is None:
            return kernel.step(q_pin, nu, a1, tau, tau)
        h = self.dt
        return kernel.step(q_pin, nu, a1, tau + disturbance(t + 0.5 * h), tau + disturbance(t + h))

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
        q0 : array_like, shape (7,)
            Initial physical configuration.
        nu0 : array_like, shape (4,)
            Initial reduced velocity in [rad/s].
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
            Called as ``callback(t, q, nu)`` (time in [s], physical q (7,), nu (4,),
            copies) every ``callback_every`` plant steps, after the sample is
            recorded: for live viewers and progress bars. It must not raise.
        callback_every : int, optional
            Calling period in plant steps (>= 1).
        backend : {"auto", "native", "python"}, optional
            Which loop runs: ``"native"`` the compiled loop (:mod:`mm_pin.sim.native`:
            the package's controllers and sensors; about 12 times faster),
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
        robot = self.robot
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
        if not isinstance(callback_every, int) or callback_every < 1:
            raise InvalidInputError(f"callback_every = {callback_every!r}, expected an integer >= 1")
        if backend not in _native_loop.BACKENDS:
            raise InvalidInputError(f"backend = {backend!r}, expected one of {', '.join(_native_loop.BACKENDS)}")
        plan = _native_loop.Plan("the Python loop was asked for")
        if backend != "python":
            plan = _native_loop.plan(controller, sensors, robot)
        if backend == "native" and plan.models is None:
            raise InvalidInputError(f"backend 'native' cannot run this simulation: {plan.reason}")
        native = plan.models is not None
        law: Law | None = controller if is_law(controller) else None  # type: ignore[assignment]
        spec = None if law is None else law.spec
        if spec is not None and spec.Ts is not None and abs(spec.Ts - self.Ts) > 1e-12 * self.Ts:
            raise InvalidInputError(
                f"law {spec.name!r} is built for Ts = {spec.Ts:g} s but the simulator samples at Ts = {self.Ts:g} s"
            )
        if law is None and law_state0 is not None:
            raise InvalidInputError(f"law_state0 is given but controller {controller.name!r} is not a Law")
        n = n_steps + 1
        try:
            every = operator.index(log_every) if not isinstance(log_every, bool) else 0
        except TypeError:
            every = 0
        if every < 1:
            raise InvalidInputError(f"log_every = {log_every!r}, expected an integer >= 1 (1 logs every step)")
        log_every = min(every, n)  # any larger value logs the first and the last step, as n does
        n_log = _native_loop.log_rows(n, log_every)
        n_sig = 0 if spec is None else spec.n_signals + spec.n_state
        check_memory(
            run_bytes(n_log, n_sig, native=native, chunk=_native_loop.input_chunk(n, self._ratio), ratio=self._ratio),
            f"a run of {duration:g} s at dt = {self.dt:g} s logging every {log_every} step(s)",
        )
        controller.reset()
        sensors.reset()
        t_log = np.zeros(n_log)
        q_log = np.zeros((n_log, 7))
        nu_log = np.zeros((n_log, 4))
        nu_dot_log = np.zeros((n_log, 4))
        tau_log = np.zeros((n_log, 4))
        tau_d_log = np.zeros((n_log, 4))
        sig_log: dict[str, FloatArray] = {}
        limits = robot.arm_joint_limits
        nu_max = self.bounds.nu_max
        check_limits = limits if self.bounds.joint_limits else None

        # The loop is the straightforward one, written with the cheapest operations that give
        # the same numbers (.notes/sweep.md): the plant kernel is fetched once, the physical
        # configuration is continued on Python floats (PhysicalState), the bound and
        # finiteness tests run on Python floats and defer to _check_state / np.isfinite only
        # to word a failure, the torque-step correction uses the kernel's LAPACK solve, and
        # the disturbance at the end of a step serves as the next sample's tau_d when the
        # two times are the same number (it is a function of time).
        kernel = self._kernel()
        accel, step = kernel.accel, kernel.step
        actuators = self.actuators
        h = self.dt
        ratio = self._ratio
        last_step = n - 1
        (lo1, hi1), (lo2, hi2) = limits
        q_pin = robot._q_to_pin(q)
        state = PhysicalState(robot, q.tolist())
        tau = np.zeros(4)
        zero = np.zeros(4)
        tau_d = zero if disturbance is None else self._disturbance_at(disturbance, 0.0)
        problem = _check_state(q, nu, nu_max, check_limits)
        if problem:
            raise InvalidInputError(f"initial state is not admissible: {problem}")
        status, reason, last = "completed", "", n - 1
        nu_dot_before, M_r_before = accel(q_pin, nu, tau + tau_d)
        x = np.zeros(0)
        if law is not None and spec is not None:
            law_model = law.model if law.model is not None else robot
            if law_state0 is None:
                y0 = measurement_vector(Measurement(0.0, q, nu, nu_dot_before, tau))
                x = first_state(law, spec, 0.0, y0, model=law_model)
            else:
                x = as_vector(law_state0, spec.n_state, f"initial state of law {spec.name!r}", spec.state_names)
            p = np.array(law.params(), dtype=np.float64).ravel()
        state_log = np.zeros((n_log, 0 if spec is None else spec.n_state))
        mode = "python"
        if plan.models is not None:
            assert law is not None
            outcome = _native_loop.run(
                plan.models,
                law,
                sensors,
                disturbance,
                q_pin0=q_pin,
                q0=q,
                nu0=nu,
                x0=x,
                n=n,
                dt=h,
                ratio=ratio,
                nu_max=nu_max,
                limits=check_limits,
                actuators=self.actuators,
                tau_d0=tau_d,
                checked=_checked,
                logs=(t_log, q_log, nu_log, nu_dot_log, tau_log, tau_d_log),
                log_every=log_every,
                callback=callback,
                callback_every=callback_every,
            )
            status, reason, last = native_stop(outcome, law, h, nu_max, check_limits)
            sig_log = dict(outcome.signals) if last >= 0 else {}
            state_log = outcome.states
            mode = outcome.mode
        else:
            signals: Mapping[str, FloatArray] = {}
            if spec is not None:
                sig_log = {key: np.zeros((n_log, size)) for key, size in spec.signals.items()}
            nu_list = nu.tolist()
            for k in range(n):
                t = k * h  # = numpy.arange(n) * dt
                # Record the state (every log_every-th step and the last); check bounds.
                row = k // log_every if k % log_every == 0 else (n_log - 1 if k == last_step else -1)
                values = state.values
                if row >= 0:
                    t_log[row] = t
                    q_log[row] = values
                    nu_log[row] = nu
                v0, v1, v2, v3 = nu_list
                if (
                    v0 > nu_max
                    or v0 < -nu_max
                    or v1 > nu_max
                    or v1 < -nu_max
                    or v2 > nu_max
                    or v2 < -nu_max
                    or v3 > nu_max
                    or v3 < -nu_max
                    or (check_limits is not None and not (lo1 <= values[5] <= hi1 and lo2 <= values[6] <= hi2))
                ):
                    problem = _check_state(np.array(values), nu, nu_max, check_limits)
                    if problem:
                        status, reason, last = "diverged", problem, k - 1
                        break
                if callback is not None and k % callback_every == 0:
                    callback(t, np.array(values), nu.copy())
                if k % ratio == 0:
                    truth = Measurement(t, np.array(values), nu.copy(), nu_dot_before.copy(), tau.copy())
                    if law is not None and spec is not None:
                        y = measurement_vector(sensors.measure(truth))
                        new_tau, x_next, sig = call_step(law, spec, t, y, x, p, model=law_model)
                    else:
                        new_tau = controller.compute(t, sensors.measure(truth))
                    if type(new_tau) is not np.ndarray or new_tau.dtype != np.float64:
                        new_tau = np.asarray(new_tau, dtype=np.float64)
                    if new_tau.shape != (4,):
                        raise InvalidInputError(
                            f"controller {controller.name!r} returned tau of shape {new_tau.shape}, expected (4,)"
                        )
                    if not _isfinite(new_tau.dot(new_tau)) and not np.all(np.isfinite(new_tau)):
                        status, reason, last = "diverged", f"controller output tau = {new_tau} is not finite", k - 1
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
                    a1 = nu_dot_before + solve(M_r_before, new_tau - tau)
                    tau = new_tau
                else:
                    a1 = nu_dot_before
                if row >= 0:
                    tau_log[row] = tau
                    tau_d_log[row] = tau_d
                    nu_dot_log[row] = a1
                    if state_log.shape[1]:
                        state_log[row] = x
                    for key, array in sig_log.items():
                        value = signals.get(key, np.nan)
                        try:
                            array[row] = value
                        except (ValueError, TypeError):
                            array[row] = np.ravel(value)
                if k == last_step:
                    break
                t_next = (k + 1) * h
                if disturbance is None:
                    q_pin, nu = step(q_pin, nu, a1, tau, tau)
                else:
                    d_mid = disturbance(t + 0.5 * h)
                    d_end = disturbance(t + h)
                    q_pin, nu = step(q_pin, nu, a1, tau + d_mid, tau + d_end)
                    tau_d = _checked(d_end if t + h == t_next else disturbance(t_next), t_next)
                nu_list = nu.tolist()
                q_list = q_pin.tolist()
                total = sum(nu_list) + sum(q_list)  # finite iff every entry is (unless it overflows)
                if not _isfinite(total) and not (np.all(np.isfinite(nu)) and np.all(np.isfinite(q_pin))):
                    status, reason, last = "diverged", f"state became non-finite after t = {t:.6g} s", k
                    break
                state.update(q_pin, q_list)
                nu_dot_before, M_r_before = accel(q_pin, nu, tau + tau_d)
            if law is not None:
                law._x = np.array(x)
                law._last_signals = {key: np.array(value) for key, value in signals.items()}

        keep = slice(0, _native_loop.rows_through(last, n, log_every))
        if state_log.shape[1] and last >= 0:
            sig_log["law_state"] = state_log
        meta = run_metadata(
            controller.name, robot, self.dt, self.Ts, duration, status, reason, disturbance, sensors, self.actuators
        )
        meta.update(
            {
                "log_every": log_every,
                "backend": "native" if native else "python",
                "law_mode": mode if law is not None else "controller",
                "law_state_names": list(spec.state_names) if spec is not None else [],
            }
        )
        meta.update(dict(metadata or {}))
        result = SimResult(
            t=t_log[keep],
            q=q_log[keep],
            nu=nu_log[keep],
            nu_dot=nu_dot_log[keep],
            tau=tau_log[keep],
            tau_d=tau_d_log[keep],
            signals={key: array[keep] for key, array in sig_log.items()},
            metadata=meta,
            robot_urdf=robot.urdf_xml,
        )
        if status == "diverged" and raise_on_divergence:
            t_last = max(last, 0) * h
            raise SimulationDivergedError(
                f"simulation with controller {controller.name!r} diverged: {reason} "
                f"(last admissible state at t = {t_last:.4f} s; partial result on .result)",
                t=t_last,
                reason=reason,
                result=result,
            )
        return result

    @staticmethod
    def _disturbance_at(disturbance: DisturbanceFn, t: float) -> FloatArray:
        return as_vector(disturbance(t), 4, f"disturbance({t:g})", ACTUATOR_NAMES)


def native_stop(
    outcome: _native_loop.NativeRun,
    law: Law,
    dt: float,
    nu_max: float,
    limits: tuple[tuple[float, float], ...] | None,
) -> tuple[str, str, int]:
    """``(status, reason, last)`` of a compiled run (either plant), worded as the Python loops word it.

    ``last`` is the last admissible step. Raises :class:`InvalidInputError` when the law
    returned outputs of other sizes than it declares.
    """
    k, spec = outcome.k, law.spec
    if outcome.status == _native_loop.BOUND:
        stopped = outcome.last_state
        return "diverged", _check_state(stopped[:7], stopped[7:], nu_max, limits), k - 1
    if outcome.status == _native_loop.TAU_NOT_FINITE:
        return "diverged", f"controller output tau = {outcome.bad_tau} is not finite", k - 1
    if outcome.status == _native_loop.STATE_NOT_FINITE:
        return "diverged", f"state became non-finite after t = {k * dt:.6g} s", k
    if outcome.status == _native_loop.LAW_BAD_OUTPUT:
        raise InvalidInputError(
            f"law {law.name!r} returned outputs of other sizes than it declares: tau (4,), "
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
    """The facts every run stores (either plant): what ran, on which robot, how it ended."""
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
        "disturbance": getattr(disturbance, "name", None if disturbance is None else type(disturbance).__name__),
        "sensors": type(sensors).__name__,
        "backend": "python",
        "q_names": list(Q_NAMES),
        "actuator_names": list(ACTUATOR_NAMES),
        "actuator_limits": None
        if actuators is None
        else {"effort": [float(v) for v in actuators.effort], "speed": [float(v) for v in actuators.speed]},
    }


def run_bytes(n_rows: int, n_signals: int, *, native: bool, chunk: int = 0, ratio: int = 1) -> int:
    """Peak memory in [bytes] of a run that logs ``n_rows`` rows: logs, their copy into the result, inputs.

    Per row: the 24 logged numbers and the signals, twice (the loop's logs and the
    result's read-only copies). The compiled loop also holds one chunk of ``chunk`` steps
    of inputs (:data:`mm_pin.sim.native.INPUT_CHUNK`): the disturbance at three times per
    step and the reference and sensor noise at each control sample. For a 300 s RAC-PIAFC
    run (21 signal columns, every step logged) this gives 842 bytes per row where
    ``tracemalloc`` measured a peak of 720 (``tests/test_bad_input.py`` bounds the ratio).
    """
    per_row = 2 * 8 * (24 + n_signals)
    inputs = 8 * (12 * chunk + 23 * (chunk // max(ratio, 1))) if native else 0
    return n_rows * per_row + inputs


def check_memory(needed: int, what: str) -> None:
    """Refuse, before allocating, a run whose logs need more memory than is available.

    Raises
    ------
    InvalidInputError
        ``needed`` exceeds :func:`available_memory`, with both figures and the remedy.
    """
    available = available_memory()
    if available is not None and needed > available:
        raise InvalidInputError(
            f"{what} needs about {needed / 1e9:.3g} GB of memory for its logs but {available / 1e9:.3g} GB "
            "are available; log fewer steps (log_every, --log-every N), shorten the duration or raise dt"
        )


def _checked(value: Any, t: float) -> FloatArray:
    """``as_vector(value, 4, ...)`` of a disturbance sample; a finite float (4,) array passes as it is."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (4,) and _isfinite(value.dot(value)):
        return value
    return as_vector(value, 4, f"disturbance({t:g})", ACTUATOR_NAMES)


def _unwrap_update(previous: FloatArray, wrapped: FloatArray) -> FloatArray:
    """Continue angles (phi, theta_L, theta_R) of ``previous`` with wrapped new values."""
    out = wrapped
    for i in (2, 3, 4):
        out[i] = previous[i] + (wrapped[i] - previous[i] + np.pi) % (2.0 * np.pi) - np.pi
    return out


def _check_state(q: FloatArray, nu: FloatArray, nu_max: float, limits: tuple[tuple[float, float], ...] | None) -> str:
    """Empty string when the state is admissible, else what is wrong."""
    big = np.abs(nu) > nu_max
    if big.any():
        i = int(np.flatnonzero(big)[0])
        return f"nu[{ACTUATOR_NAMES[i]}] = {nu[i]:.4g} rad/s exceeds nu_max = {nu_max:g} rad/s"
    if limits is not None:
        for j, (lo, hi) in enumerate(limits):
            value = q[5 + j]
            if not lo <= value <= hi:
                return f"q[{Q_NAMES[5 + j]}] = {value:.4g} rad left its URDF limits [{lo:g}, {hi:g}]"
    return ""
