"""Controllers: one interface (:class:`Controller`), one family member per file."""

from mm_pin.controllers.afc import RACAFC, RACPIAFC
from mm_pin.controllers.base import Controller, FunctionController, ZeroTorque
from mm_pin.controllers.computed_torque import ComputedTorque
from mm_pin.controllers.pd import DecentralisedPD
from mm_pin.controllers.rac import RAC, RACGains, ResolvedAcceleration

__all__ = [
    "RAC",
    "RACAFC",
    "RACPIAFC",
    "ComputedTorque",
    "Controller",
    "DecentralisedPD",
    "FunctionController",
    "RACGains",
    "ResolvedAcceleration",
    "ZeroTorque",
]
