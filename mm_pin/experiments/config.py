"""Run configuration from a TOML file (``mm-pin simulate|compare --config FILE.toml``).

The file has up to four tables, every key optional; what is not given keeps the
defaults of the command line (the tuned gains, the packaged robot, the paper's 15 s
scenarios with a 1 ms step and ideal sensors). Flags given on the command line override
the file (``--gains NAME`` replaces the whole ``[gains]`` table, ``--duration`` the
duration, ``--disturbance(s)`` the disturbance, ``--urdf`` the robot).

Example (every key shown)::

    [robot]
    urdf = "my_robot.urdf"     # relative to this file's folder; default: the packaged robot
    # what is what in the URDF (MobileManipulator.from_urdf's keywords, docs/robots.md; default: detected)
    wheels = ["wheel_left_joint", "wheel_right_joint"]
    arm = ["arm_joint_1", "arm_joint_2"]                 # base first
    end_effector = "tip"                                 # the end effector's link
    casters = ["caster_front", "caster_rear"]
    wheel_radius = 0.11        # m, or [left, right] (default: the wheel links' collision shapes)
    repair_inertia = false     # true: impossible inertias replaced by the nearest physical ones, reported
    locked = {}                # joint = value [rad or m]; every other joint is locked at 0
    # platform_point = [0.1, 0.0]  # m, F (the task's platform point) in the platform frame; default: the arm's base

    [gains]
    base = "default"           # "default" (tuned here, GainSet.for_robot elsewhere; the default), "tuned", "paper"
    # task order (the robot's task rows): x_F, y_F, phi, x_E, y_E for the packaged robot
    Kp = [450.0, 450.0, 0.004, 325.0, 325.0]     # 1/s^2, >= 0
    Kd = [320.0, 320.0, 0.001, 260.0, 260.0]     # 1/s, >= 0
    heading_weight = 1.0                          # >= 0
    # actuator order (the robot's actuators): wheel L, wheel R, joint 1, joint 2 for the packaged robot
    IN = [0.3, 0.3, 0.08, 0.01]                   # kg m^2, > 0 (RAC, RAC-AFC)
    IN_P = [0.3, 0.3, 0.08, 0.01]                 # kg m^2, > 0 (RAC-PIAFC)
    IN_I = [0.01, 0.01, 0.03, 0.03]               # kg m^2/s, >= 0 (RAC-PIAFC)

    # [task]                   # the task for any robot (mm_pin.experiments.tasks); without it: the paper's
    # radius = 10.0            # m, G's circle about the origin (counter-clockwise, heading along it)
    # speed = 0.2              # m/s, G's speed
    # tip = [0.3, -0.2, 0.4]   # m, E in the platform frame: forward, left, height above the ground
    # posture = [0.0, 0.5]     # the arm posture the inverse kinematics stays nearest to (default: home)

    [scenario]
    disturbance = "vibration"  # "none", "vibration", "impact", or a list of them (compare)
    duration = 15.0            # s, > 0
    dt = 0.001                 # plant step in s, > 0
    Ts = 0.001                 # control period in s, an integer multiple of dt (default: dt)
    sensors = "ideal"          # "ideal" (the paper's simulation) or "prototype"
    payload_kg = 0.0           # mass added at the tip of the plant, >= 0
    settle = 5.0               # s, metrics ignore [0, settle); default min(5, duration / 2)
    limits = true              # actuator limits (URDF effort, torque-speed line); false: unlimited
    start = "paper"            # "paper" (the paper's start) or "ramped" (entered from rest; with a [task]: its default)
    ramp_time = 3.0            # s, > 0: T of the ramped start (and of a [task]'s)
    plant = "rolling"          # "rolling" or "slip" (the plant that can slip; dt 0.1 ms by default)
    slip_stiffness = 1e5       # N s/m, in (0, 1e12]: the slip plant's friction slope at zero slip

Every unknown key, wrong type or out-of-range value raises
:class:`~mm_pin.errors.InvalidInputError` naming the key, for example
``config key [gains].IN has 3 values, expected 4 (wheel_left, wheel_right, arm_joint_1,
arm_joint_2)`` or ``unknown config key [gains].Kq (did you mean Kp?); valid keys: ...``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mm_pin.errors import InvalidInputError
from mm_pin.experiments.scenarios import (
    GAIN_SETS,
    PAPER_SCENARIOS,
    PLANTS,
    STARTS,
    GainSet,
    Scenario,
    default_gains,
)
from mm_pin.experiments.tasks import CircleTask
from mm_pin.laws import RACGains
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants.slip import check_stiffness
from mm_pin.sensors import SensorSpec

#: The gain set names: the packaged robot's two, and the default for any robot (:func:`default_gains`:
#: the tuned set on the packaged robot, :meth:`GainSet.for_robot` on another).
GAIN_SET_NAMES: tuple[str, ...] = (*GAIN_SETS, "default")

__all__ = ["SENSOR_PRESETS", "RunConfig", "load_config", "parse_config"]

#: Sensor presets accepted by ``[scenario].sensors``.
SENSOR_PRESETS = {"ideal": SensorSpec.ideal, "prototype": SensorSpec.prototype}

_VALID: dict[str, tuple[str, ...]] = {
    "robot": (
        "urdf",
        "wheels",
        "arm",
        "end_effector",
        "casters",
        "locked",
        "wheel_radius",
        "repair_inertia",
        "platform_point",
    ),
    "task": ("radius", "speed", "tip", "posture"),
    "gains": ("base", "Kp", "Kd", "heading_weight", "IN", "IN_P", "IN_I"),
    "scenario": (
        "disturbance",
        "duration",
        "dt",
        "Ts",
        "sensors",
        "payload_kg",
        "settle",
        "limits",
        "start",
        "ramp_time",
        "plant",
        "slip_stiffness",
    ),
}


@dataclass(frozen=True)
class RunConfig:
    """A validated configuration file; ``None`` marks what the file does not set.

    Attributes
    ----------
    source : Path or None
        The file read (None when parsed from a mapping).
    urdf : Path or None
        ``[robot].urdf``, resolved against the file's folder.
    robot_options : mapping of str to object
        The other ``[robot]`` keys, as :meth:`MobileManipulator.from_urdf` keywords (``wheels``,
        ``arm``, ``end_effector``, ``casters``, ``locked``, ``wheel_radius``, ``repair_inertia``).
    gains : GainSet or None
        ``[gains]`` applied on its ``base`` set (None without a ``[gains]`` table), for the
        robot the file names (the packaged one without ``[robot]``).
    gains_table : mapping or None
        The ``[gains]`` table as written (to size it anew for another robot).
    disturbances : tuple of str or None
        ``[scenario].disturbance``, one or several names of ``PAPER_SCENARIOS``.
    duration, dt, Ts, payload_kg, settle : float or None
        ``[scenario]`` values in [s] and [kg].
    sensors : str or None
        ``[scenario].sensors``, a key of :data:`SENSOR_PRESETS`.
    limits : bool or None
        ``[scenario].limits``: actuator limits on or off.
    start : str or None
        ``[scenario].start``, one of :data:`mm_pin.experiments.scenarios.STARTS`.
    ramp_time : float or None
        ``[scenario].ramp_time`` in [s].
    plant : str or None
        ``[scenario].plant``, ``"rolling"`` or ``"slip"``.
    task : CircleTask or None
        ``[task]``: the task for any robot (:mod:`mm_pin.experiments.tasks`); None: the paper's.
    slip_stiffness : float or None
        ``[scenario].slip_stiffness`` in [N s/m].
    """

    source: Path | None = None
    urdf: Path | None = None
    robot_options: Mapping[str, Any] = field(default_factory=dict)
    gains: GainSet | None = None
    gains_table: Mapping[str, Any] | None = None
    disturbances: tuple[str, ...] | None = None
    duration: float | None = None
    dt: float | None = None
    Ts: float | None = None
    sensors: str | None = None
    payload_kg: float | None = None
    settle: float | None = None
    limits: bool | None = None
    start: str | None = None
    ramp_time: float | None = None
    plant: str | None = None
    slip_stiffness: float | None = None
    task: CircleTask | None = None

    def gain_set(self, name: str | None = None, robot: MobileManipulator | None = None) -> GainSet:
        """The gains to use: the named set when given (command line), else the file's, else the default.

        ``robot`` (default: the packaged one) sizes them: ``"default"`` and no ``[gains]``
        table give :func:`~mm_pin.experiments.scenarios.default_gains`, and the file's
        table is applied anew when the robot is another than the file's.
        """
        if name is not None:
            if name not in GAIN_SET_NAMES:
                raise InvalidInputError(f"unknown gain set {name!r}; choose from {sorted(GAIN_SET_NAMES)}")
            if name == "default":
                return default_gains(robot if robot is not None else MobileManipulator.from_urdf())
            return GAIN_SETS[name]
        if self.gains_table is None or self.gains is None:
            return GAIN_SETS["tuned"] if robot is None else default_gains(robot)
        if robot is not None and not self.gains.fits(robot.layout):
            return _gain_set(self.gains_table, self.source, robot)
        return self.gains

    def disturbance_names(self, names: Sequence[str] | None = None, default: Sequence[str] = ("none",)) -> list[str]:
        """The disturbances to run: ``names`` (command line), else the file's, else ``default``."""
        chosen = list(names) if names is not None else list(self.disturbances or default)
        for name in chosen:
            if name not in PAPER_SCENARIOS:
                raise InvalidInputError(f"unknown disturbance {name!r}; choose from {sorted(PAPER_SCENARIOS)}")
        return chosen

    def scenario(
        self,
        disturbance: str,
        *,
        duration: float | None = None,
        settle: float | None = None,
        limits: bool | None = None,
        start: str | None = None,
        ramp_time: float | None = None,
        plant: str | None = None,
        slip_stiffness: float | None = None,
    ) -> Scenario:
        """The paper's scenario ``disturbance`` with this file's settings applied.

        Parameters
        ----------
        disturbance : str
            A key of :data:`mm_pin.experiments.scenarios.PAPER_SCENARIOS`; it stays the scenario's name.
        duration, settle, limits, start, ramp_time, plant, slip_stiffness : optional
            Command-line values, overriding the file's. The slip plant's step defaults to
            0.1 ms (:data:`mm_pin.plants.slip.MAX_DT`) where the file sets none.

        Raises
        ------
        InvalidInputError
            Unknown disturbance, or a settling window not shorter than the duration.
        """
        if disturbance not in PAPER_SCENARIOS:
            raise InvalidInputError(f"unknown disturbance {disturbance!r}; choose from {sorted(PAPER_SCENARIOS)}")
        base = PAPER_SCENARIOS[disturbance]
        T = _first(duration, self.duration, base.duration)
        if settle is None and self.settle is not None:
            if self.settle >= T:
                raise InvalidInputError(
                    f"config key [scenario].settle = {self.settle:g} s must be shorter than the duration {T:g} s"
                )
            settle = self.settle
        if settle is None:
            settle = float("nan")  # the Scenario's own default, min(5 s, duration / 2)
        slip = (plant or self.plant) == "slip"
        dt = _first(self.dt, 1e-4 if slip else None, base.dt)
        Ts = _first(self.Ts, self.dt, base.Ts)
        changes: dict[str, Any] = {"duration": T, "settle": settle, "dt": dt, "Ts": Ts}
        if self.sensors is not None:
            changes["sensors"] = SENSOR_PRESETS[self.sensors]()
        if self.payload_kg is not None:
            changes["payload_kg"] = self.payload_kg
        for key, given in (
            ("limits", limits),
            ("start", start),
            ("ramp_time", ramp_time),
            ("plant", plant),
            ("slip_stiffness", slip_stiffness),
        ):
            value = given if given is not None else getattr(self, key)
            if value is not None:
                changes[key] = value
        if self.task is not None:
            changes["task"] = self.task
            changes.setdefault("start", "ramped")  # a task starts at rest on its path
            if changes["start"] != "ramped":
                raise InvalidInputError(
                    f"start {changes['start']!r} with a [task]: a task starts at rest on its path and enters it "
                    "over ramp_time (start 'ramped', the default with a [task])"
                )
        return dataclasses.replace(base, **changes)


def _first(*values: float | None) -> float:
    for value in values:
        if value is not None:
            return float(value)
    raise AssertionError("no default")  # pragma: no cover


def load_config(path: str | Path) -> RunConfig:
    """Read and validate a TOML configuration file (format: the module docstring).

    Raises
    ------
    InvalidInputError
        The file is missing, unreadable or not TOML, or a key is unknown or has a bad
        value; the message starts with the file's name and names the key.
    """
    file = Path(path)
    if not file.is_file():
        raise InvalidInputError(f"config file {str(file)!r} does not exist")
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInputError(f"cannot read config file {str(file)!r}: {exc}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"config file {str(file)!r} is not valid TOML: {exc}") from exc
    try:
        return parse_config(data, source=file)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{file}: {exc}") from exc


def parse_config(data: Mapping[str, Any], *, source: str | Path | None = None) -> RunConfig:
    """Validate an already-parsed TOML document (a mapping) into a :class:`RunConfig`.

    ``source`` is the file the mapping came from: relative ``[robot].urdf`` paths are
    resolved against its folder (against the working directory without it).
    """
    src = None if source is None else Path(source)
    if not isinstance(data, Mapping):
        raise InvalidInputError(f"config must be a TOML table, got {type(data).__name__}")
    for key, value in data.items():
        if key not in _VALID:
            hint = _owner_hint(key)
            raise InvalidInputError(
                f"unknown config key {key!r} at the top level{hint}; valid tables: "
                + ", ".join(f"[{t}]" for t in sorted(_VALID))
            )
        if not isinstance(value, Mapping):
            raise InvalidInputError(f"config key [{key}] must be a table (a [{key}] section), got {_show(value)}")
        for sub in value:
            if sub not in _VALID[key]:
                close = difflib.get_close_matches(sub, _VALID[key], n=1, cutoff=0.5)
                hint = f" (did you mean {close[0]}?)" if close else ""
                raise InvalidInputError(
                    f"unknown config key [{key}].{sub}{hint}; valid keys: {', '.join(sorted(_VALID[key]))}"
                )
    robot = data.get("robot", {})
    gains = data.get("gains")
    scenario = data.get("scenario", {})

    urdf = None
    if "urdf" in robot:
        raw = robot["urdf"]
        if not isinstance(raw, str) or not raw:
            raise InvalidInputError(f"config key [robot].urdf = {_show(raw)}, expected a file path (a string)")
        urdf = Path(raw).expanduser()
        if not urdf.is_absolute() and src is not None:
            urdf = src.parent / urdf
        if not urdf.is_file():
            raise InvalidInputError(f"config key [robot].urdf = {raw!r}: file {str(urdf)!r} does not exist")

    values: dict[str, Any] = {"robot_options": _robot_options(robot)}
    if "disturbance" in scenario:
        values["disturbances"] = _disturbances(scenario["disturbance"])
    for key, allow_zero in (("duration", False), ("dt", False), ("Ts", False), ("payload_kg", True), ("settle", True)):
        if key in scenario:
            values[key] = _number(scenario[key], f"[scenario].{key}", allow_zero=allow_zero)
    if "ramp_time" in scenario:
        values["ramp_time"] = _number(scenario["ramp_time"], "[scenario].ramp_time", allow_zero=False)
    if "slip_stiffness" in scenario:
        values["slip_stiffness"] = check_stiffness(
            _number(scenario["slip_stiffness"], "[scenario].slip_stiffness", allow_zero=False),
            "config key [scenario].slip_stiffness",
        )
    if "plant" in scenario:
        values["plant"] = _choice(scenario["plant"], "plant", PLANTS)
    if "limits" in scenario:
        if not isinstance(scenario["limits"], bool):
            raise InvalidInputError(
                f"config key [scenario].limits = {_show(scenario['limits'])}, expected true or false"
            )
        values["limits"] = scenario["limits"]
    if "start" in scenario:
        values["start"] = _choice(scenario["start"], "start", STARTS)
    if "sensors" in scenario:
        preset = scenario["sensors"]
        if preset not in SENSOR_PRESETS:
            choices = ", ".join(repr(p) for p in SENSOR_PRESETS)
            raise InvalidInputError(f"config key [scenario].sensors = {_show(preset)}, expected one of {choices}")
        values["sensors"] = preset
    if "Ts" in values:
        dt = values.get("dt", PAPER_SCENARIOS["none"].dt)
        ratio = values["Ts"] / dt
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise InvalidInputError(
                f"config key [scenario].Ts = {values['Ts']:g} s, expected an integer multiple of dt = {dt:g} s"
            )
    if "settle" in values and "duration" in values and values["settle"] >= values["duration"]:
        raise InvalidInputError(
            f"config key [scenario].settle = {values['settle']:g} s must be shorter than "
            f"[scenario].duration = {values['duration']:g} s"
        )
    if "task" in data:
        values["task"] = _task(data["task"])
    gain_set = None
    if gains is not None:
        # the file's robot (the packaged one without [robot]) sizes it
        robot = MobileManipulator.from_urdf(urdf, **values["robot_options"])
        gain_set = _gain_set(gains, src, robot)
    return RunConfig(source=src, urdf=urdf, gains=gain_set, gains_table=gains, **values)


def _robot_options(table: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[robot]`` keys but ``urdf`` as :meth:`MobileManipulator.from_urdf` keywords, their types checked."""
    out: dict[str, Any] = {}

    def names(key: str, count: int | None) -> tuple[str, ...]:
        value = table[key]
        ok = isinstance(value, list) and all(isinstance(v, str) and v for v in value) and len(value) > 0
        if not ok or (count is not None and len(value) != count):
            size = f"{count} " if count is not None else ""
            raise InvalidInputError(f"config key [robot].{key} = {_show(value)}, expected a list of {size}names")
        return tuple(value)

    if "wheels" in table:
        out["wheels"] = names("wheels", 2)
    for key in ("arm", "casters"):
        if key in table:
            out[key] = names(key, None)
    if "end_effector" in table:
        if not isinstance(table["end_effector"], str) or not table["end_effector"]:
            raise InvalidInputError(
                f"config key [robot].end_effector = {_show(table['end_effector'])}, expected a link name"
            )
        out["end_effector"] = table["end_effector"]
    if "locked" in table:
        locked = table["locked"]
        if not isinstance(locked, Mapping):
            raise InvalidInputError(
                f"config key [robot].locked = {_show(locked)}, expected a table of joint = value (rad or m)"
            )
        for name, value in locked.items():
            if not _is_number(value) or not math.isfinite(value):
                raise InvalidInputError(
                    f"config key [robot].locked.{name} = {_show(value)}, expected a finite number (rad or m)"
                )
        out["locked"] = {str(k): float(v) for k, v in locked.items()}
    if "wheel_radius" in table:
        radius = table["wheel_radius"]
        if isinstance(radius, list):
            if len(radius) != 2:
                raise InvalidInputError(
                    f"config key [robot].wheel_radius = {_show(radius)}, expected a radius or [left, right] in m"
                )
            out["wheel_radius"] = tuple(_number(v, "[robot].wheel_radius", allow_zero=False) for v in radius)
        else:
            out["wheel_radius"] = _number(radius, "[robot].wheel_radius", allow_zero=False)
    if "platform_point" in table:
        point = table["platform_point"]
        if not isinstance(point, list) or len(point) != 2 or not all(_is_number(v) and math.isfinite(v) for v in point):
            raise InvalidInputError(
                f"config key [robot].platform_point = {_show(point)}, expected [forward, left] in m (two numbers)"
            )
        out["platform_point"] = (float(point[0]), float(point[1]))
    if "repair_inertia" in table:
        if not isinstance(table["repair_inertia"], bool):
            raise InvalidInputError(
                f"config key [robot].repair_inertia = {_show(table['repair_inertia'])}, expected true or false"
            )
        out["repair_inertia"] = table["repair_inertia"]
    return out


def _choice(value: object, key: str, choices: tuple[str, ...]) -> str:
    """``[scenario].<key>`` when it is one of ``choices``; else an error naming the value and the choices."""
    if value not in choices:
        listed = ", ".join(repr(c) for c in choices)
        raise InvalidInputError(f"config key [scenario].{key} = {_show(value)}, expected one of {listed}")
    return str(value)


def _owner_hint(key: str) -> str:
    for table, keys in _VALID.items():
        if key in keys:
            return f" (did you mean [{table}].{key}?)"
    return ""


def _show(value: Any) -> str:
    """A value as the message shows it: repr for scalars, the type for tables."""
    if isinstance(value, Mapping):
        return "a table"
    return repr(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _task(table: Mapping[str, Any]) -> CircleTask:
    """``[task]``: a :class:`CircleTask`."""
    values: dict[str, Any] = {}
    for key in ("radius", "speed"):
        if key in table:
            values[key] = _number(table[key], f"[task].{key}", allow_zero=False)
    for key, sizes, expected in (
        ("tip", (2, 3), "[forward, left, height] or [forward, left] in m"),
        ("posture", None, "one value per arm joint [rad or m]"),
    ):
        if key in table:
            value = table[key]
            if (
                not isinstance(value, list)
                or not value
                or (sizes is not None and len(value) not in sizes)
                or not all(_is_number(v) and math.isfinite(v) for v in value)
            ):
                raise InvalidInputError(f"config key [task].{key} = {_show(value)}, expected {expected}")
            values[key] = tuple(float(v) for v in value)
    return CircleTask(**values)


def _number(value: Any, key: str, *, allow_zero: bool = False) -> float:
    expected = "a finite number >= 0" if allow_zero else "a finite number > 0"
    if not _is_number(value) or not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise InvalidInputError(f"config key {key} = {_show(value)}, expected {expected}")
    return float(value)


def _disturbances(value: Any) -> tuple[str, ...]:
    names = [value] if isinstance(value, str) else value
    choices = sorted(PAPER_SCENARIOS)
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise InvalidInputError(
            f"config key [scenario].disturbance = {_show(value)}, expected a name or a list of names from {choices}"
        )
    for name in names:
        if name not in PAPER_SCENARIOS:
            raise InvalidInputError(f"config key [scenario].disturbance = {name!r}, expected one of {choices}")
    if len(set(names)) != len(names):
        raise InvalidInputError(f"config key [scenario].disturbance = {names!r} lists a disturbance twice")
    return tuple(names)


def _vector(value: Any, key: str, labels: tuple[str, ...], *, positive: bool) -> np.ndarray:
    size = len(labels)
    names = ", ".join(labels)
    if not isinstance(value, list):
        raise InvalidInputError(f"config key {key} = {_show(value)}, expected a list of {size} numbers ({names})")
    if len(value) != size:
        raise InvalidInputError(f"config key {key} has {len(value)} values, expected {size} ({names})")
    for i, x in enumerate(value):
        bound = "> 0" if positive else ">= 0"
        if not _is_number(x) or not math.isfinite(x):
            raise InvalidInputError(f"config key {key}[{i}] ({labels[i]}) = {_show(x)}, expected a finite number")
        if x < 0 or (positive and x == 0):
            raise InvalidInputError(f"config key {key}[{i}] ({labels[i]}) = {x!r}, expected {bound}")
    return np.array(value, dtype=np.float64)


def _gain_set(table: Mapping[str, Any], source: Path | None, robot: MobileManipulator) -> GainSet:
    layout = robot.layout
    base_name = table.get("base", "default")  # so that a [gains] of IN alone (mm-pin tune's) fits any robot
    if base_name not in GAIN_SET_NAMES:
        choices = ", ".join(repr(n) for n in sorted(GAIN_SET_NAMES))
        raise InvalidInputError(f"config key [gains].base = {_show(base_name)}, expected one of {choices}")
    base = default_gains(robot) if base_name == "default" else GAIN_SETS[base_name]
    tasks, actuators = layout.task_names, layout.actuator_names
    Kp = _vector(table["Kp"], "[gains].Kp", tasks, positive=False) if "Kp" in table else base.rac.Kp
    Kd = _vector(table["Kd"], "[gains].Kd", tasks, positive=False) if "Kd" in table else base.rac.Kd
    weight = base.rac.heading_weight
    if "heading_weight" in table:
        weight = _number(table["heading_weight"], "[gains].heading_weight", allow_zero=True)
    diagonals = {}
    for key, positive in (("IN", True), ("IN_P", True), ("IN_I", False)):
        if key in table:
            diagonals[key] = _vector(table[key], f"[gains].{key}", actuators, positive=positive)
        else:
            diagonals[key] = getattr(base, key)
    changed = set(table) - {"base"}
    name = base.name if not changed else f"{base.name}+{source.name if source is not None else 'config'}"
    try:
        rac = RACGains(Kp=Kp, Kd=Kd, heading_weight=weight, posture_weight=base.rac.posture_weight, rows=tasks)
        gains = GainSet(rac=rac, name=name, **diagonals)
        gains.check(layout)
    except InvalidInputError as exc:  # a base of another robot's sizes (the checks above are stricter otherwise)
        raise InvalidInputError(f"config table [gains]: {exc}") from exc
    return gains
