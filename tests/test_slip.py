"""The slip plant (mm_pin.plants.slip): the friction law, rolling recovered as the stiffness grows, a skid."""

from __future__ import annotations

import numpy as np
import pytest

import mm_pin as mp
from mm_pin.errors import InvalidInputError
from mm_pin.experiments.scenarios import TUNED_GAINS, Scenario, make_controller, paper_initial_state, scenario_reference
from mm_pin.plants.slip import SlipModel, SlipPlant
from mm_pin.sim import native


@pytest.fixture(scope="module")
def robot() -> mp.MobileManipulator:
    return mp.MobileManipulator.from_urdf()


def simulate_slip(robot, law, q0, nu0, duration, *, model=None, dt=1e-4, Ts=1e-3, actuators=None, **run):  # type: ignore[no-untyped-def]
    """The one simulator on the slip plant (what ``simulate_slip`` was before the plants shared one loop)."""
    return mp.Simulator(SlipPlant(robot, model), dt=dt, Ts=Ts, actuators=actuators).run(law, q0, nu0, duration, **run)


def test_the_friction_law_is_linear_at_small_slip_and_saturates_at_mu_n() -> None:
    law = SlipModel(stiffness=1e4, mu=0.5)
    small, _ = law.wheel_force(np.array([1e-6, -2e-6]), 100.0)
    np.testing.assert_allclose(small, [-1e-2, 2e-2], rtol=1e-6)  # -k s
    big, _ = law.wheel_force(np.array([3.0, 4.0]), 100.0)
    assert np.linalg.norm(big) == pytest.approx(50.0, rel=1e-6)  # mu N, against the slip
    np.testing.assert_allclose(big / np.linalg.norm(big), [-0.6, -0.8], rtol=1e-6)
    s = np.array([0.003, -0.001])
    _, jac = law.wheel_force(s, 80.0)
    h = 1e-9
    numeric = np.column_stack(
        [(law.wheel_force(s + h * e, 80.0)[0] - law.wheel_force(s - h * e, 80.0)[0]) / (2 * h) for e in np.eye(2)]
    )
    np.testing.assert_allclose(jac, numeric, rtol=1e-5)
    assert np.all(law.wheel_force(s, 0.0)[0] == 0.0)  # a lifted wheel has no grip
    with pytest.raises(InvalidInputError, match="stiffness"):
        SlipModel(stiffness=0.0)


def _ramped_law(robot: mp.MobileManipulator, name: str = "rac-afc"):  # type: ignore[no-untyped-def]
    scenario = Scenario("none", duration=2.0, settle=1.0, start="ramped")
    return make_controller(name, robot, scenario_reference(robot, scenario), TUNED_GAINS, 1e-3)


def test_the_slip_plant_converges_to_the_rolling_plant(robot: mp.MobileManipulator) -> None:
    """RAC on the ramped start (friction-feasible), 1.5 s: the gap to the rolling run shrinks like 1/k."""
    q0, nu0 = paper_initial_state(robot)
    rolling = mp.Simulator(robot, dt=1e-4, Ts=1e-3).run(_ramped_law(robot, "rac"), q0, nu0, 1.5)
    gaps = []
    for k in (1e3, 1e4, 1e5):
        run = simulate_slip(robot, _ramped_law(robot, "rac"), q0, nu0, 1.5, model=SlipModel(stiffness=k), dt=1e-4)
        gaps.append(float(np.abs(run.q[:, 0:2] - rolling.q[:, 0:2]).max()))
    assert gaps[0] > gaps[1] > gaps[2]
    orders = -np.diff(np.log10(gaps))
    assert orders[0] > 0.7, gaps  # about first order in 1/k until the integrator's own error takes over


def test_a_skid_when_the_torque_exceeds_friction(robot: mp.MobileManipulator) -> None:
    """Full torque on both wheels from rest: 62.5 N m at the rim is 570 N, mu N about 65 N per wheel.

    The wheels spin up to the drives' no-load speed while the platform accelerates only as fast
    as friction on the wheels' dynamic loads allows: a <= mu (N_L + N_R) / m.
    """
    import pinocchio as pin

    from mm_pin.model.actuators import ActuatorLimits
    from tests.test_actuators import ConstantTorque

    q0, nu0 = paper_initial_state(robot)
    run = simulate_slip(
        robot,
        ConstantTorque([500.0, 500.0, 0.0, 0.0]),
        q0,
        nu0,
        0.3,
        model=SlipModel(stiffness=1e4),
        actuators=ActuatorLimits.from_robot(robot),
    )
    slip, N = run.signals["slip"], run.signals["N"]
    assert slip[:, 1].min() < -0.5 and slip[:, 2].min() < -0.5  # the contact points move backwards: wheels spin
    # The centre of mass gains at most the momentum friction can give (the free arm swings, so not G's speed).
    v = robot.v_to_pinocchio(np.concatenate([run.signals["v_platform"][-1], run.nu[-1]]))
    data = robot.model.createData()
    pin.centerOfMass(robot.model, data, robot.q_to_pinocchio(run.q[-1]), v)
    v_com = data.vcom[0][:2]  # a norm, so the frame it is expressed in does not matter
    mass = pin.computeTotalMass(robot.model)
    bound = 0.6 * float(np.trapezoid(N[:, 0] + N[:, 1], run.t)) / mass
    assert 0.9 * bound < np.hypot(*v_com) <= 1.001 * bound
    assert run.metadata["plant"] == "slip"


def test_the_afc_loses_stability_on_a_compliant_tyre(robot: mp.MobileManipulator) -> None:
    """The AFC's wheel IN (0.3) is tuned on the rolling inertia (0.41); on a soft tyre the wheel alone (0.05) answers.

    With k = 1e4 N s/m the wheel's own mode is fast enough for the one-sample-delay estimator to
    see IN / I_wheel = 6 > 2: RAC-AFC diverges on the feasible start, where RAC does not. With
    k = 1e5 it holds.
    """
    q0, nu0 = paper_initial_state(robot)
    soft = simulate_slip(
        robot, _ramped_law(robot), q0, nu0, 0.3, model=SlipModel(stiffness=1e4), raise_on_divergence=False
    )
    assert soft.metadata["status"] == "diverged" and soft.t[-1] < 0.1
    rac = simulate_slip(robot, _ramped_law(robot, "rac"), q0, nu0, 0.3, model=SlipModel(stiffness=1e4))
    assert rac.metadata["status"] == "completed"
    stiff = simulate_slip(robot, _ramped_law(robot), q0, nu0, 0.3, model=SlipModel(stiffness=1e5))
    assert stiff.metadata["status"] == "completed"


@pytest.mark.skipif(not native.available(), reason="the compiled loop is not built")
def test_the_compiled_slip_loop_runs_the_python_loop(robot: mp.MobileManipulator) -> None:
    """Both loops, one plant. Every log and signal agrees to round-off:

    * RAC-PIAFC from the paper's start, where the wheels skid, with the drives' limits and
      ideal actuator sensors, undisturbed (a skid under the vibration carries round-off into
      0.1 rad/s within 0.3 s, in either loop against itself with nu0 moved by 1e-15);
    * RAC-AFC on the ramped start under the paper's vibration, with the prototype's noisy
      sensors and the limits;
    * a divergence (the AFC on a soft tyre): the same step, the same reason, the same callbacks.
    """
    from mm_pin.experiments.scenarios import PAPER_SCENARIOS
    from mm_pin.model.actuators import ActuatorLimits
    from mm_pin.sensors import ActuatorSensors, SensorSpec

    q0, nu0 = paper_initial_state(robot)
    vibration = PAPER_SCENARIOS["vibration"].disturbance
    cases = (
        ("rac-piafc", Scenario("none", duration=1.0, settle=0.5), None, SensorSpec.ideal()),
        ("rac-afc", Scenario("vibration", duration=1.0, settle=0.5, start="ramped"), vibration, SensorSpec.prototype()),
    )
    for name, scenario, disturbance, spec in cases:
        runs = {}
        for backend in ("python", "native"):
            law = make_controller(name, robot, scenario_reference(robot, scenario), TUNED_GAINS, 1e-3)
            runs[backend] = simulate_slip(
                robot,
                law,
                q0,
                nu0,
                0.3,
                disturbance=disturbance,
                sensors=ActuatorSensors(spec, 1e-3),
                actuators=ActuatorLimits.from_robot(robot),
                backend=backend,
            )
            assert law.state_vector is not None and law.signals()  # the law is left as the run ended, by either loop
        python, native = runs["python"], runs["native"]
        assert (python.metadata["backend"], native.metadata["backend"]) == ("python", "native")
        for key in ("t", "q", "nu", "nu_dot", "tau", "tau_d"):
            a, b = getattr(python, key), getattr(native, key)
            assert a.shape == b.shape and np.abs(a - b).max() <= 1e-11 * (1 + np.abs(a).max()), (name, key)
        assert python.signals.keys() == native.signals.keys()
        for key, a in python.signals.items():
            assert np.abs(a - native.signals[key]).max() <= 1e-11 * (1 + np.abs(a).max()), (name, key)
        if disturbance is None:
            # It skidded: the wheels slid at 100 times the friction law's linear range mu N / k (about 6e-4 m/s).
            assert np.abs(native.signals["slip"][:, 1:]).max() > 0.06
        else:
            assert np.abs(native.tau_d).max() > 1.0 and np.ptp(native.tau[:, 0]) > 0.1  # disturbed, noisy
    seen: dict[str, list[float]] = {"python": [], "native": []}
    diverged = [
        simulate_slip(
            robot,
            _ramped_law(robot),
            q0,
            nu0,
            0.3,
            model=SlipModel(stiffness=1e4),
            raise_on_divergence=False,
            backend=backend,
            callback=lambda t, q, nu, b=backend: seen[b].append(t),  # type: ignore[misc]
            callback_every=10,
        )
        for backend in ("python", "native")
    ]
    assert [run.metadata["status"] for run in diverged] == ["diverged", "diverged"]
    assert diverged[0].metadata["reason"] == diverged[1].metadata["reason"]
    assert len(diverged[0].t) == len(diverged[1].t) < 1000
    assert seen["python"] == seen["native"] and len(seen["python"]) > 5
    with pytest.raises(InvalidInputError, match=r"backend 'native' cannot run this simulation: sensors"):
        simulate_slip(robot, _ramped_law(robot), q0, nu0, 0.01, sensors=_OtherSensors(), backend="native")
    with pytest.raises(InvalidInputError, match=r"callback_every = 0, expected an integer >= 1"):
        simulate_slip(robot, _ramped_law(robot), q0, nu0, 0.01, callback_every=0)
    with pytest.raises(InvalidInputError, match=r"built for Ts = 0.001 s but the simulator samples at Ts = 0.002 s"):
        simulate_slip(robot, _ramped_law(robot, "rac-piafc"), q0, nu0, 0.01, Ts=2e-3)


class _OtherSensors(mp.IdealSensors):
    """Sensors of a type the compiled loop does not model."""


def test_the_slip_plant_through_run_one_the_config_and_the_cli(robot: mp.MobileManipulator, tmp_path) -> None:  # type: ignore[no-untyped-def]
    import subprocess
    import sys

    from mm_pin.experiments.compare import run_one
    from mm_pin.experiments.config import parse_config

    scenario = Scenario("none", duration=0.3, settle=0.1, start="ramped", plant="slip", dt=1e-4)
    outcome = run_one(robot, "rac-piafc", scenario)
    assert outcome.result.metadata["plant"] == "slip" and not outcome.metrics.diverged
    assert outcome.metrics.valid_fraction == 1.0 and min(outcome.metrics.normal_load_min_N) > 50
    assert parse_config({"scenario": {"plant": "slip"}}).scenario("none").dt == 1e-4  # its own default step
    with pytest.raises(InvalidInputError, match=r"dt = 0.001 s is too coarse for the slip plant"):
        run_one(robot, "rac", Scenario("none", duration=0.3, settle=0.1, plant="slip"))
    full = run_one(robot, "rac", scenario).result
    for backend in ("python", "native"):  # thinned logs: every 7th step and the last, the full run's rows
        thin = run_one(robot, "rac", scenario, log_every=7, backend=backend).result
        rows = [*range(0, len(full.t), 7), len(full.t) - 1]
        assert thin.metadata["log_every"] == 7 and len(thin.t) == len(rows)
        for key in ("t", "q", "nu", "tau"):
            np.testing.assert_allclose(getattr(thin, key), getattr(full, key)[rows], rtol=0, atol=1e-12)
        for key in ("N", "slip", "v_platform"):
            np.testing.assert_allclose(thin.signals[key], full.signals[key][rows], rtol=1e-12, atol=1e-12)
    seen: list[float] = []
    run_one(robot, "rac", scenario, callback=lambda t, q, nu: seen.append(t), callback_every=1000)
    assert seen == pytest.approx([0.0, 0.1, 0.2, 0.3])
    with pytest.raises(InvalidInputError, match=r"\[scenario\]\.plant = 'ice'"):
        parse_config({"scenario": {"plant": "ice"}})
    path = tmp_path / "slip.npz"
    cmd = [sys.executable, "-m", "mm_pin.cli", "simulate", "--plant", "slip", "--start", "ramped"]
    out = subprocess.run([*cmd, "--duration", "0.2", "-o", str(path)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert mp.SimResult.load(path).metadata["plant"] == "slip"


def test_a_slip_run_too_long_for_the_memory_is_refused_before_it_starts(
    robot: mp.MobileManipulator, monkeypatch
) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr("mm_pin.sim.simulator.available_memory", lambda: 10**8)
    q0, nu0 = paper_initial_state(robot)
    with pytest.raises(InvalidInputError, match=r"a run of 1000 s at dt = 0.0001 s .* needs about .* GB of memory"):
        simulate_slip(robot, _ramped_law(robot, "rac"), q0, nu0, 1000.0)


def test_a_stiffness_beyond_what_the_arithmetic_resolves_is_refused(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """1e30 ran to a 0.5 mm wrong answer without a word, 1e300 'diverged' at t = 0: refused, saying why, everywhere."""
    from mm_pin.errors import InvalidInputError
    from mm_pin.experiments.config import load_config
    from mm_pin.experiments.scenarios import Scenario
    from mm_pin.plants.slip import MAX_STIFFNESS

    assert SlipModel(MAX_STIFFNESS).stiffness == MAX_STIFFNESS
    with pytest.raises(InvalidInputError, match=r"stiffness = 1e\+30 N s/m, expected at most 1e\+12: .*rolling"):
        SlipModel(1e30)
    with pytest.raises(InvalidInputError, match=r"slip_stiffness = 1e\+300 N s/m, expected at most 1e\+12"):
        Scenario("none", plant="slip", slip_stiffness=1e300)
    config = tmp_path / "stiff.toml"
    config.write_text('[scenario]\nplant = "slip"\nslip_stiffness = 1e19\n')
    with pytest.raises(InvalidInputError, match=r"config key \[scenario\]\.slip_stiffness = 1e\+19 N s/m"):
        load_config(config)
