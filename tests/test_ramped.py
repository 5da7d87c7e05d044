"""The ramped reference: starts at the robot at rest, derivatives exact, the base after the ramp."""

from __future__ import annotations

import numpy as np
import pytest

import mm_pin as mp
from mm_pin.errors import InvalidInputError
from mm_pin.experiments.scenarios import paper_initial_state, paper_reference
from mm_pin.references.ramped import RampedReference, smooth_step


@pytest.fixture(scope="module")
def ramped() -> RampedReference:
    robot = mp.MobileManipulator.from_urdf()
    q0, _ = paper_initial_state(robot)
    return RampedReference(paper_reference(), robot.task_position(q0), 3.0)


def test_it_starts_at_the_robot_at_rest(ramped: RampedReference) -> None:
    at0 = ramped.sample(0.0)
    np.testing.assert_allclose(at0.position, ramped.start, atol=1e-15)
    np.testing.assert_array_equal(at0.velocity, np.zeros(5))
    np.testing.assert_array_equal(at0.acceleration, np.zeros(5))


def test_after_the_ramp_it_is_the_base_delayed_by_half_the_ramp(ramped: RampedReference) -> None:
    base = paper_reference()
    for t in (3.0, 4.2, 14.9):
        a, b = ramped.sample(t), base.sample(t - 1.5)
        np.testing.assert_allclose(a.position, b.position, atol=1e-12)
        np.testing.assert_allclose(a.velocity, b.velocity, atol=1e-12)
        np.testing.assert_allclose(a.acceleration, b.acceleration, atol=1e-12)


def test_velocity_and_acceleration_are_the_derivatives(ramped: RampedReference) -> None:
    """Central differences of the positions (and of the velocities) at times inside and across the ramp."""
    h = 1e-5
    for t in (0.3, 1.1, 1.5, 2.7, 2.99999, 3.00001, 7.0):
        p0, p1 = ramped.sample(t - h), ramped.sample(t + h)
        here = ramped.sample(t)
        np.testing.assert_allclose((p1.position - p0.position) / (2 * h), here.velocity, atol=1e-8)
        np.testing.assert_allclose((p1.velocity - p0.velocity) / (2 * h), here.acceleration, atol=1e-6)


def test_the_smooth_step_is_c2() -> None:
    for x, expected in ((0.0, (0, 0, 0)), (1.0, (1, 0, 0)), (0.5, (0.5, 1.875, 0.0))):
        np.testing.assert_allclose(smooth_step(x), expected, atol=1e-15)


def test_a_bad_ramp_time_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="ramp_time"):
        RampedReference(paper_reference(), np.zeros(5), 0.0)


def test_the_config_and_the_scenario_take_the_start_and_the_limits() -> None:
    from mm_pin.experiments.config import parse_config
    from mm_pin.experiments.scenarios import Scenario

    config = parse_config({"scenario": {"start": "ramped", "ramp_time": 2.0, "limits": False}})
    scenario = config.scenario("none")
    assert (scenario.start, scenario.ramp_time, scenario.limits) == ("ramped", 2.0, False)
    assert config.scenario("none", limits=True).limits is True  # the command line wins
    with pytest.raises(InvalidInputError, match=r"\[scenario\]\.start = 'rest', expected one of 'paper', 'ramped'"):
        parse_config({"scenario": {"start": "rest"}})
    with pytest.raises(InvalidInputError, match=r"\[scenario\]\.limits = 'yes', expected true or false"):
        parse_config({"scenario": {"limits": "yes"}})
    with pytest.raises(InvalidInputError, match="start = 'x', expected one of paper, ramped"):
        Scenario("none", start="x")
