"""Disturbances: additive torques (vibration, impact, constant load, sums) and a payload."""

from mm_pin.disturbances.base import (
    PAPER_ACTUATORS,
    PAPER_ORDER,
    Disturbance,
    NoDisturbance,
    SumOfDisturbances,
    carried,
    from_paper_order,
)
from mm_pin.disturbances.constant import ConstantLoad
from mm_pin.disturbances.impact import Impact
from mm_pin.disturbances.vibration import Vibration
from mm_pin.model.payload import with_inertia_scale, with_payload

__all__ = [
    "PAPER_ACTUATORS",
    "PAPER_ORDER",
    "ConstantLoad",
    "Disturbance",
    "Impact",
    "NoDisturbance",
    "SumOfDisturbances",
    "Vibration",
    "carried",
    "from_paper_order",
    "with_inertia_scale",
    "with_payload",
]
