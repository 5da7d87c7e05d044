"""What is what in a robot description: the wheels, the arm, the end effector, and the dimensions read from the URDF.

:func:`read_geometry` reads the wheel radius r, the half track b, the offset d of F and
the wheel axis signs, and whether the arm is planar; :func:`default_task` and
:func:`detect_layout` make the :class:`~mm_pin.model.layout.Layout` of a model whose joints
carry the packaged robot's names (``wheel_left_joint``, ``wheel_right_joint``,
``arm_joint_1``, ``arm_joint_2``, ...).
"""

from __future__ import annotations

import io
import itertools
import re
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import yourdfpy

from mm_pin.errors import InvalidInputError, URDFError
from mm_pin.model.layout import ArmJoint, Layout, TaskSpec
from mm_pin.validation import FloatArray

#: The URDF names the package looks for when none are given.
DEFAULT_WHEELS: tuple[str, str] = ("wheel_left_joint", "wheel_right_joint")
DEFAULT_END_EFFECTOR = "tip"
_BASE_FRAME = "base_link"
_ARM_JOINT = re.compile(r"arm_joint_(\d+)$")
#: Largest |R - I| entry accepted as "unrotated" for an arm joint origin.
_MOUNT_ROTATION_ATOL = 1e-9
#: Largest |axis - vertical| accepted for a joint of a planar arm.
_AXIS_ATOL = 1e-9


@dataclass(frozen=True)
class RobotGeometry:
    """Dimensions of the robot, read from its URDF.

    Attributes
    ----------
    r : float
        Wheel radius in [m] (radius of the wheel's collision cylinder).
    b : float
        Half track width in [m]: lateral distance from G to each wheel (the paper's b in
        eqs. 3-4).
    d : float
        Distance in [m] from G to F (the arm's first joint), along the platform's x axis.
    links : tuple of float
        For a planar arm whose joint origins all lie, unrotated, on the x axis of the
        previous link (the packaged robot's): the lengths in [m] from each arm joint to
        the next and from the last to the end effector E. Empty otherwise.
    wheel_sign : tuple of float
        +1 when a positive rate of that wheel joint drives the wheel forward, -1 when
        the joint axis points the other way (-y); order (left, right).
    planar : bool
        Every arm joint moves the end effector in the horizontal plane (vertical revolute
        axes, horizontal prismatic axes): the task then holds E's (x, y) only.
    """

    r: float
    b: float
    d: float
    links: tuple[float, ...] = ()
    wheel_sign: tuple[float, float] = (1.0, 1.0)
    planar: bool = True

    @property
    def l1(self) -> float:
        """Length of link 1 in [m] (the first of :attr:`links`)."""
        return self._link(0)

    @property
    def l2(self) -> float:
        """Length of link 2 in [m] (the second of :attr:`links`)."""
        return self._link(1)

    def _link(self, i: int) -> float:
        if len(self.links) <= i:
            raise InvalidInputError(
                f"the arm has no planar link {i + 1} on its x axes (links = {list(self.links)}): its lengths "
                "are not a chain of offsets; use the robot's kinematics (tip, task_position) instead"
            )
        return self.links[i]


@dataclass(frozen=True)
class RobotOptions:
    """What :meth:`MobileManipulator.from_urdf` was told: the names of the wheels, the arm and E.

    Kept with the robot so that a variant built from edited URDF text (a payload, scaled
    inertias) reads the same layout.
    """

    wheels: tuple[str, str] = DEFAULT_WHEELS
    arm: tuple[str, ...] | None = None
    end_effector: str = DEFAULT_END_EFFECTOR
    task: tuple[str, ...] | None = None


def default_task(n_arm: int, *, planar: bool) -> tuple[str, ...]:
    """The task rows for an arm of ``n_arm`` joints: F, the heading and E, and posture rows if E leaves it redundant.

    E is held in the plane (``x_E, y_E``) for a planar arm and in 3-D otherwise; an arm with
    more joints than E has coordinates also holds each arm coordinate as a posture row (so
    that the resolved acceleration is unique), weighted low by the built-in gains.
    """
    rows = ["x_F", "y_F", "phi", "x_E", "y_E"] + ([] if planar else ["z_E"])
    e_rows = 2 if planar else 3
    if n_arm > e_rows:
        layout = Layout(tuple(ArmJoint(f"j{i}") for i in range(n_arm)))
        rows += list(layout.arm_coordinates)
    return tuple(rows)


def detect_layout(model: pin.Model, source: str, *, planar: bool = True) -> Layout:
    """The layout of a model whose joints carry the packaged robot's names (``arm_joint_<k>``)."""
    arm = arm_by_name(model, source)
    kinds = [joint_kind(model, model.getJointId(a)) for a in arm]
    return Layout(
        tuple(ArmJoint(a, k) for a, k in zip(arm, kinds, strict=True)), TaskSpec(default_task(len(arm), planar=planar))
    )


def arm_by_name(model: pin.Model, source: str) -> tuple[str, ...]:
    """The joints ``arm_joint_1``, ``arm_joint_2``, ... of the model, in order (at least the first)."""
    found = {}
    for name in list(model.names)[1:]:
        match = _ARM_JOINT.match(name)
        if match:
            found[int(match.group(1))] = name
    arm = []
    k = 1
    while k in found:
        arm.append(found[k])
        k += 1
    if not arm:
        raise URDFError(
            f"{source}: joint(s) ['arm_joint_1'] not found; joints are {list(model.names)[1:]}; "
            "name the arm's joints with arm=[...]"
        )
    return tuple(arm)


def check_joints(model: pin.Model, source: str, wheels: tuple[str, str], arm: tuple[str, ...]) -> None:
    """Every named joint exists and every other movable joint is neither: say which."""
    names = list(model.names)[1:]
    missing = [n for n in (*wheels, *arm) if n not in names]
    if missing:
        raise URDFError(f"{source}: joint(s) {missing} not found; joints are {names}")
    others = [n for n in names[1:] if n not in (*wheels, *arm)]
    if others:
        raise URDFError(
            f"{source}: joint(s) {others} are neither the wheels {list(wheels)} nor the arm {list(arm)} (found by "
            "the names arm_joint_1, arm_joint_2, ..., or given as arm=[...]); expected every other joint to be fixed"
        )


def joint_kind(model: pin.Model, jid: int) -> str:
    """``"prismatic"`` for a prismatic joint, ``"revolute"`` otherwise (revolute, bounded or not)."""
    return (
        "prismatic"
        if "Prismatic" in model.joints[jid].shortname()
        or model.joints[jid].shortname()
        in (
            "JointModelPX",
            "JointModelPY",
            "JointModelPZ",
        )
        else "revolute"
    )


def read_geometry(
    xml: str, model: pin.Model, source: str, wheels: tuple[str, str], arm: tuple[str, ...], end_effector: str
) -> RobotGeometry:
    """Read r, b, d, the planar links and the wheel axis signs from the URDF (yourdfpy) and model.

    The wheels must sit on one axle: their joint axes along +/-y of base_link, at (0, +b)
    and (0, -b). d is F's offset along the platform's x axis (F on that axis). The arm is
    *planar* when every arm joint axis, carried to base_link through the fixed origins of
    the neutral configuration, is vertical (revolute) or horizontal (prismatic); its
    ``links`` are its chain of x offsets when every origin from F to E is unrotated and on
    the previous link's x axis (what the closed-form inverse kinematics needs).

    Raises
    ------
    URDFError
        yourdfpy cannot parse the text, a joint the package needs is missing, or a
        wheel or the arm's base joint is placed or oriented otherwise than assumed.
    """
    try:
        urdf = yourdfpy.URDF.load(io.BytesIO(xml.encode("utf-8")), build_scene_graph=False, load_meshes=False)
    except Exception as exc:  # yourdfpy raises a variety of parser errors
        raise URDFError(f"{source}: yourdfpy cannot parse the URDF ({exc})") from exc
    joints = urdf.joint_map
    for name in (*wheels, *arm):
        if name not in joints:
            raise URDFError(f"{source}: joint {name!r} not found; joints are {sorted(joints)}")
    if end_effector not in urdf.link_map:
        raise URDFError(
            f"{source}: link {end_effector!r} (the end effector) not found; links are {sorted(urdf.link_map)}"
        )

    radii = []
    for name in wheels:
        link_name = joints[name].child
        link = urdf.link_map.get(link_name)
        cylinders = [c.geometry.cylinder for c in (link.collisions if link else []) if c.geometry.cylinder is not None]
        if not cylinders:
            raise URDFError(
                f"{source}: link {link_name!r} needs a collision cylinder (its radius is the wheel radius r)"
            )
        radii.append(float(cylinders[0].radius))
    if abs(radii[0] - radii[1]) > 1e-12 or radii[0] <= 0:
        raise URDFError(f"{source}: wheel radii must be equal and positive, got {radii}")

    signs = []
    offsets = []
    for name in wheels:
        joint = joints[name]
        origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin)
        axis = origin[:3, :3] @ np.asarray(joint.axis, dtype=float)
        if not np.allclose(np.abs(axis), [0.0, 1.0, 0.0], atol=1e-9):
            raise URDFError(f"{source}: {name} axis in base_link is {axis.tolist()}, expected +/-y (the axle)")
        signs.append(float(np.sign(axis[1])))
        offsets.append(origin[:3, 3])
    (xl, yl, _), (xr, yr, _) = offsets
    if abs(xl) > 1e-12 or abs(xr) > 1e-12 or abs(yl + yr) > 1e-12 or yl <= 0:
        raise URDFError(
            f"{source}: wheels must sit at (0, +b) (left) and (0, -b) (right) of base_link (G), "
            f"got left {offsets[0].tolist()}, right {offsets[1].tolist()}"
        )

    # The arm: each joint's placement in base_link at the neutral configuration (yourdfpy's tree).
    chain = _arm_chain(joints, arm, end_effector, source)
    mount = _placement(chain[0])
    x, y, _ = mount[:3, 3]
    if abs(y) > 1e-12:
        raise URDFError(f"{source}: {arm[0]} origin must lie on the x axis of {_BASE_FRAME}, got ({x}, {y})")
    planar = True
    for name in arm:
        joint = joints[name]
        axis = _placement(chain[arm.index(name)])[:3, :3] @ np.asarray(joint.axis, dtype=float)
        vertical = np.allclose(np.abs(axis), [0.0, 0.0, 1.0], atol=_AXIS_ATOL)
        horizontal = abs(axis[2]) <= _AXIS_ATOL
        if not (vertical if joint.type in ("revolute", "continuous") else horizontal):
            planar = False
    links = _planar_links(chain, arm, joints) if planar else ()
    if planar and len(arm) == 2 and not links:
        _check_unrotated(chain, source)  # the packaged layout's closed-form kinematics: say what is wrong
    return RobotGeometry(
        r=radii[0], b=float(yl), d=float(x), links=links, wheel_sign=(signs[0], signs[1]), planar=planar
    )


def _arm_chain(
    joints: dict[str, yourdfpy.Joint], arm: tuple[str, ...], end_effector: str, source: str
) -> list[list[yourdfpy.Joint]]:
    """For each arm joint and for E: the joints from base_link down to it (fixed ones and the previous arm joints)."""
    by_child = {joint.child: joint for joint in joints.values()}
    paths: list[list[yourdfpy.Joint]] = []
    targets = [*arm, None]
    for k, name in enumerate(targets):
        link = joints[name].parent if name is not None else end_effector
        path = [joints[name]] if name is not None else []
        ancestor = _BASE_FRAME if k == 0 else joints[arm[k - 1]].child
        while link != ancestor:
            parent = by_child.get(link)
            if parent is None or len(path) > len(joints):
                what = name if name is not None else f"the end effector {end_effector!r}"
                names = " <- ".join(j.name for j in path)
                raise URDFError(
                    f"{source}: {what} must descend from link {ancestor!r}, but its chain ({names}) "
                    f"starts at link {link!r}"
                )
            if parent.type != "fixed":
                what = name if name is not None else f"the end effector {end_effector!r}"
                raise URDFError(
                    f"{source}: only fixed joints may sit between link {ancestor!r} and {what}, "
                    f"got {parent.type} joint {parent.name!r}"
                )
            path.append(parent)
            link = parent.parent
        previous = paths[-1] if paths else []
        paths.append(list(reversed(path)) if k == 0 else previous + list(reversed(path)))
    return paths


def _origin(joint: yourdfpy.Joint) -> FloatArray:
    return np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)


def _placement(path: list[yourdfpy.Joint]) -> FloatArray:
    """The product of the origins along ``path`` (the arm joints at zero): a joint's frame in base_link."""
    H = np.eye(4)
    for joint in path:
        H = H @ _origin(joint)
    return H


def _planar_links(chain: list[list[yourdfpy.Joint]], arm: tuple[str, ...], joints: dict) -> tuple[float, ...]:
    """The x offsets between consecutive arm joints and to E, when every origin is unrotated and on the x axis."""
    for path in chain:
        for joint in path:
            if np.abs(_origin(joint)[:3, :3] - np.eye(3)).max() > _MOUNT_ROTATION_ATOL:
                return ()
    if any(joints[a].type not in ("revolute", "continuous") for a in arm):
        return ()
    links = []
    for before, path in itertools.pairwise(chain):
        # unrotated origins: the offset is the sum of the segment's translations (summed,
        # not a difference of placements, so that 0.4 stays 0.4 and not 0.7 - 0.3)
        delta = np.zeros(3)
        for joint in path[len(before) :]:
            delta += _origin(joint)[:3, 3]
        if abs(delta[1]) > 1e-12 or delta[0] <= 0:
            return ()
        links.append(float(delta[0]))
    return tuple(links)


def _check_unrotated(chain: list[list[yourdfpy.Joint]], source: str) -> None:
    """Name the rotated or off-axis origin that keeps a planar two-link arm from the closed-form kinematics."""
    for path in chain:
        for joint in path:
            rotation = _origin(joint)[:3, :3]
            if np.abs(rotation - np.eye(3)).max() > _MOUNT_ROTATION_ATOL:
                rpy = ", ".join(f"{a + 0.0:.6g}" for a in pin.rpy.matrixToRpy(rotation))  # + 0.0: no "-0"
                raise URDFError(
                    f"{source}: joint {joint.name!r} origin is rotated, rpy = ({rpy}) rad; the planar arm's "
                    "closed-form kinematics assume every origin from base_link to the tip (the arm joints, "
                    f"the tip's joint and any fixed joint between them) is unrotated, expected rpy = 0 0 0 "
                    f"(|R - I| <= {_MOUNT_ROTATION_ATOL:g})"
                )
    positions = [_placement(path)[:3, 3] for path in chain]
    for k, (a, b) in enumerate(itertools.pairwise(positions)):
        if abs(b[1] - a[1]) > 1e-12 or b[0] - a[0] <= 0:
            raise URDFError(
                f"{source}: arm joint {k + 2 if k + 1 < len(chain) - 1 else 'tip'} origin must lie on the +x axis "
                f"of the previous link, got ({b[0] - a[0]}, {b[1] - a[1]})"
            )
