"""Controllers x scenarios -> a table of metrics (and every run saved, on request)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from mm_pin.errors import InvalidInputError, SimulationDivergedError
from mm_pin.experiments.metrics import RunMetrics, compute_metrics
from mm_pin.experiments.scenarios import (
    PAPER_SCENARIOS,
    GainSet,
    LawChoice,
    Scenario,
    default_gains,
    initial_state,
    resolve_law,
    scenario_reference,
    task_reference,
)
from mm_pin.files import file_stem, refuse_existing
from mm_pin.model.actuators import ActuatorLimits
from mm_pin.model.payload import with_payload
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants.base import Plant
from mm_pin.plants.rolling import RollingPlant
from mm_pin.plants.slip import SlipModel, SlipPlant
from mm_pin.references import TaskReference
from mm_pin.sensors import ActuatorSensors
from mm_pin.sim.result import SimResult
from mm_pin.sim.simulator import Simulator, StepCallback


def _millimetres(x: float) -> str:
    return f"{1e3 * x:.4g}"


def _dash(x: float) -> str:
    return "—"


@dataclass(frozen=True)
class RunOutcome:
    """One run of a comparison: its metrics and its result."""

    metrics: RunMetrics
    result: SimResult


@dataclass(frozen=True)
class ComparisonTable:
    """The outcome of :func:`compare`: one row per controller x scenario."""

    rows: tuple[RunMetrics, ...]
    gains: str
    results: Mapping[tuple[str, str], SimResult] = field(default_factory=dict, repr=False, compare=False)

    def records(self) -> list[dict[str, object]]:
        """JSON-ready records, one per run."""
        return [dict(row.as_dict(), gains=self.gains) for row in self.rows]

    def to_json(self) -> str:
        """The records as JSON lines (one object per line)."""
        return "\n".join(json.dumps(r) for r in self.records())

    def to_markdown(self) -> str:
        """A Markdown table of the main metrics (errors in mm)."""
        head = (
            "| controller | disturbance | tip mean [mm] | tip RMS [mm] | tip max [mm] | F mean [mm] | F max [mm] "
            "| peak tau [N m] | energy [J] | friction use all / settled | min load [N] | tip margin [m] "
            "| valid [%] | physical until [s] | saturated [s] | diverged |"
        )
        lines = [head, "|" + "---|" * 16]
        for r in self.rows:
            mm = _dash if r.diverged else _millimetres
            friction = "—" if r.diverged else f"{r.friction_ratio_max:.2f} / {r.friction_ratio_settled_max:.2f}"
            load = "—" if r.diverged else f"{min(r.normal_load_min_N):.4g}"
            margin = "—" if r.diverged else f"{r.tip_margin_min_m:.3g}"
            # rounded down: one invalid sample in 15 001 is 99.9, never 100.0
            valid = "—" if r.diverged else f"{math.floor(1000 * r.valid_fraction) / 10:.1f}"
            physical = "—" if r.diverged else ("all" if r.physical else f"{r.physical_until_s:.3g}")
            saturated = f"{max(r.saturation_s, default=0.0):.3g}"
            lines.append(
                f"| {r.controller} | {r.disturbance} | {mm(r.tip_error_mean_m)} | {mm(r.tip_error_rms_m)} | "
                f"{mm(r.tip_error_max_m)} | {mm(r.F_error_mean_m)} | {mm(r.F_error_max_m)} | {r.peak_torque_Nm:.4g} | "
                f"{r.energy_J:.4g} | {friction} | {load} | {margin} | {valid} | {physical} | {saturated} | "
                f"{'yes' if r.diverged else 'no'} |"
            )
        lines.append("")
        lines.append(
            "min load: the least normal force at any ground contact (3-D Newton-Euler, mm_pin.plants.loads); "
            "tip margin: "
            "the centre of pressure's least distance inside the support polygon; valid: share of the run with "
            "every contact loaded and both wheels within friction, judged at every sample (rounded down); "
            "physical until: the first sample that is not valid (all: none), after which the run is the rolling "
            "model's continuation of a trajectory no robot could make; saturated: the most time any one actuator's "
            "torque spends at or beyond its URDF effort limit, in total (the JSON's drive_limited_s adds the "
            "time on the torque-speed line)."
        )
        return "\n".join(lines)


def scenario_gains(gains: GainSet, robot: MobileManipulator, scenario: Scenario) -> GainSet:
    """``gains`` with the built-in laws' saturation at the drives' effort when ``scenario`` has limits."""
    if scenario.limits and gains.torque_limit is None:
        return replace(gains, torque_limit=robot.effort_limits)
    return gains


def run_one(
    robot: MobileManipulator,
    controller: LawChoice,
    scenario: Scenario,
    *,
    gains: GainSet | None = None,
    reference: TaskReference | None = None,
    callback: StepCallback | None = None,
    callback_every: int = 1,
    backend: str = "auto",
    log_every: int = 1,
) -> RunOutcome:
    """Simulate one controller on one scenario from the paper's initial state.

    ``controller`` is a name of :data:`mm_pin.experiments.scenarios.CONTROLLERS`, ``"file.py:Name"`` or
    ``"module:Name"``, or a factory ``(robot, reference, gains, Ts) -> Law`` (all built with
    ``gains`` on ``robot``; default :func:`~mm_pin.experiments.scenarios.default_gains`), or a
    Law or Controller instance, used as it is. A diverging run is not an error
    here: its metrics say ``diverged`` and carry NaN errors, and its partial result is
    kept. ``callback`` / ``callback_every`` (live viewers, progress bars), ``backend``
    (the compiled or the Python loop) and ``log_every`` (thinned logs for long runs; the
    metrics are then computed on the logged steps) are passed to :meth:`Simulator.run`.
    The reference defaults to the scenario's (:func:`mm_pin.experiments.scenarios.scenario_reference`).
    With ``scenario.limits`` the plant's drives clip the torque to the URDF's effort and
    torque-speed line (:mod:`mm_pin.model.actuators`), and the built-in laws saturate at the
    effort (``gains.torque_limit``). The scenario's disturbance is carried to the robot's
    actuators by kind (:meth:`mm_pin.disturbances.Disturbance.for_layout`). The rolling plant
    logs the support loads and constraint forces at every step, so the metrics judge the
    support and the rolling at every logged sample.
    """
    reference = scenario_reference(robot, scenario) if reference is None else reference
    gains = default_gains(robot) if gains is None else gains
    gains.check(robot.layout)
    plant_robot = with_payload(robot, scenario.payload_kg) if scenario.payload_kg > 0 else robot
    actuators = ActuatorLimits.from_robot(plant_robot) if scenario.limits else None
    gains = scenario_gains(gains, robot, scenario)
    controller = resolve_law(controller, robot, reference, gains, scenario.Ts)
    q0, nu0 = initial_state(robot, scenario)
    metadata = {
        "scenario": scenario.name,
        "gains": gains.name,
        "payload_kg": scenario.payload_kg,
        "start": scenario.start,
        "limits": scenario.limits,
    }
    if scenario.task is not None:
        metadata["task"] = repr(scenario.task)
    sensors = ActuatorSensors(scenario.sensors, scenario.Ts)
    plant: Plant = (
        SlipPlant(plant_robot, SlipModel(stiffness=scenario.slip_stiffness))
        if scenario.plant == "slip"
        else RollingPlant(plant_robot, loads=True)
    )
    try:
        sim = Simulator(plant, dt=scenario.dt, Ts=scenario.Ts, actuators=actuators)
        result = sim.run(
            controller,
            q0,
            nu0,
            scenario.duration,
            disturbance=scenario.disturbance.for_layout(robot.layout),
            sensors=sensors,
            metadata=metadata,
            callback=callback,
            callback_every=callback_every,
            backend=backend,
            log_every=log_every,
        )
    except SimulationDivergedError as exc:
        result = exc.result
    metrics = compute_metrics(
        plant_robot, result, reference, controller=controller.name, disturbance=scenario.name, settle=scenario.settle
    )
    return RunOutcome(metrics, result)


def run_file(folder: Path, law: str, scenario: str) -> Path:
    """Where ``compare(out_dir=folder)`` saves the run of ``law`` in ``scenario``: in ``folder``, whatever the names."""
    return folder / f"{file_stem(law)}_{file_stem(scenario)}.npz"


def compare(
    controllers: Sequence[LawChoice] = ("rac", "rac-afc", "rac-piafc", "computed-torque"),
    scenarios: Sequence[Scenario | str] = ("none", "vibration", "impact"),
    *,
    robot: MobileManipulator | None = None,
    gains: GainSet | None = None,
    out_dir: str | Path | None = None,
    overwrite: bool = False,
    callback: StepCallback | None = None,
    callback_every: int = 1,
) -> ComparisonTable:
    """Run every controller on every scenario and tabulate the metrics.

    Parameters
    ----------
    controllers : sequence of str, factory or Law
        Names from :data:`mm_pin.experiments.scenarios.CONTROLLERS`, ``"file.py:Name"``, ``"module:Name"``,
        factories ``(robot, reference, gains, Ts) -> Law`` or Law / Controller instances
        (an instance's state is reset before each run).
    scenarios : sequence of Scenario or str
        Scenarios, or names of :data:`mm_pin.experiments.scenarios.PAPER_SCENARIOS`.
    robot : MobileManipulator, optional
        The robot (default: the packaged one).
    gains : GainSet, optional
        Gains for the RAC family (default: :func:`~mm_pin.experiments.scenarios.default_gains`).
    out_dir : path, optional
        Save every run there as ``<controller>_<scenario>.npz``.
    overwrite : bool
        Allow replacing existing run files (otherwise an existing file stops the
        comparison before any run starts).
    callback, callback_every : optional
        Passed to every run (see :func:`run_one`); the runs go scenario by scenario,
        then controller by controller, each from ``t = 0``.
    """
    robot = MobileManipulator.from_urdf() if robot is None else robot
    gains = default_gains(robot) if gains is None else gains
    gains.check(robot.layout)
    # Build every law first: a bad name fails before any run, naming itself.
    built = [resolve_law(c, robot, task_reference(robot), gains, PAPER_SCENARIOS["none"].Ts) for c in controllers]
    labels = [law.name for law in built]
    if len(set(labels)) != len(labels) or len({file_stem(n) for n in labels}) != len(labels):
        raise InvalidInputError(
            f"controllers {labels} do not have distinct names (as file names: {[file_stem(n) for n in labels]}); "
            "rename one (law.name = ...)"
        )
    resolved: list[Scenario] = []
    for s in scenarios:
        if isinstance(s, Scenario):
            resolved.append(s)
        elif s in PAPER_SCENARIOS:
            resolved.append(PAPER_SCENARIOS[s])
        else:
            raise InvalidInputError(f"unknown disturbance scenario {s!r}; choose from {sorted(PAPER_SCENARIOS)}")
    targets: dict[tuple[str, str], Path] = {}
    if out_dir is not None:
        folder = Path(out_dir)
        folder.mkdir(parents=True, exist_ok=True)
        for name in labels:
            for s in resolved:
                path = run_file(folder, name, s.name)
                refuse_existing(path, overwrite)
                targets[(name, s.name)] = path
    rows = []
    results: dict[tuple[str, str], SimResult] = {}
    for s in resolved:
        reference, gains_s = scenario_reference(robot, s), scenario_gains(gains, robot, s)
        for c, name in zip(controllers, labels, strict=True):
            # Names and factories are built per scenario (its reference, limits and Ts); instances are used as
            # they are.
            law = resolve_law(c, robot, reference, gains_s, s.Ts)
            outcome = run_one(
                robot,
                law,
                s,
                gains=gains_s,
                reference=getattr(law, "reference", None) or reference,
                callback=callback,
                callback_every=callback_every,
            )
            rows.append(outcome.metrics)
            results[(name, s.name)] = outcome.result
            if (name, s.name) in targets:
                outcome.result.save(targets[(name, s.name)], overwrite=overwrite)
    return ComparisonTable(tuple(rows), gains.name, results)
