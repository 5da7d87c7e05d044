"""The control-law protocol: one definition that both loops run and the stability analysis linearises.

A law is a *pure step* on named views of flat float64 arrays, plus what it declares about
itself, its sizes given in terms of the robot's :class:`~mm_pin.model.layout.Layout`::

    tau, x_next, sig = step(t, y, mq, ref, x, p)

=========  =========================================================================
argument   content (n actuators, n_task task rows, nq configuration coordinates)
=========  =========================================================================
``t``      time of the control sample in [s]
``y``      what the sensors report: ``y.q`` (nq), ``y.nu`` (n), the acceleration
           ``y.nu_dot`` (n) and the torque ``y.tau`` (n) of the previous period
           (physical order, actuator order; see :class:`mm_pin.sensors.Measurement`)
``mq``     model quantities at ``(y.q, y.nu)`` on the law's model: ``mq.task_position``
           (n_task), the task Jacobian ``mq.J`` (n_task, n), ``mq.Jdot_nu`` (n_task),
           ``mq.M_r`` (n, n) and ``mq.h_r`` (n). They come by group: the kinematic
           one (position, J, J_dot nu) and the dynamic one (M_r, h_r) are computed when
           :attr:`Law.needs` declares any of their members; the rest is NaN.
``ref``    the task reference at ``t``: ``ref.position``, ``ref.velocity``,
           ``ref.acceleration`` (n_task each), rows :attr:`Layout.task_names`
``x``      the law's own state (n_x,), flat, in :attr:`Law.state` order
``p``      its parameters, one view per declared block: ``p.Kp``, ``p.IN``, ...; a block
           declared of size 1 is a float. Then the law's workspace (:attr:`Law.workspace`):
           one writable array per declared block (``p.error``, ``p.normal``), scratch
           whose contents on entry are undefined
=========  =========================================================================

It returns the torque (n,) in [N m] to hold until the next sample, the next state (n_x,)
and the signals to log (n_sig,), concatenated in :attr:`Law.signal_sizes` order.

Sizes are declared by kind (:meth:`Layout.size_of`): ``"actuator"`` (n), ``"task"``
(n_task), ``"joint"`` (the arm's joints), ``"wheel"`` (2), or a number. The same source
then runs on the packaged two-joint arm and on a seven-joint one.

A step that writes its intermediate results and its outputs into workspace blocks and
returns views of them allocates nothing: compiled, it then costs its arithmetic alone
(every NumPy expression in a compiled step allocates an array; RAC-PIAFC's 28 per step took
0.9 us of its 7.6 us closed-loop step, about 30 ns each: ``bench/bench_run_ab.py``). The
workspace is sized like the rest, with two more kinds, ``"signals"`` (n_sig) and
``"state"`` (n_x), and 2-D blocks as pairs (``("actuator", "actuator")``). The callers
copy the outputs, so returning views of the workspace is safe; a law that allocates (any
law written with NumPy expressions) is as welcome, and runs a little slower.

``step`` is a module-level function using NumPy only (no dataclasses, dicts or Python
objects; gains in ``p``, never in globals or closures), so that the same source runs:

* as plain Python: the loops call it at each control sample (any Python is allowed if
  the law sets ``jit = False``);
* compiled by numba (:mod:`mm_pin.laws.compile`): once per (law, layout), with the views'
  offsets baked in; the compiled loop calls it through a C function pointer without the GIL.

Helpers a step calls from another module must be made callable from numba with
:func:`~mm_pin.laws.linalg.jitable`. The law object itself (:class:`Law`) holds what is not
arithmetic: its reference, its model, its parameters and its initial state. The loops
and the linearisation know this protocol only, never a law's class.

A :class:`Law` is also a :class:`~mm_pin.laws.controller.Controller`: ``compute(t, y)``
runs the step on Python-side model quantities and keeps the state on the instance, for
code written against the older interface.

The flat protocol of mm_pin 0.1 (``y`` of 19 values read by offsets, ``p`` a flat vector,
the packaged robot's sizes written into the step) is refused with the changes to make
(:func:`check_protocol`).
"""

from __future__ import annotations

import difflib
import math
from abc import abstractmethod
from collections import namedtuple
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from mm_pin.errors import InvalidInputError
from mm_pin.laws.controller import Controller
from mm_pin.model import dynamics
from mm_pin.model.layout import Layout
from mm_pin.sensors import Measurement
from mm_pin.validation import FloatArray, as_vector

if TYPE_CHECKING:  # pragma: no cover
    from mm_pin.model.robot import MobileManipulator
    from mm_pin.references.base import TaskReference

#: What a law may declare in :attr:`Law.needs`.
MODEL_QUANTITIES: tuple[str, ...] = ("task_position", "J", "Jdot_nu", "M_r", "h_r")
#: The two groups in which the loops compute them (one call to Pinocchio's kinematics, one to its dynamics).
KINEMATIC_QUANTITIES: frozenset[str] = frozenset({"task_position", "J", "Jdot_nu"})
DYNAMIC_QUANTITIES: frozenset[str] = frozenset({"M_r", "h_r"})
#: The views' fields, in the order of the flat arrays.
Y_FIELDS: tuple[str, ...] = ("q", "nu", "nu_dot", "tau")
MQ_FIELDS: tuple[str, ...] = MODEL_QUANTITIES
REF_FIELDS: tuple[str, ...] = ("position", "velocity", "acceleration")
#: Signal names the simulator itself logs (its law state, the plants' signals): a law may not declare them.
RESERVED_SIGNALS: frozenset[str] = frozenset({"law_state", "v_platform", "slip", "N", "lambda"})

#: ``step(t, y, mq, ref, x, p) -> (tau, x_next, sig)``.
StepFunction = Callable[..., tuple[FloatArray, FloatArray, FloatArray]]
#: A declared size: a number, or a kind of :meth:`Layout.size_of` (``"actuator"``, ``"task"``, ...).
Size = int | str

Measured = namedtuple("Measured", ["q", "nu", "nu_dot", "tau"])
ModelQuantities = namedtuple("ModelQuantities", ["task_position", "J", "Jdot_nu", "M_r", "h_r"])
TaskTarget = namedtuple("TaskTarget", ["position", "velocity", "acceleration"])
assert (Measured._fields, ModelQuantities._fields, TaskTarget._fields) == (Y_FIELDS, MQ_FIELDS, REF_FIELDS)


# ----------------------------------------------------------------------------- spec
@dataclass(frozen=True)
class LawSpec:
    """What a law declares, resolved on a layout: the loops and the linearisation read this, never the class.

    Attributes
    ----------
    name : str
        Identifier in tables, results and on the command line.
    layout : Layout
        The robot layout the sizes are resolved on.
    state_names : tuple of str
        Names of the state vector's entries (n_x).
    params : mapping of str to int
        The parameter blocks and their sizes, in the order of the flat vector ``p``.
    param_names : tuple of str
        Names of ``p``'s entries.
    scalars : frozenset of str
        The blocks declared of size 1: passed to the step as floats.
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
        None (when numba is available and compiles it; otherwise plain, with a warning;
        but a step calling a helper that lacks ``@jitable`` is an error naming the helper).
    workspace : mapping of str to tuple of int
        The workspace blocks and their shapes, after the parameters in the flat ``p``.
    """

    name: str
    layout: Layout
    state_names: tuple[str, ...]
    params: Mapping[str, int]
    param_names: tuple[str, ...]
    scalars: frozenset[str] = frozenset()
    signals: Mapping[str, int] = field(default_factory=dict)
    needs: frozenset[str] = frozenset()
    Ts: float | None = None
    smooth: bool = True
    jit: bool | None = None
    workspace: Mapping[str, tuple[int, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown = sorted(set(self.needs) - set(MODEL_QUANTITIES))
        if unknown:
            raise InvalidInputError(f"law {self.name!r} needs {unknown}, expected a subset of {list(MODEL_QUANTITIES)}")
        for key, size in self.signals.items():
            if not isinstance(size, int) or size < 1:
                raise InvalidInputError(
                    f"law {self.name!r}: signal {key!r} has size {size!r}, expected an integer >= 1"
                )
        reserved = sorted(set(self.signals) & RESERVED_SIGNALS)
        if reserved:
            raise InvalidInputError(
                f"law {self.name!r} declares the signal(s) {reserved}, which the simulator logs itself; rename them"
            )
        clash = sorted(set(self.workspace) & set(self.params))
        if clash:
            raise InvalidInputError(
                f"law {self.name!r} names {clash} both a parameter block and a workspace block; rename one"
            )
        for key, shape in self.workspace.items():
            if not shape or any(not isinstance(d, int) or d < 1 for d in shape):
                raise InvalidInputError(
                    f"law {self.name!r}: workspace block {key!r} has shape {shape!r}, expected integers >= 1"
                )
        object.__setattr__(self, "signals", dict(self.signals))
        object.__setattr__(self, "params", dict(self.params))
        object.__setattr__(self, "workspace", {k: tuple(v) for k, v in self.workspace.items()})
        object.__setattr__(self, "needs", frozenset(self.needs))

    @property
    def n_tau(self) -> int:
        """Size of the torque: one per actuator."""
        return self.layout.n

    @property
    def n_state(self) -> int:
        return len(self.state_names)

    @property
    def n_params(self) -> int:
        """Entries of the declared parameter blocks."""
        return sum(self.params.values())

    @property
    def n_work(self) -> int:
        """Entries of the workspace blocks."""
        return sum(math.prod(shape) for shape in self.workspace.values())

    @property
    def n_p(self) -> int:
        """Length of the flat ``p`` the step gets: the parameters, then the workspace."""
        return self.n_params + self.n_work

    @property
    def n_signals(self) -> int:
        return sum(self.signals.values())

    @property
    def needs_kinematics(self) -> bool:
        return bool(self.needs & KINEMATIC_QUANTITIES)

    @property
    def needs_dynamics(self) -> bool:
        return bool(self.needs & DYNAMIC_QUANTITIES)

    def param_slices(self) -> dict[str, slice]:
        """Each block's slice of the flat ``p``."""
        out, start = {}, 0
        for name, size in self.params.items():
            out[name] = slice(start, start + size)
            start += size
        return out

    def work_slices(self) -> dict[str, slice]:
        """Each workspace block's slice of the flat ``p`` (after the parameters)."""
        out, start = {}, self.n_params
        for name, shape in self.workspace.items():
            size = math.prod(shape)
            out[name] = slice(start, start + size)
            start += size
        return out

    @cached_property
    def param_blocks(self) -> tuple[tuple[slice, bool], ...]:
        """(slice of the flat ``p``, whether it is a scalar) of each block, in order (computed once per spec)."""
        return tuple((sl, k in self.scalars) for k, sl in self.param_slices().items())

    @cached_property
    def view_fields(self) -> tuple[str, ...]:
        """The fields of the step's ``p``: the parameter blocks, then the workspace blocks."""
        return (*self.params, *self.workspace)

    @property
    def digest(self) -> str:
        """What the compiled adapter depends on besides the step's code: the layout and the blocks' sizes."""
        blocks = ",".join(f"{k}:{v}{'s' if k in self.scalars else ''}" for k, v in self.params.items())
        work = ",".join(f"{k}:{'x'.join(map(str, v))}" for k, v in self.workspace.items())
        return f"{self.layout.digest}|{blocks}|w{work}|x{self.n_state}|sig{self.n_signals}"


def _resolve(layout: Layout, sizes: Mapping[str, Size], what: str, law: str) -> dict[str, int]:
    out = {}
    for key, size in sizes.items():
        try:
            out[key] = layout.size_of(size)
        except InvalidInputError as exc:
            raise InvalidInputError(f"law {law!r}: {what} {key!r}: {exc}") from None
    return out


def _shape(layout: Layout, size: Size | tuple[Size, ...], extra: Mapping[str, int], what: str) -> tuple[int, ...]:
    """A workspace block's shape: each size by kind or number, ``"signals"`` and ``"state"`` from ``extra``."""
    dims = size if isinstance(size, tuple) else (size,)
    if not 1 <= len(dims) <= 2:
        raise InvalidInputError(f"{what} has size {size!r}, expected a size or a pair of sizes")
    shape = []
    for d in dims:
        if isinstance(d, str) and d in extra:
            if extra[d] < 1:
                raise InvalidInputError(f"{what} is sized {d!r}, but the law has no {d}")
            shape.append(extra[d])
            continue
        try:
            shape.append(layout.size_of(d))
        except InvalidInputError as exc:
            raise InvalidInputError(f"{what}: {exc} (or 'signals', 'state')") from None
    return tuple(shape)


def _labelled(layout: Layout, sizes: Mapping[str, Size]) -> tuple[str, ...]:
    """``block_label`` for each entry (the block's name alone for a block of size 1)."""
    names: list[str] = []
    for key, size in sizes.items():
        if size == 1:
            names.append(key)
        else:
            names.extend(f"{key}_{label}" for label in layout.labels_of(size))
    return tuple(names)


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
    parameters : mapping of str to size
        The parameter blocks, in order, each sized by kind or number (:data:`Size`):
        ``{"Kp": "task", "IN": "actuator", "Ts": 1}``.
    state : mapping of str to size
        The state's blocks, in order (default none): ``{"sigma": "actuator"}``.
    signal_sizes : mapping of str to size
        The logged signals, in the order ``step`` concatenates them.
    workspace : mapping of str to size or tuple of sizes
        Scratch arrays the step may write into (default none), each a size or a pair of
        sizes (2-D), by kind or number, and also ``"signals"`` (n_sig) and ``"state"``
        (n_x): ``{"tau": "actuator", "normal": ("actuator", "actuator"), "sig": "signals"}``.
        They reach the step as fields of ``p`` after the parameters (module docstring).
    needs, smooth, jit
        See :class:`LawSpec`.
    step : staticmethod
        The pure step (see the module docstring).
    reference : TaskReference or None
        Sampled at every control instant into ``ref`` (zeros when None).
    model : MobileManipulator or None
        The robot whose model quantities the step gets (required when it needs any):
        the plant's nominal robot, or a mismatched one of the same layout. Its layout
        sizes the law; a law without a model is sized by the plant it runs on.
    """

    name: str = "law"
    parameters: ClassVar[Mapping[str, Size] | None] = None
    state: ClassVar[Mapping[str, Size]] = {}
    signal_sizes: ClassVar[Mapping[str, Size]] = {}
    workspace: ClassVar[Mapping[str, Size | tuple[Size, ...]]] = {}
    needs: ClassVar[frozenset[str]] = frozenset()
    smooth: ClassVar[bool] = True
    jit: ClassVar[bool | None] = None
    step: ClassVar[StepFunction]
    reference: TaskReference | None = None
    model: MobileManipulator | None = None

    @abstractmethod
    def params(self) -> Mapping[str, Any]:
        """The parameter blocks ``{name: value}`` (sizes as declared), read at the start of each run."""

    def initial_state(self, t0: float, y0: Any, mq0: Any, ref0: Any) -> FloatArray:
        """The state x (n_x,) at the start of a run, from the true first sample's views (default: zeros)."""
        n, n_task = len(y0.nu), len(ref0.position)
        kinds = {"actuator": n, "task": n_task, "joint": n - 2, "wheel": 2}
        return np.zeros(sum(kinds[v] if isinstance(v, str) else v for v in type(self).state.values()))

    def is_smooth(self) -> bool:
        """False when this instance's step has kinks that can be active (default: :attr:`smooth`)."""
        return type(self).smooth

    def control_period(self) -> float | None:
        """The control period the law was built for in [s], or None (any)."""
        return None

    @property
    def layout(self) -> Layout | None:
        """The layout of the law's model (None without a model: the plant's sizes it)."""
        return None if self.model is None else self.model.layout

    def spec_for(self, layout: Layout) -> LawSpec:
        """The law's declarations resolved on ``layout``.

        Raises
        ------
        InvalidInputError
            The law is written against the flat protocol of mm_pin 0.1, its model's layout
            is not ``layout``, or a declaration is malformed.
        """
        check_protocol(self)
        own = self.layout
        if own is not None and own != layout:
            raise InvalidInputError(
                f"law {self.name!r} has a model of {own.describe()}, but runs on a robot of {layout.describe()}"
            )
        cls = type(self)
        assert cls.parameters is not None
        params = _resolve(layout, cls.parameters, "parameter block", self.name)
        state = _resolve(layout, cls.state, "state block", self.name)
        signals = _resolve(layout, cls.signal_sizes, "signal", self.name)
        extra = {"signals": sum(signals.values()), "state": sum(state.values())}
        workspace = {
            key: _shape(layout, size, extra, f"law {self.name!r}: workspace block {key!r}")
            for key, size in cls.workspace.items()
        }
        return LawSpec(
            name=self.name,
            layout=layout,
            state_names=_labelled(layout, cls.state),
            params=params,
            param_names=_labelled(layout, cls.parameters),
            scalars=frozenset(k for k, v in cls.parameters.items() if v == 1),
            signals=signals,
            needs=frozenset(cls.needs),
            Ts=self.control_period(),
            smooth=self.is_smooth(),
            jit=cls.jit,
            workspace=workspace,
        )

    @property
    def spec(self) -> LawSpec:
        """The law's declarations on its model's layout (:meth:`spec_for`).

        Raises
        ------
        InvalidInputError
            The law has no model: its sizes are known only on a plant (``spec_for(robot.layout)``).
        """
        layout = self.layout
        if layout is None:
            raise InvalidInputError(
                f"law {self.name!r} has no model, so its sizes are known only on a robot: "
                "use law.spec_for(robot.layout), or set law.model = robot"
            )
        return self.spec_for(layout)

    def param_vector(self, spec: LawSpec) -> FloatArray:
        """The flat parameter vector p (n_p,) of :meth:`params`, block by block, checked against ``spec``."""
        return flat_params(self, spec)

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
        tau, x_next, sig = call_step(self, spec, t, yy, x, flat_params(self, spec))
        self._x = x_next
        self._last_signals = split_signals(spec, sig)
        return tau

    def signals(self) -> Mapping[str, FloatArray]:
        return getattr(self, "_last_signals", {})

    def keep(self, x: FloatArray, signals: Mapping[str, FloatArray]) -> None:
        """Keep the state (n_x,) and the signals a loop ended with: :meth:`compute` continues from them."""
        self._x = np.array(x, dtype=np.float64)
        self._last_signals = {key: np.array(value) for key, value in signals.items()}

    @property
    def state_vector(self) -> FloatArray | None:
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


def check_protocol(law: Law) -> None:
    """Refuse a law written against the flat protocol of mm_pin 0.1, saying what to change.

    That protocol had ``y`` (19,), ``mq`` (50,), ``ref`` (15,) and a flat ``p`` read by
    offsets in the step (``y[7:11]``, ``p[0:5]``), ``state_names`` and integer signal
    sizes: the packaged robot's sizes written into the law.
    """
    cls = type(law)
    if cls.parameters is not None:
        _check_declaration_names(law)
        if not callable(getattr(cls, "step", None)):
            raise InvalidInputError(
                f"law {law.name!r} ({cls.__name__}) has no step: define the one-sample function "
                "step(t, y, mq, ref, x, p) -> (tau, x_next, sig) and set step = staticmethod(that function) "
                "on the class (see examples/sliding_mode.py)"
            )
        return
    raise InvalidInputError(
        f"law {law.name!r} ({cls.__name__}) is written against the flat protocol of mm_pin 0.1, which fixed the "
        "packaged robot's sizes; declare its parameter blocks by kind (parameters = {'Kp': 'task', 'IN': "
        "'actuator', 'Ts': 1}), its state and signals the same way (state = {'sigma': 'actuator'}, "
        "signal_sizes = {'nu_dot_ref': 'actuator'}), return them from params() as a dict, and read the named "
        "views in its step (y.nu, y.tau, mq.J, mq.M_r, ref.position, p.Kp) instead of offsets; see "
        "examples/sliding_mode.py"
    )


#: The class attributes a law declares itself by (a near miss of one is a typo that would be ignored).
DECLARATIONS: tuple[str, ...] = (
    "name",
    "parameters",
    "state",
    "signal_sizes",
    "workspace",
    "needs",
    "smooth",
    "jit",
    "step",
    "reference",
    "model",
)


def _check_declaration_names(law: Law) -> None:
    """Refuse a data attribute of the law's classes that is one letter or so from a declaration (``need``)."""
    for klass in type(law).__mro__:
        if klass is Law or not issubclass(klass, Law):
            continue
        for attr, value in vars(klass).items():
            if (
                attr.startswith("_")
                or attr in DECLARATIONS
                or callable(value)
                or isinstance(value, (staticmethod, classmethod, property))
            ):
                continue
            close = difflib.get_close_matches(attr, DECLARATIONS, n=1, cutoff=0.85)
            if close:
                raise InvalidInputError(
                    f"law {law.name!r} ({klass.__name__}) sets {attr!r}, which the law protocol does not read; "
                    f"did you mean {close[0]!r}?"
                )


# ----------------------------------------------------------------------------- flat arrays and their views
def flat_params(law: Law, spec: LawSpec) -> FloatArray:
    """The flat ``p`` (n_p,) of ``law.params()`` (a mapping by block, or a flat vector of the n_params
    values), followed by the law's workspace (zeros)."""
    values = law.params()
    if not isinstance(values, Mapping):
        flat = _block(values, spec.n_params, f"parameters of law {spec.name!r}")
        return np.concatenate((flat, np.zeros(spec.n_work))) if spec.n_work else flat
    unknown = sorted(set(values) - set(spec.params))
    missing = [k for k in spec.params if k not in values]
    if unknown or missing:
        raise InvalidInputError(
            f"law {spec.name!r}: params() gives blocks {sorted(values)}, expected {list(spec.params)}"
            + (f" (unknown {unknown})" if unknown else "")
            + (f" (missing {missing})" if missing else "")
        )
    out = np.zeros(spec.n_p)
    for key, sl in spec.param_slices().items():
        out[sl] = _block(values[key], sl.stop - sl.start, f"law {spec.name!r} parameter {key!r}")
    return out


def _block(value: Any, size: int, name: str) -> FloatArray:
    """A parameter block as float64 of ``size`` values (infinite values are meaningful: no limit)."""
    try:
        array = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} = {value!r}, expected numbers") from exc
    if array.size != size:
        raise InvalidInputError(f"{name} has {array.size} values, expected {size}")
    return array


def param_view(spec: LawSpec, p: FloatArray) -> Any:
    """The parameters' named view: one field per block (a float for a block of size 1), then one
    writable view per workspace block (of its shape)."""
    if p.shape != (spec.n_p,):
        raise InvalidInputError(
            f"law {spec.name!r}: p has shape {p.shape}, expected ({spec.n_p},) "
            f"({spec.n_params} parameters, {spec.n_work} workspace)"
        )
    cls = _params_class(spec.view_fields)
    params = (float(p[sl.start]) if scalar else p[sl] for sl, scalar in spec.param_blocks)
    work = (p[sl].reshape(spec.workspace[k]) for k, sl in spec.work_slices().items())
    return cls(*params, *work)


def _params_class(fields: tuple[str, ...]) -> Any:
    cls = _PARAMS_CLASSES.get(fields)
    if cls is None:
        cls = _PARAMS_CLASSES[fields] = namedtuple("Parameters", fields)
    return cls


#: One namedtuple class per tuple of block names (a pure function of its key: it never goes stale).
_PARAMS_CLASSES: dict[tuple[str, ...], Any] = {}


def views(layout: Layout, y: FloatArray, mq: FloatArray, ref: FloatArray) -> tuple[Any, Any, Any]:
    """The named views of the flat ``y``, ``mq`` and ``ref`` (views into them, not copies)."""
    yv = Measured(*(y[layout.y_slice(k)] for k in Y_FIELDS))
    mqv = ModelQuantities(*(mq[sl].reshape(shape) for _, sl, shape in layout.mq_blocks))
    refv = TaskTarget(*(ref[layout.ref_slice(k)] for k in REF_FIELDS))
    return yv, mqv, refv


def measurement_vector(y: Measurement) -> FloatArray:
    """The measurement as the flat ``y`` (nq + 3 n,)."""
    return np.concatenate((y.q, y.nu, y.nu_dot, y.tau)).astype(np.float64, copy=False)


class ModelQuantitiesKernel:
    """``mq`` at ``(q, nu)`` on one robot, from Pinocchio with a data of its own (the Python loops' path).

    The arithmetic of :meth:`MobileManipulator.task_kinematics` and
    :meth:`~MobileManipulator.reduced_dynamics`, without their input checks.
    """

    def __init__(self, robot: MobileManipulator) -> None:
        self.robot = robot
        self.layout = robot.layout
        self._model = robot.model
        self._data = robot.model.createData()
        self._S_pin = robot.S_pin
        self._plan = robot.task_plan
        self._heading = robot.heading_row
        self._coordinates = robot.coordinates

    def __call__(self, y: FloatArray, needs: frozenset[str]) -> FloatArray:
        layout = self.layout
        mq = np.full(layout.mq_size, np.nan)
        if not needs:
            return mq
        q, nu = y[layout.y_slice("q")], y[layout.y_slice("nu")]
        q_pin = self._coordinates.to_pin(q)
        if needs & KINEMATIC_QUANTITIES:
            p, J, J_dot_nu = dynamics.task_kinematics(
                self._model, self._data, self._S_pin, q_pin, nu, self._plan, self._heading, q
            )
            mq[layout.mq_slice("task_position")] = p
            mq[layout.mq_slice("J")] = J.ravel()
            mq[layout.mq_slice("Jdot_nu")] = J_dot_nu
        if needs & DYNAMIC_QUANTITIES:
            M_r, h_r = dynamics.reduced_dynamics(self._model, self._data, self._S_pin, q_pin, nu)
            mq[layout.mq_slice("M_r")] = M_r.ravel()
            mq[layout.mq_slice("h_r")] = h_r
        return mq


def model_quantities(
    robot: MobileManipulator | None, y: FloatArray, needs: frozenset[str], layout: Layout
) -> FloatArray:
    """``mq`` (mq_size,) at ``(y.q, y.nu)`` on ``robot``: the groups ``needs`` touches (the rest NaN)."""
    if not needs:
        return np.full(layout.mq_size, np.nan)
    if robot is None:
        raise InvalidInputError(f"the law needs {sorted(needs)} but has no model (set its .model to a robot)")
    return ModelQuantitiesKernel(robot)(y, needs)


def reference_sample(reference: TaskReference | None, t: float, layout: Layout) -> FloatArray:
    """``ref`` (3 n_task,) at ``t`` (zeros without a reference)."""
    if reference is None:
        return np.zeros(layout.ref_size)
    s = reference.sample(t)
    return np.concatenate((s.position, s.velocity, s.acceleration))


def check_reference(reference: TaskReference | None, layout: Layout, name: str) -> None:
    """Refuse a reference whose rows are not the layout's task rows."""
    if reference is None:
        return
    rows = reference.rows
    if rows is None:
        size = np.size(reference.sample(0.0).position)
        if size != layout.n_task:
            raise InvalidInputError(
                f"law {name!r}: its reference gives {size} task rows, expected {layout.n_task} "
                f"({', '.join(layout.task_names)})"
            )
        return
    if tuple(rows) != layout.task_names:
        raise InvalidInputError(
            f"law {name!r}: its reference gives the task rows ({', '.join(rows)}), expected "
            f"({', '.join(layout.task_names)})"
        )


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
    mq: FloatArray | None = None,
    kernel: ModelQuantitiesKernel | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The law's step at one sample, called from Python on the flat arrays, with its outputs checked.

    The model quantities are computed with ``kernel`` (default: on the law's own model)
    unless ``mq`` is given; the reference is sampled at ``t``. This is how the Python loop,
    the linearisation and :meth:`Law.compute` call a law.

    Raises
    ------
    InvalidInputError
        The step does not return ``(tau, x_next, sig)`` of the declared sizes.
    """
    layout = spec.layout
    if mq is None:
        mq = kernel(y, spec.needs) if kernel is not None else model_quantities(law.model, y, spec.needs, layout)
    ref = reference_sample(law.reference, t, layout)
    yv, mqv, refv = views(layout, y, mq, ref)
    out = type(law).step(float(t), yv, mqv, refv, x, param_view(spec, p))
    if not isinstance(out, tuple) or len(out) != 3:  # as the compiled loop
        raise InvalidInputError(f"law {spec.name!r} returned {type(out).__name__}, expected (tau, x_next, sig)")
    return check_outputs(spec, *out)


def first_state(
    law: Law,
    spec: LawSpec,
    t: float,
    y: FloatArray,
    *,
    mq: FloatArray | None = None,
    kernel: ModelQuantitiesKernel | None = None,
) -> FloatArray:
    """The law's :meth:`~Law.initial_state` at the sample ``y``, checked to be its declared size."""
    layout = spec.layout
    if mq is None:
        mq = kernel(y, spec.needs) if kernel is not None else model_quantities(law.model, y, spec.needs, layout)
    if type(law).initial_state is Law.initial_state:
        return np.zeros(spec.n_state)
    ref = reference_sample(law.reference, t, layout)
    yv, mqv, refv = views(layout, y, mq, ref)
    x = law.initial_state(t, yv, mqv, refv)
    return as_vector(x, spec.n_state, f"initial state of law {spec.name!r}", spec.state_names)


def check_outputs(spec: LawSpec, tau: Any, x_next: Any, sig: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The step's outputs as float arrays of the declared sizes, or an error naming the law."""
    out = []
    for what, value, size in (("tau", tau, spec.n_tau), ("x_next", x_next, spec.n_state), ("sig", sig, spec.n_signals)):
        if np.iscomplexobj(value):  # a float cast would drop the imaginary part without a word
            raise InvalidInputError(f"law {spec.name!r} returned a complex {what} = {value!r}, expected a real array")
        try:  # a copy: a step may return views of its workspace, which its next call overwrites
            array = np.array(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"law {spec.name!r} returned {what} = {value!r}, expected a float array") from exc
        if array.shape != (size,):
            raise InvalidInputError(f"law {spec.name!r} returned {what} of shape {array.shape}, expected ({size},)")
        out.append(array)
    return out[0], out[1], out[2]
