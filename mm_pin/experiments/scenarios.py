"""The paper's experiments as data: task, initial state, gains, disturbances, sensors.

On the packaged robot these are the paper's (section 4-5). On another robot (any layout,
:mod:`mm_pin.model.layout`) the same experiments are carried over by kind: F starts at the
paper's (10, 0) with its heading and the arm at a home posture (:func:`paper_initial_state`);
the task is the paper's circle seen from that start (:func:`scenario_reference`); the
gains are the paper's per kind of task row and an IN from the robot's own inertia
(:meth:`GainSet.for_robot`); the disturbances are carried by kind
(:meth:`mm_pin.disturbances.Disturbance.for_layout`).

Gain sets of the packaged robot (actuator order wheel L, wheel R, joint 1, joint 2 for IN, IN_P, IN_I):

* ``PAPER_GAINS``: section 5, converted once from the paper's order (j1, j2, wL, wR):
  IN = (2.4, 2.4, 0.0925, 0.0925), IN_P = (2.4, 2.4, 0.125, 0.125),
  IN_I = (0.01, 0.01, 0.03, 0.03), with Kp, Kd of :meth:`RACGains.paper`.
* ``TUNED_GAINS``: the same RAC gains, IN re-tuned for the physically correct robot
  by the sweep of ``analysis/tune_in.py`` (wheel IN 0.05..0.80 step 0.05, joint 1
  0.01..0.30 step 0.01, joint 2 0.005..0.060 step 0.005 kg m^2): the IN that minimises
  the spectral radius of ``I - M_r^-1 IN`` (the per-sample contraction of the AFC
  estimator with one sample of delay) while every eigenvalue of ``M_r^-1 IN`` stays
  at most 1.5 (25 % gain margin to the stability limit 2), at the paper's start.
  IN_P = IN and IN_I as in the paper.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mm_pin.disturbances import Disturbance, Impact, NoDisturbance, Vibration, carried, from_paper_order
from mm_pin.errors import InvalidGainsError, InvalidInputError
from mm_pin.experiments.tasks import CircleTask
from mm_pin.laws import RAC, RACAFC, RACPIAFC, ComputedTorque, Controller, DecentralisedPD, RACGains
from mm_pin.laws.rac import check_gain_vector
from mm_pin.model.layout import Layout
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants.slip import check_stiffness
from mm_pin.references import CircleReference, TaskReference
from mm_pin.references.ramped import RampedReference
from mm_pin.sensors import SensorSpec
from mm_pin.validation import FloatArray, as_positive


@dataclass(frozen=True)
class GainSet:
    """All gains of the RAC family, actuator order for the diagonals.

    Attributes
    ----------
    rac : RACGains
        Task-space PD gains, one per task row.
    IN : ndarray, shape (n,)
        Fixed inertia of RAC and RAC-AFC in [kg m^2].
    IN_P, IN_I : ndarray, shape (n,)
        PIAFC proportional [kg m^2] and integral [kg m^2/s] gains.
    name : str
        Label.
    torque_limit : ndarray, shape (n,), or None
        Where the built-in laws clip their command in [N m] (their saturation, with
        conditional integration for PIAFC); :func:`mm_pin.experiments.compare.run_one` sets it to the
        drives' effort when the scenario has actuator limits. None: unclipped.
    """

    rac: RACGains
    IN: FloatArray
    IN_P: FloatArray
    IN_I: FloatArray
    name: str = "custom"
    torque_limit: FloatArray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "IN", check_gain_vector(self.IN, None, "IN", positive=True))
        n = self.IN.size
        object.__setattr__(self, "IN_P", check_gain_vector(self.IN_P, n, "IN_P", positive=True))
        object.__setattr__(self, "IN_I", check_gain_vector(self.IN_I, n, "IN_I"))

    def fits(self, layout: Layout) -> bool:
        """Whether the gains have the layout's sizes (one IN per actuator, one RAC gain per task row)."""
        return self.IN.size == layout.n and self.rac.Kp.size == layout.n_task

    def check(self, layout: Layout) -> None:
        """Refuse gains of other sizes than ``layout``'s, saying how to get some."""
        if not self.fits(layout):
            raise InvalidGainsError(
                f"gain set {self.name!r} has {self.IN.size} IN values and {self.rac.Kp.size} RAC gains, expected "
                f"{layout.n} ({', '.join(layout.actuator_names)}) and {layout.n_task} "
                f"({', '.join(layout.task_names)}); GainSet.for_robot(robot) gives gains for any robot"
            )

    @classmethod
    def for_robot(
        cls, robot: MobileManipulator, q: FloatArray | None = None, name: str = "default", Ts: float = 1e-3
    ) -> GainSet:
        """Gains for any robot: the paper's RAC gains by kind of task row, and IN from the robot's own inertia.

        IN is the diagonal closest to ``M_r(q)`` in the estimator's sense (``q`` default
        :func:`paper_initial_state`): the least ``gamma`` with ``(1 - gamma) M_r <= IN <=
        (1 + gamma) M_r``, every eigenvalue of ``M_r^-1 IN`` kept below the RAC-AFC loop's
        ceiling at the E rows' Kd and ``Ts`` (:func:`mm_pin.design.programs.design_inertia`,
        :func:`~mm_pin.design.programs.full_loop_ceiling`; one semidefinite program, a
        fraction of a second). It holds at that configuration only; the design certified
        over the joint box is :func:`mm_pin.design.afc_inertia`. IN_P = IN, and IN_I =
        0.1/s x IN (the tuned set's ratio at the wheels, 0.03 / 0.3): the PIAFC loop's
        integral then stays far below its limit ``Ts IN_I / J < (IN_P / J)^2``
        (:func:`mm_pin.design.piafc_inertia`'s docstring).

        On the packaged robot this gives IN = (0.29, 0.32, 0.082, 0.013) kg m^2 where the tuned set
        has (0.3, 0.3, 0.08, 0.01); :func:`default_gains` keeps the tuned set there.
        """
        from mm_pin.design.afc_inertia import design_inertia, full_loop_ceiling

        layout = robot.layout
        q = paper_initial_state(robot)[0] if q is None else robot.check_q(q)
        M_r, _ = robot.reduced_dynamics(q, np.zeros(layout.n))
        rac = RACGains.for_task(layout.task)
        e_rows = [i for i, row in enumerate(layout.task_names) if row.endswith("_E")]
        Kd = float(np.max(rac.Kd[e_rows])) if e_rows else float(np.max(rac.Kd))
        IN, _ = design_inertia([M_r], [M_r], ceiling=full_loop_ceiling(Kd, Ts))
        return cls(rac=rac, IN=IN, IN_P=IN.copy(), IN_I=0.1 * IN, name=name)


PAPER_GAINS = GainSet(
    rac=RACGains.paper(),
    IN=from_paper_order([0.0925, 0.0925, 2.4, 2.4], "IN"),
    IN_P=from_paper_order([0.125, 0.125, 2.4, 2.4], "IN_P"),
    IN_I=from_paper_order([0.03, 0.03, 0.01, 0.01], "IN_I"),
    name="paper",
)

TUNED_GAINS = GainSet(
    rac=RACGains.paper(),
    IN=np.array([0.3, 0.3, 0.08, 0.01]),
    IN_P=np.array([0.3, 0.3, 0.08, 0.01]),
    IN_I=from_paper_order([0.03, 0.03, 0.01, 0.01], "IN_I"),
    name="tuned",
)

GAIN_SETS = {"paper": PAPER_GAINS, "tuned": TUNED_GAINS}


def default_gains(robot: MobileManipulator) -> GainSet:
    """``TUNED_GAINS`` where they fit the robot's layout (the packaged robot's sizes), else ``GainSet.for_robot``."""
    return TUNED_GAINS if TUNED_GAINS.fits(robot.layout) else GainSet.for_robot(robot)


def paper_reference() -> CircleReference:
    """The paper's task (section 4)."""
    return CircleReference.paper()


#: The settling window [s] the metrics skip by default (or half a shorter run).
DEFAULT_SETTLE = 5.0

#: The task references a :class:`Scenario` can start: the paper's, and the paper's entered at rest.
STARTS: tuple[str, ...] = ("paper", "ramped")

#: The plants a :class:`Scenario` can run on.
PLANTS: tuple[str, ...] = ("rolling", "slip")


def task_reference(robot: MobileManipulator) -> TaskReference:
    """The paper's task for ``robot``: the paper's circle, or (another robot) the circle seen from its start.

    On a robot whose arm reaches the paper's tip (:func:`paper_initial_state`), the
    paper's own reference; otherwise the task rotating rigidly about the circle's centre
    at the paper's rate from the robot's start (:meth:`CircleReference.through`): F on the
    paper's circle, the heading turning from the start's, E on the circle through its start
    position and every other row held.
    """
    if _paper_start(robot) is not None:
        return paper_reference()
    q0, _ = paper_initial_state(robot)
    return CircleReference.through(robot.layout.task_names, robot.task_position(q0), rate=paper_reference().rate)


def scenario_reference(robot: MobileManipulator, scenario: Scenario) -> TaskReference:
    """The task reference of ``scenario`` for ``robot`` (its ``task``, ``start`` and ``ramp_time``)."""
    if scenario.task is not None:
        return scenario.task.reference(robot, scenario.ramp_time)
    base = task_reference(robot)
    if scenario.start == "paper":
        return base
    q0, _ = paper_initial_state(robot)
    return RampedReference(base, robot.task_position(q0), scenario.ramp_time)


#: F's start (x, y) [m] and heading [rad] in the paper, and its tip's start.
PAPER_F: tuple[float, float] = (10.0, 0.0)
PAPER_HEADING = np.pi / 2.4
PAPER_TIP: tuple[float, float] = (10.55, 0.35)


def _paper_start(robot: MobileManipulator) -> FloatArray | None:
    """The paper's start for a planar two-link arm that reaches the paper's tip, else None."""
    if robot.layout.task_names != CircleReference().rows or len(robot.geometry.links) != 2:
        return None
    try:
        return robot.configuration_from_task(list(PAPER_F), PAPER_HEADING, list(PAPER_TIP), elbow=1)
    except InvalidInputError:
        return None


def paper_initial_state(robot: MobileManipulator) -> tuple[FloatArray, FloatArray]:
    """F at (10, 0), heading pi/2.4, tip at (10.55, 0.35), at rest (the paper's start).

    The elbow branch theta_2 > 0 is taken (the paper does not say). On a robot whose arm
    is not a planar two-link chain that reaches that tip, F and the heading are the
    paper's and the arm is at its home posture (:meth:`MobileManipulator.home_configuration`).
    """
    q0 = _paper_start(robot)
    if q0 is None:
        q0 = robot.home_configuration(PAPER_F, PAPER_HEADING)
    return q0, np.zeros(robot.layout.n)


def initial_state(robot: MobileManipulator, scenario: Scenario) -> tuple[FloatArray, FloatArray]:
    """Where ``scenario`` starts ``robot``: its task's start, else the paper's (:func:`paper_initial_state`)."""
    return paper_initial_state(robot) if scenario.task is None else scenario.task.start(robot)


@dataclass(frozen=True)
class Scenario:
    """One experiment: disturbance, duration, sampling, sensors and plant changes.

    Attributes
    ----------
    name : str
        Label (``"vibration"``).
    disturbance : Disturbance
        Additive torque disturbance.
    duration : float
        Simulated time in [s] (the paper's models run 15 s).
    dt, Ts : float
        Plant step and control period in [s].
    sensors : SensorSpec
        The AFC's measurement model.
    payload_kg : float
        Mass added at the tip of the *plant* (controllers keep the nominal model).
    settle : float, optional
        Settling window of the metrics in [s] (not given: min(5, duration / 2), as a run file's).
    limits : bool
        Actuator limits (:mod:`mm_pin.model.actuators`, the URDF's effort and velocity): the
        plant's drives clip the torque, and the built-in laws saturate at the effort
        (default True; False for the paper's unlimited runs).
    start : {"paper", "ramped"}
        The task reference: the paper's circle from its start (the tip 0.14 m off, F at the
        circle's speed while the robot stands still), or the same circle entered from the
        robot's initial pose at rest over ``ramp_time`` (:class:`~mm_pin.references.ramped.RampedReference`).
    ramp_time : float
        T of the ramped start in [s].
    plant : {"rolling", "slip"}
        The rolling plant (the constraint projected out, exact while friction suffices) or
        the plant that can slip (:mod:`mm_pin.plants.slip`, first order in dt; the compiled loop where it applies).
    slip_stiffness : float
        The slip plant's friction law slope k in [N s/m].
    task : CircleTask, optional
        The task for any robot (:mod:`mm_pin.experiments.tasks`): the start at rest on its
        path and the reference entered over ``ramp_time`` (``start`` is then "ramped").
        None: the paper's task.
    """

    name: str = "custom"
    disturbance: Disturbance = field(default_factory=NoDisturbance)
    duration: float = 15.0
    dt: float = 1e-3
    Ts: float = 1e-3
    sensors: SensorSpec = field(default_factory=SensorSpec.ideal)
    payload_kg: float = 0.0
    settle: float = float("nan")
    limits: bool = True
    start: str = "paper"
    ramp_time: float = 3.0
    plant: str = "rolling"
    slip_stiffness: float = 1e5
    task: CircleTask | None = None

    def __post_init__(self) -> None:
        as_positive(self.duration, "duration")
        if isinstance(self.settle, float) and math.isnan(self.settle):  # not given
            object.__setattr__(self, "settle", min(DEFAULT_SETTLE, 0.5 * float(self.duration)))
        as_positive(self.dt, "dt")
        as_positive(self.Ts, "Ts")
        as_positive(self.payload_kg, "payload_kg", allow_zero=True)
        as_positive(self.ramp_time, "ramp_time")
        if self.start not in STARTS:
            raise InvalidInputError(f"start = {self.start!r}, expected one of {', '.join(STARTS)}")
        if self.task is not None and not isinstance(self.task, CircleTask):
            raise InvalidInputError(f"task = {self.task!r}, expected a CircleTask (mm_pin.experiments.tasks) or None")
        if self.task is not None and self.start != "ramped":
            raise InvalidInputError(
                f"start = {self.start!r} with a task: a task starts at rest on its path and enters it over "
                "ramp_time, expected start = 'ramped'"
            )
        if self.plant not in PLANTS:
            raise InvalidInputError(f"plant = {self.plant!r}, expected one of {', '.join(PLANTS)}")
        check_stiffness(self.slip_stiffness, "slip_stiffness")
        if self.settle >= self.duration:
            raise InvalidInputError(f"settle = {self.settle} s must be shorter than duration = {self.duration} s")


PAPER_SCENARIOS: dict[str, Scenario] = {
    "none": Scenario("none"),
    "vibration": Scenario("vibration", Vibration.paper()),
    "impact": Scenario("impact", Impact.paper()),
}

ControllerFactory = Callable[[MobileManipulator, TaskReference, GainSet, float], Controller]

CONTROLLERS: dict[str, ControllerFactory] = {
    "rac": lambda robot, ref, g, Ts: RAC(robot, ref, g.rac, g.IN, g.torque_limit),
    "rac-afc": lambda robot, ref, g, Ts: RACAFC(robot, ref, g.rac, g.IN, g.torque_limit),
    "rac-piafc": lambda robot, ref, g, Ts: RACPIAFC(robot, ref, g.rac, g.IN_P, g.IN_I, Ts, g.torque_limit),
    "computed-torque": lambda robot, ref, g, Ts: ComputedTorque(robot, ref, g.rac, torque_limit=g.torque_limit),
    "computed-torque-120": lambda robot, ref, g, Ts: _named(
        ComputedTorque(robot, ref, g.rac, 1.2, torque_limit=g.torque_limit), "computed-torque-120"
    ),
    "pd": lambda robot, ref, g, Ts: DecentralisedPD(
        robot, ref, Kp=pd_task_gains(robot), Kv=pd_velocity_gains(robot, Ts)
    ),
}


def pd_task_gains(robot: MobileManipulator) -> FloatArray:
    """The decentralised PD's task gains [1/s]: 2 on the points' rows and posture rows, 0 on the heading."""
    return np.array([0.0 if r == "phi" else 2.0 for r in robot.layout.task_names])


#: The PD's sampled velocity loop is kept this far from its stability limit (2): the largest
#: ``Ts lambda(M_r^-1 Kv)`` allowed at the start, and each actuator's ``Ts (M_r^-1)_ii Kv_i``.
PD_LOOP_BOUND, PD_ACTUATOR_BOUND = 0.1, 0.05


def pd_velocity_gains(robot: MobileManipulator, Ts: float = 1e-3) -> FloatArray:
    """The decentralised PD's velocity gains [N m s/rad]: 5 at the wheels, 2 at the first arm joint, 0.5 beyond.

    Capped where the robot's inertias are too small for them at the sampling period ``Ts``
    [s]: ``Kv`` drives ``nu`` through ``M_r^-1``, and the sampled loop is unstable once
    ``Ts lambda_max(M_r^-1 Kv)`` reaches 2. At the start configuration
    (:func:`paper_initial_state`) each actuator's ``Ts (M_r^-1)_ii Kv_i`` is held to
    :data:`PD_ACTUATOR_BOUND` and then the whole loop's to :data:`PD_LOOP_BOUND`. The
    packaged robot's are 0.013-0.037 and 0.053 (1 ms): its gains are the uncapped ones.
    A light distal link (a spatial arm's wrist) gets a smaller gain instead of a loop
    that diverges in a few samples.
    """
    Kv = carried([5.0, 5.0, 2.0, 0.5], robot.layout)
    q0, _ = paper_initial_state(robot)
    M_inv = np.linalg.inv(robot.reduced_dynamics(q0, np.zeros(robot.layout.n))[0])
    Kv = np.minimum(Kv, PD_ACTUATOR_BOUND / (Ts * np.diag(M_inv)))
    top = float(np.max(np.linalg.eigvals(M_inv @ np.diag(Kv)).real)) * Ts
    return Kv * min(1.0, PD_LOOP_BOUND / top)


#: The laws whose margins ``mm-pin margins`` and :func:`mm_pin.experiments.margins.margins_table` report by default.
MARGIN_LAWS: tuple[str, ...] = ("rac", "rac-afc", "rac-piafc", "computed-torque")

#: What names a law: a name of :data:`CONTROLLERS`, ``"path/to/file.py:Name"``, ``"package.module:Name"``,
#: a factory ``(robot, reference, gains, Ts) -> Law`` (a Law class with that constructor is one), or an instance.
LawChoice = str | ControllerFactory | Controller


def _named(controller: Controller, name: str) -> Controller:
    controller.name = name
    return controller


def load_object(spec: str) -> Any:
    """The object ``Name`` of ``"path/to/file.py:Name"`` or ``"package.module:Name"``.

    A file is imported with its own folder first on ``sys.path`` (restored after), so that it
    may import the modules beside it.

    Raises
    ------
    InvalidInputError
        The file or module cannot be found or imported, or has no such name.
    """
    where, sep, name = spec.rpartition(":")
    if not sep or not where or not name.isidentifier():
        raise InvalidInputError(f"controller {spec!r}: expected 'path/to/file.py:Name' or 'package.module:Name'")
    if where.endswith(".py") or "/" in where or os.sep in where:
        path = Path(where).expanduser().resolve()
        if not path.is_file():
            raise InvalidInputError(f"controller {spec!r}: no such file {str(path)!r}")
        key = "mm_pin_user_" + hashlib.sha1(os.fsencode(path)).hexdigest()[:12] + "_" + path.stem.replace("-", "_")
        module = sys.modules.get(key)
        if module is None or getattr(module, "__file__", None) != str(path):
            loader_spec = importlib.util.spec_from_file_location(key, path)
            if loader_spec is None or loader_spec.loader is None:
                raise InvalidInputError(f"controller {spec!r}: {str(path)!r} is not a Python file")
            module = importlib.util.module_from_spec(loader_spec)
            sys.modules[key] = module  # numba's cache and pickling find the module by this name
            # As `python file.py` does, the file's folder comes first on the path while it is imported, so
            # that it can import the modules beside it; the path is restored after (they stay imported).
            saved = list(sys.path)
            sys.path.insert(0, str(path.parent))
            try:
                loader_spec.loader.exec_module(module)
            except BaseException as exc:
                del sys.modules[key]
                if isinstance(exc, SystemExit):
                    raise InvalidInputError(
                        f"controller {spec!r}: importing {str(path)!r} called sys.exit({exc.code!r}); "
                        "a law file should define the law, not run a program"
                    ) from exc
                if not isinstance(exc, Exception):
                    raise
                raise InvalidInputError(f"controller {spec!r}: importing {str(path)!r} failed: {exc!r}") from exc
            finally:
                sys.path[:] = saved
    else:
        try:
            module = importlib.import_module(where)
        except Exception as exc:  # the user's module may raise anything while importing
            raise InvalidInputError(f"controller {spec!r}: cannot import module {where!r} ({exc!r})") from exc
    if not hasattr(module, name):
        found = sorted(k for k in vars(module) if not k.startswith("_"))
        raise InvalidInputError(f"controller {spec!r}: {where!r} has no {name!r}; it defines {found}")
    return getattr(module, name)


def resolve_law(
    choice: LawChoice, robot: MobileManipulator, reference: TaskReference, gains: GainSet, Ts: float
) -> Controller:
    """The controller ``choice`` names (see :data:`LawChoice`), built on ``robot`` with ``gains``.

    Raises
    ------
    InvalidInputError
        An unknown name (the message names it and the valid choices), or a factory that
        does not return a controller.
    """
    if isinstance(choice, Controller):
        return choice
    if isinstance(choice, str):
        if choice in CONTROLLERS:
            return CONTROLLERS[choice](robot, reference, gains, Ts)
        if ":" not in choice:
            raise InvalidInputError(
                f"unknown controller {choice!r}; choose from {sorted(CONTROLLERS)}, "
                "or name your own as 'path/to/file.py:Name' or 'package.module:Name'"
            )
        obj = load_object(choice)
        label = choice
    else:
        obj, label = choice, getattr(choice, "__name__", repr(choice))
    if isinstance(obj, Controller):
        return obj
    if not callable(obj):
        raise InvalidInputError(
            f"controller {label!r} is {type(obj).__name__}, expected a Law, a Law class or a factory"
        )
    try:
        built = obj(robot, reference, gains, Ts)
    except TypeError as exc:
        raise InvalidInputError(
            f"controller {label!r} could not be built as {label}(robot, reference, gains, Ts): {exc}"
        ) from exc
    if not isinstance(built, Controller):
        raise InvalidInputError(f"controller {label!r} returned {type(built).__name__}, expected a Law or Controller")
    return built


def make_controller(
    name: str, robot: MobileManipulator, reference: TaskReference, gains: GainSet, Ts: float
) -> Controller:
    """Build a controller by its name (``CONTROLLERS``'s keys, or ``file.py:Name`` / ``module:Name``).

    ``computed-torque-120`` uses a model 20 % too heavy (every inertia x 1.2).
    """
    return resolve_law(name, robot, reference, gains, Ts)
