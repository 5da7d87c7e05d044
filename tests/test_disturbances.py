"""Disturbances: the paper's models value by value, sums, and the payload edit."""

from __future__ import annotations

import numpy as np
import pytest

from mm_pin.disturbances import (
    ConstantLoad,
    Disturbance,
    Impact,
    NoDisturbance,
    Vibration,
    from_paper_order,
    with_payload,
)
from mm_pin.errors import InvalidInputError
from mm_pin.model.robot import MobileManipulator


def test_paper_order_is_converted_to_actuator_order() -> None:
    np.testing.assert_array_equal(from_paper_order([1, 2, 3, 4]), [3, 4, 1, 2])


def test_paper_vibration_values() -> None:
    """PARAMETERS.md: j1 0.3 sin 20t; j2 -0.3 sin(18t+0.5); wL 2 sin 14t; wR -2 sin(14t+0.5)."""
    v = Vibration.paper()
    for t in (0.0, 0.37, 2.1):
        expected = [2 * np.sin(14 * t), -2 * np.sin(14 * t + 0.5), 0.3 * np.sin(20 * t), -0.3 * np.sin(18 * t + 0.5)]
        np.testing.assert_allclose(v(t), expected, atol=1e-15)


@pytest.mark.parametrize(
    ("t", "expected"),
    [
        (8.4, [0, 0, 0, 0]),
        (8.6, [0, 0, 0.9, 0]),
        (8.95, [0, 0, -0.45, 0]),
        (9.6, [0, 0, 0, 0.9]),
        (10.15, [5, 0, 0, 0]),
        (10.45, [-2.5, 0, 0, 0]),
        (11.2, [0, 5, 0, 0]),
        (11.5, [0, -2.5, 0, 0]),
        (11.7, [0, 0, 0, 0]),
    ],
)
def test_paper_impact_values(t: float, expected: list) -> None:
    np.testing.assert_allclose(Impact.paper()(t), expected)


def test_sum_of_disturbances() -> None:
    total = Vibration.paper() + ConstantLoad([1, 2, 3, 4]) + Impact.paper()
    np.testing.assert_allclose(total(8.6), Vibration.paper()(8.6) + np.array([1.0, 2, 3, 4]) + Impact.paper()(8.6))
    assert total.name == "vibration+constant+impact"


def test_payload_adds_its_inertia_at_the_tip(robot: MobileManipulator) -> None:
    """Joint 2's reduced inertia grows by m l2^2 + 2/5 m r^2 (parallel-axis theorem)."""
    q = np.zeros(7)
    M0, _ = robot.reduced_dynamics(q, np.zeros(4))
    heavy = with_payload(robot, 1.0, radius=0.03)
    M1, _ = heavy.reduced_dynamics(q, np.zeros(4))
    l2 = robot.geometry.l2
    assert M1[3, 3] - M0[3, 3] == pytest.approx(1.0 * l2**2 + 0.4 * 1.0 * 0.03**2, rel=1e-9)
    assert robot.reduced_dynamics(q, np.zeros(4))[0][3, 3] == M0[3, 3]  # the nominal robot is untouched
    assert "payload" in heavy.source


def test_bad_disturbance_parameters_raise(robot: MobileManipulator) -> None:
    with pytest.raises(
        InvalidInputError,
        match=r"Vibration's amplitude, omega and phase have 2, 4 and 4 values, expected one per actuator",
    ):
        Vibration(amplitude=[1, 2])
    with pytest.raises(InvalidInputError, match=r"Impact.width = -0.1"):
        Impact(width=-0.1)
    with pytest.raises(InvalidInputError, match="payload mass = -1"):
        with_payload(robot, -1)


def _sample_times() -> np.ndarray:
    # Onsets and ends of the paper's impact halves exactly, plus the 1 ms grid around them.
    edges = np.array([0.0, 8.5, 8.8, 9.1, 9.5, 9.8, 10.0, 10.3, 10.6, 11.0, 11.3, 11.6])
    return np.concatenate([edges, np.arange(0.0, 12.0, 1e-3), [-1.0, 100.0]])


class _PerCall(Vibration):
    """A Vibration that samples through the base class's call-by-call default."""

    def samples(self, t):  # type: ignore[no-untyped-def]
        return super(Vibration, self).samples(t)


@pytest.mark.parametrize(
    "disturbance",
    [
        Vibration.paper(),
        Impact.paper(),
        ConstantLoad(torque=[1.0, -2.0, 0.3, 0.0], t_on=9.5),
        NoDisturbance(),
        Vibration.paper() + Impact.paper() + ConstantLoad(torque=[0.1, 0.2, 0.3, 0.4], t_on=1.0),
        _PerCall(amplitude=[1.0, 2.0, 3.0, 4.0], omega=[1.0, 2.0, 3.0, 4.0]),
    ],
    ids=["vibration", "impact", "constant", "none", "sum", "default"],
)
def test_samples_are_the_disturbance_at_each_time(disturbance: Disturbance) -> None:
    t = _sample_times()
    rows = np.array([disturbance(float(ti)) for ti in t])
    table = disturbance.samples(t)
    assert table.shape == (t.size, 4)
    assert np.abs(table - rows).max() <= 1e-15 * max(1.0, float(np.abs(rows).max()))
    # The impact's halves switch at the same instants (no rounding at the edges).
    assert np.array_equal(table != 0, rows != 0)


def test_inertia_scale_scales_the_reduced_inertia_and_keeps_the_centres_of_mass() -> None:
    import pinocchio as pin

    from mm_pin.disturbances import with_inertia_scale
    from mm_pin.model.robot import MobileManipulator

    robot = MobileManipulator.from_urdf()
    heavy = with_inertia_scale(robot, 1.2)
    q = np.array([0.3, -0.2, 0.5, 0.1, 0.2, -1.0, 0.7])
    np.testing.assert_allclose(
        heavy.reduced_dynamics(q, np.zeros(4))[0], 1.2 * robot.reduced_dynamics(q, np.zeros(4))[0], rtol=1e-12
    )
    assert pin.computeTotalMass(heavy.model) == pytest.approx(1.2 * pin.computeTotalMass(robot.model), rel=1e-12)
    for a, b in zip(robot.model.inertias, heavy.model.inertias, strict=True):
        np.testing.assert_allclose(a.lever, b.lever, atol=1e-15)
