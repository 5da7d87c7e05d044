"""The compiled closed loop (mm_pin._closed_loop) against Pinocchio's Python bindings and the Python loop.

The extension rebuilds the model from the Python model's numbers and runs Simulator.run's
loop on Pinocchio's C++ algorithms. Checked here:

* its model gives Pinocchio's (Python) M, h and task kinematics, on the packaged robot and
  on one whose wheel axis is reversed (an unaligned joint);
* a run on it equals the same run on the Python loop to 1e-12 (relative to each signal's
  scale), for every controller (the package's five), sensor model and disturbance it covers, with torque
  saturation, with a plant that differs from the controller's model, and when a run
  diverges (same status, reason and partial result);
* it refuses what it does not cover when asked for explicitly, and ``auto`` falls back.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from mm_pin.disturbances import ConstantLoad, Impact, Vibration, with_payload
from mm_pin.errors import InvalidInputError
from mm_pin.experiments.scenarios import PAPER_GAINS, TUNED_GAINS, make_controller, paper_initial_state, paper_reference
from mm_pin.laws import RAC, RACPIAFC, FunctionController
from mm_pin.model.generated import generated_robot, planar_arm
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants import compiled
from mm_pin.references import CircleReference
from mm_pin.sensors import ActuatorSensors, IdealSensors, SensorSpec
from mm_pin.sim import native as _native_loop
from mm_pin.sim.simulator import SimResult, Simulator
from tests.conftest import random_states

REL = 1e-12


def test_the_extension_is_built() -> None:
    assert _native_loop.available(), _native_loop.unavailable_reason()


@pytest.mark.parametrize("which", ["robot", "flipped_robot"])
def test_rebuilt_model_gives_pinocchios_mass_matrix_and_nonlinear_effects(which: str, request: Any) -> None:
    robot: MobileManipulator = request.getfixturevalue(which)
    model = compiled.robot_model(robot)
    data = robot.model.createData()
    rng = np.random.default_rng(3)
    for q, _, _ in random_states(5, 40, robot):
        q_pin = robot.q_to_pinocchio(q)
        v = rng.normal(size=robot.layout.nv)
        M, h = compiled.extension.crba_nle(model, q_pin, v)
        M_py = pin.crba(robot.model, data, q_pin)
        h_py = pin.nonLinearEffects(robot.model, data, q_pin, v)
        assert np.abs(M - M_py).max() <= 1e-14 * max(1.0, float(np.abs(M_py).max()))
        assert np.abs(h - h_py).max() <= 1e-14 * max(1.0, float(np.abs(h_py).max()))


@pytest.mark.parametrize("which", ["robot", "flipped_robot"])
def test_rebuilt_model_gives_the_robots_task_kinematics(which: str, request: Any) -> None:
    robot: MobileManipulator = request.getfixturevalue(which)
    model = compiled.robot_model(robot)
    for q, nu, _ in random_states(6, 40, robot):
        p, J, J_dot_nu = compiled.extension.task_kinematics(model, q, nu)
        p_py, J_py, J_dot_nu_py = robot.task_kinematics(q, nu)
        assert np.abs(p - p_py).max() <= 1e-14 * max(1.0, float(np.abs(p_py).max()))
        assert np.abs(J - J_py).max() <= 1e-14
        assert np.abs(J_dot_nu - J_dot_nu_py).max() <= 1e-13 * max(1.0, float(np.abs(J_dot_nu_py).max()))


def _both(run: Callable[[str], SimResult]) -> tuple[SimResult, SimResult]:
    python, native = run("python"), run("native")
    assert python.metadata["backend"] == "python"
    assert native.metadata["backend"] == "native"
    return python, native


def _assert_same_run(python: SimResult, native: SimResult) -> None:
    assert len(python) == len(native)
    assert python.metadata["status"] == native.metadata["status"]
    assert python.metadata["reason"] == native.metadata["reason"]
    assert np.array_equal(python.t, native.t)
    assert np.abs(python.q - native.q).max(initial=0.0) <= REL * max(1.0, float(np.abs(python.q).max(initial=0.0)))
    for name in ("nu", "nu_dot", "tau", "tau_d"):
        a, b = getattr(python, name), getattr(native, name)
        assert np.abs(a - b).max(initial=0.0) <= REL * max(1.0, float(np.abs(a).max(initial=0.0))), name
    assert python.signals.keys() == native.signals.keys()
    for name, a in python.signals.items():
        b = native.signals[name]
        assert a.shape == b.shape
        assert np.abs(a - b).max(initial=0.0) <= REL * max(1.0, float(np.abs(a).max(initial=0.0))), name


EARLY_IMPACT = Impact(amplitude=[5.0, 5.0, 0.9, 0.9], start=[0.1, 0.2, 0.3, 0.4], width=0.1)

#: (controller, sensors spec or None for IdealSensors, disturbance, Ts)
CASES: dict[str, tuple[str, SensorSpec | None, Any, float]] = {
    "rac-ideal-none": ("rac", None, None, 1e-3),
    "rac-afc-prototype-impact": (
        "rac-afc",
        SensorSpec.prototype(seed=4),
        EARLY_IMPACT,
        1e-3,
    ),
    "rac-piafc-ideal-vibration": ("rac-piafc", SensorSpec.ideal(), Vibration.paper(), 1e-3),
    "rac-piafc-filter-delay-Ts2ms": (
        "rac-piafc",
        SensorSpec(filter_cutoff_hz=30.0, extra_delay_samples=2),
        Vibration.paper() + ConstantLoad(torque=[0.5, -0.5, 0.1, 0.05], t_on=0.3),
        2e-3,
    ),
    "rac-afc-encoder": ("rac-afc", SensorSpec(acceleration="encoder", current_lsb_A=0.005), Vibration.paper(), 1e-3),
    "computed-torque-exact": ("computed-torque", None, Vibration.paper(), 1e-3),
    "computed-torque-120-Ts5ms": ("computed-torque-120", SensorSpec.prototype(), EARLY_IMPACT, 5e-3),
    "pd": ("pd", None, Vibration.paper(), 1e-3),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_native_run_equals_the_python_run(robot: MobileManipulator, case: str) -> None:
    name, spec, disturbance, Ts = CASES[case]
    q0, nu0 = paper_initial_state(robot)

    def run(backend: str) -> SimResult:
        controller = make_controller(name, robot, paper_reference(), TUNED_GAINS, Ts)
        sensors = IdealSensors() if spec is None else ActuatorSensors(spec, Ts)
        sim = Simulator(robot, dt=1e-3, Ts=Ts)
        return sim.run(controller, q0, nu0, 0.8, disturbance=disturbance, sensors=sensors, backend=backend)

    _assert_same_run(*_both(run))


@pytest.mark.parametrize("case", ["rac-piafc-filter-delay-Ts2ms", "computed-torque-120-Ts5ms", "pd"])
def test_the_fixed_size_and_the_dynamic_size_arithmetic_give_the_same_run(
    robot: MobileManipulator, case: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The packaged robot's sizes run on fixed-size Eigen types; forced onto the dynamic ones, the run is the same."""
    name, spec, disturbance, Ts = CASES[case]
    q0, nu0 = paper_initial_state(robot)
    assert compiled.robot_model(robot).fixed_sizes and not compiled.robot_model(robot, fixed_sizes=False).fixed_sizes
    assert not compiled.robot_model(generated_robot(planar_arm(3))).fixed_sizes  # other sizes: dynamic only

    def run(fixed: bool) -> SimResult:
        controller = make_controller(name, robot, paper_reference(), TUNED_GAINS, Ts)
        sensors = IdealSensors() if spec is None else ActuatorSensors(spec, Ts)
        original = compiled.robot_model
        with monkeypatch.context() as patch:
            patch.setattr(compiled, "robot_model", lambda r, fixed_sizes=True: original(r, fixed_sizes=fixed))
            return Simulator(robot, dt=1e-3, Ts=Ts).run(
                controller, q0, nu0, 0.8, disturbance=disturbance, sensors=sensors, backend="native"
            )

    _assert_same_run(run(False), run(True))


def test_native_run_with_saturation_and_anti_windup_equals_the_python_run(robot: MobileManipulator) -> None:
    """The start transient asks 174 N m of a wheel: limits of 40 N m saturate it and freeze the integral."""
    q0, nu0 = paper_initial_state(robot)
    limits = np.array([40.0, 40.0, 2.0, 1.0])
    gains = TUNED_GAINS
    sigmas: dict[str, np.ndarray] = {}

    def run(backend: str) -> SimResult:
        controller = RACPIAFC(robot, paper_reference(), gains.rac, gains.IN_P, 10 * gains.IN_I, 1e-3, limits)
        sensors = ActuatorSensors(SensorSpec(), 1e-3)
        res = Simulator(robot).run(
            controller, q0, nu0, 0.8, disturbance=Vibration.paper(), sensors=sensors, backend=backend
        )
        sigmas[backend] = controller.state_vector.copy()  # type: ignore[union-attr]
        return res

    python, native = _both(run)
    assert np.abs(python.tau).max() == pytest.approx(40.0)  # the limit is reached
    _assert_same_run(python, native)
    scale = max(1.0, float(np.abs(sigmas["python"]).max()))
    assert np.abs(sigmas["python"] - sigmas["native"]).max() <= REL * scale


def test_native_run_of_a_heavier_plant_under_the_nominal_controller(robot: MobileManipulator) -> None:
    """Plant and controller models differ: the plant carries 1.5 kg at the tip."""
    plant = with_payload(robot, 1.5)
    q0, nu0 = paper_initial_state(robot)

    def run(backend: str) -> SimResult:
        controller = make_controller("rac-afc", robot, paper_reference(), TUNED_GAINS, 1e-3)
        return Simulator(plant).run(controller, q0, nu0, 0.8, disturbance=Vibration.paper(), backend=backend)

    python, native = _both(run)
    _assert_same_run(python, native)
    nominal = Simulator(robot).run(
        make_controller("rac-afc", robot, paper_reference(), TUNED_GAINS, 1e-3), q0, nu0, 0.8
    )
    assert np.abs(native.tau - nominal.tau).max() > 1e-3  # the payload is felt


def test_a_diverging_run_stops_alike_on_both_loops(robot: MobileManipulator) -> None:
    """The paper's IN diverge within 10 ms: same status, reason and partial result."""
    q0, nu0 = paper_initial_state(robot)

    def run(backend: str) -> SimResult:
        controller = make_controller("rac-piafc", robot, paper_reference(), PAPER_GAINS, 1e-3)
        return Simulator(robot).run(controller, q0, nu0, 1.0, raise_on_divergence=False, backend=backend)

    python, native = _both(run)
    assert native.diverged
    assert "exceeds nu_max" in native.metadata["reason"]
    _assert_same_run(python, native)


def test_a_non_finite_controller_output_stops_alike_on_both_loops(robot: MobileManipulator) -> None:
    class Broken(CircleReference):
        def sample(self, t: float) -> Any:
            s = super().sample(t)
            return type(s)(s.position * (np.nan if t >= 0.25 else 1.0), s.velocity, s.acceleration)

        def samples(self, t: Any) -> Any:  # the default, per-sample path
            return super(CircleReference, self).samples(t)

    q0, nu0 = paper_initial_state(robot)

    def run(backend: str) -> SimResult:
        controller = RAC(robot, Broken(), TUNED_GAINS.rac, TUNED_GAINS.IN)
        return Simulator(robot).run(controller, q0, nu0, 1.0, raise_on_divergence=False, backend=backend)

    python, native = _both(run)
    assert native.diverged
    assert "is not finite" in native.metadata["reason"]
    assert native.t[-1] == pytest.approx(0.249)
    _assert_same_run(python, native)


def test_a_plain_function_disturbance_is_sampled_call_by_call(robot: MobileManipulator) -> None:
    vibration = Vibration.paper()
    q0, nu0 = paper_initial_state(robot)

    def run(backend: str) -> SimResult:
        controller = make_controller("rac-afc", robot, paper_reference(), TUNED_GAINS, 1e-3)
        return Simulator(robot).run(controller, q0, nu0, 0.5, disturbance=lambda t: vibration(t), backend=backend)

    _assert_same_run(*_both(run))


@pytest.mark.parametrize("backend", ["python", "native"])
def test_a_disturbance_that_is_not_finite_is_refused_with_its_time(robot: MobileManipulator, backend: str) -> None:
    q0, nu0 = paper_initial_state(robot)
    controller = make_controller("rac-afc", robot, paper_reference(), TUNED_GAINS, 1e-3)
    with pytest.raises(InvalidInputError, match=r"disturbance\(0\.1\)\[0\] \(wheel_left\) is nan"):
        Simulator(robot).run(
            controller, q0, nu0, 0.5, disturbance=lambda t: np.full(4, np.nan if t >= 0.1 else 0.0), backend=backend
        )


def test_backend_choice_is_validated_and_auto_falls_back(robot: MobileManipulator) -> None:
    q0, nu0 = paper_initial_state(robot)
    own = FunctionController(lambda t, y: np.zeros(4), name="own")
    with pytest.raises(InvalidInputError, match="backend = 'fast'"):
        Simulator(robot).run(own, q0, nu0, 0.01, backend="fast")
    with pytest.raises(InvalidInputError, match=r"is written against Controller\.compute, not the law protocol"):
        Simulator(robot).run(own, q0, nu0, 0.01, backend="native")
    assert Simulator(robot).run(own, q0, nu0, 0.01).metadata["backend"] == "python"

    class MySensors(IdealSensors):
        pass

    rac = make_controller("rac", robot, paper_reference(), TUNED_GAINS, 1e-3)
    assert Simulator(robot).run(rac, q0, nu0, 0.01).metadata["backend"] == "native"
    assert Simulator(robot).run(rac, q0, nu0, 0.01, sensors=MySensors()).metadata["backend"] == "python"


def test_the_callback_sees_the_same_samples_on_both_loops(robot: MobileManipulator) -> None:
    q0, nu0 = paper_initial_state(robot)
    seen: dict[str, list[tuple[float, np.ndarray, np.ndarray]]] = {"python": [], "native": []}

    def run(backend: str) -> SimResult:
        def callback(t: float, q: np.ndarray, nu: np.ndarray) -> None:
            seen[backend].append((t, q, nu))
            q[:] = np.nan  # a copy: the run must not see this

        controller = make_controller("rac-piafc", robot, paper_reference(), TUNED_GAINS, 1e-3)
        return Simulator(robot).run(controller, q0, nu0, 0.5, callback=callback, callback_every=7, backend=backend)

    python, native = _both(run)
    _assert_same_run(python, native)
    assert [t for t, _, _ in seen["native"]] == [t for t, _, _ in seen["python"]] == list(python.t[::7])
    for (_, _, nu_py), (_, _, nu_nat), k in zip(seen["python"], seen["native"], range(0, len(python), 7), strict=True):
        assert np.array_equal(nu_nat, native.nu[k])
        assert np.abs(nu_nat - nu_py).max() <= 1e-12


def test_an_exception_in_the_callback_leaves_the_compiled_loop(robot: MobileManipulator) -> None:
    class StopError(Exception):
        pass

    def callback(t: float, q: np.ndarray, nu: np.ndarray) -> None:
        if t >= 0.1:
            raise StopError(t)

    q0, nu0 = paper_initial_state(robot)
    rac = make_controller("rac", robot, paper_reference(), TUNED_GAINS, 1e-3)
    with pytest.raises(StopError):
        Simulator(robot).run(rac, q0, nu0, 1.0, callback=callback, callback_every=10, backend="native")


def test_the_controller_is_left_as_the_python_loop_leaves_it(robot: MobileManipulator) -> None:
    q0, nu0 = paper_initial_state(robot)
    left = {}
    for backend in ("python", "native"):
        controller = make_controller("rac-piafc", robot, paper_reference(), TUNED_GAINS, 1e-3)
        Simulator(robot).run(controller, q0, nu0, 0.3, disturbance=Vibration.paper(), backend=backend)
        left[backend] = (controller.signals(), controller.state_vector)  # type: ignore[attr-defined]
    (sig_py, sigma_py), (sig_nat, sigma_nat) = left["python"], left["native"]
    assert sig_py.keys() == sig_nat.keys()
    for name in sig_py:
        assert np.abs(sig_py[name] - sig_nat[name]).max() <= REL * max(1.0, float(np.abs(sig_py[name]).max()))
    assert np.abs(sigma_py - sigma_nat).max() <= 1e-15


# --------------------------------------------------------------------------- what a user may change
def test_a_gain_changed_after_construction_is_the_one_used(robot: MobileManipulator) -> None:
    """RACPIAFC.compute reads IN_P; the compiled loop must read it too (not IN)."""
    q0, nu0 = paper_initial_state(robot)

    def run(backend: str) -> SimResult:
        controller = make_controller("rac-piafc", robot, paper_reference(), TUNED_GAINS, 1e-3)
        controller.IN_P = controller.IN_P * 0.5  # type: ignore[attr-defined]
        return Simulator(robot).run(controller, q0, nu0, 0.5, disturbance=Vibration.paper(), backend=backend)

    python, native = _both(run)
    _assert_same_run(python, native)
    untouched = Simulator(robot).run(
        make_controller("rac-piafc", robot, paper_reference(), TUNED_GAINS, 1e-3), q0, nu0, 0.5
    )
    assert np.abs(native.tau - untouched.tau).max() > 1e-3


def test_methods_set_on_an_instance_run_in_python(robot: MobileManipulator) -> None:
    q0, nu0 = paper_initial_state(robot)
    controller = make_controller("rac-afc", robot, paper_reference(), TUNED_GAINS, 1e-3)
    law_compute = controller.compute
    controller.compute = lambda t, y: np.clip(law_compute(t, y), -5.0, 5.0)  # type: ignore[method-assign]
    res = Simulator(robot).run(controller, q0, nu0, 0.05)
    assert res.metadata["backend"] == "python"
    assert np.abs(res.tau).max() <= 5.0
    with pytest.raises(InvalidInputError, match=r"written against Controller\.compute"):
        Simulator(robot).run(controller, q0, nu0, 0.05, backend="native")


def test_subclasses_overriding_call_or_sample_are_honoured(robot: MobileManipulator) -> None:
    class Stronger(Vibration):
        def __call__(self, t: float) -> np.ndarray:
            return 3.0 * super().__call__(t)

    class Ahead(CircleReference):
        def sample(self, t: float) -> Any:
            return super().sample(t + 1.0)

    q0, nu0 = paper_initial_state(robot)

    def run(backend: str) -> SimResult:
        controller = make_controller("rac-afc", robot, Ahead(), TUNED_GAINS, 1e-3)
        return Simulator(robot).run(controller, q0, nu0, 0.5, disturbance=Stronger.paper(), backend=backend)

    _assert_same_run(*_both(run))


def test_a_disturbance_that_turns_bad_after_a_divergence_does_not_matter(robot: MobileManipulator) -> None:
    """The paper's IN diverge within 10 ms; the disturbance is NaN only from 0.4 s: both loops diverge."""
    q0, nu0 = paper_initial_state(robot)

    def run(backend: str) -> SimResult:
        controller = make_controller("rac-piafc", robot, paper_reference(), PAPER_GAINS, 1e-3)
        return Simulator(robot).run(
            controller,
            q0,
            nu0,
            1.0,
            disturbance=lambda t: np.full(4, np.nan if t >= 0.4 else 0.1),
            raise_on_divergence=False,
            backend=backend,
        )

    python, native = _both(run)
    assert native.diverged
    _assert_same_run(python, native)


def test_the_plants_armature_and_gravity_are_kept() -> None:
    plant = MobileManipulator.from_urdf()
    plant.model.armature[plant.model.idx_vs[plant.model.getJointId("wheel_left_joint")]] = 0.05
    plant.model.gravity.linear = np.array([0.3, 0.0, -9.8])  # a tilted floor
    nominal = MobileManipulator.from_urdf()
    q0, nu0 = paper_initial_state(nominal)

    def run(backend: str) -> SimResult:
        controller = make_controller("rac-afc", nominal, paper_reference(), TUNED_GAINS, 1e-3)
        return Simulator(plant).run(controller, q0, nu0, 0.5, backend=backend)

    python, native = _both(run)
    _assert_same_run(python, native)
    flat = Simulator(nominal).run(
        make_controller("rac-afc", nominal, paper_reference(), TUNED_GAINS, 1e-3), q0, nu0, 0.5
    )
    assert np.abs(native.signals["Q_hat"] - flat.signals["Q_hat"]).max() > 1e-3


def test_a_prismatic_arm_joint_runs_compiled_as_in_python(robot: MobileManipulator) -> None:
    """arm_joint_2 made prismatic along z: a spatial arm (the task holds z_E), rebuilt by the extension."""
    from mm_pin.experiments.scenarios import GainSet, task_reference

    xml = robot.urdf_xml
    head, tail = xml.split('<joint name="arm_joint_2"', 1)
    prismatic = MobileManipulator.from_urdf_string(
        head + '<joint name="arm_joint_2"' + tail.replace('type="revolute"', 'type="prismatic"', 1)
    )
    assert [j.kind for j in prismatic.layout.arm] == ["revolute", "prismatic"]
    assert "z_E" in prismatic.layout.task_names
    q0, nu0 = paper_initial_state(prismatic)
    gains = GainSet.for_robot(prismatic)

    def run(backend: str) -> SimResult:
        controller = make_controller("rac-afc", prismatic, task_reference(prismatic), gains, 1e-3)
        return Simulator(prismatic).run(controller, q0, nu0, 0.3, backend=backend)

    python, native = _both(run)
    _assert_same_run(python, native)


def test_computed_torque_on_a_mismatched_model_runs_compiled_on_its_own_model(robot: MobileManipulator) -> None:
    """The law's model quantities come from its own model (1 kg heavier), not from the plant's."""
    q0, nu0 = paper_initial_state(robot)
    heavy = with_payload(robot, 1.0)

    def run(backend: str) -> SimResult:
        controller = make_controller("computed-torque", heavy, paper_reference(), TUNED_GAINS, 1e-3)
        return Simulator(robot).run(controller, q0, nu0, 0.5, disturbance=Vibration.paper(), backend=backend)

    python, native = _both(run)
    _assert_same_run(python, native)
    exact = Simulator(robot).run(
        make_controller("computed-torque", robot, paper_reference(), TUNED_GAINS, 1e-3), q0, nu0, 0.5
    )
    assert np.abs(native.tau - exact.tau).max() > 1e-2  # the heavier model is felt


# ---------------------------------------------------------------------------- long runs
def _exactly_equal(a: SimResult, b: SimResult) -> None:
    for name in ("t", "q", "nu", "nu_dot", "tau", "tau_d"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.signals.keys() == b.signals.keys()
    for name, value in a.signals.items():
        assert np.array_equal(value, b.signals[name]), name


@pytest.mark.parametrize("case", ["rac-afc-prototype-impact", "rac-piafc-filter-delay-Ts2ms", "rac-afc-encoder"])
def test_inputs_fed_in_chunks_give_the_same_run_bit_for_bit(
    robot: MobileManipulator, case: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Reference, disturbance and sensor noise sampled 64 steps at a time: the same numbers as all at once."""
    name, spec, disturbance, Ts = CASES[case]
    q0, nu0 = paper_initial_state(robot)

    def run() -> SimResult:
        controller = make_controller(name, robot, paper_reference(), TUNED_GAINS, Ts)
        sensors = IdealSensors() if spec is None else ActuatorSensors(spec, Ts)
        sim = Simulator(robot, dt=1e-3, Ts=Ts)
        return sim.run(controller, q0, nu0, 0.5, disturbance=disturbance, sensors=sensors, backend="native")

    whole = run()
    monkeypatch.setattr(_native_loop, "INPUT_CHUNK", 64)
    assert _native_loop.input_chunk(len(whole), round(Ts / 1e-3)) == 64
    _exactly_equal(whole, run())


def test_a_disturbance_turning_bad_in_a_later_chunk_is_refused_at_its_time(
    robot: MobileManipulator, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(_native_loop, "INPUT_CHUNK", 32)
    q0, nu0 = paper_initial_state(robot)
    controller = make_controller("rac-afc", robot, paper_reference(), TUNED_GAINS, 1e-3)
    with pytest.raises(InvalidInputError, match=r"disturbance\(0\.1\)\[0\] \(wheel_left\) is nan"):
        Simulator(robot).run(
            controller, q0, nu0, 0.5, disturbance=lambda t: np.full(4, np.nan if t >= 0.1 else 0.0), backend="native"
        )


@pytest.mark.parametrize("backend", ["python", "native"])
@pytest.mark.parametrize("log_every", [1, 7, 50])
def test_log_every_keeps_every_nth_step_and_the_last(robot: MobileManipulator, backend: str, log_every: int) -> None:
    """The thinned logs are rows of the full logs, bit for bit: the run itself is unchanged."""
    q0, nu0 = paper_initial_state(robot)

    def run(every: int) -> SimResult:
        controller = make_controller("rac-piafc", robot, paper_reference(), TUNED_GAINS, 1e-3)
        sim = Simulator(robot)
        return sim.run(controller, q0, nu0, 0.3, disturbance=Vibration.paper(), backend=backend, log_every=every)

    full, thin = run(1), run(log_every)
    rows = sorted({*range(0, len(full), log_every), len(full) - 1})
    assert len(thin) == _native_loop.log_rows(len(full), log_every) == len(rows)
    assert thin.metadata["log_every"] == log_every
    for name in ("t", "q", "nu", "nu_dot", "tau", "tau_d"):
        assert np.array_equal(getattr(thin, name), getattr(full, name)[rows]), name
    for name, value in full.signals.items():
        assert np.array_equal(thin.signals[name], value[rows]), name


def test_log_every_on_a_diverging_run_keeps_the_logged_steps_before_it(robot: MobileManipulator) -> None:
    q0, nu0 = paper_initial_state(robot)

    def run(backend: str, every: int) -> SimResult:
        controller = make_controller("rac-piafc", robot, paper_reference(), PAPER_GAINS, 1e-3)
        return Simulator(robot).run(
            controller, q0, nu0, 1.0, raise_on_divergence=False, backend=backend, log_every=every
        )

    full = run("native", 1)
    for backend in ("python", "native"):
        thin = run(backend, 3)
        assert thin.diverged and thin.metadata["reason"] == full.metadata["reason"]
        rows = list(range(0, len(full), 3))
        assert np.abs(thin.q - full.q[rows]).max() <= REL * max(1.0, float(np.abs(full.q).max()))


def test_log_every_is_validated(robot: MobileManipulator) -> None:
    q0, nu0 = paper_initial_state(robot)
    controller = make_controller("rac", robot, paper_reference(), TUNED_GAINS, 1e-3)
    for bad in (0, -1, 2.5, True):
        with pytest.raises(InvalidInputError, match="log_every"):
            Simulator(robot).run(controller, q0, nu0, 0.01, log_every=bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("which", ["robot", "flipped_robot"])
def test_the_compiled_task_positions_are_pythons(which: str, request: Any) -> None:
    """One C++ call over a run's configurations gives Python's task positions (the track errors read them)."""
    robot: MobileManipulator = request.getfixturevalue(which)
    q = np.array([state[0] for state in random_states(7, 50, robot)])
    q[:, 0:2] *= 100.0  # far from the origin, as after a long run
    p = compiled.task_positions(robot, q)
    assert p.shape == (50, robot.layout.task.size)
    np.testing.assert_allclose(p, robot.task_positions(q), rtol=0, atol=1e-12)


SLOW_LAW = """
import faulthandler, inspect, os, signal, sys, threading, time
import numpy as np

import mm_pin as mp
from mm_pin.sim import native


def slow_step(t, y, mq, ref, x, p):
    acc = 0.0
    for i in range(int(p.work)):  # about 0.1 s of arithmetic a sample
        acc += i * 1e-12
    return -1.0 * y.nu + 0.0 * acc, x, np.zeros(0)


class Slow(mp.Law):
    name = "slow"
    jit = True
    parameters = {"work": 1}
    step = staticmethod(slow_step)

    def __init__(self, work):
        self.work = work

    def params(self):
        return {"work": float(self.work)}


robot = mp.MobileManipulator.from_urdf()
q0, nu0 = mp.paper_initial_state(robot)
sim = mp.Simulator(robot)
sim.run(Slow(1), q0, nu0, 0.002)  # compiles (or loads) the law first
# Ctrl-C raises KeyboardInterrupt here whatever this process inherited: a suite started in the background by a
# shell without job control (`(make test &)`) passes SIGINT on ignored, and Python then installs no handler (the
# run would rightly go on: this test hung so twice on 2026-12-25).
signal.signal(signal.SIGINT, signal.default_int_handler)
# Should what follows hang all the same: every thread's stack to stderr, which the test prints, well before the
# test's own timeout.
faulthandler.dump_traceback_later(60, exit=True)
main = threading.main_thread().ident
lines, first = inspect.getsourcelines(native.run)
LOOP_LINE = first + next(i for i, line in enumerate(lines) if "extension.run_loop(" in line)


def interrupt_inside_the_loop():
    while True:  # until the main thread is in the compiled loop's call itself (not native.run's other lines)
        frame = sys._current_frames().get(main)
        if frame is not None and frame.f_code is native.run.__code__ and frame.f_lineno == LOOP_LINE:
            break
        time.sleep(0.005)
    print("sent", flush=True)
    os.kill(os.getpid(), signal.SIGINT)


threading.Thread(target=interrupt_inside_the_loop, daemon=True).start()
try:
    sim.run(Slow(100_000_000), q0, nu0, 1000.0)
except KeyboardInterrupt:
    print("interrupted", flush=True)
"""


def test_ctrl_c_stops_a_compiled_run_of_a_slow_law_at_once(tmp_path: Path) -> None:
    """A law of about 0.1 s a sample: the compiled loop reads Ctrl-C within about 50 ms, not after 4096 samples
    (about 7 minutes here). The child interrupts itself once its main thread is inside the loop."""
    import os
    import subprocess
    import sys

    if not _native_loop.available():
        pytest.skip(_native_loop.unavailable_reason())
    script = tmp_path / "slow.py"
    script.write_text(SLOW_LAW)
    env = {**os.environ, "MM_PIN_CACHE_DIR": str(tmp_path / "cache")}
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split() == ["sent", "interrupted"]
