"""Robots the package has never seen: the packaged base with planar arms of 1, 3 and 4 links and a spatial arm.

The spatial arm is a yaw joint and three pitch joints (OpenMANIPULATOR-X's layout). For
each robot: its reduced inertia equals S^T M S built here from Pinocchio's ``crba`` on the
raw URDF with a constraint basis written from the paper's kinematics; every built-in law
and the sliding-mode example runs compiled and in Python to the same run; the linear model
equals central differences of ``Simulator.run`` over one period; margins, ``compare``,
``sweep`` and the CLI run on it.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import mm_pin as mp
from mm_pin.errors import InvalidInputError
from mm_pin.experiments.scenarios import CONTROLLERS, default_gains, make_controller, paper_initial_state
from mm_pin.experiments.sweep import simulate_point
from mm_pin.model.generated import ArmLink, arm_urdf, planar_arm, spatial_arm
from mm_pin.model.robot import MobileManipulator
from mm_pin.plants import compiled
from mm_pin.references import PointToPointReference
from mm_pin.sensors import ActuatorSensors, SensorSpec
from mm_pin.sim.simulator import Simulator
from mm_pin.stability.linearise import closed_loop, linear_plant, moving_state, operating_point, world_state

ROOT = Path(__file__).resolve().parents[1]
ARMS = {
    "planar-1": planar_arm(1),
    "planar-3": planar_arm(3),
    "planar-4": planar_arm(4),
    "spatial-4": spatial_arm(),
}
IDS = sorted(ARMS)


@pytest.fixture(scope="module", params=IDS)
def generated(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path]:
    """(id, URDF file) of one generated robot."""
    path = tmp_path_factory.mktemp("robots") / f"{request.param}.urdf"
    path.write_text(arm_urdf(ARMS[request.param]))
    return request.param, path


@pytest.fixture(scope="module")
def robot(generated: tuple[str, Path]) -> MobileManipulator:
    return MobileManipulator.from_urdf(generated[1])


def _random_q(robot: MobileManipulator, rng: np.random.Generator) -> np.ndarray:
    limits = np.array(robot.arm_joint_limits)
    arm = rng.uniform(np.maximum(limits[:, 0], -np.pi), np.minimum(limits[:, 1], np.pi))
    return np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-np.pi, np.pi, 3), arm])


def test_the_layout_is_read_from_the_file(generated: tuple[str, Path], robot: MobileManipulator) -> None:
    name, _ = generated
    n_arm = len(ARMS[name])
    layout = robot.layout
    assert layout.n_arm == n_arm and layout.n == 2 + n_arm and layout.nq == 5 + n_arm
    assert layout.actuator_names[:2] == ("wheel_left", "wheel_right")
    planar = name.startswith("planar")
    assert robot.geometry.planar == planar
    e_rows = ("x_E", "y_E") if planar else ("x_E", "y_E", "z_E")
    assert layout.task_names[:3] == ("x_F", "y_F", "phi") and layout.task_names[3 : 3 + len(e_rows)] == e_rows
    # an arm with more joints than E has coordinates holds its posture too (the resolution is unique)
    assert layout.n_task == 3 + len(e_rows) + (n_arm if n_arm > len(e_rows) else 0)


def _independent_S(robot: MobileManipulator, raw: pin.Model) -> np.ndarray:
    """v = S nu on the raw model (planar root joint): the paper's rolling kinematics, written from scratch.

    Forward speed r (w_L + w_R) / 2 and yaw rate r (w_R - w_L) / (2 b) in the platform frame, no
    lateral speed; the wheel and arm joints move at their own rates (the wheels' axes are +y).
    """
    r, b = robot.geometry.r, robot.geometry.b
    layout = robot.layout
    S = np.zeros((raw.nv, layout.n))
    S[0, 0] = S[0, 1] = r / 2  # planar joint: (v_x, v_y, omega) in the platform frame
    S[2, 0], S[2, 1] = -r / (2 * b), r / (2 * b)
    joints = ["wheel_left_joint", "wheel_right_joint", *(j.name for j in layout.arm)]
    for k, name in enumerate(joints):
        S[raw.joints[raw.getJointId(name)].idx_v, k] = 1.0
    return S


def _raw_q(robot: MobileManipulator, raw: pin.Model, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration of the raw model at the physical q (x, y, phi, wheels, arm)."""
    q_pin = np.zeros(raw.nq)
    q_pin[0:4] = [q[0], q[1], np.cos(q[2]), np.sin(q[2])]
    joints = ["wheel_left_joint", "wheel_right_joint", *(j.name for j in robot.layout.arm)]
    for k, name in enumerate(joints):
        joint = raw.joints[raw.getJointId(name)]
        value = q[3 + k]
        if joint.nq == 2:  # continuous: (cos, sin)
            q_pin[joint.idx_q : joint.idx_q + 2] = [np.cos(value), np.sin(value)]
        else:
            q_pin[joint.idx_q] = value
    return q_pin


def test_reduced_inertia_is_s_transpose_m_s_of_the_raw_urdf(
    generated: tuple[str, Path], robot: MobileManipulator
) -> None:
    raw = pin.buildModelFromUrdf(str(generated[1]), pin.JointModelPlanar())
    data = raw.createData()
    S = _independent_S(robot, raw)
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = _random_q(robot, rng)
        M = pin.crba(raw, data, _raw_q(robot, raw, q))
        M = np.triu(M) + np.triu(M, 1).T
        M_r, _ = robot.reduced_dynamics(q, rng.normal(size=robot.layout.n))
        assert np.abs(M_r - S.T @ M @ S).max() <= 1e-12 * max(1.0, float(np.abs(M_r).max()))


def _laws(robot: MobileManipulator, Ts: float) -> list[mp.Law]:
    """Every built-in law and the sliding-mode example (loaded as a user's file is), with the default gains."""
    reference = mp.task_reference(robot)
    gains = default_gains(robot)
    names = [*CONTROLLERS, f"{ROOT / 'examples' / 'sliding_mode.py'}:SlidingMode"]
    return [make_controller(name, robot, reference, gains, Ts) for name in names]  # type: ignore[misc]


@pytest.mark.skipif(not compiled.available(), reason=compiled.IMPORT_ERROR or "the extension is not built")
def test_every_law_runs_compiled_as_in_python(robot: MobileManipulator) -> None:
    """0.2 s of each law from the paper's start (or the arm's home posture) under vibration, prototype sensors."""
    Ts = 1e-3
    q0, nu0 = paper_initial_state(robot)
    disturbance = mp.Vibration.paper().for_layout(robot.layout)
    for law in _laws(robot, Ts):
        runs = {}
        for backend in ("native", "python"):
            sim = Simulator(robot, dt=Ts, Ts=Ts)
            sensors = ActuatorSensors(SensorSpec.prototype(), Ts)
            runs[backend] = sim.run(
                law, q0, nu0, 0.2, disturbance=disturbance, sensors=sensors, backend=backend, raise_on_divergence=False
            )
        native, python = runs["native"], runs["python"]
        assert native.metadata["backend"] == "native", law.name
        assert native.metadata["law_mode"] == "compiled", law.name
        assert len(native) == len(python), law.name
        for field in ("q", "nu", "nu_dot", "tau"):
            a, b = getattr(native, field), getattr(python, field)
            scale = max(1.0, float(np.abs(b).max()))
            assert np.abs(a - b).max() <= 1e-12 * scale, (law.name, field, float(np.abs(a - b).max()))


def _at_rest(robot: MobileManipulator) -> PointToPointReference:
    """The task held where the robot's start puts it: a reference at rest (its operating point is static)."""
    q0, _ = paper_initial_state(robot)
    p = robot.task_position(q0)
    return PointToPointReference(p, p, 1.0, task_rows=robot.layout.task_names)


def test_the_linear_plant_is_the_central_difference_of_one_period(robot: MobileManipulator) -> None:
    """exp of the linear plant over Ts (ZOH) vs central differences of Simulator.run over one period."""
    import control

    Ts = 1e-3
    law = make_controller("rac-afc", robot, _at_rest(robot), default_gains(robot), Ts)
    point = operating_point(robot, None, law)
    plant = linear_plant(robot, point)
    ns, n = plant.A.shape[0], robot.layout.n
    discrete = control.sample_system(control.ss(plant.A, plant.B, np.eye(ns), np.zeros((ns, n))), Ts, method="zoh")
    Phi, Gam = np.asarray(discrete.A), np.asarray(discrete.B)
    sim = Simulator(robot, dt=Ts / 4, Ts=Ts)
    mp_const = _constant_law()

    def one_period(s: np.ndarray, tau: np.ndarray) -> np.ndarray:
        q, nu = world_state(s, 0.0, 0.0)
        run = sim.run(mp_const(tau), q, nu, Ts, backend="python")
        return moving_state(run.q[-1], run.nu[-1], 0.0, Ts)

    h_s, h_u = 1e-6, 1e-4
    fd_s = np.column_stack(
        [
            (one_period(point.s + h_s * e, point.tau) - one_period(point.s - h_s * e, point.tau)) / (2 * h_s)
            for e in np.eye(ns)
        ]
    )
    fd_u = np.column_stack(
        [
            (one_period(point.s, point.tau + h_u * e) - one_period(point.s, point.tau - h_u * e)) / (2 * h_u)
            for e in np.eye(n)
        ]
    )
    assert np.abs(Phi - fd_s).max() <= 1e-7
    assert np.abs(Gam - fd_u).max() <= 1e-7


def _constant_law() -> type:
    from tests.test_actuators import ConstantTorque

    return ConstantTorque


def test_margins_and_the_closed_loop_on_the_generated_robot(robot: MobileManipulator) -> None:
    """RAC-AFC with the default gains held at the start: a linear model, poles and per-actuator margins."""
    from mm_pin.stability.margins import analyse

    Ts = 1e-3
    law = make_controller("rac-afc", robot, _at_rest(robot), default_gains(robot), Ts)
    plant = linear_plant(robot, operating_point(robot, None, law))
    model = closed_loop(plant, law, Ts)
    report = analyse(model)
    assert np.isfinite(model.A_cl).all()
    assert len(report.loops) == robot.layout.n
    assert [loop.actuator for loop in report.loops] == list(robot.layout.actuator_names)
    assert report.verdict in ("stable", "marginal", "unstable")


def test_compare_and_sweep_run_it(generated: tuple[str, Path], robot: MobileManipulator) -> None:
    table = mp.compare(["rac-afc", "computed-torque"], [mp.Scenario("none", duration=0.2, settle=0.1)], robot=robot)
    assert len(table.rows) == 2
    row = simulate_point({"urdf": str(generated[1]), "controller": "rac-piafc", "duration": 0.2, "settle": 0.1})
    assert row["t_end_s"] == pytest.approx(0.2)


def test_the_cli_runs_it(generated: tuple[str, Path], tmp_path: Path) -> None:
    _, urdf = generated
    run = tmp_path / "run.npz"
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "mm_pin.cli",
            "simulate",
            "--urdf",
            str(urdf),
            "--duration",
            "0.1",
            "-o",
            str(run),
            "-q",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    result = mp.SimResult.load(run)
    assert result.q.shape[1] == MobileManipulator.from_urdf(urdf).layout.nq
    html = tmp_path / "replay.html"
    view = subprocess.run(
        [sys.executable, "-m", "mm_pin.cli", "view", str(run), "--html", str(html)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert view.returncode == 0, view.stderr
    assert html.stat().st_size > 10_000
    # every arm link is drawn, and the replay poses the whole chain
    from mm_pin import viz

    viewer = viz.create_viewer(offline=True)
    visual = viz.RobotVisual(result.robot(), viewer)
    n_arm = result.robot().layout.n_arm
    assert {f"arm_link_{k}_0" for k in range(1, n_arm + 1)} <= set(visual.geometry_names)
    viz.replay(result, result.robot(), viewer=viz.create_viewer(offline=True), play=False)
    info = subprocess.run(
        [sys.executable, "-m", "mm_pin.cli", "info", "--urdf", str(urdf)], capture_output=True, text=True, timeout=600
    )
    assert info.returncode == 0 and "arm_joint_" in info.stdout, info.stderr


def test_an_arm_link_with_a_bad_value_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="ArmLink axis 'roll'"):
        ArmLink("roll")
    with pytest.raises(InvalidInputError, match="ArmLink length = 0"):
        ArmLink(length=0.0)
