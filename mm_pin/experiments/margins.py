"""The margins of the paper's laws and gain sets on a robot, as a table (``mm-pin margins``).

Each law is built from :mod:`mm_pin.experiments.scenarios` (its names, gain sets and
task), linearised at its equilibrium (:mod:`mm_pin.stability.linearise`) and analysed
(:func:`mm_pin.stability.margins.analyse`).
"""

from __future__ import annotations

from collections.abc import Sequence

from mm_pin.errors import InvalidInputError, NoEquilibriumError
from mm_pin.experiments.scenarios import (
    MARGIN_LAWS,
    PAPER_GAINS,
    TUNED_GAINS,
    GainSet,
    LawChoice,
    default_gains,
    paper_initial_state,
    resolve_law,
    task_reference,
)
from mm_pin.laws.protocol import Law, is_law
from mm_pin.model.robot import MobileManipulator
from mm_pin.references import PointToPointReference
from mm_pin.references.base import TaskReference
from mm_pin.sensors import SensorSpec
from mm_pin.stability.linearise import closed_loop, linear_plant, operating_point
from mm_pin.stability.margins import analyse

__all__ = ["margins_table"]


def margins_table(
    robot: MobileManipulator,
    laws: Sequence[LawChoice] | None = None,
    gain_sets: Sequence[GainSet] = (),
    *,
    Ts: float = 1e-3,
    sensors: SensorSpec | None = None,
    reference: TaskReference | None = None,
    at: str = "circle",
) -> list[dict[str, object]]:
    """One record per law x gain set: stability, poles, every margin (JSON-ready).

    ``laws`` are names (:data:`mm_pin.experiments.scenarios.CONTROLLERS`, ``file.py:Name``,
    ``module:Name``), factories ``(robot, reference, gains, Ts) -> Law`` or Law instances
    (used as they are, once, whatever ``gain_sets``); default
    :data:`mm_pin.experiments.scenarios.MARGIN_LAWS`. ``gain_sets`` default to the paper's and
    the tuned ones on the packaged robot, to :func:`~mm_pin.experiments.scenarios.default_gains`
    on another. Linearised at the law's (relative) equilibrium:
    ``at="circle"`` on the paper's circle (the steady run), ``at="start"`` at the paper's
    start configuration held at rest (the arm configuration of the start transient, whose
    reduced inertia is more coupled). An explicit ``reference`` overrides ``at``. A loop
    that is not stable (unstable, or marginal: a pole within ``POLE_TOL`` of the unit
    circle) gets its verdict and growth radius, and no margins.
    """
    if reference is None:
        if at == "circle":
            reference = task_reference(robot)
        elif at == "start":
            task = robot.task_position(paper_initial_state(robot)[0])
            rows = robot.layout.task_names
            reference = PointToPointReference(task, task, 1.0, name="paper start, at rest", task_rows=rows)
        else:
            raise InvalidInputError(f"at = {at!r}, expected 'circle' or 'start'")
    if not gain_sets:
        gain_sets = (PAPER_GAINS, TUNED_GAINS) if TUNED_GAINS.fits(robot.layout) else (default_gains(robot),)
    gain_sets = tuple(gain_sets)
    records: list[dict[str, object]] = []
    for choice in MARGIN_LAWS if laws is None else laws:
        own = is_law(choice)
        for gains in gain_sets[:1] if own else gain_sets:
            law = resolve_law(choice, robot, reference, gains, Ts)
            if not is_law(law):
                raise InvalidInputError(
                    f"controller {law.name!r} is written against Controller.compute: its state is hidden, so it "
                    "cannot be linearised; write it as a Law (declare the state)"
                )
            assert isinstance(law, Law)
            try:
                point = operating_point(robot, reference, law)
                plant = linear_plant(robot, point)
            except NoEquilibriumError as exc:
                # the law has no equilibrium on this task (within the joint limits): no loop to linearise
                records.append(
                    {
                        "law": law.name,
                        "stable": False,
                        "verdict": "no equilibrium",
                        "reason": " ".join(str(exc).split()),
                        "spectral_radius": float("nan"),
                        "gains": "own" if own else gains.name,
                        "at": reference.name,
                    }
                )
                continue
            model = closed_loop(plant, law, Ts, sensors)
            if model.is_stable():
                record = analyse(model).as_dict()
            else:
                record = {
                    "law": model.law,
                    "stable": False,
                    "verdict": model.verdict(),
                    "spectral_radius": model.growth_radius(),
                }
            record["gains"] = "own" if own else gains.name
            record["at"] = reference.name
            records.append(record)
    return records
