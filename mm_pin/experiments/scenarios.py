"""The paper's experiments as data: task, initial state, gains, disturbances, sensors.

Gain sets (actuator order wheel L, wheel R, joint 1, joint 2 for IN, IN_P, IN_I):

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
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mm_pin.disturbances import Disturbance, Impact, NoDisturbance, Vibration, from_paper_order
from mm_pin.errors import InvalidInputError
from mm_pin.laws import RAC, RACAFC, RACPIAFC, ComputedTorque, Controller, DecentralisedPD, RACGains
from mm_pin.laws.rac import check_gain_vector
from mm_pin.model.robot import ACTUATOR_NAMES, MobileManipulator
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
        Task-space PD gains.
    IN : ndarray, shape (4,)
        Fixed inertia of RAC and RAC-AFC in [kg m^2].
    IN_P, IN_I : ndarray, shape (4,)
        PIAFC proportional [kg m^2] and integral [kg m^2/s] gains.
    name : str
        Label.
    torque_limit : ndarray, shape (4,), or None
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
        object.__setattr__(self, "IN", check_gain_vector(self.IN, 4, "IN", ACTUATOR_NAMES, positive=True))
        object.__setattr__(self, "IN_P", check_gain_vector(self.IN_P, 4, "IN_P", ACTUATOR_NAMES, positive=True))
        object.__setattr__(self, "IN_I", check_gain_vector(self.IN_I, 4, "IN_I", ACTUATOR_NAMES))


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


def paper_reference() -> CircleReference:
    """The paper's task (section 4)."""
    return CircleReference.paper()


#: The task references a :class:`Scenario` can start: the paper's, and the paper's entered at rest.
STARTS: tuple[str, ...] = ("paper", "ramped")

#: The plants a :class:`Scenario` can run on.
PLANTS: tuple[str, ...] = ("rolling", "slip")


def scenario_reference(robot: MobileManipulator, scenario: Scenario) -> TaskReference:
    """The task reference of ``scenario`` for ``robot`` (its ``start`` and ``ramp_time``)."""
    if scenario.start == "paper":
        return paper_reference()
    q0, _ = paper_initial_state(robot)
    return RampedReference(paper_reference(), robot.task_position(q0), scenario.ramp_time)


def paper_initial_state(robot: MobileManipulator) -> tuple[FloatArray, FloatArray]:
    """F at (10, 0), heading pi/2.4, tip at (10.55, 0.35), at rest (the paper's start).

    The elbow branch theta_2 > 0 is taken (the paper does not say).
    """
    q0 = robot.configuration_from_task([10.0, 0.0], np.pi / 2.4, [10.55, 0.35], elbow=1)
    return q0, np.zeros(4)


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
    settle : float
        Settling window of the metrics in [s].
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
    """

    name: str
    disturbance: Disturbance = field(default_factory=NoDisturbance)
    duration: float = 15.0
    dt: float = 1e-3
    Ts: float = 1e-3
    sensors: SensorSpec = field(default_factory=SensorSpec.ideal)
    payload_kg: float = 0.0
    settle: float = 5.0
    limits: bool = True
    start: str = "paper"
    ramp_time: float = 3.0
    plant: str = "rolling"
    slip_stiffness: float = 1e5

    def __post_init__(self) -> None:
        as_positive(self.duration, "duration")
        as_positive(self.dt, "dt")
        as_positive(self.Ts, "Ts")
        as_positive(self.payload_kg, "payload_kg", allow_zero=True)
        as_positive(self.ramp_time, "ramp_time")
        if self.start not in STARTS:
            raise InvalidInputError(f"start = {self.start!r}, expected one of {', '.join(STARTS)}")
        if self.plant not in PLANTS:
            raise InvalidInputError(f"plant = {self.plant!r}, expected one of {', '.join(PLANTS)}")
        as_positive(self.slip_stiffness, "slip_stiffness")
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
    "pd": lambda robot, ref, g, Ts: DecentralisedPD(robot, ref, Kp=[2, 2, 0.0, 2, 2], Kv=[5.0, 5.0, 2.0, 0.5]),
}

#: The laws whose margins ``mm-pin margins`` and :func:`mm_pin.stability.margins_table` report by default.
MARGIN_LAWS: tuple[str, ...] = ("rac", "rac-afc", "rac-piafc", "computed-torque")

#: What names a law: a name of :data:`CONTROLLERS`, ``"path/to/file.py:Name"``, ``"package.module:Name"``,
#: a factory ``(robot, reference, gains, Ts) -> Law`` (a Law class with that constructor is one), or an instance.
LawChoice = str | ControllerFactory | Controller


def _named(controller: Controller, name: str) -> Controller:
    controller.name = name
    return controller


def load_object(spec: str) -> Any:
    """The object ``Name`` of ``"path/to/file.py:Name"`` or ``"package.module:Name"``.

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
        key = "mm_pin_user_" + hashlib.sha1(str(path).encode()).hexdigest()[:12] + "_" + path.stem.replace("-", "_")
        module = sys.modules.get(key)
        if module is None or getattr(module, "__file__", None) != str(path):
            loader_spec = importlib.util.spec_from_file_location(key, path)
            if loader_spec is None or loader_spec.loader is None:
                raise InvalidInputError(f"controller {spec!r}: {str(path)!r} is not a Python file")
            module = importlib.util.module_from_spec(loader_spec)
            sys.modules[key] = module  # numba's cache and pickling find the module by this name
            try:
                loader_spec.loader.exec_module(module)
            except BaseException as exc:
                del sys.modules[key]
                if not isinstance(exc, Exception):
                    raise
                raise InvalidInputError(f"controller {spec!r}: importing {str(path)!r} failed: {exc!r}") from exc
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
