"""References: analytic derivatives against finite differences; the paper's task."""

from __future__ import annotations

import numpy as np
import pytest

from mm_pin.errors import InvalidInputError
from mm_pin.references import CircleReference, LineReference, PointToPointReference, TaskReference

REFERENCES = [
    CircleReference.paper(),
    LineReference(start=[1.0, 2.0], direction=0.4, speed=0.3),
    PointToPointReference([0, 0, 0, 0.4, -0.3], [1, 0.5, 0.3, 1.2, 0.1], 4.0),
]


@pytest.mark.parametrize("ref", REFERENCES, ids=lambda r: r.name)
def test_velocity_and_acceleration_match_finite_differences(ref) -> None:
    h = 1e-5
    for t in (0.3, 1.7, 3.2):
        p0, p1, pm = ref.sample(t), ref.sample(t + h), ref.sample(t - h)
        np.testing.assert_allclose((p1.position - pm.position) / (2 * h), p0.velocity, atol=1e-8)
        np.testing.assert_allclose((p1.velocity - pm.velocity) / (2 * h), p0.acceleration, atol=1e-7)


def test_paper_circle_starts_where_the_paper_does() -> None:
    s = CircleReference.paper().sample(0.0)
    np.testing.assert_allclose(s.position, [10.0, 0.0, np.pi / 2.4, 10.41, 0.35], atol=1e-12)
    assert np.linalg.norm(s.velocity[:2]) == pytest.approx(0.2)
    # The tip's circle is concentric and rotates with F: the F-to-tip offset is rigid.
    for t in (5.0, 50.0):
        s = CircleReference.paper().sample(t)
        assert np.linalg.norm(s.position[3:] - s.position[:2]) == pytest.approx(np.hypot(0.41, 0.35), rel=1e-9)


def test_point_to_point_rests_at_both_ends() -> None:
    ref = REFERENCES[2]
    for t in (0.0, 4.0, 9.0):
        s = ref.sample(t)
        np.testing.assert_allclose(s.velocity, 0.0, atol=1e-15)
    np.testing.assert_allclose(ref.sample(9.0).position, ref.goal)


def test_bad_reference_parameters_raise() -> None:
    with pytest.raises(InvalidInputError, match=r"radius_F = -1"):
        CircleReference(radius_F=-1)
    with pytest.raises(InvalidInputError, match=r"goal has shape \(5,\), expected \(3,\)"):
        PointToPointReference([0, 0, 0], [0] * 5, 1.0)
    with pytest.raises(InvalidInputError, match=r"duration = 0"):
        PointToPointReference([0] * 5, [0] * 5, 0.0)


@pytest.mark.parametrize(
    "reference",
    [
        CircleReference.paper(),
        CircleReference(radius_F=3.0, rate=-0.1, phase_F=1.0, radius_E=3.5, phase_E=1.2, heading0=0.3),
        LineReference(start=[1.0, 2.0], direction=0.4, speed=0.3),
        PointToPointReference(start=np.zeros(5), goal=np.array([1.0, 0.5, 0.2, 1.3, 0.4]), duration=2.0),
    ],
    ids=["circle", "circle-cw", "line", "point-to-point"],
)
def test_samples_are_the_reference_at_each_time(reference: TaskReference) -> None:
    t = np.concatenate([np.arange(0.0, 3.0, 1e-3), [137.0, -1.0]])
    position, velocity, acceleration = reference.samples(t)
    for table, attr in ((position, "position"), (velocity, "velocity"), (acceleration, "acceleration")):
        rows = np.array([getattr(reference.sample(float(ti)), attr) for ti in t])
        assert table.shape == (t.size, 5)
        assert np.abs(table - rows).max() <= 1e-15 * max(1.0, float(np.abs(rows).max())), attr
