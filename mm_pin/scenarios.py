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

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mm_pin._validation import FloatArray, as_positive
from mm_pin.controllers import RAC, RACAFC, RACPIAFC, ComputedTorque, Controller, DecentralisedPD, RACGains
from mm_pin.controllers.rac import check_gain_vector
from mm_pin.disturbances import Disturbance, Impact, NoDisturbance, Vibration, from_paper_order
from mm_pin.errors import InvalidInputError
from mm_pin.references import CircleReference, TaskReference
from mm_pin.robot import ACTUATOR_NAMES, MobileManipulator
from mm_pin.sensors import SensorSpec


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
    """

    rac: RACGains
    IN: FloatArray
    IN_P: FloatArray
    IN_I: FloatArray
    name: str = "custom"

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
    """

    name: str
    disturbance: Disturbance = field(default_factory=NoDisturbance)
    duration: float = 15.0
    dt: float = 1e-3
    Ts: float = 1e-3
    sensors: SensorSpec = field(default_factory=SensorSpec.ideal)
    payload_kg: float = 0.0
    settle: float = 5.0

    def __post_init__(self) -> None:
        as_positive(self.duration, "duration")
        as_positive(self.dt, "dt")
        as_positive(self.Ts, "Ts")
        as_positive(self.payload_kg, "payload_kg", allow_zero=True)
        if self.settle >= self.duration:
            raise InvalidInputError(f"settle = {self.settle} s must be shorter than duration = {self.duration} s")


PAPER_SCENARIOS: dict[str, Scenario] = {
    "none": Scenario("none"),
    "vibration": Scenario("vibration", Vibration.paper()),
    "impact": Scenario("impact", Impact.paper()),
}

ControllerFactory = Callable[[MobileManipulator, TaskReference, GainSet, float], Controller]

CONTROLLERS: dict[str, ControllerFactory] = {
    "rac": lambda robot, ref, g, Ts: RAC(robot, ref, g.rac, g.IN),
    "rac-afc": lambda robot, ref, g, Ts: RACAFC(robot, ref, g.rac, g.IN),
    "rac-piafc": lambda robot, ref, g, Ts: RACPIAFC(robot, ref, g.rac, g.IN_P, g.IN_I, Ts),
    "computed-torque": lambda robot, ref, g, Ts: ComputedTorque(robot, ref, g.rac),
    "computed-torque-120": lambda robot, ref, g, Ts: _named(
        ComputedTorque(robot, ref, g.rac, 1.2), "computed-torque-120"
    ),
    "pd": lambda robot, ref, g, Ts: DecentralisedPD(robot, ref, Kp=[2, 2, 0.0, 2, 2], Kv=[5.0, 5.0, 2.0, 0.5]),
}


def _named(controller: Controller, name: str) -> Controller:
    controller.name = name
    return controller


def make_controller(
    name: str, robot: MobileManipulator, reference: TaskReference, gains: GainSet, Ts: float
) -> Controller:
    """Build a controller by its name (``CONTROLLERS``'s keys).

    ``computed-torque-120`` uses a model 20 % too heavy (every inertia x 1.2).
    """
    if name not in CONTROLLERS:
        raise InvalidInputError(f"unknown controller {name!r}; choose from {sorted(CONTROLLERS)}")
    return CONTROLLERS[name](robot, reference, gains, Ts)
