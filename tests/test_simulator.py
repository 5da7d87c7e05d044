"""The simulator: conservation laws, constraint keeping, order of accuracy, sampling, I/O."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mm_pin.errors import InvalidInputError, ResultExistsError, ResultFileError, SimulationDivergedError
from mm_pin.laws.controller import Controller, FunctionController, ZeroTorque
from mm_pin.model import contacts
from mm_pin.model.robot import MobileManipulator
from mm_pin.sensors import Measurement
from mm_pin.sim.simulator import Bounds, SimResult, Simulator

Q0 = np.array([1.0, -2.0, 0.3, 0.0, 0.0, -0.8, 1.0])
NU0 = np.array([2.0, 1.0, 0.4, -0.5])


@pytest.fixture(scope="module")
def free_run(robot: MobileManipulator) -> SimResult:
    sim = Simulator(robot, dt=1e-3, bounds=Bounds(joint_limits=False))
    return sim.run(ZeroTorque(), Q0, NU0, 10.0)


def test_free_motion_conserves_kinetic_energy(robot: MobileManipulator, free_run: SimResult) -> None:
    E = np.array([robot.kinetic_energy(q, nu) for q, nu in zip(free_run.q[::50], free_run.nu[::50], strict=True)])
    assert np.abs(E / E[0] - 1).max() < 1e-10  # measured 1.2e-14; the issue asks for 1e-6


def test_free_motion_keeps_rolling_without_slip(robot: MobileManipulator, free_run: SimResult) -> None:
    """Lateral velocity of G from the *positions* (5-point differences) stays below 1e-9 m/s."""
    x, y, phi = free_run.q[:, 0], free_run.q[:, 1], free_run.q[:, 2]
    h = free_run.t[1] - free_run.t[0]

    def d5(f: np.ndarray) -> np.ndarray:
        return (f[:-4] - 8 * f[1:-3] + 8 * f[3:-1] - f[4:]) / (12 * h)

    lateral = -np.sin(phi[2:-2]) * d5(x) + np.cos(phi[2:-2]) * d5(y)
    assert np.abs(lateral).max() < 1e-9
    # And Pinocchio's contact points are at rest at sampled states.
    S = robot.constraint_basis()
    for q, nu in zip(free_run.q[::1000], free_run.nu[::1000], strict=True):
        assert np.abs(contacts.contact_point_jacobian(robot, q) @ S @ nu).max() < 1e-12


def test_power_balance_under_constant_torque(robot: MobileManipulator) -> None:
    """KE(T) - KE(0) = integral of tau . nu dt (Simpson's rule on the 1 ms grid)."""
    tau = np.array([0.3, -0.2, 0.05, -0.02])
    sim = Simulator(robot, dt=1e-3, bounds=Bounds(joint_limits=False))
    res = sim.run(FunctionController(lambda t, y: tau), Q0, NU0 * 0.2, 2.0)
    power = res.nu @ tau
    h = res.t[1] - res.t[0]
    work = h / 3 * (power[0] + power[-1] + 4 * power[1:-1:2].sum() + 2 * power[2:-1:2].sum())
    dE = robot.kinetic_energy(res.q[-1], res.nu[-1]) - robot.kinetic_energy(res.q[0], res.nu[0])
    assert dE == pytest.approx(work, rel=1e-8)


def test_integrator_is_fourth_order_on_the_manifold(robot: MobileManipulator) -> None:
    """Halving dt divides the final-state error by about 16, for q (SE(2) x tori) and nu."""
    tau = np.array([0.5, -0.4, 0.05, -0.03])
    ctrl = FunctionController(lambda t, y: tau)
    bounds = Bounds(joint_limits=False)

    def final(dt: float) -> np.ndarray:
        res = Simulator(robot, dt=dt, Ts=0.04, bounds=bounds).run(ctrl, Q0, NU0, 1.2)
        return np.concatenate([res.q[-1], res.nu[-1]])

    ref = final(0.04 / 64)
    errors = [np.abs(final(dt) - ref).max() for dt in (0.04 / 4, 0.04 / 8)]
    assert 12 < errors[0] / errors[1] < 20


class Recorder(Controller):
    """Records the times and measurements it is called with; returns a ramp."""

    name = "recorder"

    def __init__(self) -> None:
        self.calls: list[Measurement] = []

    def reset(self) -> None:
        self.calls = []

    def compute(self, t: float, y: Measurement) -> np.ndarray:
        self.calls.append(y)
        return np.full(4, 0.01 * len(self.calls))

    def signals(self) -> dict[str, np.ndarray]:
        return {"count": np.array([len(self.calls)], dtype=float)}


def test_control_is_sampled_every_Ts_and_held(robot: MobileManipulator) -> None:
    ctrl = Recorder()
    res = Simulator(robot, dt=1e-3, Ts=5e-3).run(ctrl, Q0, np.zeros(4), 0.1)
    times = [y.t for y in ctrl.calls]
    np.testing.assert_allclose(times, np.arange(0, 0.1 + 1e-12, 5e-3))
    # Held between samples: torque changes only at multiples of Ts.
    changes = np.flatnonzero(np.any(np.diff(res.tau, axis=0) != 0, axis=1)) + 1
    np.testing.assert_array_equal(changes % 5, 0)
    # The measurement carries the torque applied before the sample and its acceleration.
    second = ctrl.calls[1]
    np.testing.assert_allclose(second.tau, 0.01)
    before = robot.forward_dynamics(res.q[5], res.nu[5], np.full(4, 0.01))
    np.testing.assert_allclose(second.nu_dot, before, atol=1e-12)
    after = robot.forward_dynamics(res.q[5], res.nu[5], np.full(4, 0.02))
    np.testing.assert_allclose(res.nu_dot[5], after, atol=1e-12)
    assert res.signals["count"].shape == (len(res), 1)
    assert res.signals["count"][7, 0] == 2.0


def test_disturbance_enters_additively(robot: MobileManipulator) -> None:
    d = np.array([0.2, 0.1, 0.0, 0.01])
    sim = Simulator(robot)
    with_d = sim.run(ZeroTorque(), Q0, np.zeros(4), 0.5, disturbance=lambda t: d)
    as_tau = sim.run(FunctionController(lambda t, y: d), Q0, np.zeros(4), 0.5)
    np.testing.assert_allclose(with_d.q, as_tau.q, atol=1e-13)
    np.testing.assert_allclose(with_d.tau_d[3], d)


def test_divergence_stops_with_partial_result(robot: MobileManipulator) -> None:
    unstable = FunctionController(lambda t, y: 50.0 * y.nu, name="positive-feedback")
    sim = Simulator(robot, bounds=Bounds(nu_max=50.0, joint_limits=False))
    with pytest.raises(SimulationDivergedError, match=r"positive-feedback.*nu\[.*exceeds nu_max") as info:
        sim.run(unstable, Q0, NU0 * 0.1, 30.0)
    err = info.value
    assert 0 < err.t < 30.0
    assert err.result.diverged and err.result.t[-1] == pytest.approx(err.t)
    assert np.abs(err.result.nu).max() <= 50.0
    partial = sim.run(unstable, Q0, NU0 * 0.1, 30.0, raise_on_divergence=False)
    assert partial.diverged and len(partial) == len(err.result)


def test_nan_torque_stops_the_run(robot: MobileManipulator) -> None:
    bad = FunctionController(lambda t, y: np.full(4, np.nan) if t > 0.05 else np.zeros(4), name="nan")
    with pytest.raises(SimulationDivergedError, match="not finite"):
        Simulator(robot).run(bad, Q0, np.zeros(4), 1.0)


def test_joint_limit_is_a_bound(robot: MobileManipulator) -> None:
    push = FunctionController(lambda t, y: np.array([0, 0, 0, 2.0]), name="push")
    with pytest.raises(SimulationDivergedError, match=r"theta_2.*URDF limits"):
        Simulator(robot).run(push, Q0, np.zeros(4), 5.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": -1e-3}, r"dt = -0.001, expected a finite number > 0"),
        ({"dt": 1e-3, "Ts": 2.5e-3}, "integer multiple"),
        ({"dt": float("nan")}, "dt = nan"),
    ],
)
def test_bad_simulator_settings_raise(robot: MobileManipulator, kwargs: dict, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        Simulator(robot, **kwargs)


def test_bad_run_arguments_raise(robot: MobileManipulator) -> None:
    sim = Simulator(robot)
    with pytest.raises(InvalidInputError, match="duration = -1"):
        sim.run(ZeroTorque(), Q0, NU0, -1)
    with pytest.raises(InvalidInputError, match=r"nu0\[1\] \(wheel_right\) is nan"):
        sim.run(ZeroTorque(), Q0, [0, np.nan, 0, 0], 1.0)
    with pytest.raises(InvalidInputError, match=r"returned tau of shape \(2,\)"):
        sim.run(FunctionController(lambda t, y: np.zeros(2)), Q0, NU0, 0.1)
    with pytest.raises(InvalidInputError, match=r"initial state is not admissible.*theta_1"):
        sim.run(ZeroTorque(), [0, 0, 0, 0, 0, 3.5, 0], NU0, 0.1)
    with pytest.raises(InvalidInputError, match=r"disturbance\(0\) has shape \(3,\)"):
        sim.run(ZeroTorque(), Q0, NU0, 0.1, disturbance=lambda t: np.zeros(3))


def test_result_save_load_round_trip(robot: MobileManipulator, tmp_path: Path) -> None:
    res = Simulator(robot).run(Recorder(), Q0, NU0 * 0.1, 0.05, metadata={"note": "x"})
    path = res.save(tmp_path / "run")
    assert path.name == "run.npz"
    back = SimResult.load(path)
    for name in ("t", "q", "nu", "nu_dot", "tau", "tau_d"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    np.testing.assert_array_equal(back.signals["count"], res.signals["count"])
    assert back.metadata == res.metadata and back.metadata["note"] == "x"
    with pytest.raises(ValueError, match="read-only"):
        back.q[0, 0] = 1.0


def test_save_never_overwrites_silently(robot: MobileManipulator, tmp_path: Path) -> None:
    res = Simulator(robot).run(ZeroTorque(), Q0, NU0 * 0.1, 0.01)
    path = res.save(tmp_path / "run.npz")
    before = path.read_bytes()
    with pytest.raises(ResultExistsError, match="exists"):
        res.save(path)
    assert path.read_bytes() == before
    res.save(path, overwrite=True)


def test_load_rejects_missing_and_corrupt_files(tmp_path: Path) -> None:
    with pytest.raises(ResultFileError, match="does not exist"):
        SimResult.load(tmp_path / "none.npz")
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(ResultFileError, match="not a readable mm_pin result"):
        SimResult.load(corrupt)
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(ResultFileError, match="not a readable"):
        SimResult.load(other)


def test_callback_sees_every_nth_recorded_sample(robot: MobileManipulator) -> None:
    seen: list[tuple[float, np.ndarray]] = []
    res = Simulator(robot).run(
        ZeroTorque(), Q0, NU0 * 0.1, 0.05, callback=lambda t, q, nu: seen.append((t, q.copy())), callback_every=10
    )
    np.testing.assert_allclose([t for t, _ in seen], res.t[::10])
    np.testing.assert_array_equal(seen[2][1], res.q[20])
    with pytest.raises(InvalidInputError, match="callback_every = 0"):
        Simulator(robot).run(ZeroTorque(), Q0, NU0, 0.01, callback=print, callback_every=0)


def test_a_result_as_named_columns_and_as_a_dataframe(robot: MobileManipulator) -> None:
    from mm_pin.laws import ZeroTorque

    res = Simulator(robot).run(ZeroTorque(), np.zeros(7), np.array([1.0, 0.5, 0.0, 0.0]), 0.01)
    cols = res.columns()
    assert len(cols) == 1 + 7 + 4 * 4
    np.testing.assert_array_equal(cols["q_phi"], res.q[:, 2])
    np.testing.assert_array_equal(cols["tau_d_arm_joint_2"], res.tau_d[:, 3])
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="needs pandas"):
            res.to_pandas()
    else:
        frame = res.to_pandas()
        assert frame.shape == (len(res), len(cols) - 1)
        np.testing.assert_array_equal(frame.index.to_numpy(), res.t)


@pytest.mark.parametrize("backend", ["auto", "python"])
def test_a_run_keeps_its_logs_read_only_without_copies_a_users_arrays_are_copied(
    robot: MobileManipulator, backend: str
) -> None:
    from mm_pin.experiments.scenarios import TUNED_GAINS, make_controller, paper_initial_state, paper_reference

    q0, nu0 = paper_initial_state(robot)
    law = make_controller("rac-piafc", robot, paper_reference(), TUNED_GAINS, 1e-3)
    res = Simulator(robot).run(law, q0, nu0, 0.05, backend=backend)
    arrays = [res.t, res.q, res.nu, res.nu_dot, res.tau, res.tau_d, res.signals["law_state"]]
    blocks = set()
    for array in arrays:  # views of one read-only block: nothing can write them, nothing was copied
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0.0
        base = array
        while base.base is not None:
            base = base.base
            assert not base.flags.writeable
        blocks.add(id(base))
    assert len(blocks) == 1
    # A result made from a user's writable arrays (or read-only views of them) copies them.
    q = np.array(res.q)
    view = q.view()
    view.setflags(write=False)
    mine = SimResult(t=res.t, q=view, nu=res.nu, nu_dot=res.nu_dot, tau=res.tau, tau_d=res.tau_d)
    q[:, 0] += 1.0
    assert np.array_equal(mine.q, res.q)
