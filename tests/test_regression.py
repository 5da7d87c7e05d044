"""Regression: the built-in laws give the runs and margins they gave before issue 10's rewrite.

The fixtures were written by ``tests/fixtures/make_regression.py`` with the code of commit
17512c0, where each law was written three times (its Controller class, a branch of the
C++ loop and a sampled model in the linearisation). They are snapshots on purpose: the
laws are now defined once through the public law protocol, and these tests show that the
rewrite changed no run (every logged array to 1e-12 of its scale, on both loops) and no
margin (1e-6 relative). The physics of the laws is tested against analytic results
elsewhere (tests/test_controllers.py, tests/test_stability.py).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from mm_pin.model.robot import MobileManipulator
from tests.fixtures import make_regression as fixtures

REL_RUN = 1e-12
REL_MARGIN = 1e-6


@pytest.fixture(scope="module")
def stored_runs() -> dict[str, np.ndarray]:
    with np.load(fixtures.RUNS, allow_pickle=False) as npz:
        return {key: npz[key] for key in npz.files}


@pytest.mark.parametrize("backend", ["auto", "python"])
@pytest.mark.parametrize("name", sorted(fixtures.cases()))
def test_every_logged_array_equals_the_stored_run(
    robot: MobileManipulator, stored_runs: dict[str, np.ndarray], name: str, backend: str
) -> None:
    result = fixtures.run_case(robot, fixtures.cases()[name], backend=backend)
    assert result.metadata["status"] == "completed"
    keys = [key for key in stored_runs if key.startswith(name + "/")]
    assert len(keys) >= 8
    for key in keys:
        field = key.split("/", 1)[1]
        stored = stored_runs[key]
        now = result.signals[field.split(":", 1)[1]] if field.startswith("signal:") else getattr(result, field)
        assert now.shape == stored.shape, key
        scale = max(1.0, float(np.abs(stored).max(initial=0.0)))
        assert np.abs(now - stored).max(initial=0.0) <= REL_RUN * scale, key


#: Pole counts stored without a tolerance, and the count of the poles within POLE_TOL that
#: round-off may have put on either side (mm_pin.stability.poles): the stored count must lie
#: in [unstable now, unstable now + marginal now].
_COUNTS = {"open_loop_unstable_poles": "open_loop_marginal_poles"}


def _close(now: Any, stored: Any, where: str) -> None:
    if isinstance(stored, dict):
        assert set(now) >= set(stored), where
        for key, value in stored.items():
            if key in _COUNTS:
                marginal = now[_COUNTS[key]]
                assert now[key] <= value <= now[key] + marginal, (f"{where}.{key}", value, now[key], marginal)
                continue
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
            assert now == pytest.approx(stored, rel=REL_MARGIN, abs=1e-9), where
    else:
        assert now == stored, where


@pytest.mark.parametrize("case", range(len(fixtures.margins_cases())))
def test_the_margins_table_equals_the_stored_one(robot: MobileManipulator, case: int) -> None:
    from mm_pin.experiments.margins import margins_table
    from mm_pin.sensors import SensorSpec

    spec = fixtures.margins_cases()[case]
    stored = [r["record"] for r in json.loads(fixtures.MARGINS.read_text()) if r["case"] == spec]
    sensors = SensorSpec.prototype() if spec["sensors"] == "prototype" else None
    now = margins_table(robot, sensors=sensors, at=spec["at"])
    assert len(now) == len(stored) == 8
    for a, b in zip(now, stored, strict=True):
        _close(json.loads(json.dumps(a)), b, f"{b['law']}/{b['gains']}")
