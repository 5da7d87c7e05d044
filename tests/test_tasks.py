"""Tasks for any robot: the platform point, the start from inverse kinematics, the example runs.

References that do not go through the code under test: Pinocchio's forward kinematics on
the robot's own model (E and the platform point), the joint limits of the URDF, the drive
limits of the URDF, and the rigid-body law that a reference rotating rigidly with a
rolling platform is followed exactly by computed torque (an exact model inverse).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from mm_pin.errors import InvalidInputError, URDFError, URDFWarning
from mm_pin.experiments.compare import run_one
from mm_pin.experiments.config import load_config, parse_config
from mm_pin.experiments.scenarios import Scenario, initial_state, scenario_reference
from mm_pin.experiments.tasks import CircleTask
from mm_pin.model.inverse_kinematics import LIMIT_MARGIN, arm_for_tip
from mm_pin.model.robot import MobileManipulator

HERE = Path(__file__).resolve().parent
ROBOTS = HERE / "fixtures" / "robots"
EXAMPLES = HERE.parent / "examples"
TB3 = ROBOTS / "turtlebot3_waffle_pi_open_manipulator_x.urdf"


def _quiet(**keywords: object) -> MobileManipulator:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)
        return MobileManipulator.from_urdf(TB3, end_effector="end_effector_link", **keywords)  # type: ignore[arg-type]


def _frame_position(robot: MobileManipulator, q: np.ndarray, frame: str) -> np.ndarray:
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, robot.q_to_pinocchio(q))
    return data.oMf[model.getFrameId(frame)].translation.copy()


def test_the_platform_point_is_where_the_platform_carries_it() -> None:
    robot = _quiet(platform_point=(0.1, -0.03))
    rng = np.random.default_rng(4)
    for _ in range(5):
        x, y, phi = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-np.pi, np.pi)
        q = np.concatenate(([x, y, phi], rng.uniform(-1, 1, 2), robot.home_posture()))
        F = robot.task_position(q)[:2]
        c, s = np.cos(phi), np.sin(phi)
        np.testing.assert_allclose(F, [x + 0.1 * c + 0.03 * s, y + 0.1 * s - 0.03 * c], atol=1e-12)
    assert (robot.geometry.d, robot.geometry.d_y) == (0.1, -0.03)


def test_a_platform_point_behind_the_axle_is_warned_about_and_one_ahead_is_not() -> None:
    with pytest.warns(URDFWarning, match=r"0\.08 m behind the axle.*platform_point"):
        MobileManipulator.from_urdf(TB3, end_effector="end_effector_link")
    with warnings.catch_warnings():
        warnings.simplefilter("error", URDFWarning)
        warnings.filterwarnings("ignore", ".*wheel_.*axis is", URDFWarning)
        MobileManipulator.from_urdf(TB3, end_effector="end_effector_link", platform_point=(0.1, 0.0))


def test_the_constructor_refuses_a_geometry_that_misplaces_f() -> None:
    from dataclasses import replace

    robot = _quiet()
    moved = replace(robot.geometry, d=robot.geometry.d + 0.05)
    with pytest.raises(URDFError, match=r"puts F at .* but F \(the arm's first joint\) is at \(-0\.08, 0\)"):
        MobileManipulator(robot.model, moved, robot.urdf_xml, robot.source, robot.layout, robot.end_effector)


@pytest.mark.parametrize("value", [(0.1,), ("a", 0.0), (np.nan, 0.0), (0.0, 0.1), (5e3, 0.0)])
def test_a_bad_platform_point_is_refused_by_name(value: tuple) -> None:
    with pytest.raises(InvalidInputError, match="platform_point"):
        _quiet(platform_point=value)


def test_inverse_kinematics_puts_e_exactly_where_asked_within_the_limits() -> None:
    robot = _quiet(platform_point=(0.1, 0.0))
    pose = (2.0, -1.0, 0.7)
    for tip in ([2.05, -0.9, 0.2], [1.9, -1.05, 0.3], [2.1, -0.95, 0.12]):
        q = arm_for_tip(robot, pose, tip)
        np.testing.assert_allclose(q[:5], [*pose, 0.0, 0.0])
        np.testing.assert_allclose(_frame_position(robot, q, "end_effector_link"), tip, atol=1e-9)
        for value, (lo, hi) in zip(q[5:], robot.arm_joint_limits, strict=True):
            inset = LIMIT_MARGIN * (hi - lo)
            assert lo + inset - 1e-12 <= value <= hi - inset + 1e-12


def test_an_unreachable_tip_is_refused_with_the_distance_left() -> None:
    robot = _quiet(platform_point=(0.1, 0.0))
    with pytest.raises(InvalidInputError, match=r"E cannot reach .* m short at best"):
        arm_for_tip(robot, (0.0, 0.0, 0.0), [1.0, 0.0, 0.2])


def test_a_circle_task_starts_on_its_path_at_rest_and_rotates_rigidly() -> None:
    robot = _quiet(platform_point=(0.1, 0.0))
    task = CircleTask(radius=5.0, speed=0.25, tip=(-0.05, 0.02, 0.25))
    scenario = Scenario("none", duration=2.0, settle=1.0, start="ramped", ramp_time=1.0, task=task)
    q0, nu0 = initial_state(robot, scenario)
    assert not nu0.any()
    np.testing.assert_allclose(q0[:3], [5.0, 0.0, np.pi / 2])
    E = _frame_position(robot, q0, "end_effector_link")
    np.testing.assert_allclose(E, [5.0 - 0.02, -0.05, 0.25 - robot.geometry.root_height], atol=1e-9)
    reference = scenario_reference(robot, scenario)
    start = reference.sample(0.0)
    np.testing.assert_allclose(start.position, robot.task_position(q0), atol=1e-12)
    assert not start.velocity.any()
    # after the ramp: the start's task rotated about the origin by the rate times (t - T/2)
    t, rate = 1.7, 0.25 / 5.0
    angle = rate * (t - 0.5)
    c, s = np.cos(angle), np.sin(angle)
    p0, p = robot.task_position(q0), reference.sample(t).position
    names = robot.layout.task_names
    for point in ("F", "E"):
        x0, y0 = p0[names.index(f"x_{point}")], p0[names.index(f"y_{point}")]
        np.testing.assert_allclose(
            [p[names.index(f"x_{point}")], p[names.index(f"y_{point}")]], [c * x0 - s * y0, s * x0 + c * y0]
        )
    np.testing.assert_allclose(p[names.index("phi")], np.pi / 2 + angle)
    held = [i for i, r in enumerate(names) if r == "z_E" or r.startswith("theta_")]
    np.testing.assert_allclose(p[held], p0[held])


def test_a_task_needs_the_ramped_start() -> None:
    with pytest.raises(InvalidInputError, match="expected start = 'ramped'"):
        Scenario("none", task=CircleTask())
    with pytest.raises(InvalidInputError, match=r"start 'paper' with a \[task\]"):
        parse_config({"task": {}, "scenario": {"start": "paper"}}).scenario("none")


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ({"tip": [0.1]}, r"\[task\]\.tip = \[0\.1\], expected \[forward, left, height\]"),
        ({"radius": 0.0}, r"\[task\]\.radius = 0\.0, expected a finite number > 0"),
        ({"posture": ["a"]}, r"\[task\]\.posture"),
        ({"speeed": 0.2}, r"unknown config key \[task\]\.speeed \(did you mean speed\?\)"),
    ],
)
def test_a_bad_task_table_is_refused_by_key(table: dict, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        parse_config({"task": table})


def test_a_replayed_run_rebuilds_the_robot_with_its_platform_point() -> None:
    robot = _quiet(platform_point=(0.1, 0.0))
    scenario = Scenario("none", duration=0.05, settle=0.02, start="ramped", task=CircleTask(tip=(-0.05, 0.0, 0.25)))
    result = run_one(robot, "computed-torque", scenario).result
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)
        again = result.robot()
    assert again.options.platform_point == (0.1, 0.0)
    np.testing.assert_allclose(again.task_position(result.q[-1]), robot.task_position(result.q[-1]), atol=1e-15)


EXAMPLE_FILES = sorted(EXAMPLES.glob("*.toml"))


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=[p.stem for p in EXAMPLE_FILES])
def test_each_example_runs_valid_within_the_urdf_limits_compiled(path: Path) -> None:
    """RAC-AFC, RAC-PIAFC and computed torque: compiled, never beyond the drives, every contact loaded."""
    config = load_config(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)
        robot = MobileManipulator.from_urdf(config.urdf, **config.robot_options)
    scenario = config.scenario("none", duration=5.0, settle=4.0)
    gains = config.gain_set(None, robot)
    effort, speed = robot.effort_limits, robot.velocity_limits
    for law in ("rac-afc", "rac-piafc", "computed-torque"):
        outcome = run_one(robot, law, scenario, gains=gains)
        result, metrics = outcome.result, outcome.metrics
        assert result.metadata["status"] == "completed", (law, result.metadata["reason"])
        assert result.metadata["backend"] == "native" and result.metadata["law_mode"] == "compiled"
        assert metrics.valid_fraction == 1.0, (law, metrics.valid_intervals)
        assert min(metrics.normal_load_min_N) > 0 and metrics.tip_margin_min_m > 0
        assert np.all(np.abs(result.tau) <= effort * (1 + 1e-12)), law
        assert np.all(np.abs(result.nu) <= speed), law
        assert not any(metrics.saturation_s), law
        assert metrics.tip_error_max_m < (1e-6 if law == "computed-torque" else 1e-4), (law, metrics.tip_error_max_m)


def test_margins_on_the_task_circle_and_a_law_without_an_equilibrium_is_said_so() -> None:
    """Plain RAC cannot hold a gravity-loaded arm: no equilibrium within the limits, one row saying so."""
    from mm_pin.experiments.margins import margins_table
    from mm_pin.stability.margins import margins_markdown

    config = load_config(EXAMPLES / "turtlebot3_open_manipulator_x.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", URDFWarning)
        robot = MobileManipulator.from_urdf(config.urdf, **config.robot_options)
    assert config.task is not None
    records = margins_table(robot, ["rac", "rac-afc"], reference=config.task.circle(robot))
    rac, afc = records
    assert rac["verdict"] == "no equilibrium" and "outside joint" in str(rac["reason"])
    assert afc["stable"] is True and 0 < float(afc["disk_margin"]) < 1  # type: ignore[arg-type]
    table = margins_markdown(records)
    assert "| rac | default | no equilibrium |" in table and "rac (default): the operating point" in table


def test_a_height_for_an_arm_that_moves_e_in_the_plane_is_refused() -> None:
    planar = MobileManipulator.from_urdf()
    with pytest.raises(InvalidInputError, match=r"gives a height, but this arm moves E in the plane"):
        CircleTask(tip=(0.5, -0.3, 0.2)).start(planar)
    q0, _ = CircleTask(tip=(0.5, -0.3)).start(planar)
    np.testing.assert_allclose(planar.tip(q0), [10.0 + 0.3, 0.5], atol=1e-9)


def test_tune_refuses_gamma_and_gain_margin_together() -> None:
    from mm_pin.design import afc_inertia

    with pytest.raises(InvalidInputError, match="gamma and gain_margin both given"):
        afc_inertia(MobileManipulator.from_urdf(), grid=9, gamma=0.99, gain_margin=1.35)
