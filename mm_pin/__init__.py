"""mm_pin: an exact Pinocchio model of a nonholonomic mobile manipulator and its control.

``import mm_pin as mp`` gives what a script needs: the robot and its layout, the plants,
the simulator and its result, the comparison, the control laws and their protocol (to
write your own), the references, disturbances and sensors, and the stability analysis.

Each name is imported on first use (PEP 562), so that ``import mm_pin`` and a command that
needs no linear analysis do not pay for python-control and scipy.signal.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names as the type checker and the editor see them
    from mm_pin.disturbances import ConstantLoad, Disturbance, Impact, NoDisturbance, Vibration
    from mm_pin.errors import MMPinError
    from mm_pin.experiments.compare import ComparisonTable, compare, run_one
    from mm_pin.experiments.margins import margins_table
    from mm_pin.experiments.scenarios import (
        CONTROLLERS,
        PAPER_GAINS,
        PAPER_SCENARIOS,
        TUNED_GAINS,
        GainSet,
        Scenario,
        default_gains,
        paper_initial_state,
        paper_reference,
        task_reference,
    )
    from mm_pin.laws import (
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
        afc_estimate_entry,
        afc_torque,
        afc_torque_entry,
        jitable,
        matmul,
        matvec,
        resolved_acceleration,
        resolved_acceleration_into,
        saturate,
        saturated,
        solve_linear,
        task_error,
        task_error_into,
        weighted_resolution,
        weighted_resolution_into,
        wrap_angle,
    )
    from mm_pin.model.layout import ArmJoint, Layout, TaskSpec
    from mm_pin.model.payload import with_payload
    from mm_pin.model.robot import MobileManipulator
    from mm_pin.plants.rolling import RollingPlant
    from mm_pin.plants.slip import SlipModel, SlipPlant
    from mm_pin.references import CircleReference, LineReference, PointToPointReference, TaskReference
    from mm_pin.sensors import ActuatorSensors, IdealSensors, Measurement, SensorSpec
    from mm_pin.sim.result import SimResult
    from mm_pin.sim.simulator import Bounds, Simulator
    from mm_pin.stability import (  # type: ignore[no-redef]  # linearise: the function, not its submodule
        analyse,
        closed_loop,
        linear_plant,
        linearise,
        margins_along,
        operating_point,
    )

#: Where each public name lives: module -> names.
_EXPORTS: dict[str, tuple[str, ...]] = {
    "mm_pin.disturbances": (
        "ConstantLoad",
        "Disturbance",
        "Impact",
        "NoDisturbance",
        "Vibration",
    ),
    "mm_pin.errors": ("MMPinError",),
    "mm_pin.experiments.compare": (
        "ComparisonTable",
        "compare",
        "run_one",
    ),
    "mm_pin.experiments.margins": ("margins_table",),
    "mm_pin.experiments.scenarios": (
        "CONTROLLERS",
        "PAPER_GAINS",
        "PAPER_SCENARIOS",
        "TUNED_GAINS",
        "GainSet",
        "Scenario",
        "default_gains",
        "paper_initial_state",
        "paper_reference",
        "task_reference",
    ),
    "mm_pin.laws": (
        "MODEL_QUANTITIES",
        "RAC",
        "RACAFC",
        "RACPIAFC",
        "ComputedTorque",
        "Controller",
        "DecentralisedPD",
        "FunctionController",
        "Law",
        "LawSpec",
        "RACGains",
        "ZeroTorque",
        "afc_estimate",
        "afc_estimate_entry",
        "afc_torque",
        "afc_torque_entry",
        "jitable",
        "matmul",
        "matvec",
        "resolved_acceleration",
        "resolved_acceleration_into",
        "saturate",
        "saturated",
        "solve_linear",
        "task_error",
        "task_error_into",
        "weighted_resolution",
        "weighted_resolution_into",
        "wrap_angle",
    ),
    "mm_pin.model.layout": (
        "ArmJoint",
        "Layout",
        "TaskSpec",
    ),
    "mm_pin.model.payload": ("with_payload",),
    "mm_pin.model.robot": ("MobileManipulator",),
    "mm_pin.plants.rolling": ("RollingPlant",),
    "mm_pin.plants.slip": (
        "SlipModel",
        "SlipPlant",
    ),
    "mm_pin.references": (
        "CircleReference",
        "LineReference",
        "PointToPointReference",
        "TaskReference",
    ),
    "mm_pin.sensors": (
        "ActuatorSensors",
        "IdealSensors",
        "Measurement",
        "SensorSpec",
    ),
    "mm_pin.sim.result": ("SimResult",),
    "mm_pin.sim.simulator": (
        "Bounds",
        "Simulator",
    ),
    "mm_pin.stability": (
        "analyse",
        "closed_loop",
        "linear_plant",
        "linearise",
        "margins_along",
        "operating_point",
    ),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}


#: The subpackages and modules ``mm_pin.<name>`` gives on first use, as the eager imports did.
_SUBMODULES = frozenset(
    {"cli", "design", "disturbances", "errors", "experiments", "files", "laws", "model", "plants", "references",
     "sensors", "sim", "stability", "system", "validation", "viz"}
)  # fmt: skip


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None and name in _SUBMODULES:
        return importlib.import_module(f"mm_pin.{name}")
    if module is None:
        raise AttributeError(f"module 'mm_pin' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once imported, a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_MODULE_OF) | _SUBMODULES)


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
    "ArmJoint",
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
    "Layout",
    "LineReference",
    "MMPinError",
    "Measurement",
    "MobileManipulator",
    "NoDisturbance",
    "PointToPointReference",
    "RACGains",
    "RollingPlant",
    "Scenario",
    "SensorSpec",
    "SimResult",
    "Simulator",
    "SlipModel",
    "SlipPlant",
    "TaskReference",
    "TaskSpec",
    "Vibration",
    "ZeroTorque",
    "afc_estimate",
    "afc_estimate_entry",
    "afc_torque",
    "afc_torque_entry",
    "analyse",
    "closed_loop",
    "compare",
    "default_gains",
    "jitable",
    "linear_plant",
    "linearise",
    "margins_along",
    "margins_table",
    "matmul",
    "matvec",
    "operating_point",
    "paper_initial_state",
    "paper_reference",
    "resolved_acceleration",
    "resolved_acceleration_into",
    "run_one",
    "saturate",
    "saturated",
    "solve_linear",
    "task_error",
    "task_error_into",
    "task_reference",
    "weighted_resolution",
    "weighted_resolution_into",
    "with_payload",
    "wrap_angle",
]
