"""The control-law protocol: one definition that both loops run and the stability analysis linearises.

A law is a *pure step* on flat float64 arrays, plus what it declares about itself::

    tau, x_next, sig = step(t, y, mq, ref, x, p)

===========  ==========  ===============================================================
argument     shape       content
===========  ==========  ===============================================================
``t``        float       time of the control sample in [s]
``y``        (19,)       what the sensors report: ``q`` (7) ``[Y_Q]``, ``nu`` (4) ``[Y_NU]``,
                         the acceleration ``nu_dot`` (4) ``[Y_NU_DOT]`` and the torque
                         ``tau`` (4) ``[Y_TAU]`` of the previous period (physical order,
                         actuator order; see :class:`mm_pin.sensors.Measurement`)
``mq``       (50,)       model quantities at ``(y.q, y.nu)`` on the law's model: the task
                         position (5) ``[MQ_P]``, the task Jacobian J (5 x 4, row-major)
                         ``[MQ_J]``, ``J_dot nu`` (5) ``[MQ_JDOT_NU]``, ``M_r`` (4 x 4,
                         row-major) ``[MQ_M_R]`` and ``h_r`` (4) ``[MQ_H_R]``. They come by
                         group: the kinematic one (position, J, J_dot nu) and the dynamic one
                         (M_r, h_r) are computed when :attr:`Law.needs` declares any of their
                         members; the rest is NaN.
``ref``      (15,)       the task reference at ``t``: position (5), velocity (5),
                         acceleration (5), task order (x_F, y_F, phi, x_E, y_E)
``x``        (n_x,)      the law's own state (:attr:`Law.state_names`)
``p``        (n_p,)      its parameters (:meth:`Law.params`)
===========  ==========  ===============================================================

It returns the torque (4,) in [N m] to hold until the next sample, the next state
(n_x,) and the signals to log (n_sig,), concatenated in :attr:`Law.signal_sizes` order.

``step`` is a module-level function using NumPy only (no dataclasses, dicts or Python
objects; gains in ``p``, never in globals or closures), so that the same source runs:

* as plain Python: the loops call it at each control sample (any Python is allowed if
  the law sets ``jit = False``);
* compiled by numba (:mod:`mm_pin.laws.compile`): the compiled loop calls it
  through a C function pointer without the GIL.

Helpers a step calls from another module must be made callable from numba with
:func:`jitable` (the accessors below are). The law object itself (:class:`Law`) holds
what is not arithmetic: its reference, its model, its parameters and its initial state.
The loops and the linearisation know this protocol only, never a law's class.

A :class:`Law` is also a :class:`~mm_pin.laws.controller.Controller`: ``compute(t, y)``
runs the step on Python-side model quantities and keeps the state on the instance, for
code written against the older interface.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

import numpy as np

from mm_pin.errors import InvalidInputError
from mm_pin.laws.controller import Controller
from mm_pin.plants.kernels import solve as _fast_solve
from mm_pin.sensors import Measurement
from mm_pin.validation import FloatArray, as_vector

if TYPE_CHECKING:  # pragma: no cover
    from mm_pin.model.robot import MobileManipulator
    from mm_pin.references.base import TaskReference

#: Layout of the measurement ``y`` (19,).
Y_Q, Y_NU, Y_NU_DOT, Y_TAU = slice(0, 7), slice(7, 11), slice(11, 15), slice(15, 19)
Y_SIZE = 19
#: Layout of the model quantities ``mq`` (50,).
MQ_P, MQ_J, MQ_JDOT_NU, MQ_M_R, MQ_H_R = slice(0, 5), slice(5, 25), slice(25, 30), slice(30, 46), slice(46, 50)
MQ_SIZE = 50
#: Layout of the reference sample ``ref`` (15,).
REF_POSITION, REF_VELOCITY, REF_ACCELERATION = slice(0, 5), slice(5, 10), slice(10, 15)
REF_SIZE = 15
#: What a law may declare in :attr:`Law.needs`.
MODEL_QUANTITIES: tuple[str, ...] = ("task_position", "J", "Jdot_nu", "M_r", "h_r")
#: The two groups in which the loops compute them (one call to Pinocchio's kinematics, one to its dynamics).
KINEMATIC_QUANTITIES: frozenset[str] = frozenset({"task_position", "J", "Jdot_nu"})
DYNAMIC_QUANTITIES: frozenset[str] = frozenset({"M_r", "h_r"})

#: ``step(t, y, mq, ref, x, p) -> (tau, x_next, sig)``.
StepFunction = Callable[..., tuple[FloatArray, FloatArray, FloatArray]]

F = TypeVar("F", bound=Callable[..., Any])
_JITABLE: list[Callable[..., Any]] = []


def jitable(fn: F) -> F:
    """Mark a helper that law steps call, so that numba can compile it into them.

    It stays a plain Python function when called from Python; numba registers it
    (``numba.extending.register_jitable``) the first time a law is compiled.
    """
    _JITABLE.append(fn)
    return fn


def jitable_helpers() -> tuple[Callable[..., Any], ...]:
    """Every helper marked with :func:`jitable` so far."""
    return tuple(_JITABLE)


_COMPILED_FORMS: list[tuple[Callable[..., Any], Callable[..., Any]]] = []


def compiled_form(numba_impl: Callable[..., Any]) -> Callable[[F], F]:
    """Give a small linear-algebra primitive the loops numba compiles instead of its NumPy call.

    For 4 x 4 and 5 x 4 operands NumPy's and numba's BLAS/LAPACK calls cost far more than
    their arithmetic (numba: about 0.2 us per ``dot``, 0.4 us per ``solve``); the same
    mathematics as plain loops costs some 20 ns. Only these primitives have two forms,
    never a law: in plain Python the NumPy/LAPACK call runs, in a compiled step the loops
    (the two agree to round-off, as the tests of the laws check on whole runs).
    """

    def decorate(fn: F) -> F:
        _COMPILED_FORMS.append((fn, numba_impl))
        return fn

    return decorate


def compiled_forms() -> tuple[tuple[Callable[..., Any], Callable[..., Any]], ...]:
    """The (primitive, its numba form) pairs of :func:`compiled_form`."""
    return tuple(_COMPILED_FORMS)


def _matvec_loops(A: FloatArray, b: FloatArray) -> FloatArray:
    out = np.empty(A.shape[0])
    for i in range(A.shape[0]):
        acc = 0.0
        for j in range(A.shape[1]):
            acc += A[i, j] * b[j]
        out[i] = acc
    return out


def _matmul_loops(A: FloatArray, b: FloatArray) -> FloatArray:
    out = np.empty((A.shape[0], b.shape[1]))
    for i in range(A.shape[0]):
        for j in range(b.shape[1]):
            acc = 0.0
            for k in range(A.shape[1]):
                acc += A[i, k] * b[k, j]
            out[i, j] = acc
    return out


def _solve_loops(A: FloatArray, b: FloatArray) -> FloatArray:
    """Gaussian elimination with partial pivoting (LAPACK's dgetf2 order); NaN when singular."""
    n = A.shape[0]
    M = np.empty((n, n))
    x = np.empty(n)
    for i in range(n):
        x[i] = b[i]
        for j in range(n):
            M[i, j] = A[i, j]
    for k in range(n):
        p = k
        big = abs(M[k, k])
        for i in range(k + 1, n):
            if abs(M[i, k]) > big:
                big = abs(M[i, k])
                p = i
        if big == 0.0 or big != big:
            return np.full(n, np.nan)
        if p != k:
            for j in range(n):
                M[k, j], M[p, j] = M[p, j], M[k, j]
            x[k], x[p] = x[p], x[k]
        for i in range(k + 1, n):
            f = M[i, k] / M[k, k]
            for j in range(k + 1, n):
                M[i, j] -= f * M[k, j]
            x[i] -= f * x[k]
    for i in range(n - 1, -1, -1):
        acc = x[i]
        for j in range(i + 1, n):
            acc -= M[i, j] * x[j]
        x[i] = acc / M[i, i]
    return x


@compiled_form(_matvec_loops)
def matvec(A: FloatArray, b: FloatArray) -> FloatArray:
    """``A b`` for a small matrix and a vector (NumPy's ``dot``; plain loops when compiled)."""
    return A.dot(b)


@compiled_form(_matmul_loops)
def matmul(A: FloatArray, b: FloatArray) -> FloatArray:
    """``A b`` for small matrices (NumPy's ``dot``; plain loops when compiled)."""
    return A.dot(b)


@compiled_form(_solve_loops)
def solve_linear(A: FloatArray, b: FloatArray) -> FloatArray:
    """``A^-1 b`` for a small square system: LAPACK's LU with partial pivoting (``dgesv``).

    Compiled, the same elimination as loops; a singular matrix gives NaN there (the loop
    then stops the run as diverged) and raises ``LinAlgError`` in plain Python.
    """
    return _fast_solve(A, b)


# ----------------------------------------------------------------------------- accessors
@jitable
def task_position(mq: FloatArray) -> FloatArray:
    """Task position p (5,) = (x_F, y_F, phi, x_E, y_E) in [m], [rad]."""
    return mq[0:5]


@jitable
def task_jacobian(mq: FloatArray) -> FloatArray:
    """Task Jacobian J (5, 4): ``p_dot = J nu``."""
    return mq[5:25].reshape((5, 4))


@jitable
def task_bias(mq: FloatArray) -> FloatArray:
    """``J_dot nu`` (5,): ``p_ddot = J nu_dot + J_dot nu``."""
    return mq[25:30]


@jitable
def reduced_inertia(mq: FloatArray) -> FloatArray:
    """``M_r`` (4, 4) in [kg m^2], symmetric."""
    return mq[30:46].reshape((4, 4))


@jitable
def reduced_bias(mq: FloatArray) -> FloatArray:
    """``h_r`` (4,) in [N m]: Coriolis and centrifugal terms of the reduced dynamics."""
    return mq[46:50]


@jitable
def wrap_angle(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi) (Python's float modulo, as numba compiles it)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


# ----------------------------------------------------------------------------- spec
@dataclass(frozen=True)
class LawSpec:
    """What a law declares: the loops and the linearisation read this, never the class.

    Attributes
    ----------
    name : str
        Identifier in tables, results and on the command line.
    state_names : tuple of str
        Names of the state vector's entries (n_x).
    param_names : tuple of str
        Names of the parameter vector's entries (n_p).
    signals : mapping of str to int
        Logged signals and their sizes, in the order ``step`` concatenates them.
    needs : frozenset of str
        Model quantities the step reads (subset of :data:`MODEL_QUANTITIES`).
    Ts : float or None
        The control period the law is built for in [s] (None: any). The simulator refuses
        another.
    smooth : bool
        False when the step has kinks (saturation, ``sign``): the linearisation then
        says so (it holds only where no branch switches).
    jit : bool or None
        Compile the step with numba: True (required), False (never: plain Python),
        None (when numba is available and compiles it; otherwise plain, with a warning).
    """

    name: str
    state_names: tuple[str, ...]
    param_names: tuple[str, ...]
    signals: Mapping[str, int] = field(default_factory=dict)
    needs: frozenset[str] = frozenset()
    Ts: float | None = None
    smooth: bool = True
    jit: bool | None = None

    def __post_init__(self) -> None:
        unknown = sorted(set(self.needs) - set(MODEL_QUANTITIES))
        if unknown:
            raise InvalidInputError(f"law {self.name!r} needs {unknown}, expected a subset of {list(MODEL_QUANTITIES)}")
        for key, size in self.signals.items():
            if not isinstance(size, int) or size < 1:
                raise InvalidInputError(
                    f"law {self.name!r}: signal {key!r} has size {size!r}, expected an integer >= 1"
                )
        object.__setattr__(self, "signals", dict(self.signals))
        object.__setattr__(self, "needs", frozenset(self.needs))

    @property
    def n_state(self) -> int:
        return len(self.state_names)

    @property
    def n_signals(self) -> int:
        return sum(self.signals.values())

    @property
    def needs_kinematics(self) -> bool:
        return bool(self.needs & KINEMATIC_QUANTITIES)

    @property
    def needs_dynamics(self) -> bool:
        return bool(self.needs & DYNAMIC_QUANTITIES)


# ----------------------------------------------------------------------------- the law object
class Law(Controller):
    """Base class of every control law: declarations, parameters and a pure ``step``.

    Subclasses set the class attributes and ``step`` (a module-level function wrapped
    in ``staticmethod``), and implement :meth:`params`; a law with state may override
    :meth:`initial_state` (default: zeros).

    Attributes
    ----------
    name : str
        Identifier (``"rac-afc"``); an instance may rename itself.
    state_names, signal_sizes, needs, smooth, jit
        See :class:`LawSpec`.
    step : staticmethod
        The pure step (see the module docstring).
    reference : TaskReference or None
        Sampled at every control instant into ``ref`` (zeros when None).
    model : MobileManipulator or None
        The robot whose model quantities the step gets (required when it needs any):
        the plant's nominal robot, or a mismatched one.
    """

    name: str = "law"
    state_names: ClassVar[tuple[str, ...]] = ()
    signal_sizes: ClassVar[Mapping[str, int]] = {}
    needs: ClassVar[frozenset[str]] = frozenset()
    smooth: ClassVar[bool] = True
    jit: ClassVar[bool | None] = None
    step: ClassVar[StepFunction]
    reference: TaskReference | None = None
    model: MobileManipulator | None = None

    @abstractmethod
    def params(self) -> FloatArray:
        """The parameter vector p (n_p,), read at the start of each run (so later changes count)."""

    def param_names(self) -> tuple[str, ...]:
        """Names of the parameter vector's entries."""
        return tuple(f"p{i}" for i in range(np.size(self.params())))

    def initial_state(self, t0: float, y0: FloatArray, mq0: FloatArray, ref0: FloatArray) -> FloatArray:
        """The state x (n_x,) at the start of a run, from the true first sample (default: zeros)."""
        return np.zeros(len(self.state_names))

    def is_smooth(self) -> bool:
        """False when this instance's step has kinks that can be active (default: :attr:`smooth`)."""
        return type(self).smooth

    def control_period(self) -> float | None:
        """The control period the law was built for in [s], or None (any)."""
        return None

    @property
    def spec(self) -> LawSpec:
        """The law's declarations (:class:`LawSpec`)."""
        return LawSpec(
            name=self.name,
            state_names=tuple(self.state_names),
            param_names=self.param_names(),
            signals=dict(self.signal_sizes),
            needs=frozenset(self.needs),
            Ts=self.control_period(),
            smooth=self.is_smooth(),
            jit=self.jit,
        )

    # ------------------------------------------------------------------ the Controller interface
    def reset(self) -> None:
        self._x: FloatArray | None = None
        self._last_signals: dict[str, FloatArray] = {}

    def compute(self, t: float, y: Measurement) -> FloatArray:
        """One step on Python-side model quantities; the state is kept on the instance."""
        spec = self.spec
        yy = measurement_vector(y)
        x = getattr(self, "_x", None)
        if x is None:
            x = first_state(self, spec, t, yy)
        tau, x_next, sig = call_step(self, spec, t, yy, x, self.params())
        self._x = x_next
        self._last_signals = split_signals(spec, sig)
        return tau

    def signals(self) -> Mapping[str, FloatArray]:
        return getattr(self, "_last_signals", {})

    @property
    def state(self) -> FloatArray | None:
        """The state after the last :meth:`compute` (or a run), or None before any."""
        return getattr(self, "_x", None)


def is_law(obj: object) -> bool:
    """True for a :class:`Law` whose step is set and whose ``compute`` is the protocol's.

    A Law whose ``compute`` is replaced (on the instance or in a subclass) is run as what
    it then is, a controller written against ``Controller.compute``.
    """
    return (
        isinstance(obj, Law)
        and callable(getattr(type(obj), "step", None))
        and "compute" not in vars(obj)
        and type(obj).compute is Law.compute
    )


# ----------------------------------------------------------------------------- Python-side helpers
def measurement_vector(y: Measurement) -> FloatArray:
    """The measurement as the step's ``y`` (19,)."""
    out = np.empty(Y_SIZE)
    out[Y_Q] = y.q
    out[Y_NU] = y.nu
    out[Y_NU_DOT] = y.nu_dot
    out[Y_TAU] = y.tau
    return out


def model_quantities(robot: MobileManipulator | None, y: FloatArray, needs: frozenset[str]) -> FloatArray:
    """``mq`` (50,) at ``(y.q, y.nu)`` on ``robot``: the groups ``needs`` touches (the rest NaN)."""
    mq = np.full(MQ_SIZE, np.nan)
    if not needs:
        return mq
    if robot is None:
        raise InvalidInputError(f"the law needs {sorted(needs)} but has no model (set its .model to a robot)")
    q, nu = y[Y_Q], y[Y_NU]
    if needs & KINEMATIC_QUANTITIES:
        p, J, J_dot_nu = robot.task_kinematics(q, nu)
        mq[MQ_P] = p
        mq[MQ_J] = J.ravel()
        mq[MQ_JDOT_NU] = J_dot_nu
    if needs & DYNAMIC_QUANTITIES:
        M_r, h_r = robot.reduced_dynamics(q, nu)
        mq[MQ_M_R] = M_r.ravel()
        mq[MQ_H_R] = h_r
    return mq


def reference_sample(reference: TaskReference | None, t: float) -> FloatArray:
    """``ref`` (15,) at ``t`` (zeros without a reference)."""
    if reference is None:
        return np.zeros(REF_SIZE)
    s = reference.sample(t)
    return np.concatenate((s.position, s.velocity, s.acceleration))


def split_signals(spec: LawSpec, sig: FloatArray) -> dict[str, FloatArray]:
    """The signal vector (n_sig,), or a log (n, n_sig), as ``{name: view}`` in the spec's order."""
    out: dict[str, FloatArray] = {}
    start = 0
    for name, size in spec.signals.items():
        out[name] = sig[..., start : start + size]
        start += size
    return out


def call_step(
    law: Law,
    spec: LawSpec,
    t: float,
    y: FloatArray,
    x: FloatArray,
    p: FloatArray,
    *,
    model: MobileManipulator | None = None,
    mq: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The law's step at one sample, called from Python, with its outputs checked.

    The model quantities are computed on ``model`` (default: the law's own) unless ``mq``
    is given; the reference is sampled at ``t``. This is how the Python loop, the
    linearisation and :meth:`Law.compute` call a law.

    Raises
    ------
    InvalidInputError
        The step does not return ``(tau, x_next, sig)`` of the declared sizes.
    """
    if mq is None:
        mq = model_quantities(law.model if model is None else model, y, spec.needs)
    out = type(law).step(float(t), y, mq, reference_sample(law.reference, t), x, p)
    if not isinstance(out, tuple) or len(out) != 3:  # as the compiled loop
        raise InvalidInputError(f"law {spec.name!r} returned {type(out).__name__}, expected (tau, x_next, sig)")
    return check_outputs(spec, *out)


def first_state(
    law: Law,
    spec: LawSpec,
    t: float,
    y: FloatArray,
    *,
    model: MobileManipulator | None = None,
    mq: FloatArray | None = None,
) -> FloatArray:
    """The law's :meth:`~Law.initial_state` at the sample ``y``, checked to be its declared size."""
    if mq is None:
        mq = model_quantities(law.model if model is None else model, y, spec.needs)
    x = law.initial_state(t, y, mq, reference_sample(law.reference, t))
    return as_vector(x, spec.n_state, f"initial state of law {spec.name!r}", spec.state_names)


def check_outputs(spec: LawSpec, tau: Any, x_next: Any, sig: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The step's outputs as float arrays of the declared sizes, or an error naming the law."""
    out = []
    for what, value, size in (("tau", tau, 4), ("x_next", x_next, spec.n_state), ("sig", sig, spec.n_signals)):
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"law {spec.name!r} returned {what} = {value!r}, expected a float array") from exc
        if array.shape != (size,):
            raise InvalidInputError(f"law {spec.name!r} returned {what} of shape {array.shape}, expected ({size},)")
        out.append(array)
    return out[0], out[1], out[2]
