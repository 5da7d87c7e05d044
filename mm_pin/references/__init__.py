"""Task references: one per file, all giving position, velocity and acceleration."""

from mm_pin.references.base import TaskReference, TaskSample
from mm_pin.references.circle import CircleReference
from mm_pin.references.line import LineReference
from mm_pin.references.point_to_point import PointToPointReference

__all__ = ["CircleReference", "LineReference", "PointToPointReference", "TaskReference", "TaskSample"]
