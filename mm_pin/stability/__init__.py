"""Linearised closed loops (any law of the law protocol) and their margins, on python-control."""

from __future__ import annotations

from mm_pin.laws.protocol import Law
from mm_pin.model.robot import MobileManipulator
from mm_pin.sensors import SensorSpec
from mm_pin.stability.along import MarginsAt, margins_along
from mm_pin.stability.linearise import (
    ClosedLoopModel,
    LinearPlant,
    OperatingPoint,
    closed_loop,
    law_jacobians,
    linear_plant,
    operating_point,
)
from mm_pin.stability.margins import StabilityReport, analyse, margins_markdown


def linearise(
    robot: MobileManipulator,
    law: Law,
    *,
    Ts: float | None = None,
    sensors: SensorSpec | None = None,
    elbow: int = 1,
) -> ClosedLoopModel:
    """The sampled closed loop of ``law`` on ``robot``, linearised at its equilibrium on the law's reference.

    ``operating_point`` + ``linear_plant`` + ``closed_loop`` in one call; ``analyse`` of the
    result gives every margin. ``elbow`` (1 or -1, the sign of theta_2) picks the arm's
    branch where the equilibrium is sought.
    """
    point = operating_point(robot, None, law, elbow=elbow)
    return closed_loop(linear_plant(robot, point), law, Ts=Ts, sensors=sensors)


__all__ = [
    "ClosedLoopModel",
    "LinearPlant",
    "MarginsAt",
    "OperatingPoint",
    "StabilityReport",
    "analyse",
    "closed_loop",
    "law_jacobians",
    "linear_plant",
    "linearise",
    "margins_along",
    "margins_markdown",
    "operating_point",
]
