"""URDF validation at load time: inertials, arm mount rotations, urdfdom's stderr.

Each bad description is the packaged URDF with one edit, and must raise
:class:`~mm_pin.errors.URDFError` naming the element and the bad value; yourdfpy's
forward kinematics is the independent reference for the arm chain.
"""

from __future__ import annotations

import io
import os
import threading
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from mm_pin.errors import InvalidInputError, URDFError
from mm_pin.model import urdf_checks as _urdf_checks
from mm_pin.model.robot import MobileManipulator, packaged_urdf_path

PACKAGED = packaged_urdf_path().read_text(encoding="utf-8")
CASTER_INERTIAL = (
    '<origin xyz="0 0 0" rpy="0 0 0"/>\n      <mass value="0.25"/>\n'
    '      <inertia ixx="0.00016" ixy="0" ixz="0" iyy="0.00016" iyz="0" izz="0.00016"/>'
)


def edit_link(link: str, old: str, new: str, xml: str = PACKAGED) -> str:
    """The URDF with the first ``old`` inside link ``link`` replaced by ``new``."""
    head, tail = xml.split(f'<link name="{link}">', 1)
    body, rest = tail.split("</link>", 1)
    assert old in body, f"{old!r} not in link {link!r}"
    return f'{head}<link name="{link}">{body.replace(old, new, 1)}</link>{rest}'


def caster_inertial(inner: str) -> str:
    """The URDF with the front caster's ``<inertial>`` content replaced by ``inner``."""
    return edit_link("caster_front", CASTER_INERTIAL, inner)


def inertia(ixx: float, iyy: float, izz: float, ixy: float = 0.0, ixz: float = 0.0, iyz: float = 0.0) -> str:
    return f'<inertia ixx="{ixx!r}" ixy="{ixy!r}" ixz="{ixz!r}" iyy="{iyy!r}" iyz="{iyz!r}" izz="{izz!r}"/>'


def xml_masses(xml: str) -> float:
    """Total mass in [kg] of the links, read by yourdfpy (a second parser)."""
    urdf = yourdfpy.URDF.load(_as_file(xml), build_scene_graph=False, load_meshes=False)
    return sum(link.inertial.mass for link in urdf.robot.links if link.inertial is not None)


def _as_file(xml: str) -> io.BytesIO:
    return io.BytesIO(xml.encode("utf-8"))


# ---------------------------------------------------------------------- Task 1: inertials
def test_packaged_robot_model_is_unchanged() -> None:
    """Validation only reads the text: the model equals Pinocchio's own, bit for bit."""
    robot = MobileManipulator.from_urdf()
    reference = pin.buildModelFromUrdf(str(packaged_urdf_path()), pin.JointModelPlanar())
    assert robot.model == reference
    for ours, theirs in zip(robot.model.inertias, reference.inertias, strict=True):
        np.testing.assert_array_equal(ours.toDynamicParameters(), theirs.toDynamicParameters())
    assert pin.computeTotalMass(robot.model) == pytest.approx(xml_masses(PACKAGED), rel=1e-15)


BAD_INERTIALS = [
    # (id, caster <inertial> content, message pattern)
    ("mass nan", CASTER_INERTIAL.replace('"0.25"', '"nan"'), r"link 'caster_front': mass value = 'nan', expected"),
    ("mass inf", CASTER_INERTIAL.replace('"0.25"', '"inf"'), r"link 'caster_front': mass value = 'inf'"),
    ("mass -inf", CASTER_INERTIAL.replace('"0.25"', '"-inf"'), r"link 'caster_front': mass value = '-inf'"),
    ("mass overflow", CASTER_INERTIAL.replace('"0.25"', '"1e400"'), r"mass value = '1e400' is not finite"),
    ("mass abc", CASTER_INERTIAL.replace('"0.25"', '"abc"'), r"link 'caster_front': mass value = 'abc'"),
    ("mass empty", CASTER_INERTIAL.replace('"0.25"', '""'), r"link 'caster_front': mass value = ''"),
    ("mass 1_0", CASTER_INERTIAL.replace('"0.25"', '"1_0"'), r"link 'caster_front': mass value = '1_0'"),
    ("mass negative", CASTER_INERTIAL.replace('"0.25"', '"-0.5"'), r"link 'caster_front': mass = -0.5 kg, expected"),
    ("no mass", CASTER_INERTIAL.replace('<mass value="0.25"/>', ""), r"link 'caster_front': <inertial> has no <mass"),
    ("mass no value", CASTER_INERTIAL.replace('<mass value="0.25"/>', "<mass/>"), r"mass value = None"),
    ("no inertia", CASTER_INERTIAL.split("<inertia")[0], r"link 'caster_front': <inertial> has no <inertia"),
    ("ixx missing", CASTER_INERTIAL.replace('ixx="0.00016" ', ""), r"link 'caster_front': inertia ixx = None"),
    ("iyz nan", CASTER_INERTIAL.replace('iyz="0"', 'iyz="nan"'), r"link 'caster_front': inertia iyz = 'nan'"),
    ("ixx abc", CASTER_INERTIAL.replace('ixx="0.00016"', 'ixx="abc"'), r"link 'caster_front': inertia ixx = 'abc'"),
    ("origin xyz nan", CASTER_INERTIAL.replace('xyz="0 0 0"', 'xyz="nan 0 0"'), r"origin xyz = 'nan 0 0'"),
    ("origin xyz 2", CASTER_INERTIAL.replace('xyz="0 0 0"', 'xyz="0 0"'), r"origin xyz = '0 0' has 2 number"),
    ("origin rpy abc", CASTER_INERTIAL.replace('rpy="0 0 0"', 'rpy="0 abc 0"'), r"origin rpy = '0 abc 0'"),
    (
        "negative moment",
        CASTER_INERTIAL.replace('ixx="0.00016"', 'ixx="-0.00016"'),
        r"link 'caster_front': inertia .* expected a positive semi-definite",
    ),
    (
        "not PSD (off-diagonal)",
        CASTER_INERTIAL.replace('ixy="0"', 'ixy="0.00032"'),
        r"principal moments \[-0\.00016, 0\.00016, 0\.00048\], expected a positive semi-definite",
    ),
    (
        "triangle inequality",
        CASTER_INERTIAL.replace('izz="0.00016"', 'izz="0.00033"'),
        r"link 'caster_front': .*largest exceeds the sum of the other two .*triangle inequality",
    ),
    (
        "zero mass, nonzero inertia",
        CASTER_INERTIAL.replace('"0.25"', '"0"'),
        r"link 'caster_front': mass = 0 with a nonzero inertia .* expected a zero inertia",
    ),
    # urdfdom refuses trailing blanks in a mass and then drops the inertial; its own
    # message is reported (the error-on-success rule of build_model).
    ("mass '0.25 '", CASTER_INERTIAL.replace('"0.25"', '"0.25 "'), r"urdfdom reported an error .*mass \[0\.25 \]"),
]


@pytest.mark.parametrize(("inner", "match"), [c[1:] for c in BAD_INERTIALS], ids=[c[0] for c in BAD_INERTIALS])
def test_impossible_inertial_is_refused(inner: str, match: str, capfd: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(URDFError, match=match):
        MobileManipulator.from_urdf_string(caster_inertial(inner), source="bad.urdf")
    assert capfd.readouterr().err == ""


def test_message_names_the_source(tmp_path: Path) -> None:
    path = tmp_path / "neg.urdf"
    path.write_text(caster_inertial(CASTER_INERTIAL.replace('"0.25"', '"-0.5"')))
    with pytest.raises(URDFError, match=r"neg\.urdf: link 'caster_front': mass = -0\.5"):
        MobileManipulator.from_urdf(path)


def test_impossible_inertial_on_an_arm_link_is_refused() -> None:
    xml = edit_link("arm_link_2", 'izz="0.0035991666666666667"', 'izz="0.01"')
    with pytest.raises(URDFError, match=r"link 'arm_link_2': .*triangle inequality"):
        MobileManipulator.from_urdf_string(xml)


m, rad, length = 0.3, 0.07, 0.4
BOUNDARY_INERTIALS = [
    # (id, caster <inertial> content): physically possible, on or near the boundary
    ("thin rod", f'<mass value="{m}"/>' + inertia(0.0, m * length**2 / 12, m * length**2 / 12)),
    ("flat disc", f'<mass value="{m}"/>' + inertia(m * rad**2 / 4, m * rad**2 / 4, m * rad**2 / 2)),
    ("flat disc, tilted", f'<mass value="{m}"/>' + inertia(0.3675e-3, 0.3675e-3 * 2, 0.3675e-3 * 3)),
    ("point mass", f'<mass value="{m}"/>' + inertia(0.0, 0.0, 0.0)),
    ("massless", '<mass value="0"/>' + inertia(0.0, 0.0, 0.0)),
    ("no origin", '<mass value="0.5"/>' + inertia(0.00032, 0.00032, 0.00032)),
    ("origin without rpy", '<origin xyz="0.01 0 0"/><mass value="0.5"/>' + inertia(0.00032, 0.00032, 0.00032)),
    ("leading blank, exponent", '<mass value=" 5e-1"/>' + inertia(3.2e-4, 3.2e-4, 3.2e-4)),
    ("rotated PSD tensor", '<mass value="0.5"/>' + inertia(0.0004, 0.0004, 0.0003, ixy=0.0001)),
]


@pytest.mark.parametrize("inner", [c[1] for c in BOUNDARY_INERTIALS], ids=[c[0] for c in BOUNDARY_INERTIALS])
def test_possible_inertial_loads_with_its_mass(inner: str, capfd: pytest.CaptureFixture[str]) -> None:
    xml = caster_inertial(inner)
    robot = MobileManipulator.from_urdf_string(xml)
    # Nothing dropped: Pinocchio's total mass is the sum of the links' masses (yourdfpy).
    assert pin.computeTotalMass(robot.model) == pytest.approx(xml_masses(xml), rel=1e-14)
    assert capfd.readouterr().err == ""


def test_check_inertial_triangle_tolerance_is_relative() -> None:
    """A moment 1e-12 relative above the sum of the others loads; 1e-6 above does not."""

    def element(izz: float) -> ET.Element:
        return ET.fromstring(f'<inertial><mass value="1"/>{inertia(1.0, 1.0, izz)}</inertial>')

    _urdf_checks.check_inertial(element(2.0 * (1 + 1e-12)), "x")
    with pytest.raises(URDFError, match="triangle"):
        _urdf_checks.check_inertial(element(2.0 * (1 + 1e-6)), "x")


def test_malformed_xml_keeps_todays_error() -> None:
    with pytest.raises(URDFError, match=r"<string>: not a valid URDF model \(malformed XML: unclosed token"):
        MobileManipulator.from_urdf_string("<robot name='x'><link name='a'")


# ---------------------------------------------------------------------- Task 2: arm mount
def yourdfpy_tip(urdf: yourdfpy.URDF, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tip position in the world (3,) and its rotation in base_link (3, 3), from yourdfpy."""
    urdf.update_cfg({"wheel_left_joint": q[3], "wheel_right_joint": q[4], "arm_joint_1": q[5], "arm_joint_2": q[6]})
    c, s = np.cos(q[2]), np.sin(q[2])
    world_base = np.array([[c, -s, 0, q[0]], [s, c, 0, q[1]], [0, 0, 1, 0], [0, 0, 0, 1]])
    base_tip = urdf.get_transform("tip", "base_link")
    return (world_base @ base_tip)[:3, 3], base_tip[:3, :3]


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


MOUNTED = PACKAGED.replace(
    '<joint name="arm_joint_1" type="revolute">\n    <parent link="base_link"/>',
    '<joint name="arm_mount_joint" type="fixed">\n    <parent link="base_link"/>\n    <child link="arm_mount"/>\n'
    '    <origin xyz="0.1 0 0.1" rpy="0 0 0"/>\n  </joint>\n  <link name="arm_mount"/>\n\n'
    '  <joint name="arm_joint_1" type="revolute">\n    <parent link="arm_mount"/>',
).replace('<origin xyz="0.3 0 0.17" rpy="0 0 0"/>', '<origin xyz="0.2 0 0.07" rpy="0 0 0"/>')


@pytest.mark.parametrize("xml", [PACKAGED, MOUNTED], ids=["packaged", "unrotated fixed mount"])
def test_arm_chain_matches_yourdfpy_and_closed_form(xml: str) -> None:
    """The arm frames are parallel to base_link: yourdfpy's tip equals Pinocchio's and the IK's."""
    robot = MobileManipulator.from_urdf_string(xml)
    g = robot.geometry
    assert (g.d, g.l1, g.l2) == pytest.approx((0.3, 0.4, 0.35), abs=1e-15)
    urdf = yourdfpy.URDF.load(_as_file(xml), load_meshes=False)
    rng = np.random.default_rng(7)
    (lo1, hi1), (lo2, hi2) = robot.arm_joint_limits
    for _ in range(10):
        q = np.array([*rng.uniform(-5, 5, 2), *rng.uniform(-np.pi, np.pi, 3), rng.uniform(lo1, hi1), 0.0])
        q[6] = rng.uniform(lo2, hi2)
        E, R_base_tip = yourdfpy_tip(urdf, q)
        np.testing.assert_allclose(robot.tip(q), E[:2], atol=1e-12)
        # Identity mounts: the tip's yaw in base_link is exactly theta_1 + theta_2.
        np.testing.assert_allclose(R_base_tip, rot_z(q[5] + q[6]), atol=1e-12)
        elbow = 1 if q[6] >= 0 else -1
        q_ik = robot.configuration_from_task(robot.point_F(q), q[2], E[:2], elbow=elbow, wheels=q[3:5])
        np.testing.assert_allclose(q_ik, q, atol=1e-9)


ROTATED = {
    "arm_joint_1 yawed 90 deg": PACKAGED.replace('xyz="0.3 0 0.17" rpy="0 0 0"', 'xyz="0.3 0 0.17" rpy="0 0 1.5708"'),
    "arm_joint_1 rolled pi": PACKAGED.replace(
        'xyz="0.3 0 0.17" rpy="0 0 0"', 'xyz="0.3 0 0.17" rpy="3.141592653589793 0 0"'
    ),
    "arm_joint_2 yawed": PACKAGED.replace('xyz="0.4 0 0.035" rpy="0 0 0"', 'xyz="0.4 0 0.035" rpy="0 0 0.5"'),
    "tip_joint yawed": PACKAGED.replace('xyz="0.35 0 0" rpy="0 0 0"', 'xyz="0.35 0 0" rpy="0 0 0.3"'),
}


@pytest.mark.parametrize("xml", list(ROTATED.values()), ids=list(ROTATED))
def test_a_rotated_arm_mount_loads_and_its_tip_is_pinocchios(xml: str) -> None:
    """A rotated origin in a planar two-link arm: no closed form, E from Pinocchio's kinematics, never misplaced."""
    robot = MobileManipulator.from_urdf_string(xml)
    assert robot.geometry.links == ()
    model = pin.buildModelFromXML(xml, pin.JointModelPlanar())
    data = model.createData()
    rng = np.random.default_rng(9)
    (lo1, hi1), (lo2, hi2) = robot.arm_joint_limits
    for _ in range(5):
        q = np.array([*rng.uniform(-5, 5, 2), *rng.uniform(-np.pi, np.pi, 3), rng.uniform(lo1, hi1), 0.0])
        q[6] = rng.uniform(lo2, hi2)
        pin.framesForwardKinematics(model, data, robot.q_to_pinocchio(q))
        np.testing.assert_allclose(robot.tip_3d(q), data.oMf[model.getFrameId("tip")].translation, atol=1e-12)
    with pytest.raises(InvalidInputError, match="arm_for_tip places E for any arm"):
        robot.configuration_from_task([0.0, 0.0], 0.0, [0.5, 0.0])


def test_a_mount_that_moves_f_off_the_x_axis_loads_and_places_f_where_asked() -> None:
    """A yawed fixed mount puts arm_joint_1 beside the platform's x axis: F is read where Pinocchio has it."""
    xml = MOUNTED.replace('xyz="0.1 0 0.1" rpy="0 0 0"', 'xyz="0.1 0 0.1" rpy="0 0 1.5708"')
    robot = MobileManipulator.from_urdf_string(xml)
    model = pin.buildModelFromXML(xml, pin.JointModelPlanar())
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    F = data.oMi[model.getJointId("arm_joint_1")].translation
    assert abs(robot.geometry.d - F[0]) < 1e-15 and abs(robot.geometry.d_y - F[1]) < 1e-15
    assert abs(F[1]) > 0.09 and robot.geometry.links == ()  # off the axis: no closed-form chain
    for phi in (0.0, 0.7, -2.0):
        q = robot.home_configuration([1.0, -0.5], phi)
        np.testing.assert_allclose(robot.point_F(q), [1.0, -0.5], atol=1e-14)


def test_a_pitched_mount_makes_a_spatial_arm_without_the_closed_form_kinematics() -> None:
    """Pitched by 1e-6 rad, the arm's axes are not vertical: it loads as a spatial arm (E in 3-D), exactly."""
    xml = PACKAGED.replace('xyz="0.3 0 0.17" rpy="0 0 0"', 'xyz="0.3 0 0.17" rpy="0 1e-6 0"')
    robot = MobileManipulator.from_urdf_string(xml)
    assert not robot.geometry.planar
    assert robot.layout.task_names[:6] == ("x_F", "y_F", "phi", "x_E", "y_E", "z_E")
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.4, -0.3])
    flat = MobileManipulator.from_urdf().tip_3d(q)
    assert np.abs(robot.tip_3d(q) - flat).max() < 1e-6  # the tilt moves E by about 1e-6 x its reach
    with pytest.raises(InvalidInputError, match="configuration_from_task is the closed-form inverse kinematics"):
        robot.configuration_from_task([0.3, 0.0], 0.0, [0.9, 0.2])


def test_full_turn_is_the_identity_and_loads() -> None:
    xml = PACKAGED.replace('xyz="0.3 0 0.17" rpy="0 0 0"', 'xyz="0.3 0 0.17" rpy="0 0 6.283185307179586"')
    assert MobileManipulator.from_urdf_string(xml).geometry.d == 0.3


def test_arm_joint_2_off_the_chain_is_refused() -> None:
    xml = PACKAGED.replace('<parent link="arm_link_1"/>\n    <child link="arm_link_2"/>', "").replace(
        '<joint name="arm_joint_2" type="revolute">',
        '<joint name="arm_joint_2" type="revolute">\n    <parent link="base_link"/>\n    <child link="arm_link_2"/>',
    )
    with pytest.raises(URDFError, match=r"arm_joint_2 must descend from link 'arm_link_1'"):
        MobileManipulator.from_urdf_string(xml)


# ---------------------------------------------------------------------- Task 3: urdfdom stderr
BAD_FOR_URDFDOM = [
    # (id, URDF, urdfdom's reason expected in the message)
    (
        "revolute without limit",
        '<robot name="x"><link name="a"/><joint name="j" type="revolute"><parent link="a"/>'
        '<child link="b"/></joint></robot>',
        r"Joint \[j\] is of type REVOLUTE but it does not specify limits",
    ),
    (
        "undeclared child link",
        '<robot name="x"><link name="a"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
        '<limit effort="1" velocity="1" lower="0" upper="1"/></joint></robot>',
        r"child link \[b\] of joint \[j\] not found",
    ),
    (
        "malformed limit number",
        PACKAGED.replace('upper="2.9" effort="62.5"', 'upper="2.9" effort="abc"', 1),
        r"joint \[arm_joint_1\]: effort value \(abc\) is not a valid float",
    ),
    (
        "malformed joint origin",
        PACKAGED.replace('xyz="0.3 0 0.17"', 'xyz="0.3 0 abc"'),
        r"Unable to parse component \[abc\].*Malformed parent origin element for joint \[arm_joint_1\]",
    ),
    ("no robot element", "<foo/>", r"Could not find the 'robot' element"),
    (
        "visual dropped by urdfdom",
        edit_link("caster_front", '<sphere radius="0.04"/>', '<sphere radius="abc"/>'),
        r"urdfdom reported an error .*radius \[abc\] is not a valid float",
    ),
]


@pytest.mark.parametrize(("xml", "reason"), [c[1:] for c in BAD_FOR_URDFDOM], ids=[c[0] for c in BAD_FOR_URDFDOM])
def test_urdfdom_reason_is_in_the_error_not_on_stderr(xml: str, reason: str, capfd: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(URDFError, match=reason) as info:
        MobileManipulator.from_urdf_string(xml)
    message = str(info.value)
    assert "\n" not in message
    assert "urdf_parser/src" not in message
    assert " at line " not in message
    os.write(2, b"fd 2 restored\n")
    assert capfd.readouterr().err == "fd 2 restored\n"


def test_packaged_robot_loads_silently(capfd: pytest.CaptureFixture[str]) -> None:
    MobileManipulator.from_urdf()
    out = capfd.readouterr()
    assert (out.out, out.err) == ("", "")


def test_urdfdom_messages_drop_source_locations() -> None:
    text = (
        "Error:   Inertial: mass [0.5\n] is not a float\n         at line 380 in /p/urdfdom/urdf_parser/src/link.cpp\n"
        "Warning: something odd\n         at line 1 in /p/x.cpp\n"
    )
    assert _urdf_checks.urdfdom_messages(text) == [
        ("Error", "Inertial: mass [0.5 ] is not a float"),
        ("Warning", "something odd"),
    ]


def test_concurrent_loads_keep_their_own_urdfdom_reason(capfd: pytest.CaptureFixture[str]) -> None:
    """The fd swap is serialised: each thread's error carries its own joint's name."""
    messages: dict[int, str] = {}

    def load(k: int) -> None:
        xml = (
            f'<robot name="x"><link name="a"/><joint name="j{k}" type="revolute"><parent link="a"/>'
            '<child link="b"/></joint><link name="b"/></robot>'
        )
        try:
            MobileManipulator.from_urdf_string(xml)
        except URDFError as exc:
            messages[k] = str(exc)

    threads = [threading.Thread(target=load, args=(k,)) for k in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(messages) == list(range(8))
    for k, message in messages.items():
        assert f"Joint [j{k}] is of type REVOLUTE" in message
        assert sum(f"[j{i}]" in message for i in range(8)) == 1
    assert capfd.readouterr().err == ""


def test_a_massless_last_link_is_refused_naming_its_actuator() -> None:
    """It loaded, then every run, margin and design died on numpy's 'Singular matrix' traceback."""
    xml = PACKAGED
    for link, mass, inertia in (
        ("arm_link_2", "0.35", 'ixx="0.00004447916666666667" ixy="0" ixz="0" iyy="0.0035911458333333336" iyz="0" '
         'izz="0.0035991666666666667"'),
        ("tip", "0.1", 'ixx="0.000036" ixy="0" ixz="0" iyy="0.000036" iyz="0" izz="0.000036"'),
    ):  # fmt: skip
        xml = edit_link(link, f'<mass value="{mass}"/>', '<mass value="0.0"/>', xml)
        xml = edit_link(link, inertia, 'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"', xml)
    with pytest.raises(URDFError, match=r"actuator 'arm_joint_2' moves no mass or inertia .* M_r is 0 kg m\^2"):
        MobileManipulator.from_urdf_string(xml)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('<cylinder radius="0.11" length="0.05"/>', '<cylinder radius="0.1l" length="0.05"/>', r"radius = '0\.1l'"),
        ('<origin xyz="0 0.4 0"', '<origin xyz="0 0.4"', r"xyz = '0 0\.4', expected three numbers"),
    ],
)
def test_read_geometry_names_a_malformed_number(old: str, new: str, message: str) -> None:
    """The geometry is read from the text itself: a number it cannot read is named, not a bare ValueError."""
    from mm_pin.model.description import read_geometry
    from mm_pin.model.robot import MobileManipulator

    robot = MobileManipulator.from_urdf()
    xml = robot.urdf_xml
    assert old in xml
    layout = robot.layout
    with pytest.raises(URDFError, match=message):
        read_geometry(
            xml.replace(old, new),
            robot.model,
            "edited",
            layout.wheels,
            layout.actuated_joints[2:],
            robot.end_effector,
        )
