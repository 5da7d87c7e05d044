"""Shared fixtures: the packaged robot and seeded random states."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mm_pin.model.robot import MobileManipulator, packaged_urdf_path


@pytest.fixture(scope="session")
def robot() -> MobileManipulator:
    return MobileManipulator.from_urdf()


@pytest.fixture(scope="session")
def flipped_robot(tmp_path_factory: pytest.TempPathFactory) -> MobileManipulator:
    """The same robot with the right wheel's joint axis reversed (-y)."""
    xml = packaged_urdf_path().read_text()
    head, tail = xml.split('<joint name="wheel_right_joint"', 1)
    tail = tail.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 -1 0"/>', 1)
    path = Path(tmp_path_factory.mktemp("urdf")) / "flipped.urdf"
    path.write_text(head + '<joint name="wheel_right_joint"' + tail)
    return MobileManipulator.from_urdf(path)


def random_state(rng: np.random.Generator, robot: MobileManipulator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A physical q inside the joint limits, a reduced velocity and a torque."""
    (lo1, hi1), (lo2, hi2) = robot.arm_joint_limits
    q = np.array(
        [
            rng.uniform(-10, 10),
            rng.uniform(-10, 10),
            rng.uniform(-np.pi, np.pi),
            rng.uniform(-np.pi, np.pi),
            rng.uniform(-np.pi, np.pi),
            rng.uniform(lo1, hi1),
            rng.uniform(lo2, hi2),
        ]
    )
    nu = rng.uniform(-3, 3, 4)
    tau = rng.uniform(-5, 5, 4)
    return q, nu, tau


def random_states(seed: int, n: int, robot: MobileManipulator) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [random_state(rng, robot) for _ in range(n)]
