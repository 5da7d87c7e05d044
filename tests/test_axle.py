"""A URDF whose root link is not centred on the wheels' axle: the same robot, its platform frame G recentred.

The references: the packaged robot itself (the same physical robot, described from another
origin, must have the same dynamics, loads and run), and Pinocchio's forward kinematics on the
shifted file as it is, its root placed by the offset the first test pins to the shift made.
"""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from mm_pin.errors import URDFError
from mm_pin.model.description import AXLE_LINK
from mm_pin.model.robot import MobileManipulator

PACKAGED = Path(__file__).resolve().parents[1] / "mm_pin" / "urdf" / "mobile_manipulator.urdf"

#: How far the shifted file's root link origin is from the packaged one's, (x, y) in its own frame [m].
SHIFT = (0.137, -0.021)


def _shifted(xml: str, shift: tuple[float, float], *, right_y: float | None = None) -> str:
    """The file with its root link's origin moved by ``shift``: every pose given in that link, less ``shift``.

    ``right_y``: also move the right wheel to this y [m] (of the packaged frame): a track off the root link's x axis.
    """
    urdf = ET.fromstring(xml)
    children = {c.get("link") for c in urdf.iterfind("joint/child")}
    (root,) = [e for e in urdf.findall("link") if e.get("name") not in children]
    delta = np.array([shift[0], shift[1], 0.0])

    def moved(element: ET.Element, extra: np.ndarray | None = None) -> None:
        origin = element.find("origin")
        if origin is None:
            origin = ET.SubElement(element, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
        xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
        if extra is not None:
            xyz = extra
        origin.set("xyz", " ".join(repr(float(v)) for v in xyz - delta))

    for tag in ("inertial", "visual", "collision"):
        for element in root.findall(tag):
            moved(element)
    for joint in urdf.findall("joint"):
        if joint.find("parent").get("link") == root.get("name"):  # type: ignore[union-attr]
            extra = None
            if right_y is not None and joint.get("name") == "wheel_right_joint":
                xyz = np.array([float(v) for v in joint.find("origin").get("xyz").split()])  # type: ignore[union-attr]
                extra = np.array([xyz[0], right_y, xyz[2]])
            moved(joint, extra)
    return ET.tostring(urdf, encoding="unicode")


def _raw_configuration(raw: pin.Model, robot: MobileManipulator, q: np.ndarray) -> np.ndarray:
    """The shifted file's own Pinocchio configuration at the physical q: its root link where G puts it."""
    x_a, y_a = robot.geometry.axle_offset  # G in the root link's frame
    c, s = np.cos(q[2]), np.sin(q[2])
    out = pin.neutral(raw)
    out[0:4] = (q[0] - (c * x_a - s * y_a), q[1] - (s * x_a + c * y_a), c, s)
    for value, name in zip(q[3:], robot.layout.actuated_joints, strict=True):
        jid = raw.getJointId(name)
        i = raw.idx_qs[jid]
        out[i : i + raw.nqs[jid]] = (np.cos(value), np.sin(value)) if raw.nqs[jid] == 2 else value
    return out


@pytest.fixture(scope="module")
def robots() -> tuple[MobileManipulator, MobileManipulator, str]:
    packaged = MobileManipulator.from_urdf(PACKAGED)
    xml = _shifted(PACKAGED.read_text(), SHIFT)
    return packaged, MobileManipulator.from_urdf_string(xml, source="shifted"), xml


def test_g_is_recentred_on_the_axle_and_the_dimensions_stay(robots) -> None:
    packaged, shifted, _ = robots
    assert packaged.geometry.axle_offset == (0.0, 0.0)
    np.testing.assert_allclose(shifted.geometry.axle_offset, (-SHIFT[0], -SHIFT[1]), rtol=0, atol=1e-15)
    for name in ("r", "b", "d", "d_y", "root_height"):
        assert getattr(shifted.geometry, name) == pytest.approx(getattr(packaged.geometry, name), abs=1e-15), name
    assert shifted.geometry.links == pytest.approx(packaged.geometry.links, abs=1e-15)
    assert shifted.model.existFrame(AXLE_LINK)
    assert pin.computeTotalMass(shifted.model) == pytest.approx(pin.computeTotalMass(packaged.model), rel=1e-15)


def test_the_same_robot_has_the_same_reduced_dynamics_and_end_effector(robots) -> None:
    packaged, shifted, _ = robots
    rng = np.random.default_rng(11)
    for _ in range(4):
        q = np.concatenate((rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi, 3), rng.uniform(-1.5, 1.5, 2)))
        nu = rng.uniform(-1, 1, packaged.layout.n)
        M0, h0 = packaged.reduced_dynamics(q, nu)
        M1, h1 = shifted.reduced_dynamics(q, nu)
        np.testing.assert_allclose(M1, M0, rtol=0, atol=1e-12 * np.abs(M0).max())
        np.testing.assert_allclose(h1, h0, rtol=0, atol=1e-12 * max(np.abs(h0).max(), 1.0))
        np.testing.assert_allclose(shifted.tip_3d(q), packaged.tip_3d(q), rtol=0, atol=1e-12)


def test_the_end_effector_is_where_pinocchio_puts_it_in_the_shifted_file(robots) -> None:
    _, shifted, xml = robots
    raw = pin.buildModelFromXML(xml, pin.JointModelPlanar())  # root at the shifted root link, not at G
    data = raw.createData()
    rng = np.random.default_rng(5)
    for _ in range(4):
        q = np.concatenate((rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi, 3), rng.uniform(-1.5, 1.5, 2)))
        pin.framesForwardKinematics(raw, data, _raw_configuration(raw, shifted, q))
        E = data.oMf[raw.getFrameId(shifted.end_effector)].translation
        np.testing.assert_allclose(shifted.tip_3d(q), E, rtol=0, atol=1e-12)


def test_a_run_of_the_shifted_file_is_the_packaged_robots_run(robots) -> None:
    from mm_pin.experiments.scenarios import default_gains, make_controller, paper_initial_state, task_reference
    from mm_pin.sim.simulator import Simulator

    runs = []
    for robot in robots[:2]:
        q0, nu0 = paper_initial_state(robot)
        law = make_controller("rac-afc", robot, task_reference(robot), default_gains(robot), 1e-3)
        runs.append(Simulator(robot).run(law, q0, nu0, 1.0))
    assert [r.metadata["status"] for r in runs] == ["completed"] * 2
    np.testing.assert_allclose(runs[1].q, runs[0].q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(runs[1].tau, runs[0].tau, rtol=0, atol=1e-7)


def test_a_track_off_the_root_links_axis_is_centred_too() -> None:
    xml = _shifted(PACKAGED.read_text(), (0.0, 0.0), right_y=-0.23)
    packaged = MobileManipulator.from_urdf(PACKAGED)
    robot = MobileManipulator.from_urdf_string(xml, source="wide right")
    b0 = packaged.geometry.b
    assert robot.geometry.b == pytest.approx(0.5 * (b0 + 0.23), abs=1e-15)
    assert robot.geometry.axle_offset == pytest.approx((0.0, 0.5 * (b0 - 0.23)), abs=1e-15)
    raw = pin.buildModelFromXML(xml, pin.JointModelPlanar())
    data = raw.createData()
    q = np.array([0.3, -0.2, 0.7, 0.1, -0.4, 0.5, -0.9])
    pin.framesForwardKinematics(raw, data, _raw_configuration(raw, robot, q))
    for name in (robot.end_effector, "wheel_left", "wheel_right"):
        expected = data.oMf[raw.getFrameId(name)].translation
        np.testing.assert_allclose(_frame(robot, q, name), expected, rtol=0, atol=1e-12, err_msg=name)
    # the wheels at (0, +b) and (0, -b) of G
    for name, y in (("wheel_left", robot.geometry.b), ("wheel_right", -robot.geometry.b)):
        at_rest = _frame(robot, np.zeros(7), name)
        np.testing.assert_allclose(at_rest[:2], (0.0, y), rtol=0, atol=1e-12, err_msg=name)


def _frame(robot: MobileManipulator, q: np.ndarray, name: str) -> np.ndarray:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_to_pinocchio(q))
    return np.array(data.oMf[robot.model.getFrameId(name)].translation)


def test_a_file_that_uses_mm_pins_name_is_refused_by_name() -> None:
    xml = _shifted(PACKAGED.read_text(), SHIFT).replace('name="base_link"', f'name="{AXLE_LINK}"')
    xml = xml.replace('link="base_link"', f'link="{AXLE_LINK}"')
    with pytest.raises(URDFError, match=f"the names '{AXLE_LINK}' and '{AXLE_LINK}_joint' are mm_pin's"):
        MobileManipulator.from_urdf_string(xml, source="clash")


def test_mm_pin_info_says_where_g_is(tmp_path: Path) -> None:
    path = tmp_path / "shifted.urdf"
    path.write_text(_shifted(PACKAGED.read_text(), SHIFT))
    out = subprocess.run(
        [sys.executable, "-m", "mm_pin.cli", "--urdf", str(path), "info"], capture_output=True, text=True, check=True
    ).stdout
    assert f"platform frame G: the wheels' axle midpoint, at ({-SHIFT[0]:g}, {-SHIFT[1]:g}) m of base_link" in out


def test_the_constructor_refuses_a_model_whose_wheels_are_off_g(robots) -> None:
    packaged, _, xml = robots
    raw = pin.buildModelFromXML(xml, pin.JointModelPlanar())  # wheels at (-0.137, 0.021 +/- b) of its root
    with pytest.raises(URDFError, match=r"wheel joint 'wheel_left_joint' is at \(-0.137, 0.421\) m"):
        MobileManipulator(raw, packaged.geometry, xml, "shifted", packaged.layout, packaged.end_effector)


def test_a_payload_variant_of_a_recentred_robot_keeps_its_g(robots) -> None:
    from mm_pin.model.payload import with_payload

    packaged, shifted, _ = robots
    heavy, heavy_shifted = with_payload(packaged, 0.5), with_payload(shifted, 0.5)
    assert heavy_shifted.geometry.axle_offset == pytest.approx(shifted.geometry.axle_offset, abs=1e-15)
    q = np.array([0.3, -0.2, 0.7, 0.1, -0.4, 0.5, -0.9])
    M0, _ = heavy.reduced_dynamics(q, np.zeros(4))
    M1, _ = heavy_shifted.reduced_dynamics(q, np.zeros(4))
    np.testing.assert_allclose(M1, M0, rtol=0, atol=1e-12 * np.abs(M0).max())
    assert not np.allclose(M0, packaged.reduced_dynamics(q, np.zeros(4))[0])  # the payload is in it


def test_support_loads_and_casters_of_the_recentred_robot_are_the_packaged_ones(robots) -> None:
    from mm_pin.plants.loads import SupportLoads

    packaged, shifted, _ = robots
    assert shifted.casters == packaged.casters
    q = np.array([0.3, -0.2, 0.7, 0.1, -0.4, 0.5, -0.9])
    nu, nu_dot = np.array([0.4, -0.2, 0.3, 0.1]), np.array([1.0, 0.5, -2.0, 0.7])
    N0 = SupportLoads(packaged).normal_forces(q, nu, nu_dot)
    N1 = SupportLoads(shifted).normal_forces(q, nu, nu_dot)
    np.testing.assert_allclose(N1, N0, rtol=0, atol=1e-9 * np.abs(N0).max())
    margins = (SupportLoads(r).tip_margin(q, nu, nu_dot) for r in (packaged, shifted))
    assert next(margins) == pytest.approx(next(margins), abs=1e-12)


def test_a_recentred_text_edited_so_its_wheels_move_is_recentred_again(robots) -> None:
    packaged, shifted, _ = robots
    # the recentred text itself, its wheels then moved back by 0.05 m (an edit of robot.urdf_xml)
    urdf = ET.fromstring(shifted.urdf_xml)
    for joint in urdf.findall("joint"):
        if joint.get("name") in ("wheel_left_joint", "wheel_right_joint"):
            origin = joint.find("origin")
            x, y, z = (float(v) for v in origin.get("xyz").split())  # type: ignore[union-attr]
            origin.set("xyz", f"{x - 0.05!r} {y!r} {z!r}")  # type: ignore[union-attr]
    again = MobileManipulator.from_urdf_string(ET.tostring(urdf, encoding="unicode"), source="edited")
    np.testing.assert_allclose(again.geometry.axle_offset, (-SHIFT[0] - 0.05, -SHIFT[1]), rtol=0, atol=1e-12)
    assert again.geometry.d == pytest.approx(packaged.geometry.d + 0.05, abs=1e-12)  # F is 0.05 m further ahead
    assert again.geometry.b == pytest.approx(packaged.geometry.b, abs=1e-12)
    assert ET.tostring(urdf, encoding="unicode").count(f'name="{AXLE_LINK}"') == 1
