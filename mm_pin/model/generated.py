"""Mobile manipulators generated on the packaged base: any serial arm of revolute or prismatic links.

The packaged platform (its wheels, casters and chassis) keeps every value; its two-link
arm is replaced by a chain of :class:`ArmLink`, each a joint and a uniform box link along
the joint frame's x axis, ending in the tip frame ``tip`` (E). Joints are named
``arm_joint_1`` ... ``arm_joint_n``, links ``arm_link_1`` ... , so that
:meth:`MobileManipulator.from_urdf_string` finds the arm without options.

This is how the package's tests and benchmarks build arms of 1 to 7 joints, planar and
spatial (:func:`planar_arm`, :func:`spatial_arm`); it is as good a start for a user who
wants to try an arm before writing its URDF.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

from mm_pin.errors import InvalidInputError
from mm_pin.model.robot import MobileManipulator, packaged_urdf_path

#: Joint axes an :class:`ArmLink` may take, in its joint frame: yaw (z) or pitch (y) for a
#: revolute joint, along x for a prismatic one.
AXES = {"yaw": "0 0 1", "pitch": "0 1 0", "slide": "1 0 0"}


@dataclass(frozen=True)
class ArmLink:
    """One joint and the link it moves.

    Attributes
    ----------
    axis : {"yaw", "pitch", "slide"}
        A revolute joint about the joint frame's z (yaw) or y (pitch) axis, or a
        prismatic joint along its x axis.
    length : float
        The link's length along its x axis in [m]: the offset to the next joint (or E).
    mass : float
        The link's mass in [kg] (a uniform box ``length`` x 0.04 x 0.03 m).
    rise : float
        The joint's height above the previous link's end in [m] (its origin's z).
    lower, upper : float
        Joint limits in [rad] (revolute) or [m] (prismatic).
    effort, velocity : float
        The drive's torque [N m] (force [N]) and no-load speed [rad/s] ([m/s]).
    """

    axis: str = "yaw"
    length: float = 0.3
    mass: float = 0.4
    rise: float = 0.0
    lower: float = -2.6
    upper: float = 2.6
    effort: float = 62.5
    velocity: float = 3.0

    def __post_init__(self) -> None:
        if self.axis not in AXES:
            raise InvalidInputError(f"ArmLink axis {self.axis!r}, expected one of {sorted(AXES)}")
        for name in ("length", "mass", "effort", "velocity"):
            value = getattr(self, name)
            if not value > 0:
                raise InvalidInputError(f"ArmLink {name} = {value!r}, expected > 0")
        if not self.lower < self.upper:
            raise InvalidInputError(f"ArmLink limits [{self.lower}, {self.upper}], expected lower < upper")


def _box_inertia(mass: float, x: float, y: float, z: float) -> dict[str, str]:
    return {
        "ixx": repr(mass * (y * y + z * z) / 12.0),
        "ixy": "0",
        "ixz": "0",
        "iyy": repr(mass * (x * x + z * z) / 12.0),
        "iyz": "0",
        "izz": repr(mass * (x * x + y * y) / 12.0),
    }


def _sub(parent: ET.Element, tag: str, **attrib: str) -> ET.Element:
    return ET.SubElement(parent, tag, attrib)


def arm_urdf(links: Sequence[ArmLink], *, mount: tuple[float, float] = (0.3, 0.17), name: str | None = None) -> str:
    """The packaged robot's URDF with its arm replaced by ``links``.

    Parameters
    ----------
    links : sequence of ArmLink
        The arm, base to tip (at least one).
    mount : (float, float)
        The first joint's position (x, z) on the platform's x axis in [m] (the packaged arm's).
    name : str, optional
        The robot's name (default ``generated_<n>_link``).

    Returns
    -------
    str
        URDF text.
    """
    links = list(links)
    if not links:
        raise InvalidInputError("arm_urdf needs at least one ArmLink")
    tree = ET.parse(packaged_urdf_path())
    robot = tree.getroot()
    for element in list(robot):
        if element.get("name", "").startswith(("arm_", "tip")):
            robot.remove(element)
    robot.set("name", name or f"generated_{len(links)}_link")
    parent, origin = "base_link", (mount[0], mount[1])
    for k, link in enumerate(links, start=1):
        kind = "prismatic" if link.axis == "slide" else "revolute"
        joint = _sub(robot, "joint", name=f"arm_joint_{k}", type=kind)
        _sub(joint, "parent", link=parent)
        _sub(joint, "child", link=f"arm_link_{k}")
        _sub(joint, "origin", xyz=f"{origin[0]!r} 0 {origin[1]!r}", rpy="0 0 0")
        _sub(joint, "axis", xyz=AXES[link.axis])
        _sub(
            joint,
            "limit",
            lower=repr(link.lower),
            upper=repr(link.upper),
            effort=repr(link.effort),
            velocity=repr(link.velocity),
        )
        body = _sub(robot, "link", name=f"arm_link_{k}")
        inertial = _sub(body, "inertial")
        centre = f"{link.length / 2!r} 0 0"
        _sub(inertial, "origin", xyz=centre, rpy="0 0 0")
        _sub(inertial, "mass", value=repr(link.mass))
        _sub(inertial, "inertia", **_box_inertia(link.mass, link.length, 0.04, 0.03))
        for tag in ("visual", "collision"):
            shape = _sub(body, tag)
            _sub(shape, "origin", xyz=centre, rpy="0 0 0")
            _sub(_sub(shape, "geometry"), "box", size=f"{link.length!r} 0.04 0.03")
            if tag == "visual":
                _sub(shape, "material", name="blue" if k % 2 else "orange")
        parent = f"arm_link_{k}"
        nxt = links[k] if k < len(links) else None
        origin = (link.length, 0.0 if nxt is None else nxt.rise)
    tip_joint = _sub(robot, "joint", name="tip_joint", type="fixed")
    _sub(tip_joint, "parent", link=parent)
    _sub(tip_joint, "child", link="tip")
    _sub(tip_joint, "origin", xyz=f"{origin[0]!r} 0 0", rpy="0 0 0")
    tip = _sub(robot, "link", name="tip")
    inertial = _sub(tip, "inertial")
    _sub(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    _sub(inertial, "mass", value="0.1")
    _sub(inertial, "inertia", ixx="0.000036", ixy="0", ixz="0", iyy="0.000036", iyz="0", izz="0.000036")
    visual = _sub(tip, "visual")
    _sub(_sub(visual, "geometry"), "sphere", radius="0.03")
    _sub(visual, "material", name="red")
    ET.indent(tree)
    return ET.tostring(robot, encoding="unicode", xml_declaration=True)


def planar_arm(n: int, *, length: float = 0.7, mass: float = 0.85) -> list[ArmLink]:
    """``n`` yaw links sharing ``length`` [m] and ``mass`` [kg] equally (the packaged arm's totals)."""
    if not (isinstance(n, int) and n >= 1):
        raise InvalidInputError(f"planar_arm n = {n!r}, expected an integer >= 1")
    return [ArmLink("yaw", length / n, mass / n, rise=0.0 if k == 0 else 0.035) for k in range(n)]


def spatial_arm() -> list[ArmLink]:
    """A yaw joint, then three pitch joints (the layout of ROBOTIS's OpenMANIPULATOR-X), its sizes rounded."""
    return [
        ArmLink("yaw", 0.012, 0.08, lower=-2.8, upper=2.8),
        ArmLink("pitch", 0.13, 0.14, rise=0.06, lower=-1.8, upper=1.5),
        ArmLink("pitch", 0.124, 0.13, lower=-1.6, upper=1.4),
        ArmLink("pitch", 0.126, 0.14, lower=-1.8, upper=2.0),
    ]


def generated_robot(links: Sequence[ArmLink], **options: object) -> MobileManipulator:
    """The robot of :func:`arm_urdf` (``options``: those of :meth:`MobileManipulator.from_urdf_string`)."""
    xml = arm_urdf(links)
    kinds = "-".join(link.axis for link in links)
    return MobileManipulator.from_urdf_string(xml, f"<generated {len(links)}-joint arm: {kinds}>", **options)  # type: ignore[arg-type]


__all__ = ["AXES", "ArmLink", "arm_urdf", "generated_robot", "planar_arm", "spatial_arm"]
