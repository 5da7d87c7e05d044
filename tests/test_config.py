"""mm_pin.experiments.config: the TOML run configuration, its defaults, precedence and every error message."""

from __future__ import annotations

import re
import shutil
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import mm_pin.experiments.config as config_module
from mm_pin.errors import InvalidInputError
from mm_pin.experiments.config import RunConfig, load_config, parse_config
from mm_pin.experiments.scenarios import PAPER_GAINS, PAPER_SCENARIOS, TUNED_GAINS
from mm_pin.model.robot import MobileManipulator, packaged_urdf_path
from mm_pin.sensors import SensorSpec


def docstring_example() -> str:
    """The TOML example of the module docstring (the indented block after 'Example')."""
    doc = config_module.__doc__ or ""
    block = doc.split("Example (every key shown)::", 1)[1].split("\n\nEvery unknown key", 1)[0]
    lines = [line[4:] if line.startswith("    ") else line for line in block.strip("\n").splitlines()]
    return "\n".join(lines) + "\n"


def test_the_documented_example_is_valid_and_means_what_it_says(tmp_path: Path) -> None:
    shutil.copy(packaged_urdf_path(), tmp_path / "my_robot.urdf")
    (tmp_path / "run.toml").write_text(docstring_example())
    cfg = load_config(tmp_path / "run.toml")
    assert cfg.urdf == tmp_path / "my_robot.urdf"  # relative to the file's folder
    assert cfg.robot_options == {
        "wheels": ("wheel_left_joint", "wheel_right_joint"),
        "arm": ("arm_joint_1", "arm_joint_2"),
        "end_effector": "tip",
        "casters": ("caster_front", "caster_rear"),
        "wheel_radius": 0.11,
        "repair_inertia": False,
        "locked": {},
    }
    assert cfg.disturbances == ("vibration",)
    assert (cfg.duration, cfg.dt, cfg.Ts, cfg.sensors, cfg.payload_kg, cfg.settle) == (
        15.0,
        0.001,
        0.001,
        "ideal",
        0.0,
        5.0,
    )
    gains = cfg.gain_set()
    np.testing.assert_array_equal(gains.rac.Kp, TUNED_GAINS.rac.Kp)
    np.testing.assert_array_equal(gains.rac.Kd, TUNED_GAINS.rac.Kd)
    np.testing.assert_array_equal(gains.IN, TUNED_GAINS.IN)
    np.testing.assert_array_equal(gains.IN_P, TUNED_GAINS.IN_P)
    np.testing.assert_array_equal(gains.IN_I, TUNED_GAINS.IN_I)
    assert gains.rac.heading_weight == 1.0
    assert gains.name == "tuned+run.toml"
    scenario = cfg.scenario("vibration")
    assert scenario == PAPER_SCENARIOS["vibration"]


def test_the_documented_task_and_platform_point_mean_what_they_say(tmp_path: Path) -> None:
    """The example's commented-out [task] and platform_point, switched on."""
    from mm_pin.experiments.tasks import CircleTask

    shutil.copy(packaged_urdf_path(), tmp_path / "my_robot.urdf")
    text = docstring_example().replace("# [task]", "[task]").replace('start = "paper"', 'start = "ramped"')
    text = "\n".join(
        line[2:]
        if line.startswith("# ") and line[2:].split(" ")[0] in {"radius", "speed", "tip", "posture", "platform_point"}
        else line
        for line in text.splitlines()
    )
    (tmp_path / "run.toml").write_text(text)
    cfg = load_config(tmp_path / "run.toml")
    assert cfg.robot_options["platform_point"] == (0.1, 0.0)
    assert cfg.task == CircleTask(radius=10.0, speed=0.2, tip=(0.3, -0.2, 0.4), posture=(0.0, 0.5))
    assert cfg.scenario("none").task == cfg.task


def test_an_empty_file_keeps_every_default(tmp_path: Path) -> None:
    (tmp_path / "empty.toml").write_text("# nothing\n")
    cfg = load_config(tmp_path / "empty.toml")
    assert cfg == RunConfig(source=tmp_path / "empty.toml")
    assert cfg.gain_set() is TUNED_GAINS
    assert cfg.disturbance_names() == ["none"]
    assert cfg.disturbance_names(default=("none", "impact")) == ["none", "impact"]
    for name, scenario in PAPER_SCENARIOS.items():
        assert cfg.scenario(name) == scenario


def test_gains_override_single_entries_of_their_base() -> None:
    cfg = parse_config({"gains": {"base": "paper", "IN": [0.4, 0.4, 0.1, 0.02], "heading_weight": 0}})
    gains = cfg.gain_set()
    np.testing.assert_array_equal(gains.IN, [0.4, 0.4, 0.1, 0.02])
    np.testing.assert_array_equal(gains.IN_P, PAPER_GAINS.IN_P)
    np.testing.assert_array_equal(gains.IN_I, PAPER_GAINS.IN_I)
    np.testing.assert_array_equal(gains.rac.Kp, PAPER_GAINS.rac.Kp)
    assert gains.rac.heading_weight == 0.0
    assert gains.name == "paper+config"
    assert parse_config({"gains": {"base": "paper"}}).gain_set() is not None
    assert parse_config({"gains": {"base": "paper"}}).gain_set().name == "paper"


def test_command_line_values_override_the_file() -> None:
    cfg = parse_config(
        {
            "gains": {"IN": [0.4, 0.4, 0.1, 0.02]},
            "scenario": {"disturbance": ["none", "impact"], "duration": 8.0, "settle": 2.0},
        }
    )
    assert cfg.gain_set("paper") is PAPER_GAINS  # --gains replaces the whole [gains] table
    assert cfg.disturbance_names() == ["none", "impact"]
    assert cfg.disturbance_names(["vibration"]) == ["vibration"]
    assert cfg.scenario("impact").duration == 8.0
    assert cfg.scenario("impact").settle == 2.0
    quick = cfg.scenario("impact", duration=3.0, settle=1.0)
    assert (quick.duration, quick.settle, quick.name) == (3.0, 1.0, "impact")
    with pytest.raises(InvalidInputError, match=r"\[scenario\]\.settle = 2 s must be shorter than the duration 1 s"):
        cfg.scenario("impact", duration=1.0)
    with pytest.raises(InvalidInputError, match="unknown gain set 'magic'"):
        cfg.gain_set("magic")
    with pytest.raises(InvalidInputError, match="unknown disturbance 'earthquake'"):
        cfg.disturbance_names(["earthquake"])


def test_scenario_settings() -> None:
    cfg = parse_config({"scenario": {"dt": 0.0005, "sensors": "prototype", "payload_kg": 1, "duration": 4}})
    s = cfg.scenario("vibration")
    assert (s.dt, s.Ts, s.payload_kg, s.duration, s.settle) == (0.0005, 0.0005, 1.0, 4.0, 2.0)  # Ts defaults to dt
    assert s.sensors == SensorSpec.prototype()
    assert s.disturbance == PAPER_SCENARIOS["vibration"].disturbance
    s = parse_config({"scenario": {"Ts": 0.004}}).scenario("none")
    assert (s.dt, s.Ts) == (0.001, 0.004)
    assert parse_config({"scenario": {"sensors": "ideal"}}).scenario("none").sensors == SensorSpec.ideal()


def test_relative_urdf_is_resolved_against_the_file(tmp_path: Path) -> None:
    (tmp_path / "robots").mkdir()
    shutil.copy(packaged_urdf_path(), tmp_path / "robots" / "r.urdf")
    cfg = parse_config({"robot": {"urdf": "robots/r.urdf"}}, source=tmp_path / "cfg.toml")
    assert cfg.urdf == tmp_path / "robots" / "r.urdf"
    absolute = parse_config({"robot": {"urdf": str(packaged_urdf_path())}})
    assert absolute.urdf == packaged_urdf_path()


ACTUATORS = r"\(wheel_left, wheel_right, arm_joint_1, arm_joint_2\)"
TASKS = r"\(x_F, y_F, phi, x_E, y_E\)"


@pytest.mark.parametrize(
    ("data", "message"),
    [
        # structure
        (
            {"gainz": {}},
            r"unknown config key 'gainz' at the top level; valid tables: \[gains\], \[robot\], \[scenario\]",
        ),
        ({"duration": 3}, r"unknown config key 'duration' at the top level \(did you mean \[scenario\]\.duration\?\)"),
        ({"gains": 3}, r"config key \[gains\] must be a table"),
        ({"gains": {"Kq": [1, 2, 3]}}, r"unknown config key \[gains\]\.Kq \(did you mean Kp\?\); valid keys: IN, IN_I"),
        ({"scenario": {"Durration": 3}}, r"unknown config key \[scenario\]\.Durration \(did you mean duration\?\)"),
        ({"robot": {"path": "x"}}, r"unknown config key \[robot\]\.path; valid keys: arm, casters, .*, urdf"),
        ({"robot": {"wheels": ["a"]}}, r"\[robot\]\.wheels = \['a'\], expected a list of 2 names"),
        ({"robot": {"locked": {"j": "x"}}}, r"\[robot\]\.locked\.j = 'x', expected a finite number"),
        ({"robot": {"repair_inertia": 1}}, r"\[robot\]\.repair_inertia = 1, expected true or false"),
        # gains
        ({"gains": {"IN": [1, 2, 3]}}, rf"config key \[gains\]\.IN has 3 values, expected 4 {ACTUATORS}"),
        ({"gains": {"IN_P": [1, 2, 3, 4, 5]}}, rf"config key \[gains\]\.IN_P has 5 values, expected 4 {ACTUATORS}"),
        ({"gains": {"Kp": [1, 2, 3, 4]}}, rf"config key \[gains\]\.Kp has 4 values, expected 5 {TASKS}"),
        ({"gains": {"Kd": 320}}, rf"config key \[gains\]\.Kd = 320, expected a list of 5 numbers {TASKS}"),
        ({"gains": {"Kp": [1, 2, "x", 4, 5]}}, r"\[gains\]\.Kp\[2\] \(phi\) = 'x', expected a finite number"),
        ({"gains": {"Kp": [1, 2, 3, 4, float("nan")]}}, r"\[gains\]\.Kp\[4\] \(y_E\) = nan, expected a finite number"),
        ({"gains": {"Kd": [1, True, 3, 4, 5]}}, r"\[gains\]\.Kd\[1\] \(y_F\) = True, expected a finite number"),
        ({"gains": {"Kd": [1, -2, 3, 4, 5]}}, r"\[gains\]\.Kd\[1\] \(y_F\) = -2, expected >= 0"),
        ({"gains": {"IN": [0.3, 0.3, 0, 0.01]}}, r"\[gains\]\.IN\[2\] \(arm_joint_1\) = 0, expected > 0"),
        ({"gains": {"IN_I": [0, 0, 0, -1]}}, r"\[gains\]\.IN_I\[3\] \(arm_joint_2\) = -1, expected >= 0"),
        ({"gains": {"heading_weight": -1}}, r"\[gains\]\.heading_weight = -1, expected a finite number >= 0"),
        ({"gains": {"base": "magic"}}, r"\[gains\]\.base = 'magic', expected one of 'default', 'paper', 'tuned'"),
        # scenario
        ({"scenario": {"duration": -1}}, r"\[scenario\]\.duration = -1, expected a finite number > 0"),
        ({"scenario": {"duration": 0}}, r"\[scenario\]\.duration = 0, expected a finite number > 0"),
        ({"scenario": {"duration": "15 s"}}, r"\[scenario\]\.duration = '15 s', expected a finite number > 0"),
        ({"scenario": {"dt": float("inf")}}, r"\[scenario\]\.dt = inf, expected a finite number > 0"),
        ({"scenario": {"payload_kg": -0.5}}, r"\[scenario\]\.payload_kg = -0.5, expected a finite number >= 0"),
        ({"scenario": {"Ts": 0.0015}}, r"\[scenario\]\.Ts = 0\.0015 s, expected an integer multiple of dt = 0\.001 s"),
        ({"scenario": {"dt": 0.002, "Ts": 0.001}}, r"\[scenario\]\.Ts = 0\.001 s, expected an integer multiple"),
        ({"scenario": {"sensors": "perfect"}}, r"\[scenario\]\.sensors = 'perfect', expected one of 'ideal', 'proto"),
        ({"scenario": {"disturbance": "earthquake"}}, r"\[scenario\]\.disturbance = 'earthquake', expected one of"),
        ({"scenario": {"disturbance": []}}, r"\[scenario\]\.disturbance = \[\], expected a name or a list of names"),
        ({"scenario": {"disturbance": ["none", "none"]}}, r"lists a disturbance twice"),
        ({"scenario": {"duration": 4, "settle": 4}}, r"\[scenario\]\.settle = 4 s must be shorter than \[scenario\]"),
        # robot
        ({"robot": {"urdf": 3}}, r"config key \[robot\]\.urdf = 3, expected a file path \(a string\)"),
        ({"robot": {"urdf": "nope/robot.urdf"}}, r"config key \[robot\]\.urdf = 'nope/robot\.urdf': file .* not exist"),
    ],
)
def test_every_bad_key_or_value_is_named(data: dict[str, Any], message: str) -> None:
    with pytest.raises(InvalidInputError, match=message):
        parse_config(data)


def test_errors_are_one_line_and_name_the_file(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('[scenario]\nsensors = "perfect"\n')
    with pytest.raises(InvalidInputError) as info:
        load_config(path)
    text = str(info.value)
    assert text.startswith(f"{path}: config key [scenario].sensors")
    assert "\n" not in text


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("[gains\nIN = [1, 2]\n", r"is not valid TOML: Expected '\]' at the end of a table declaration \(at line 1"),
        ("duration = \n", r"is not valid TOML: Invalid value \(at line 1"),
        ("[gains]\n[gains]\n", r"is not valid TOML"),
    ],
)
def test_malformed_toml(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(content)
    with pytest.raises(tomllib.TOMLDecodeError):
        tomllib.loads(content)
    with pytest.raises(InvalidInputError, match=message) as info:
        load_config(path)
    assert "\n" not in str(info.value)


def test_missing_or_unreadable_file(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match=re.escape(f"config file {str(tmp_path / 'no.toml')!r} does not exist")):
        load_config(tmp_path / "no.toml")
    with pytest.raises(InvalidInputError, match="does not exist"):
        load_config(tmp_path)  # a folder
    (tmp_path / "latin1.toml").write_bytes(b'[scenario]\nsensors = "\xe9"\n')
    with pytest.raises(InvalidInputError, match="cannot read config file"):
        load_config(tmp_path / "latin1.toml")


def test_the_result_is_frozen() -> None:
    cfg = parse_config({"scenario": {"duration": 2}})
    with pytest.raises(AttributeError):
        cfg.duration = 3.0  # type: ignore[misc]


def test_a_scenario_needs_no_name_and_settles_as_a_run_file_does() -> None:
    from mm_pin.experiments.scenarios import Scenario

    short = Scenario(duration=1.0)
    assert (short.name, short.settle) == ("custom", 0.5)
    assert Scenario().settle == 5.0 and Scenario(duration=4.0, settle=0.0).settle == 0.0
    assert parse_config({"scenario": {"duration": 1.0}}).scenario("none").settle == short.settle
    with pytest.raises(InvalidInputError, match=r"settle = 2\.0 s must be shorter than duration = 1\.0 s"):
        Scenario(duration=1.0, settle=2.0)


def test_a_gains_table_of_in_alone_fits_any_robot(tmp_path: Path) -> None:
    """mm-pin tune's snippet ([gains] with IN alone) on a robot of other sizes: its base was the packaged robot's
    tuned set, so the file was refused (Kp of 5 values for another task); the base is now the default set."""
    from mm_pin.experiments.scenarios import GainSet
    from mm_pin.model.generated import arm_urdf, spatial_arm

    (tmp_path / "arm.urdf").write_text(arm_urdf(spatial_arm()))
    (tmp_path / "run.toml").write_text(
        '[robot]\nurdf = "arm.urdf"\n\n[gains]\nIN = [0.2, 0.2, 0.01, 0.02, 0.01, 0.005]\n'
    )
    cfg = load_config(tmp_path / "run.toml")
    robot = MobileManipulator.from_urdf(cfg.urdf, **cfg.robot_options)
    gains = cfg.gain_set(None, robot)
    np.testing.assert_array_equal(gains.IN, [0.2, 0.2, 0.01, 0.02, 0.01, 0.005])
    np.testing.assert_array_equal(gains.rac.Kp, GainSet.for_robot(robot).rac.Kp)
    assert (
        parse_config({"gains": {"IN": [0.4, 0.4, 0.1, 0.02]}}).gain_set().name == "tuned+config"
    )  # packaged: as before
