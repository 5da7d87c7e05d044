"""mm_pin: an exact Pinocchio model of a nonholonomic mobile manipulator and its control.

``import mm_pin as mp`` gives what a script needs: the robot, the simulator and its
result, the comparison, the control laws and their protocol (to write your own), the
references, disturbances and sensors, and the stability analysis.
"""

from mm_pin.compare import ComparisonTable, compare, run_one
from mm_pin.controllers import (
    MODEL_QUANTITIES,
    RAC,
    RACAFC,
    RACPIAFC,
    ComputedTorque,
    Controller,
    DecentralisedPD,
    FunctionController,
    Law,
    LawSpec,
    RACGains,
    ZeroTorque,
    afc_estimate,
    afc_torque,
    jitable,
    reduced_bias,
    reduced_inertia,
    resolved_acceleration,
    saturate,
    task_bias,
    task_jacobian,
    task_position,
    weighted_resolution,
    wrap_angle,
)
from mm_pin.disturbances import ConstantLoad, Disturbance, Impact, NoDisturbance, Vibration, with_payload
from mm_pin.errors import MMPinError
from mm_pin.references import CircleReference, LineReference, PointToPointReference, TaskReference
from mm_pin.robot import MobileManipulator
from mm_pin.scenarios import (
    CONTROLLERS,
    PAPER_GAINS,
    PAPER_SCENARIOS,
    TUNED_GAINS,
    GainSet,
    Scenario,
    paper_initial_state,
    paper_reference,
)
from mm_pin.sensors import ActuatorSensors, IdealSensors, Measurement, SensorSpec
from mm_pin.simulator import Bounds, SimResult, Simulator
from mm_pin.stability import analyse, closed_loop, linear_plant, linearise, margins_table, operating_point

__all__ = [
    "CONTROLLERS",
    "MODEL_QUANTITIES",
    "PAPER_GAINS",
    "PAPER_SCENARIOS",
    "RAC",
    "RACAFC",
    "RACPIAFC",
    "TUNED_GAINS",
    "ActuatorSensors",
    "Bounds",
    "CircleReference",
    "ComparisonTable",
    "ComputedTorque",
    "ConstantLoad",
    "Controller",
    "DecentralisedPD",
    "Disturbance",
    "FunctionController",
    "GainSet",
    "IdealSensors",
    "Impact",
    "Law",
    "LawSpec",
    "LineReference",
    "MMPinError",
    "Measurement",
    "MobileManipulator",
    "NoDisturbance",
    "PointToPointReference",
    "RACGains",
    "Scenario",
    "SensorSpec",
    "SimResult",
    "Simulator",
    "TaskReference",
    "Vibration",
    "ZeroTorque",
    "afc_estimate",
    "afc_torque",
    "analyse",
    "closed_loop",
    "compare",
    "jitable",
    "linear_plant",
    "linearise",
    "margins_table",
    "operating_point",
    "paper_initial_state",
    "paper_reference",
    "reduced_bias",
    "reduced_inertia",
    "resolved_acceleration",
    "run_one",
    "saturate",
    "task_bias",
    "task_jacobian",
    "task_position",
    "weighted_resolution",
    "with_payload",
    "wrap_angle",
]
