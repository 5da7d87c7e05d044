"""The robot's layout: its wheels, its arm, its task, and every size and name that follows from them.

A :class:`Layout` is read from the model once (:attr:`mm_pin.model.robot.MobileManipulator.layout`)
and sizes everything downstream: laws, plants, sensors, loops, linearisations, designs and
figures. Nothing else in the package holds a robot's size. It is plain data (no Pinocchio
object), frozen and hashable, so that a compiled law can be cached per layout.

Coordinates, for an arm of ``n_arm`` joints (revolute or prismatic, from the base to the
end effector):

* physical configuration ``q`` (``nq = 5 + n_arm``): ``(x, y, phi, theta_L, theta_R)`` of the
  platform and its wheels, then one coordinate per arm joint (``theta_i`` in [rad] for a
  revolute joint, ``d_i`` in [m] for a prismatic one);
* generalized velocity ``v`` (``nv = 5 + n_arm``): ``(v_x, v_y, omega)`` of the platform in its
  own frame, the wheel rates, the arm joint rates;
* reduced velocity ``nu`` (``n = 2 + n_arm``, one per actuator): the two wheel rates, then
  the arm joint rates, with ``v = S nu``. This is the package's single actuator order
  (``nu``, ``tau``, ``tau_d``, IN, every per-actuator vector).

The task vector (:class:`TaskSpec`) holds named rows: the platform point F (``x_F``,
``y_F``: the first arm joint's origin in the world plane), the heading ``phi``, the end
effector E (``x_E``, ``y_E``, and ``z_E`` for a spatial arm), and optionally arm joint
coordinates as posture rows (for an arm with more joints than E has coordinates).

The law protocol's flat arrays (:mod:`mm_pin.laws.protocol`) are laid out by the layout too:
the measurement ``y = (q, nu, nu_dot, tau)``, the model quantities ``mq = (task position,
J (n_task x n, row-major), J_dot nu, M_r (n x n, row-major), h_r)`` and the reference sample
``ref = (position, velocity, acceleration)`` of the task. For the packaged robot (a two-joint
planar arm) these are 19, 50 and 15 values.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

from mm_pin.errors import InvalidInputError

#: The kinds of arm joint a layout holds.
JOINT_KINDS: tuple[str, ...] = ("revolute", "prismatic")
#: The task rows of points and angles (posture rows are named after the arm's coordinates).
POINT_ROWS: tuple[str, ...] = ("x_F", "y_F", "phi", "x_E", "y_E", "z_E")
#: The task rows that are angles (their errors are wrapped to [-pi, pi)).
ANGLE_ROWS: frozenset[str] = frozenset({"phi"})
#: The platform's coordinates, in order, and its velocity coordinates.
PLATFORM_Q: tuple[str, ...] = ("x", "y", "phi", "theta_L", "theta_R")
PLATFORM_V: tuple[str, ...] = ("v_x", "v_y", "omega", "dtheta_L", "dtheta_R")
#: The wheels' actuator names (left, right).
WHEEL_ACTUATORS: tuple[str, str] = ("wheel_left", "wheel_right")


@dataclass(frozen=True)
class ArmJoint:
    """One actuated arm joint.

    Attributes
    ----------
    name : str
        The URDF joint's name; it is also the actuator's name.
    kind : {"revolute", "prismatic"}
        Its motion: a rotation [rad] or a translation [m].
    """

    name: str
    kind: str = "revolute"

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InvalidInputError(f"arm joint name {self.name!r}, expected a non-empty string")
        if self.kind not in JOINT_KINDS:
            raise InvalidInputError(f"arm joint {self.name!r}: kind {self.kind!r}, expected one of {JOINT_KINDS}")


@dataclass(frozen=True)
class TaskSpec:
    """Which points and angles the task vector holds, in order.

    Attributes
    ----------
    rows : tuple of str
        Row names: any of :data:`POINT_ROWS`, and posture rows named after arm coordinates
        (``theta_3``, ``d_2``, ...). Each name at most once.
    """

    rows: tuple[str, ...]

    def __post_init__(self) -> None:
        rows = tuple(self.rows)
        if not rows:
            raise InvalidInputError("a task needs at least one row")
        if len(set(rows)) != len(rows):
            raise InvalidInputError(f"task rows {list(rows)} repeat a name")
        object.__setattr__(self, "rows", rows)

    @classmethod
    def planar(cls) -> TaskSpec:
        """The paper's task (eqs. 12-16): ``(x_F, y_F, phi, x_E, y_E)``."""
        return cls(("x_F", "y_F", "phi", "x_E", "y_E"))

    @property
    def size(self) -> int:
        return len(self.rows)

    def index(self, row: str) -> int:
        """Position of ``row`` in the task vector."""
        try:
            return self.rows.index(row)
        except ValueError:
            raise InvalidInputError(f"task row {row!r} is not in the task {list(self.rows)}") from None

    @property
    def angles(self) -> tuple[bool, ...]:
        """Per row, whether it is an angle whose error wraps to [-pi, pi) (the heading)."""
        return tuple(r in ANGLE_ROWS for r in self.rows)


def _coordinate_name(i: int, joint: ArmJoint) -> str:
    return f"theta_{i + 1}" if joint.kind == "revolute" else f"d_{i + 1}"


@dataclass(frozen=True)
class Layout:
    """A wheel pair and an arm: the sizes and names of every vector of the package (module docstring).

    Attributes
    ----------
    arm : tuple of ArmJoint
        The arm's actuated joints, base to end effector (at least one).
    task : TaskSpec
        The task vector's rows.
    wheels : tuple of str
        The URDF names of the left and right wheel joints.
    """

    arm: tuple[ArmJoint, ...]
    task: TaskSpec = field(default_factory=TaskSpec.planar)
    wheels: tuple[str, str] = ("wheel_left_joint", "wheel_right_joint")

    def __post_init__(self) -> None:
        arm = tuple(self.arm)
        if not arm or not all(isinstance(j, ArmJoint) for j in arm):
            raise InvalidInputError(f"arm = {arm!r}, expected at least one ArmJoint")
        names = [j.name for j in arm]
        if len(set(names)) != len(names) or set(names) & set(self.wheels):
            raise InvalidInputError(f"arm joints {names} and wheels {list(self.wheels)} must have distinct names")
        object.__setattr__(self, "arm", arm)
        object.__setattr__(self, "wheels", tuple(self.wheels))
        coordinates = set(self.arm_coordinates)
        for row in self.task.rows:
            if row not in POINT_ROWS and row not in coordinates:
                raise InvalidInputError(
                    f"task row {row!r} is neither a point or angle ({', '.join(POINT_ROWS)}) "
                    f"nor an arm coordinate ({', '.join(self.arm_coordinates)})"
                )

    # ------------------------------------------------------------------ sizes
    @property
    def n_arm(self) -> int:
        """Arm joints."""
        return len(self.arm)

    @property
    def n(self) -> int:
        """Actuators, and the size of ``nu``: two wheels and the arm joints."""
        return 2 + len(self.arm)

    @property
    def nq(self) -> int:
        """Physical configuration coordinates."""
        return 5 + len(self.arm)

    @property
    def nv(self) -> int:
        """Generalized velocity coordinates."""
        return 5 + len(self.arm)

    @property
    def arm_q(self) -> slice:
        """Where the arm's coordinates lie in ``q`` (and its joint rates in ``v``): after the platform's five."""
        return slice(len(PLATFORM_Q), len(PLATFORM_Q) + len(self.arm))

    @property
    def n_task(self) -> int:
        """Task rows."""
        return self.task.size

    # ------------------------------------------------------------------ names
    @property
    def arm_coordinates(self) -> tuple[str, ...]:
        """The arm's coordinates in ``q``: ``theta_i`` (revolute) or ``d_i`` (prismatic), i from 1."""
        return tuple(_coordinate_name(i, j) for i, j in enumerate(self.arm))

    @property
    def q_names(self) -> tuple[str, ...]:
        return (*PLATFORM_Q, *self.arm_coordinates)

    @property
    def v_names(self) -> tuple[str, ...]:
        return (*PLATFORM_V, *(f"d{c}" for c in self.arm_coordinates))

    @property
    def actuator_names(self) -> tuple[str, ...]:
        """``wheel_left``, ``wheel_right``, then the arm joints' URDF names."""
        return (*WHEEL_ACTUATORS, *(j.name for j in self.arm))

    @property
    def actuated_joints(self) -> tuple[str, ...]:
        """The URDF joints of the actuators, in actuator order."""
        return (*self.wheels, *(j.name for j in self.arm))

    @property
    def task_names(self) -> tuple[str, ...]:
        return self.task.rows

    # ------------------------------------------------------------------ the law protocol's arrays
    @property
    def y_sizes(self) -> dict[str, int]:
        """Blocks of the measurement ``y``: q, nu, nu_dot, tau."""
        return {"q": self.nq, "nu": self.n, "nu_dot": self.n, "tau": self.n}

    @property
    def mq_shapes(self) -> dict[str, tuple[int, ...]]:
        """Blocks of the model quantities ``mq`` and their shapes (matrices row-major)."""
        n, t = self.n, self.n_task
        return {"task_position": (t,), "J": (t, n), "Jdot_nu": (t,), "M_r": (n, n), "h_r": (n,)}

    @property
    def ref_sizes(self) -> dict[str, int]:
        """Blocks of the reference sample ``ref``: position, velocity, acceleration of the task."""
        t = self.n_task
        return {"position": t, "velocity": t, "acceleration": t}

    @cached_property
    def y_size(self) -> int:
        return sum(self.y_sizes.values())

    @cached_property
    def mq_size(self) -> int:
        return sum(_count(s) for s in self.mq_shapes.values())

    @cached_property
    def ref_size(self) -> int:
        return sum(self.ref_sizes.values())

    def y_slice(self, block: str) -> slice:
        return self._y_slices[block]

    def mq_slice(self, block: str) -> slice:
        return self._mq_slices[block]

    def ref_slice(self, block: str) -> slice:
        return self._ref_slices[block]

    @cached_property
    def mq_blocks(self) -> tuple[tuple[str, slice, tuple[int, ...]], ...]:
        """(name, slice, shape) of each block of ``mq``, in order (computed once per layout)."""
        shapes = self.mq_shapes
        return tuple((k, self.mq_slice(k), shapes[k]) for k in shapes)

    # Computed once per layout (the Python loop names its views at every sample).
    @cached_property
    def _y_slices(self) -> dict[str, slice]:
        return _slices(self.y_sizes)

    @cached_property
    def _mq_slices(self) -> dict[str, slice]:
        return _slices({k: _count(s) for k, s in self.mq_shapes.items()})

    @cached_property
    def _ref_slices(self) -> dict[str, slice]:
        return _slices(self.ref_sizes)

    # ------------------------------------------------------------------ sizes by kind
    def size_of(self, kind: int | str) -> int:
        """A block's size, given as a number or by kind: ``"actuator"`` (n), ``"task"``, ``"joint"``, ``"wheel"``."""
        if isinstance(kind, bool):
            raise InvalidInputError(f"size {kind!r}, expected an integer or one of {', '.join(SIZE_KINDS)}")
        if isinstance(kind, int):
            if kind < 1:
                raise InvalidInputError(f"size {kind!r}, expected an integer >= 1")
            return kind
        sizes = {"actuator": self.n, "task": self.n_task, "joint": self.n_arm, "wheel": 2}
        if kind not in sizes:
            raise InvalidInputError(f"size {kind!r}, expected an integer or one of {', '.join(SIZE_KINDS)}")
        return sizes[kind]

    def labels_of(self, kind: int | str) -> tuple[str, ...]:
        """The entries' labels of a block of that kind (actuator names, task rows, ...; indices for a number)."""
        if kind == "actuator":
            return self.actuator_names
        if kind == "task":
            return self.task_names
        if kind == "joint":
            return tuple(j.name for j in self.arm)
        if kind == "wheel":
            return WHEEL_ACTUATORS
        return tuple(str(i) for i in range(self.size_of(kind)))

    @property
    def digest(self) -> str:
        """A short stable digest of the layout (the compiled laws' cache key)."""
        text = repr((self.wheels, [(j.name, j.kind) for j in self.arm], self.task.rows))
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def describe(self) -> str:
        """One line: the arm and the task."""
        joints = ", ".join(f"{j.name} ({j.kind})" for j in self.arm)
        return f"{self.n} actuators (2 wheels; arm {joints}); task ({', '.join(self.task.rows)})"


#: The kinds a size may be given by.
SIZE_KINDS: tuple[str, ...] = ("actuator", "task", "joint", "wheel")


def _count(shape: Sequence[int]) -> int:
    out = 1
    for s in shape:
        out *= s
    return out


def _slices(sizes: dict[str, int]) -> dict[str, slice]:
    out, start = {}, 0
    for name, size in sizes.items():
        out[name] = slice(start, start + size)
        start += size
    return out
