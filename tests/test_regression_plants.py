"""Regression: the plants, loads, metrics, margins along a run and designs give what they gave before issue 20.

The fixtures were written by ``tests/fixtures/make_regression_plants.py`` with the code of
commit ffbe4c8, before the rewrite around one Layout, one Plant interface and one loop
(issue 20). They are snapshots on purpose: they show that the rewrite changed no run of
either plant (every logged array to 1e-12 of its scale, on both loops), no support load,
no metric, no margin along a run (1e-6 relative) and no certified design. The physics is
tested against independent references elsewhere (Drake, MuJoCo, analytic results).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from mm_pin.model.robot import MobileManipulator
from tests.fixtures import make_regression_plants as fixtures

# 1e-12 of an array's scale, except for the one place where the last bits of a machine's arithmetic
# show: the Python loop's computed-torque run with the impact, whose nu_dot (and nu_dot_ref) differ from
# the stored ones by 2.44e-12 at t = 0.09 s on an AMD EPYC machine. The code that wrote the fixtures
# (commit e6e44d8) gives the same 2.4407038889950883e-12 there, so this is the machine, not the rewrite.
REL_RUN = 1e-12
REL_RUN_ACROSS_MACHINES = {("rolling-computed-torque-ramped-impact", "python"): 1e-11}
REL_RECORD = 1e-6
# The metrics of the fixtures judged the support loads at every 10th logged sample (the metrics' only stride
# then); runs now log their loads and are judged at every sample, so the stored records are compared with the
# same runs judged at the fixtures' stride.
FIXTURE_LOAD_STRIDE = 10


@pytest.fixture(scope="module")
def stored_runs() -> dict[str, np.ndarray]:
    with np.load(fixtures.RUNS, allow_pickle=False) as npz:
        return {key: npz[key] for key in npz.files}


@pytest.fixture(scope="module")
def stored_records() -> dict[str, Any]:
    return json.loads(fixtures.RECORDS.read_text())


def _same_array(now: np.ndarray, stored: np.ndarray, key: str, rel: float) -> None:
    assert now.shape == stored.shape, key
    finite = np.isfinite(stored)
    assert np.array_equal(np.isfinite(now), finite), key
    assert np.array_equal(now[~finite], stored[~finite]), key  # the same infinities
    scale = max(1.0, float(np.abs(stored[finite]).max(initial=0.0)))
    assert np.abs(now[finite] - stored[finite]).max(initial=0.0) <= rel * scale, key


def _close(now: Any, stored: Any, where: str) -> None:
    if isinstance(stored, dict):
        assert set(now) >= set(stored), where
        for key, value in stored.items():
            _close(now[key], value, f"{where}.{key}")
    elif isinstance(stored, list):
        assert isinstance(now, (list, tuple)) and len(now) == len(stored), where
        for i, (a, b) in enumerate(zip(now, stored, strict=True)):
            _close(a, b, f"{where}[{i}]")
    elif isinstance(stored, float) and not isinstance(stored, bool):
        assert isinstance(now, (int, float)), where
        if math.isnan(stored):
            assert math.isnan(now), where
        else:
            assert now == pytest.approx(stored, rel=REL_RECORD, abs=1e-9), where
    else:
        assert now == stored, where


@pytest.mark.parametrize("backend", ["auto", "python"])
@pytest.mark.parametrize("name", sorted(fixtures.cases()))
def test_every_logged_array_and_load_equals_the_stored_run(
    robot: MobileManipulator,
    stored_runs: dict[str, np.ndarray],
    stored_records: dict[str, Any],
    name: str,
    backend: str,
) -> None:
    outcome = fixtures.run_case(robot, fixtures.cases()[name], backend=backend)
    result = outcome.result
    assert result.metadata["status"] == "completed"
    now = fixtures.run_arrays(result) | {f"loads:{k}": v for k, v in fixtures.loads_arrays(robot, result).items()}
    keys = {key.split("/", 1)[1] for key in stored_runs if key.startswith(name + "/")}
    # the loop may log more than it did when the fixture was stored (the slip
    # plant now logs the law's state like the rolling one), never less
    assert keys <= set(now), sorted(keys - set(now))
    for key in sorted(keys):
        rel = REL_RUN_ACROSS_MACHINES.get((name, backend), REL_RUN)
        _same_array(now[key], stored_runs[f"{name}/{key}"], f"{name}/{key}", rel)
    metrics = _metrics_at_the_fixtures_stride(robot, fixtures.cases()[name], outcome)
    _close(json.loads(json.dumps(metrics.as_dict())), stored_records["metrics"][name], f"{name}.metrics")


def _metrics_at_the_fixtures_stride(robot: MobileManipulator, case: dict[str, Any], outcome: Any) -> Any:
    """``outcome``'s metrics as ``run_one`` computed them, with the loads judged at :data:`FIXTURE_LOAD_STRIDE`."""
    from mm_pin.experiments.metrics import compute_metrics
    from mm_pin.experiments.scenarios import scenario_reference

    scenario = fixtures.scenario_for(case)
    m = outcome.metrics
    return compute_metrics(
        robot,
        outcome.result,
        scenario_reference(robot, scenario),
        controller=m.controller,
        disturbance=m.disturbance,
        settle=scenario.settle,
        load_stride=FIXTURE_LOAD_STRIDE,
    )


def test_the_margins_along_a_run_equal_the_stored_ones(robot: MobileManipulator, stored_records: dict) -> None:
    _close(json.loads(json.dumps(fixtures.along_records(robot))), stored_records["along"], "along")


def test_the_certified_designs_equal_the_stored_ones(robot: MobileManipulator, stored_records: dict) -> None:
    _close(fixtures.design_records(robot), stored_records["design"], "design")
