"""What is what in a robot description: the wheels, the arm, the end effector, and the dimensions read from the URDF.

:func:`read_geometry` reads the wheel radius r, the half track b, the offset d of F and
the wheel axis signs, and whether the arm is planar; :func:`default_task` and
:func:`detect_layout` make the :class:`~mm_pin.model.layout.Layout` of a model whose joints
carry the packaged robot's names (``wheel_left_joint``, ``wheel_right_joint``,
``arm_joint_1``, ``arm_joint_2``, ...).
"""

from __future__ import annotations

import itertools
import re
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from mm_pin.errors import InvalidInputError, URDFError, URDFWarning
from mm_pin.model.layout import ArmJoint, Layout, TaskSpec
from mm_pin.validation import FloatArray

#: The URDF names the package looks for when none are given.
DEFAULT_WHEELS: tuple[str, str] = ("wheel_left_joint", "wheel_right_joint")
DEFAULT_END_EFFECTOR = "tip"
_ARM_JOINT = re.compile(r"arm_joint_(\d+)$")
#: Largest |R - I| entry accepted as "unrotated" for an arm joint origin.
_MOUNT_ROTATION_ATOL = 1e-9
#: Largest |axis - vertical| accepted for a joint of a planar arm.
_AXIS_ATOL = 1e-9
#: Largest angle in [rad] between a wheel's axis and the axle accepted (with a warning above 1e-9): CAD
#: exports round rpy (TurtleBot3's -1.57 for -pi/2 tilts it by 8e-4 rad).
WHEEL_AXIS_MAX_TILT = 0.02
_ROOT = "root_joint"
#: The link mm_pin adds as the URDF's root when its root link is not centred on the wheels' axle: the
#: platform frame G of the model (the axle midpoint, the paper's G), the file's root link fixed to it.
AXLE_LINK = "mm_pin_axle_midpoint"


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
        Distance in [m] from G to F along the platform's x axis. F is the task's platform
        point: the arm's first joint, unless the robot was given another
        (``platform_point``).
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
    wheel_radii : (float, float), optional
        Each wheel's radius (left, right) when they differ (None: both r).
    height : float, optional
        Height of the platform frame's origin above the ground (None: r, the frame on the axle).
    d_y : float
        F's lateral offset in [m] from the platform's x axis (0 for F on the axis).
    axle_offset : (float, float)
        (x, y) in [m] of G, the axle midpoint, in the frame of the URDF's own root link.
        (0, 0) when that link's origin is on the axle midpoint; otherwise the model's
        platform frame is G (the link :data:`AXLE_LINK`, which mm_pin adds as the root, with
        the file's root link fixed to it at (-x, -y, 0)), and the configuration's (x, y) are G's.
    """

    r: float
    b: float
    d: float
    links: tuple[float, ...] = ()
    wheel_sign: tuple[float, float] = (1.0, 1.0)
    planar: bool = True
    wheel_radii: tuple[float, float] | None = None
    height: float | None = None
    d_y: float = 0.0
    axle_offset: tuple[float, float] = (0.0, 0.0)

    @property
    def radii(self) -> tuple[float, float]:
        """Each wheel's own radius (left, right) in [m]; r is their mean."""
        return (self.r, self.r) if self.wheel_radii is None else self.wheel_radii

    @property
    def root_height(self) -> float:
        """Height in [m] of the platform frame's origin above the ground (r when it sits on the axle)."""
        return self.r if self.height is None else self.height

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
    """What :meth:`MobileManipulator.from_urdf` was told: the names of the wheels, the arm and E, and the rest.

    Kept with the robot so that a variant built from edited URDF text (a payload, scaled
    inertias) reads the same layout. ``wheels = None`` detects them; ``casters`` None
    takes the links named ``caster*``; ``locked`` holds the values of joints locked at
    other than their neutral value (every joint that is neither a wheel nor the arm's is
    locked); ``wheel_radius`` overrides the radii read from the wheels' collision shapes;
    ``platform_point`` is F, the task's platform point, in the platform frame (None: the arm's
    base joint).
    """

    wheels: tuple[str, str] | None = DEFAULT_WHEELS
    arm: tuple[str, ...] | None = None
    end_effector: str = DEFAULT_END_EFFECTOR
    task: tuple[str, ...] | None = None
    casters: tuple[str, ...] | None = None
    locked: tuple[tuple[str, float], ...] = ()
    wheel_radius: tuple[float, float] | None = None
    repair_inertia: bool = False
    platform_point: tuple[float, float] | None = None


def default_task(n_arm: int, *, planar: bool, kinds: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """The task rows for an arm of ``n_arm`` joints: F, the heading and E, and posture rows if E leaves it redundant.

    E is held in the plane (``x_E, y_E``) for a planar arm and in 3-D otherwise; an arm with
    more joints than E has coordinates also holds each arm coordinate as a posture row (so
    that the resolved acceleration is unique), weighted low by the built-in gains.
    """
    rows = ["x_F", "y_F", "phi", "x_E", "y_E"] + ([] if planar else ["z_E"])
    e_rows = 2 if planar else 3
    if n_arm > e_rows:
        kinds = kinds if kinds is not None else ("revolute",) * n_arm
        layout = Layout(tuple(ArmJoint(f"j{i}", kinds[i]) for i in range(n_arm)))
        rows += list(layout.arm_coordinates)
    return tuple(rows)


def detect_layout(model: pin.Model, source: str, *, planar: bool = True) -> Layout:
    """The layout of a model whose joints carry the packaged robot's names (``arm_joint_<k>``)."""
    arm = arm_by_name(model, source)
    kinds = [joint_kind(model, model.getJointId(a)) for a in arm]
    task = TaskSpec(default_task(len(arm), planar=planar, kinds=tuple(kinds)))
    return Layout(tuple(ArmJoint(a, k) for a, k in zip(arm, kinds, strict=True)), task)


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


def detect_wheels(model: pin.Model, source: str) -> tuple[str, str]:
    """The driven wheels of a model that does not name them: ``wheel_left_joint``/``wheel_right_joint``, else the
    one pair of continuous joints on coaxial, horizontal axes (left: the one on +y).

    Raises
    ------
    URDFError
        No such pair, or more than one: the candidates and the option that picks them.
    """
    if all(model.existJointName(n) for n in DEFAULT_WHEELS):
        return DEFAULT_WHEELS
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    found = []
    for jid in range(2, model.njoints):
        if model.nqs[jid] != 2 or model.nvs[jid] != 1:
            continue
        axis = data.oMi[jid].rotation @ joint_axis(model, jid)
        if abs(float(axis[2])) <= WHEEL_AXIS_MAX_TILT:
            found.append((model.names[jid], axis, np.array(data.oMi[jid].translation)))
    pairs = []
    for (na, aa, ca), (nb, ab, cb) in itertools.combinations(found, 2):
        gap = cb - ca
        parallel = abs(abs(float(aa @ ab)) - 1.0) <= WHEEL_AXIS_MAX_TILT
        coaxial = np.linalg.norm(gap) > 0 and abs(abs(float(gap @ aa)) / np.linalg.norm(gap) - 1.0) <= 1e-6
        if parallel and coaxial and abs(float(gap[2])) <= 1e-9:
            pairs.append((na, nb) if ca[1] > cb[1] else (nb, na))
    if len(pairs) == 1:
        return pairs[0]
    names = [f[0] for f in found]
    what = "no pair" if not pairs else f"{len(pairs)} pairs ({', '.join(f'{a}/{b}' for a, b in pairs)})"
    raise URDFError(
        f"{source}: found {what} of continuous joints on one horizontal axle among {names}; name the driven "
        "wheels (wheels=(left, right), --wheels LEFT RIGHT)"
    )


def arm_to(model: pin.Model, end_effector: str, wheels: tuple[str, str], source: str) -> tuple[str, ...]:
    """The movable joints from the platform to the end effector's frame, base first (the actuated chain)."""
    if not model.existFrame(end_effector):
        leaves = sorted(
            f.name
            for f in model.frames
            if f.type == pin.FrameType.BODY and all(model.parents[j] != f.parentJoint for j in range(1, model.njoints))
        )
        raise URDFError(
            f"{source}: no link named {end_effector!r} (the end effector); name it (end_effector=..., "
            f"--end-effector) or the arm's joints (arm=[...]); links at the ends of the tree: {leaves}"
        )
    jid = model.frames[model.getFrameId(end_effector)].parentJoint
    chain = []
    while jid > 1:  # 1: the planar root
        chain.append(model.names[jid])
        jid = model.parents[jid]
    chain = [n for n in reversed(chain) if n not in wheels]
    if not chain:
        raise URDFError(f"{source}: the end effector {end_effector!r} is on the platform: no arm joint leads to it")
    return tuple(chain)


def lock_others(
    model: pin.Model, keep: tuple[str, ...], values: tuple[tuple[str, float], ...], source: str
) -> tuple[pin.Model, tuple[tuple[str, float], ...]]:
    """The model with every movable joint but ``keep`` locked (Pinocchio's ``buildReducedModel``).

    Each locked joint stays at its neutral value (0) unless ``values`` gives one (an angle in
    [rad] or a displacement in [m]). Returns the reduced model and every (joint, value) locked.

    Raises
    ------
    URDFError
        ``values`` names a joint that does not exist or is kept.
    """
    names = list(model.names)[2:]  # after the universe and the root
    given = dict(values)
    bad = [n for n in given if n not in names or n in keep]
    if bad:
        raise URDFError(
            f"{source}: locked joint(s) {bad} are not joints to lock; the joints other than the wheels and the arm "
            f"are {[n for n in names if n not in keep]}"
        )
    q_ref = pin.neutral(model)
    locked = []
    for name in names:
        if name in keep:
            continue
        jid = model.getJointId(name)
        value = float(given.get(name, 0.0))
        i = model.idx_qs[jid]
        if model.nqs[jid] == 2:
            q_ref[i : i + 2] = (np.cos(value), np.sin(value))
        elif model.nqs[jid] == 1:
            q_ref[i] = value
        else:
            raise URDFError(f"{source}: joint {name!r} ({model.joints[jid].shortname()}) cannot be locked at a value")
        locked.append((name, value))
    if not locked:
        return model, ()
    ids = [model.getJointId(n) for n, _ in locked]
    return pin.buildReducedModel(model, ids, q_ref), tuple(locked)


def axle_midpoint(model: pin.Model, wheels: tuple[str, str]) -> tuple[float, float] | None:
    """(x, y) in [m] of the wheel joints' midpoint in the root body's frame, when both hang from the root.

    None when either wheel hangs from another joint (:func:`read_geometry` says why that is refused).
    """
    root = model.getJointId(_ROOT)
    ids = [model.getJointId(name) for name in wheels]
    if any(model.parents[jid] != root for jid in ids):
        return None
    left, right = (model.jointPlacements[jid].translation for jid in ids)
    return (0.5 * (float(left[0]) + float(right[0])), 0.5 * (float(left[1]) + float(right[1])))


def centre_on_axle(urdf: ET.Element, offset: tuple[float, float], source: str) -> None:
    """Make G, the axle midpoint at ``offset`` (x, y) of the root link, the URDF's root link (in place).

    Adds the link :data:`AXLE_LINK` and a fixed joint from it to the file's root link at
    (-x, -y, 0): the same robot, its platform frame on the axle midpoint, where the
    rolling constraint and the paper's kinematics put G. Nothing else in the file changes.
    A text this function recentred before (``robot.urdf_xml``, edited since so that its
    wheels moved) has that joint's origin moved by ``-offset`` instead.

    Raises
    ------
    URDFError
        The file has a link or joint of those names that is not mm_pin's recentring.
    """
    joint_name = f"{AXLE_LINK}_joint"
    roots = _root_links(urdf)
    if len(roots) != 1:
        raise URDFError(f"{source}: expected one root link (a link no joint has as its child), got {roots}")
    x, y = offset
    joints = [e for e in urdf.findall("joint") if e.get("name") == joint_name]
    if roots[0] == AXLE_LINK and len(joints) == 1 and joints[0].find(f"parent[@link='{AXLE_LINK}']") is not None:
        origin = joints[0].find("origin")
        if origin is None:
            origin = ET.SubElement(joints[0], "origin", {"rpy": "0 0 0"})
        ox, oy, oz = _triple(origin, "xyz", f"{source}: joint {joint_name!r} origin")
        origin.set("xyz", f"{ox - x!r} {oy - y!r} {oz!r}")
        return
    taken = {e.get("name") for e in urdf.findall("link")} | {e.get("name") for e in urdf.findall("joint")}
    if AXLE_LINK in taken or joint_name in taken:
        raise URDFError(
            f"{source}: the names {AXLE_LINK!r} and {joint_name!r} are mm_pin's (the link it adds at the axle "
            "midpoint), and the URDF uses one otherwise; rename that link or joint"
        )
    link = ET.Element("link", {"name": AXLE_LINK})
    joint = ET.Element("joint", {"name": joint_name, "type": "fixed"})
    ET.SubElement(joint, "parent", {"link": AXLE_LINK})
    ET.SubElement(joint, "child", {"link": str(roots[0])})
    ET.SubElement(joint, "origin", {"xyz": f"{-x!r} {-y!r} 0", "rpy": "0 0 0"})
    urdf.insert(0, joint)
    urdf.insert(0, link)


def recentred_offset(urdf: ET.Element) -> tuple[float, float] | None:
    """G's (x, y) in the file's root link where the text is one :func:`centre_on_axle` recentred, else None."""
    origin = urdf.find(f"joint[@name='{AXLE_LINK}_joint']/origin")
    if origin is None:
        return None
    x, y, _ = _triple(origin, "xyz", f"joint {AXLE_LINK}_joint")
    return (-x, -y)


def file_root_link(xml: str) -> str:
    """The name of the file's own root link: the child of :data:`AXLE_LINK` where mm_pin recentred it."""
    urdf = ET.fromstring(xml)
    joint = urdf.find(f"joint[@name='{AXLE_LINK}_joint']/child")
    if joint is not None:
        return str(joint.get("link"))
    return _root_links(urdf)[0]


def _root_links(urdf: ET.Element) -> list[str]:
    """The links no joint has as its child (a valid URDF has one)."""
    children = {c.get("link") for c in urdf.iterfind("joint/child")}
    return [str(e.get("name")) for e in urdf.findall("link") if e.get("name") not in children]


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
    xml: str,
    model: pin.Model,
    source: str,
    wheels: tuple[str, str],
    arm: tuple[str, ...],
    end_effector: str,
    wheel_radius: tuple[float, float] | None = None,
) -> RobotGeometry:
    """Read r, b, d, the planar links and the wheel axis signs from the URDF text and model.

    The wheels must sit on one axle: their joint axes along +/-y of base_link, at (0, +b)
    and (0, -b) of the model's platform frame (:func:`centre_on_axle` puts it there). d is
    F's offset along the platform's x axis (F on that axis). The arm is
    *planar* when every arm joint axis, carried to base_link through the fixed origins of
    the neutral configuration, is vertical (revolute) or horizontal (prismatic); its
    ``links`` are its chain of x offsets when every origin from F to E is unrotated and on
    the previous link's x axis (what the closed-form inverse kinematics needs).

    Raises
    ------
    URDFError
        The text is not XML, a joint the package needs is missing, or a wheel or the
        arm's base joint is placed or oriented otherwise than assumed.
    """
    try:
        urdf = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise URDFError(f"{source}: not a valid URDF model (malformed XML: {exc})") from exc
    joints = _joints(urdf, source)
    links = {str(e.get("name")): e for e in urdf.findall("link")}
    for name in (*wheels, *arm):
        if name not in joints:
            raise URDFError(f"{source}: joint {name!r} not found; joints are {sorted(joints)}")
    if end_effector not in links:
        raise URDFError(f"{source}: link {end_effector!r} (the end effector) not found; links are {sorted(links)}")

    radii = _wheel_radii(links, joints, wheels, source) if wheel_radius is None else wheel_radius
    if min(radii) <= 0:
        raise URDFError(f"{source}: wheel radii must be positive, got {list(radii)}")

    # The wheels as Pinocchio places them on the platform: fixed joints composed, locked joints folded in.
    root = model.getJointId(_ROOT)
    signs, offsets = [], []
    for name in wheels:
        jid = model.getJointId(name)
        if model.parents[jid] != root:
            raise URDFError(
                f"{source}: wheel joint {name!r} hangs from joint {model.names[model.parents[jid]]!r}, expected "
                "the platform (lock that joint: every joint but the wheels and the arm is locked unless named)"
            )
        placement = model.jointPlacements[jid]
        axis = placement.rotation @ joint_axis(model, jid)
        tilt = float(np.arccos(min(1.0, abs(float(axis[1])))))
        if tilt > WHEEL_AXIS_MAX_TILT:
            raise URDFError(
                f"{source}: {name} axis in the platform frame is {np.round(axis, 9).tolist()}, "
                f"{tilt:.3g} rad from +/-y (the axle), expected at most {WHEEL_AXIS_MAX_TILT:g} rad"
            )
        if tilt > _AXIS_ATOL:
            warnings.warn(
                f"{source}: {name} axis is {tilt:.3g} rad ({np.degrees(tilt):.3g} deg) from the axle (+/-y); "
                "the rolling constraint takes the axle's direction",
                URDFWarning,
                stacklevel=4,
            )
        signs.append(float(np.sign(axis[1])))
        offsets.append(np.array(placement.translation))
    (xl, yl, zl), (xr, yr, zr) = offsets
    if abs(xl) > 1e-12 or abs(xr) > 1e-12 or abs(yl + yr) > 1e-12 or yl <= 0:
        raise URDFError(
            f"{source}: wheels must sit at (0, +b) (left) and (0, -b) (right) of the platform frame G, the axle "
            "midpoint (from_urdf recentres G there; the axle must lie along the root link's y axis), "
            f"got left {offsets[0].tolist()}, right {offsets[1].tolist()}"
        )
    r = 0.5 * (radii[0] + radii[1])
    ground = 0.5 * ((zl - radii[0]) + (zr - radii[1]))  # the contact plane's height in the platform frame

    # The arm: each joint's placement in the platform frame at the neutral configuration (Pinocchio's tree).
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    x, y, _ = data.oMi[model.getJointId(arm[0])].translation
    planar = True
    for name in arm:
        jid = model.getJointId(name)
        axis = data.oMi[jid].rotation @ joint_axis(model, jid)
        vertical = np.allclose(np.abs(axis), [0.0, 0.0, 1.0], atol=_AXIS_ATOL)
        horizontal = abs(axis[2]) <= _AXIS_ATOL
        if not (vertical if joint_kind(model, jid) == "revolute" else horizontal):
            planar = False
    base = _root_links(urdf)[0]  # the tree's root link: the platform's
    chain = _arm_chain(joints, arm, end_effector, source, base) if planar else []
    lengths = _planar_links(chain, arm, joints) if planar and abs(y) <= 1e-12 else ()
    return RobotGeometry(
        r=r,
        b=float(yl),
        d=float(x),
        links=lengths,
        wheel_sign=(signs[0], signs[1]),
        planar=planar,
        wheel_radii=None if radii[0] == radii[1] else (float(radii[0]), float(radii[1])),
        height=None if ground == -r else -ground,
        d_y=float(y),
    )


@dataclass(frozen=True)
class _Joint:
    """A URDF ``<joint>`` as the geometry reads it: its origin the child frame in the parent link's, (4, 4)."""

    name: str
    type: str
    parent: str
    child: str
    origin: FloatArray


def _triple(element: ET.Element, key: str, where: str) -> list[float]:
    """The three numbers of ``element``'s attribute ``key`` (default zeros)."""
    text = element.get(key, "0 0 0")
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        values = []
    if len(values) != 3:
        raise URDFError(f"{where}: {key} = {text!r}, expected three numbers")
    return values


def _joints(urdf: ET.Element, source: str = "<string>") -> dict[str, _Joint]:
    """The file's joints by name, each with its origin, parent and child links."""
    joints = {}
    for e in urdf.findall("joint"):
        name = str(e.get("name"))
        origin = np.eye(4)
        o = e.find("origin")
        if o is not None:
            where = f"{source}: joint {name!r} origin"
            origin[:3, :3] = pin.rpy.rpyToMatrix(*_triple(o, "rpy", where))
            origin[:3, 3] = _triple(o, "xyz", where)
        parent, child = e.find("parent"), e.find("child")
        joints[name] = _Joint(
            name,
            str(e.get("type")),
            str(None if parent is None else parent.get("link")),
            str(None if child is None else child.get("link")),
            origin,
        )
    return joints


def _wheel_radii(
    links: dict[str, ET.Element], joints: dict[str, _Joint], wheels: tuple[str, str], source: str
) -> tuple[float, float]:
    """Each wheel's radius: its link's (first) collision cylinder, or else sphere."""
    radii = []
    for name in wheels:
        link_name = joints[name].child
        link = links.get(link_name)
        shapes = [] if link is None else link.findall("collision/geometry/*")
        found = [_radius(g, link_name, source) for g in shapes if g.tag == "cylinder"]
        found += [_radius(g, link_name, source) for g in shapes if g.tag == "sphere"]
        if not found:
            raise URDFError(
                f"{source}: link {link_name!r} needs a collision cylinder or sphere (its radius is the wheel's), "
                "or give the radius (wheel_radius=..., --wheel-radius)"
            )
        radii.append(float(found[0]))
    return (radii[0], radii[1])


def _radius(shape: ET.Element, link: str, source: str) -> float:
    """A collision cylinder's or sphere's radius in [m]."""
    text = shape.get("radius")
    try:
        return float(str(text))
    except ValueError:
        where = f"{source}: link {link!r}: collision {shape.tag}"
        raise URDFError(f"{where} radius = {text!r}, expected a number") from None


def joint_axis(model: pin.Model, jid: int) -> FloatArray:
    """A one-degree-of-freedom joint's unit axis in its own frame: angular (revolute) or linear (prismatic)."""
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    column = pin.getJointJacobian(model, data, jid, pin.LOCAL)[:, model.idx_vs[jid]]
    axis = column[3:] if np.linalg.norm(column[3:]) > 0 else column[:3]
    return np.asarray(axis / np.linalg.norm(axis))


def _arm_chain(
    joints: dict[str, _Joint], arm: tuple[str, ...], end_effector: str, source: str, base: str
) -> list[list[_Joint]]:
    """For each arm joint and for E: the joints from base_link down to it (fixed ones and the previous arm joints)."""
    by_child = {joint.child: joint for joint in joints.values()}
    paths: list[list[_Joint]] = []
    targets = [*arm, None]
    for k, name in enumerate(targets):
        link = joints[name].parent if name is not None else end_effector
        path = [joints[name]] if name is not None else []
        ancestor = base if k == 0 else joints[arm[k - 1]].child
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


def _planar_links(chain: list[list[_Joint]], arm: tuple[str, ...], joints: dict[str, _Joint]) -> tuple[float, ...]:
    """The x offsets between consecutive arm joints and to E, when every origin is unrotated and on the x axis."""
    for path in chain:
        for joint in path:
            if np.abs(joint.origin[:3, :3] - np.eye(3)).max() > _MOUNT_ROTATION_ATOL:
                return ()
    if any(joints[a].type not in ("revolute", "continuous") for a in arm):
        return ()
    links = []
    for before, path in itertools.pairwise(chain):
        # unrotated origins: the offset is the sum of the segment's translations (summed,
        # not a difference of placements, so that 0.4 stays 0.4 and not 0.7 - 0.3)
        delta = np.zeros(3)
        for joint in path[len(before) :]:
            delta += joint.origin[:3, 3]
        if abs(delta[1]) > 1e-12 or delta[0] <= 0:
            return ()
        links.append(float(delta[0]))
    return tuple(links)
