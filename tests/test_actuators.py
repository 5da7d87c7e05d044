"""Actuator limits (mm_pin.model.actuators): the torque-speed line, both loops, and the default of every scenario."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import mm_pin as mp
from mm_pin.errors import InvalidInputError
from mm_pin.experiments.compare import run_one
from mm_pin.experiments.scenarios import PAPER_SCENARIOS, Scenario, paper_initial_state
from mm_pin.model.actuators import ActuatorLimits


def constant_step(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    return p.tau.copy(), x, np.zeros(0)


class ConstantTorque(mp.Law):
    """Commands the same torque forever (a drive asked for more than it has)."""

    name = "constant"
    parameters = {"tau": "actuator"}
    step = staticmethod(constant_step)

    def __init__(self, tau: list[float]) -> None:
        self.tau = np.asarray(tau, dtype=float)

    def params(self) -> dict[str, np.ndarray]:
        return {"tau": self.tau}


@pytest.fixture(scope="module")
def robot() -> mp.MobileManipulator:
    return mp.MobileManipulator.from_urdf()


def test_the_bounds_are_the_dc_torque_speed_line() -> None:
    limits = ActuatorLimits([10.0, 10.0, 2.0, 2.0], [5.0, 5.0, 1.0, np.inf])
    lo, hi = limits.bounds([0.0, 2.5, -0.5, 100.0])
    np.testing.assert_allclose(hi, [10.0, 5.0, 2.0, 2.0])  # at rest, half speed, braking, no speed limit
    np.testing.assert_allclose(lo, [-10.0, -10.0, -1.0, -2.0])
    lo, hi = limits.bounds([6.0, -6.0, 1.0, 0.0])  # past the no-load speed even full voltage brakes
    np.testing.assert_allclose(hi, [-2.0, 10.0, 0.0, 2.0])
    np.testing.assert_allclose(lo, [-10.0, 2.0, -2.0, -2.0])
    lo, hi = limits.bounds([50.0, 0.0, 0.0, 0.0])  # and the current limit caps the braking
    assert hi[0] == -10.0 and lo[0] == -10.0
    np.testing.assert_allclose(limits.apply(np.array([50.0, -50.0, 0.3, -9.0]), np.zeros(4)), [10, -10, 0.3, -2])


def test_bad_limits_name_the_value() -> None:
    with pytest.raises(InvalidInputError, match=r"actuator effort\[0\] = 0, expected > 0"):
        ActuatorLimits([0.0, 1.0, 1.0, 1.0], [1.0] * 4)
    names = ("wheel_left", "wheel_right", "arm_joint_1", "arm_joint_2")
    with pytest.raises(InvalidInputError, match=r"actuator speed\[3\] \(arm_joint_2\) = nan, expected > 0"):
        ActuatorLimits([1.0] * 4, [1.0, 1.0, 1.0, np.nan], names)
    with pytest.raises(InvalidInputError, match="actuator speed has 3 values, expected 4"):
        ActuatorLimits([1.0] * 4, [1.0] * 3)


def test_the_packaged_drives_are_the_prototypes(robot: mp.MobileManipulator) -> None:
    """Ktn 0.0625 N m/A x gear 100 x the current sensor's 10 A (PARAMETERS.md, the prototype)."""
    limits = ActuatorLimits.from_robot(robot)
    np.testing.assert_allclose(limits.effort, [0.0625 * 100 * 10] * 4)
    np.testing.assert_allclose(limits.speed, [10.0, 10.0, 3.0, 3.0])


@pytest.mark.parametrize("backend", ["native", "python"])
def test_a_drive_cannot_pass_its_no_load_speed(robot: mp.MobileManipulator, backend: str) -> None:
    """Full torque asked of both wheels for 6 s: the applied torque follows the line, the speed settles at 10 rad/s.

    The free arm swings and trades momentum with the platform, so a wheel overshoots the no-load
    speed for a while; past it the drive brakes.
    """
    from mm_pin.sim.simulator import Bounds

    limits = ActuatorLimits.from_robot(robot)
    sim = mp.Simulator(robot, actuators=limits, bounds=Bounds(joint_limits=False))  # the arm swings freely
    q0, _ = paper_initial_state(robot)
    run = sim.run(ConstantTorque([500.0, 500.0, 0.0, 0.0]), q0, np.zeros(4), 6.0, backend=backend)
    assert run.metadata["backend"] == backend
    wheel = run.nu[:, 0]
    assert abs(wheel[-1] - 10.0) < 0.1 and wheel.max() < 11.0
    # The torque set at each sample (and held) is the line at that sample's speed.
    np.testing.assert_allclose(run.tau[:, 0], 62.5 * np.clip(1.0 - run.nu[:, 0] / 10.0, -1, 1), rtol=0, atol=1e-9)
    assert run.tau[:, 0].min() < 0  # it braked past the no-load speed
    assert run.metadata["actuator_limits"] == {"effort": [62.5] * 4, "speed": [10.0, 10.0, 3.0, 3.0]}


def test_both_loops_agree_on_a_saturating_run(robot: mp.MobileManipulator) -> None:
    scenario = PAPER_SCENARIOS["vibration"]
    native = run_one(robot, "rac-piafc", scenario, backend="native").result
    python = run_one(robot, "rac-piafc", scenario, backend="python").result
    assert np.abs(native.tau).max() == pytest.approx(62.5)  # the paper's start saturates
    np.testing.assert_allclose(native.q, python.q, atol=1e-9)
    np.testing.assert_allclose(native.tau, python.tau, atol=1e-9)


def test_limits_are_the_default_and_no_limits_is_the_papers_run(robot: mp.MobileManipulator) -> None:
    limited = run_one(robot, "rac", Scenario("none", duration=1.0, settle=0.5))
    free = run_one(robot, "rac", Scenario("none", duration=1.0, settle=0.5, limits=False))
    assert limited.result.metadata["limits"] is True and free.result.metadata["actuator_limits"] is None
    assert np.abs(limited.result.tau).max() == pytest.approx(62.5)
    assert np.abs(free.result.tau).max() == pytest.approx(173.6, abs=0.1)  # the README's unlimited demand
    assert limited.metrics.saturation_s[0] > 0 and free.metrics.saturation_s[0] > 0


def test_the_cli_flags(tmp_path) -> None:  # type: ignore[no-untyped-def]
    cmd = [sys.executable, "-m", "mm_pin.cli", "simulate", "--controller", "rac", "--duration", "0.5"]
    for extra, peak in (([], "62.5"), (["--no-limits"], "173.6")):
        out = subprocess.run([*cmd, *extra, "-o", str(tmp_path / f"r{len(extra)}.npz")], capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        run = mp.SimResult.load(tmp_path / f"r{len(extra)}.npz")
        assert f"{np.abs(run.tau).max():.4g}" == peak


def test_the_ramped_start_is_feasible_for_every_controller(robot: mp.MobileManipulator) -> None:
    """Through the ramp (3 s) and after: every contact loaded, friction use below 1, no drive at its limit."""
    scenario = Scenario("none", duration=4.0, settle=3.5, start="ramped")
    for name in ("rac", "rac-afc", "rac-piafc", "computed-torque", "pd"):
        m = run_one(robot, name, scenario).metrics
        assert not m.diverged, name
        assert min(m.normal_load_min_N) > 50.0, name
        assert m.friction_ratio_max < 1.0 and m.valid_fraction == 1.0, name
        assert max(m.saturation_s) == 0.0 and m.tip_margin_min_m > 0.2, name
