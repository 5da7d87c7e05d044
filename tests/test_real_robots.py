"""Real diff-drive mobile manipulators from their own URDFs (``tests/fixtures/robots``, see its README).

Each robot is loaded as a user would, naming only its end effector (TIAGo also opts in to the
inertia repair its file needs). Checked against references that do not go through mm_pin:

* the total mass against Pinocchio's on the raw URDF (planar root), the wheel radii and the
  track against the robots' README (read off the files by hand);
* the reduced mass matrix M_r against an independent SᵀMS: Pinocchio's ``crba`` on the raw
  URDF (every joint kept), with the locked joints at rest and this file's own S (rolling
  wheels of their own radius, the wheels' axis signs read from the raw model);
* the end effector's position against Pinocchio's forward kinematics on the raw model.
"""

from __future__ import annotations

import subprocess
import sys
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from mm_pin.errors import URDFError, URDFWarning
from mm_pin.model.robot import MobileManipulator

#: Copies of ../shared/robots (their README and licences with them), so that a clean clone tests them too.
ROBOTS = Path(__file__).resolve().parent / "fixtures" / "robots"

#: file, keywords, (r_L, r_R), track [m], actuators: the numbers from tests/fixtures/robots/README.md.
CASES = {
    "turtlebot3-omx": (
        "turtlebot3_waffle_pi_open_manipulator_x.urdf",
        {"end_effector": "end_effector_link"},
        (0.033, 0.033),
        0.288,
        6,
    ),
    "locobot-px100": (
        "locobot_px100_kobuki.urdf",
        {"end_effector": "locobot/ee_gripper_link"},
        (0.0352, 0.0350),
        0.230,
        6,
    ),
    "locobot-wx250s": (
        "locobot_wx250s_create3.urdf",
        {"end_effector": "locobot/ee_gripper_link"},
        (0.03575, 0.03575),
        0.233,
        8,
    ),
    "tiago": (
        "tiago_pal_gripper.urdf",
        {"end_effector": "arm_tool_link", "repair_inertia": True},
        (0.0985,) * 2,
        0.4044,
        10,
    ),
}

pytestmark = pytest.mark.skipif(not ROBOTS.is_dir(), reason=f"the real robots' URDFs are not at {ROBOTS}")


def _load(case: str) -> tuple[MobileManipulator, Path]:
    name, keywords, *_ = CASES[case]
    path = ROBOTS / name
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)
        return MobileManipulator.from_urdf(path, **keywords), path


def _raw(robot: MobileManipulator, path: Path) -> pin.Model:
    """Pinocchio's model of the file itself (of the repaired text when the robot repaired inertias)."""
    if robot.inertia_repairs:
        return pin.buildModelFromXML(robot.urdf_xml, pin.JointModelPlanar())
    return pin.buildModelFromUrdf(str(path), pin.JointModelPlanar())


def _raw_configuration(raw: pin.Model, robot: MobileManipulator, q: np.ndarray) -> np.ndarray:
    """The raw model's configuration at the physical q: every joint not in the robot at rest."""
    out = pin.neutral(raw)
    out[0:4] = (q[0], q[1], np.cos(q[2]), np.sin(q[2]))
    for value, name in zip(q[3:], robot.layout.actuated_joints, strict=True):
        jid = raw.getJointId(name)
        i = raw.idx_qs[jid]
        if raw.nqs[jid] == 2:
            out[i : i + 2] = (np.cos(value), np.sin(value))
        else:
            out[i] = value
    return out


def _random_q(robot: MobileManipulator, rng: np.random.Generator) -> np.ndarray:
    arm = [rng.uniform(max(lo, -2.0), min(hi, 2.0)) for lo, hi in robot.arm_joint_limits]
    return np.concatenate((rng.uniform(-1.0, 1.0, 2), rng.uniform(-np.pi, np.pi, 3), arm))


@pytest.mark.parametrize("case", sorted(CASES))
def test_mass_wheels_and_track_agree_with_pinocchio_and_the_files(case: str) -> None:
    robot, path = _load(case)
    _, _, radii, track, n = CASES[case]
    raw = pin.buildModelFromUrdf(str(path), pin.JointModelPlanar())
    assert abs(pin.computeTotalMass(robot.model) - pin.computeTotalMass(raw)) <= 1e-12 * pin.computeTotalMass(raw)
    np.testing.assert_allclose(robot.geometry.radii, radii, rtol=0, atol=1e-12)
    assert abs(2 * robot.geometry.b - track) <= 1e-12
    assert robot.layout.n == n
    assert robot.casters, "every one of these robots has casters"


@pytest.mark.parametrize("case", sorted(CASES))
def test_reduced_mass_matrix_equals_an_independent_st_m_s(case: str) -> None:
    robot, path = _load(case)
    raw = _raw(robot, path)
    data = raw.createData()
    _, _, (rL, rR), track, n = CASES[case]
    b = 0.5 * track
    # This file's own S on the raw model's velocity (every joint kept; locked ones get no column).
    pin.forwardKinematics(raw, data, pin.neutral(raw))
    wheels = [raw.getJointId(w) for w in robot.layout.wheels]
    signs = []
    pin.computeJointJacobians(raw, data, pin.neutral(raw))
    for jid in wheels:
        local = pin.getJointJacobian(raw, data, jid, pin.LOCAL)[3:, raw.idx_vs[jid]]  # the axis, joint frame
        signs.append(float(np.sign((data.oMi[jid].rotation @ local)[1])))
    sL, sR = signs
    S = np.zeros((raw.nv, n))
    S[0, 0], S[0, 1] = 0.5 * rL * sL, 0.5 * rR * sR
    S[2, 0], S[2, 1] = -0.5 * rL * sL / b, 0.5 * rR * sR / b
    for col, name in enumerate(robot.layout.actuated_joints):
        S[raw.idx_vs[raw.getJointId(name)], col] = 1.0
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = _random_q(robot, rng)
        M = pin.crba(raw, data, _raw_configuration(raw, robot, q))
        M = np.triu(M) + np.triu(M, 1).T
        expected = S.T @ M @ S
        M_r, _ = robot.reduced_dynamics(q, np.zeros(n))
        assert np.abs(M_r - expected).max() <= 1e-12 * np.abs(expected).max(), case


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_end_effector_is_where_pinocchio_puts_it(case: str) -> None:
    robot, path = _load(case)
    raw = _raw(robot, path)
    data = raw.createData()
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = _random_q(robot, rng)
        pin.framesForwardKinematics(raw, data, _raw_configuration(raw, robot, q))
        E = data.oMf[raw.getFrameId(robot.end_effector)].translation
        np.testing.assert_allclose(robot.tip_3d(q), E, rtol=0, atol=1e-12)


def test_every_impossible_inertia_is_listed_at_once_and_the_repair_is_opt_in() -> None:
    path = ROBOTS / "tiago_pal_gripper.urdf"
    with pytest.raises(URDFError, match=r"5 links have an invalid inertial") as info:
        MobileManipulator.from_urdf(path, end_effector="arm_tool_link")
    for link in ("base_antenna_left_link", "base_antenna_right_link", "arm_1_link", "gripper_left_finger_link"):
        assert link in str(info.value)
    assert "repair_inertia=True" in str(info.value)
    with pytest.warns(URDFWarning, match=r"repaired inertia of link 'arm_1_link'"):
        robot = MobileManipulator.from_urdf(path, end_effector="arm_tool_link", repair_inertia=True)
    assert len(robot.inertia_repairs) == 5
    for repair in robot.inertia_repairs:  # physical now: each moment at most the sum of the other two
        a, b, c = repair.after
        assert c <= a + b + 1e-12 * (a + b + c) and a >= -1e-12 * c


def test_a_cad_rounded_wheel_axis_loads_with_a_warning_that_states_the_angle() -> None:
    """TurtleBot3's wheel joints have rpy = -1.57 for -pi/2: the axis is 8e-4 rad off the axle."""
    with pytest.warns(URDFWarning, match=r"wheel_left_joint axis is 0\.000796 rad"):
        MobileManipulator.from_urdf(ROBOTS / CASES["turtlebot3-omx"][0], end_effector="end_effector_link")


def test_mm_pin_info_reports_what_was_detected() -> None:
    name = CASES["locobot-px100"][0]
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "mm_pin.cli",
            "--urdf",
            str(ROBOTS / name),
            "--end-effector",
            "locobot/ee_gripper_link",
            "info",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert "wheels wheel_left_joint (left), wheel_right_joint (right): r_L = 0.0352 m, r_R = 0.035 m" in text
    assert "track 2b = 0.23 m" in text
    assert "mass 7.80" in text and "casters locobot/caster_back_link, locobot/caster_front_link" in text
    for joint in ("waist", "shoulder", "elbow", "wrist_angle"):
        assert f"arm joint {joint} (revolute)" in text
    assert "locked (5): " in text and "pan = 0" in text


def test_an_arm_that_is_not_one_chain_to_the_end_effector_is_refused() -> None:
    path = ROBOTS / CASES["locobot-px100"][0]
    with pytest.raises(URDFError, match=r"arm joint 'pan' hangs from joint 'root_joint', expected 'shoulder'"):
        MobileManipulator.from_urdf(path, arm=["waist", "shoulder", "pan"], end_effector="locobot/ee_gripper_link")
    arm = ["waist", "shoulder", "elbow", "wrist_angle"]  # with E on the camera (its pan and tilt locked)
    with pytest.raises(URDFError, match=r"end effector 'locobot/camera_link' moves with joint 'root_joint'"):
        MobileManipulator.from_urdf(path, arm=arm, end_effector="locobot/camera_link")


def test_a_toml_robot_table_names_what_is_what_and_the_command_line_wins(tmp_path: Path) -> None:
    from mm_pin.cli.common import load_robot
    from mm_pin.cli.program import build_parser
    from mm_pin.experiments.config import load_config

    name = CASES["tiago"][0]
    (tmp_path / "tiago.toml").write_text(
        f'[robot]\nurdf = "{ROBOTS / name}"\nend_effector = "arm_tool_link"\nrepair_inertia = true\n'
        "locked = { head_1_joint = 0.5 }\n"
    )
    config = load_config(tmp_path / "tiago.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)
        robot = load_robot(build_parser().parse_args(["info"]), config)
        assert ("head_1_joint", 0.5) in robot.locked and robot.end_effector == "arm_tool_link"
        args = build_parser().parse_args(["--end-effector", "arm_7_link", "info"])
        assert load_robot(args, config).end_effector == "arm_7_link"
    with pytest.raises(Exception, match=r"\[robot\]\.wheel_radius = -1"):
        (tmp_path / "bad.toml").write_text("[robot]\nwheel_radius = -1\n")
        load_config(tmp_path / "bad.toml")


@pytest.mark.parametrize("case", sorted(CASES))
def test_it_is_drawn_without_its_meshes(case: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The files keep their package:// mesh URIs (meshes not shipped): each link is drawn as its collision shape."""
    from mm_pin import viz as vz

    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    robot, _ = _load(case)
    root = ET.fromstring(robot.urdf_xml)
    meshes = [link.get("name") for link in root.iter("link") if link.find("visual/geometry/mesh") is not None]
    with pytest.warns(URDFWarning, match=rf"{len(meshes)} visual mesh\(es\) drawn as a primitive"):
        visual = vz.RobotVisual(robot, vz.create_viewer(offline=True))
    assert len(visual.stand_ins) == len(meshes) > 0
    placements = visual.placements(robot.home_configuration([0.0, 0.0], 0.0))
    assert len(placements) == len(visual.geometry_names)
    assert all(np.isfinite(H).all() for H in placements.values())


def _example_robot_data_tiago() -> Path | None:
    """TIAGo's URDF in Pinocchio's robot collection (the example-robot-data wheel), or None where it is absent."""
    import importlib.metadata

    try:
        files = importlib.metadata.files("example-robot-data") or []
    except importlib.metadata.PackageNotFoundError:
        return None
    found = [f for f in files if str(f).endswith("tiago_description/robots/tiago.urdf")]
    return Path(str(found[0].locate())) if found else None


def test_the_tiago_of_example_robot_data_loads_and_replays_with_its_meshes(tmp_path: Path) -> None:
    from mm_pin import viz as vz
    from mm_pin.experiments.scenarios import default_gains, make_controller, paper_initial_state
    from mm_pin.references import PointToPointReference
    from mm_pin.sim.simulator import Simulator

    path = _example_robot_data_tiago()
    if path is None:
        pytest.skip("example-robot-data (a dev dependency) is not installed")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)  # the same five inertias as the PAL file's, repaired
        robot = MobileManipulator.from_urdf(path, end_effector="arm_tool_link", repair_inertia=True)
    raw = pin.buildModelFromUrdf(str(path), pin.JointModelPlanar())
    assert abs(pin.computeTotalMass(robot.model) - pin.computeTotalMass(raw)) <= 1e-12 * pin.computeTotalMass(raw)
    assert robot.layout.n == 10 and robot.geometry.radii == (0.0985, 0.0985)
    q0, nu0 = paper_initial_state(robot)
    task = robot.task_position(q0)
    law = make_controller("computed-torque", robot, PointToPointReference(task, task, 1.0), default_gains(robot), 1e-3)
    run = Simulator(robot).run(law, q0, nu0, 0.05)
    assert run.metadata["status"] == "completed"
    with warnings.catch_warnings():
        warnings.simplefilter("error", URDFWarning)  # every mesh found: no stand-in
        page = vz.export_html(run, tmp_path / "tiago.html", robot)
    html = Path(page).read_text()
    assert html.count("_meshfile") > 0


def test_tiago_stretched_out_carries_its_weight_where_its_centre_of_mass_is() -> None:
    """At rest the loads' total is m g and their centre of pressure Pinocchio's centre of mass (x, y).

    TIAGo with its arm folded, then stretched forward (E 0.85 m ahead at 0.9 m): both stand, and
    stretching moves the centre of pressure forward and the tip-over margin down by as much.
    """
    from mm_pin.model.inverse_kinematics import arm_for_tip
    from mm_pin.plants.loads import SupportLoads

    robot, _ = _load("tiago")
    loads = SupportLoads(robot)
    mass = pin.computeTotalMass(robot.model)
    rest = np.zeros(robot.layout.n)
    folded = robot.home_configuration([0.0, 0.0], 0.0)
    stretched = arm_for_tip(robot, (0.0, 0.0, 0.0), [0.85, -0.15, 0.9])
    cops, margins = [], []
    for q in (folded, stretched):
        total, mx, my = loads.resultant(loads.wrench(q, rest, rest))
        data = robot.model.createData()
        com = pin.centerOfMass(robot.model, data, robot.q_to_pinocchio(q))
        assert total == pytest.approx(-mass * robot.model.gravity.linear[2], rel=1e-12)
        np.testing.assert_allclose([mx / total, my / total], com[:2] - q[:2], atol=1e-9)  # about G, heading 0
        assert np.all(loads.normal_forces(q, rest, rest) > 0)
        cops.append(com[:2] - q[:2])
        margins.append(loads.tip_margin(q, rest, rest))
    assert cops[1][0] > cops[0][0] + 0.02  # the arm's weight moves forward
    assert 0 < margins[1] < margins[0]


def test_a_real_robot_run_replays_to_html_without_its_meshes(tmp_path: Path) -> None:
    """simulate --config examples/tiago.toml -o run.npz, then view --html: the stored robot, drawn without meshes."""
    example = Path(__file__).resolve().parent.parent / "examples" / "tiago.toml"
    cli = [sys.executable, "-m", "mm_pin.cli"]
    sim = subprocess.run(
        [*cli, "simulate", "--config", str(example), "--duration", "0.3", "-q", "-o", str(tmp_path / "run.npz")],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert sim.returncode == 0, sim.stderr
    view = subprocess.run(
        [*cli, "view", str(tmp_path / "run.npz"), "--html", str(tmp_path / "run.html")],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
    )
    assert view.returncode == 0, view.stderr
    assert "visual mesh(es) drawn as a primitive" in view.stderr
    from tests.test_cli import html_commands

    commands = html_commands((tmp_path / "run.html").read_text())
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {"/meshcat/mm_pin/run/visuals/arm_1_link_0", "/meshcat/mm_pin/run/visuals/wheel_left_link_0"} <= objects
    assert "/meshcat/mm_pin/run/traces/tip" in objects
    assert sum(c["type"] == "set_animation" for c in commands) == 1
