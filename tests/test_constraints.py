"""The rolling constraint: A S = 0 against Pinocchio's contact-point Jacobians."""

from __future__ import annotations

import numpy as np
import pytest

from mm_pin.model import contacts
from mm_pin.model.robot import MobileManipulator

from .conftest import random_states


@pytest.mark.parametrize("which", ["robot", "flipped_robot"])
def test_contact_points_do_not_move_under_admissible_velocities(which: str, request: pytest.FixtureRequest) -> None:
    robot = request.getfixturevalue(which)
    S = robot.constraint_basis()
    for q, _, _ in random_states(10, 50, robot):
        Jc = contacts.contact_point_jacobian(robot, q)
        assert np.abs(Jc @ S).max() < 1e-14
        assert np.linalg.matrix_rank(Jc, tol=1e-10) == 3


@pytest.mark.parametrize("which", ["robot", "flipped_robot"])
def test_constraint_matrix_spans_pinocchio_contact_rows(which: str, request: pytest.FixtureRequest) -> None:
    """A (analytic, body frame) and Jc (Pinocchio, world frame) describe the same constraint."""
    robot = request.getfixturevalue(which)
    A, S = robot.constraint_matrix(), robot.constraint_basis()
    np.testing.assert_allclose(A @ S, 0.0, atol=1e-15)
    assert np.linalg.matrix_rank(S) == 4
    for q, _, _ in random_states(11, 20, robot):
        Jc = contacts.contact_point_jacobian(robot, q)
        assert np.linalg.matrix_rank(np.vstack([A, Jc]), tol=1e-10) == 3


def test_wheel_axis_sign_reverses_forward_speed(robot: MobileManipulator, flipped_robot: MobileManipulator) -> None:
    """Positive rates of both wheel joints drive forward only when both axes are +y."""
    assert robot.geometry.wheel_sign == (1.0, 1.0)
    assert flipped_robot.geometry.wheel_sign == (1.0, -1.0)
    nu = np.array([1.0, 1.0, 0.0, 0.0])
    v = robot.constraint_basis() @ nu
    assert v[0] == pytest.approx(robot.geometry.r) and v[2] == pytest.approx(0.0)
    v_flipped = flipped_robot.constraint_basis() @ nu
    assert v_flipped[0] == pytest.approx(0.0) and v_flipped[2] != 0.0


def test_contact_points_lie_on_the_ground(robot: MobileManipulator) -> None:
    for q, _, _ in random_states(12, 5, robot):
        points = contacts.contact_points_in_world(robot, q)
        np.testing.assert_allclose(points[:, 2], -robot.geometry.r, atol=1e-14)
        np.testing.assert_allclose(np.linalg.norm(points[0, :2] - points[1, :2]), 2 * robot.geometry.b, atol=1e-12)
