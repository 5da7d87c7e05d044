"""Control laws: one protocol (:class:`Law`), one family member per file.

The package's five laws are written through the same public extension point a user has:
a pure ``step`` on named views of flat arrays, sized by the robot's layout, plus
declarations (:mod:`mm_pin.laws.protocol`). The older interface, :class:`Controller` with
``compute(t, y)``, keeps working (on the Python loop).
"""

from mm_pin.laws.afc import RACAFC, RACPIAFC, afc_estimate, afc_estimate_entry, afc_torque, afc_torque_entry
from mm_pin.laws.computed_torque import ComputedTorque
from mm_pin.laws.controller import Controller, FunctionController, ZeroTorque
from mm_pin.laws.linalg import (
    jitable,
    matmul,
    matvec,
    saturated,
    solve_linear,
    weighted_resolution_into,
    wrap_angle,
)
from mm_pin.laws.pd import DecentralisedPD
from mm_pin.laws.protocol import MODEL_QUANTITIES, Law, LawSpec
from mm_pin.laws.rac import (
    RAC,
    RACGains,
    RACLaw,
    ResolvedAcceleration,
    resolved_acceleration,
    resolved_acceleration_into,
    saturate,
    task_error,
    task_error_into,
    weighted_resolution,
)

__all__ = [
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
    "RACLaw",
    "ResolvedAcceleration",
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
]
