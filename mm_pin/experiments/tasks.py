"""Tasks for any robot: where it starts, and the reference it follows from there.

The paper's task (F on a 10 m circle with a heading reference that no platform can
follow, the tip 0.14 m off at the start: :func:`mm_pin.experiments.scenarios.paper_initial_state`)
is written for its own two-link arm. :class:`CircleTask` is the same experiment made
realisable for any arm:

* G drives counter-clockwise on a circle of ``radius`` about the origin at ``speed``, its
  heading along the circle (what the rolling constraint allows: G's velocity is along
  the heading);
* E is held fixed relative to the platform, at ``tip`` = (forward, left, height above
  the ground) in the platform frame, the arm's posture from inverse kinematics
  (:func:`mm_pin.model.inverse_kinematics.arm_for_tip`, redundancy resolved towards
  ``posture``, within the joint limits);
* the robot starts on the circle at rest, at (radius, 0) with heading pi/2; the reference
  is the whole task rotating rigidly about the origin at ``speed / radius``
  (:meth:`CircleReference.through`), entered from rest over the scenario's ``ramp_time``
  (:class:`RampedReference`, a pure time warp here: the start lies on the path).

Every row of that reference is consistent with the others and with rolling: a perfect
controller follows it exactly, so what a run measures is the controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mm_pin.errors import InvalidInputError
from mm_pin.model.inverse_kinematics import arm_for_tip
from mm_pin.model.robot import MobileManipulator
from mm_pin.references import CircleReference, PointToPointReference, TaskReference
from mm_pin.references.ramped import RampedReference
from mm_pin.validation import FloatArray, as_positive, as_vector

__all__ = ["CircleTask"]


@dataclass(frozen=True)
class CircleTask:
    """G on a circle about the origin, heading along it, E fixed relative to the platform (module docstring).

    Attributes
    ----------
    radius : float
        Radius of G's circle in [m], > 0.
    speed : float
        G's speed along it in [m/s], > 0 (counter-clockwise).
    tip : tuple of float, optional
        E in the platform frame: (forward, left, height above the ground) in [m]; for an arm
        that moves E in the plane, (forward, left) (its height is the arm's own). None: where
        the arm's :attr:`posture` puts it.
    posture : tuple of float, optional
        The arm posture (n_arm,) in [rad] or [m] that the inverse kinematics stays nearest to
        (default :meth:`MobileManipulator.home_posture`).
    """

    radius: float = 10.0
    speed: float = 0.2
    tip: tuple[float, ...] | None = None
    posture: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        as_positive(self.radius, "CircleTask.radius")
        as_positive(self.speed, "CircleTask.speed")
        if self.tip is not None:
            size = np.size(self.tip)
            if size not in (2, 3):
                raise InvalidInputError(
                    f"CircleTask.tip = {self.tip!r}, expected (forward, left, height) or (forward, left) in m"
                )
            object.__setattr__(self, "tip", tuple(float(v) for v in as_vector(self.tip, size, "CircleTask.tip")))
        if self.posture is not None:
            posture = as_vector(self.posture, np.size(self.posture), "CircleTask.posture")
            object.__setattr__(self, "posture", tuple(float(v) for v in posture))

    @property
    def pose(self) -> tuple[float, float, float]:
        """The platform's start ``(x_G, y_G, phi)``: on the circle at (radius, 0), heading along it."""
        return (self.radius, 0.0, 0.5 * np.pi)

    def start(self, robot: MobileManipulator) -> tuple[FloatArray, FloatArray]:
        """The initial state ``(q0, nu0)``: on the circle, at rest, E at :attr:`tip`."""
        layout = robot.layout
        missing = [r for r in ("x_F", "y_F", "phi", "x_E", "y_E") if r not in layout.task_names]
        if missing:
            raise InvalidInputError(
                f"CircleTask needs the task rows x_F, y_F, phi, x_E, y_E; this robot's task "
                f"({', '.join(layout.task_names)}) lacks {', '.join(missing)}"
            )
        if self.tip is not None and len(self.tip) == 3 and "z_E" not in layout.task_names:
            raise InvalidInputError(
                f"CircleTask.tip = {list(self.tip)} gives a height, but this arm moves E in the plane (its height is "
                "its own): give tip = [forward, left]"
            )
        posture = None if self.posture is None else as_vector(self.posture, layout.n_arm, "CircleTask.posture")
        x_G, y_G, phi = self.pose
        if self.tip is None:
            theta = robot.home_posture() if posture is None else posture
            q0 = np.concatenate(([x_G, y_G, phi, 0.0, 0.0], theta))
            robot.check_q(q0)
        else:
            c, s = np.cos(phi), np.sin(phi)
            forward, left = self.tip[0], self.tip[1]
            world = [x_G + c * forward - s * left, y_G + s * forward + c * left]
            if len(self.tip) == 3:
                world.append(self.tip[2] - robot.geometry.root_height)
            q0 = arm_for_tip(robot, self.pose, world, posture)
        return q0, np.zeros(layout.n)

    def circle(self, robot: MobileManipulator) -> CircleReference:
        """The steady task: the start's task position rotating rigidly about the origin (no ramp)."""
        return self._through(robot, robot.task_position(self.start(robot)[0]))

    def _through(self, robot: MobileManipulator, p0: FloatArray) -> CircleReference:
        """The task position ``p0`` rotating rigidly about the origin at speed / radius."""
        return CircleReference.through(robot.layout.task_names, p0, rate=self.speed / self.radius, name="circle task")

    def at_rest(self, robot: MobileManipulator) -> PointToPointReference:
        """The start held at rest (the operating point of the start's configuration)."""
        q0, _ = self.start(robot)
        p0 = robot.task_position(q0)
        return PointToPointReference(p0, p0, 1.0, name="task start, at rest", task_rows=robot.layout.task_names)

    def reference(self, robot: MobileManipulator, ramp_time: float) -> TaskReference:
        """:meth:`circle` entered from rest at the start over ``ramp_time`` [s]."""
        p0 = robot.task_position(self.start(robot)[0])  # one inverse kinematics solve
        return RampedReference(self._through(robot, p0), p0, ramp_time)
