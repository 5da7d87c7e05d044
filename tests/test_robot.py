"""Loading, coordinates and kinematics, with yourdfpy as a second, independent parser."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from mm_pin.errors import InvalidInputError, URDFError, URDFNotFoundError
from mm_pin.model.robot import MobileManipulator, packaged_urdf_path

from .conftest import random_states


def test_geometry_is_read_from_the_urdf(robot: MobileManipulator) -> None:
    g = robot.geometry
    assert (g.r, g.b, g.d) == (0.11, 0.4, 0.3)
    assert g.l1 + g.l2 >= 0.652  # the paper's start (10.55, 0.35) from F at (10, 0)


def test_packaged_urdf_ships_inside_the_package() -> None:
    path = packaged_urdf_path()
    assert path.is_file()
    assert "mm_pin" in path.parts


def test_configuration_round_trip(robot: MobileManipulator) -> None:
    for q, _, _ in random_states(20, 20, robot):
        q_pin = robot.q_to_pinocchio(q)
        assert q_pin.shape == (robot.model.nq,)
        np.testing.assert_allclose(robot.q_from_pinocchio(q_pin), q, atol=1e-12)


def test_velocity_permutation_round_trip(robot: MobileManipulator) -> None:
    v = np.arange(7.0)
    np.testing.assert_array_equal(robot.v_from_pinocchio(robot.v_to_pinocchio(v)), v)


def yourdfpy_positions(urdf: yourdfpy.URDF, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """F and E in the world from yourdfpy's forward kinematics and the planar base pose."""
    urdf.update_cfg({"wheel_left_joint": q[3], "wheel_right_joint": q[4], "arm_joint_1": q[5], "arm_joint_2": q[6]})
    c, s = np.cos(q[2]), np.sin(q[2])
    world_base = np.array([[c, -s, 0, q[0]], [s, c, 0, q[1]], [0, 0, 1, 0], [0, 0, 0, 1]])
    F = world_base @ urdf.get_transform("arm_link_1", "base_link")
    E = world_base @ urdf.get_transform("tip", "base_link")
    return F[:2, 3], E[:2, 3]


def test_point_F_and_tip_match_yourdfpy(robot: MobileManipulator) -> None:
    urdf = yourdfpy.URDF.load(str(packaged_urdf_path()), load_meshes=False)
    for q, _, _ in random_states(21, 30, robot):
        F, E = yourdfpy_positions(urdf, q)
        np.testing.assert_allclose(robot.point_F(q), F, atol=1e-12)
        np.testing.assert_allclose(robot.tip(q), E, atol=1e-12)
        task = robot.task_position(q)
        np.testing.assert_allclose(task[[0, 1, 3, 4]], np.concatenate([F, E]), atol=1e-12)
        assert task[2] == q[2]


def test_every_link_inertia_is_physical() -> None:
    urdf = yourdfpy.URDF.load(str(packaged_urdf_path()), load_meshes=False)
    for link in urdf.robot.links:
        assert link.inertial is not None, link.name
        assert link.inertial.mass > 0, link.name
        inertia = np.asarray(link.inertial.inertia)
        np.testing.assert_allclose(inertia, inertia.T)
        a, b, c = np.linalg.eigvalsh(inertia)
        assert a > 0, link.name
        assert a + b >= c and a + c >= b and b + c >= a, link.name


def test_platform_totals_match_parameters(robot: MobileManipulator) -> None:
    """Chassis + two casters: 40 kg, COM at G, 11.525 kg m^2 about G (PARAMETERS.md)."""
    urdf = yourdfpy.URDF.load(str(packaged_urdf_path()), load_meshes=False)
    parts = []
    for name, offset in (
        ("base_link", np.zeros(3)),
        ("caster_front", urdf.joint_map["caster_front_joint"].origin[:3, 3]),
        ("caster_rear", urdf.joint_map["caster_rear_joint"].origin[:3, 3]),
    ):
        inertial = urdf.link_map[name].inertial
        parts.append((inertial.mass, offset + inertial.origin[:3, 3], inertial.inertia[2, 2]))
    m = sum(p[0] for p in parts)
    x_com = sum(p[0] * p[1][0] for p in parts) / m
    I_G = sum(Izz + mi * (c[0] ** 2 + c[1] ** 2) for mi, c, Izz in parts)
    assert m == pytest.approx(40.0)
    assert x_com == pytest.approx(0.0, abs=1e-12)
    assert pytest.approx(11.525, rel=1e-12) == I_G


# ---------------------------------------------------------------------- bad input
def test_missing_file_raises() -> None:
    with pytest.raises(URDFNotFoundError, match=r"nope\.urdf"):
        MobileManipulator.from_urdf("nope.urdf")


def test_malformed_xml_raises(tmp_path: Path) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text("<robot name='x'><link name='a'")
    with pytest.raises(URDFError, match="not a valid URDF"):
        MobileManipulator.from_urdf(path)


@pytest.mark.parametrize(
    ("joint", "wheels", "arm"),
    [
        ("wheel_left_joint", ("renamed_joint", "wheel_right_joint"), ("arm_joint_1", "arm_joint_2")),
        ("wheel_right_joint", ("wheel_left_joint", "renamed_joint"), ("arm_joint_1", "arm_joint_2")),
        ("arm_joint_1", ("wheel_left_joint", "wheel_right_joint"), ("renamed_joint", "arm_joint_2")),
    ],
)
def test_a_renamed_wheel_or_first_arm_joint_is_found_by_the_structure(
    tmp_path: Path, joint: str, wheels: tuple[str, str], arm: tuple[str, ...]
) -> None:
    """The wheels: the one coaxial pair of continuous joints; the arm: the joints from the platform to the tip."""
    xml = packaged_urdf_path().read_text().replace(f'name="{joint}"', 'name="renamed_joint"')
    path = tmp_path / "renamed.urdf"
    path.write_text(xml)
    robot = MobileManipulator.from_urdf(path)
    assert robot.layout.wheels == wheels and tuple(j.name for j in robot.layout.arm) == arm
    packaged = MobileManipulator.from_urdf()
    q = packaged.home_configuration([0.2, 0.1], 0.3)
    np.testing.assert_array_equal(robot.mass_matrix(q), packaged.mass_matrix(q))


def test_a_joint_in_the_named_arm_chain_that_is_not_named_is_refused(tmp_path: Path) -> None:
    xml = packaged_urdf_path().read_text().replace('name="arm_joint_2"', 'name="renamed_joint"')
    with pytest.raises(URDFError, match=r"only fixed joints may sit between .* 'renamed_joint'"):
        MobileManipulator.from_urdf_string(xml)


def test_urdf_without_tip_raises() -> None:
    xml = packaged_urdf_path().read_text().replace('name="tip"', 'name="hand"').replace('link="tip"', 'link="hand"')
    with pytest.raises(URDFError, match="tip"):
        MobileManipulator.from_urdf_string(xml)


@pytest.mark.parametrize(
    ("method", "args", "match"),
    [
        ("point_F", (np.zeros(6),), r"q has shape \(6,\), expected \(7,\)"),
        ("tip", ([0, 0, np.nan, 0, 0, 0, 0],), r"q\[2\] \(phi\) is nan"),
        ("reduced_dynamics", (np.zeros(7), [0, 0, np.inf, 0]), r"nu\[2\] \(arm_joint_1\) is inf"),
        ("forward_dynamics", (np.zeros(7), np.zeros(4), np.zeros(3)), r"tau has shape \(3,\)"),
        ("forward_dynamics", (np.zeros(7), np.zeros(4), [np.nan, 0, 0, 0]), r"tau\[0\] \(wheel_left\) is nan"),
        ("forward_dynamics", (np.zeros(7), np.zeros(4), np.zeros(4), np.ones(5)), r"tau_d has shape \(5,\)"),
        ("mass_matrix", ("abc",), "q must be a numeric vector"),
        ("task_jacobian", (np.zeros(7), np.zeros((2, 2))), r"nu has shape \(2, 2\)"),
    ],
)
def test_bad_input_raises_a_package_error(robot: MobileManipulator, method: str, args: tuple, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        getattr(robot, method)(*args)


def test_urdf_string_parse_error_is_a_package_error() -> None:
    with pytest.raises(URDFError):
        MobileManipulator.from_urdf_string(io.StringIO("x").read())


def test_task_positions_are_task_position_row_by_row(robot: MobileManipulator) -> None:
    q = np.random.default_rng(11).uniform(-3.0, 3.0, (200, 7))
    rows = np.array([robot.task_position(qi) for qi in q])
    assert np.abs(robot.task_positions(q) - rows).max() <= 1e-14
    with pytest.raises(InvalidInputError, match=r"expected \(N, 7\)"):
        robot.task_positions(q[:, :6])
    q[5, 3] = np.nan
    with pytest.raises(InvalidInputError, match=r"q\[5\]"):
        robot.task_positions(q)
