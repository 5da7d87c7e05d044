"""A user's law (the README's sliding-mode example) through the public protocol only.

* its compiled (numba) and plain Python forms give the same run to 1e-12;
* its linear model equals a central-difference Jacobian of ``Simulator.run`` over one
  control period (an independent computation: the nonlinear simulator, not the
  linearisation's code) to 1e-7;
* its margins predict the nonlinear simulation at 0.9x and 1.1x of the upper end of one
  loop's gain interval;
* compare, the CLI and the stability analysis accept it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import mm_pin as mp
from mm_pin.errors import InvalidInputError, SimulationDivergedError
from mm_pin.stability.linearise import world_state

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))
from sliding_mode import SlidingMode  # noqa: E402

REL = 1e-12


@pytest.fixture(scope="module")
def law(robot: mp.MobileManipulator) -> SlidingMode:
    return SlidingMode(robot, mp.paper_reference())


class PlainSlidingMode(SlidingMode):
    jit = False


def test_compiled_and_plain_forms_give_the_same_run(robot: mp.MobileManipulator, law: SlidingMode) -> None:
    q0, nu0 = mp.paper_initial_state(robot)
    runs = {}
    for which, instance in (("compiled", law), ("plain", PlainSlidingMode(robot, mp.paper_reference()))):
        runs[which] = mp.Simulator(robot).run(instance, q0, nu0, 0.6, disturbance=mp.Vibration.paper())
    assert runs["compiled"].metadata["law_mode"] == "compiled"
    assert runs["plain"].metadata["law_mode"] == "python"
    python_loop = mp.Simulator(robot).run(law, q0, nu0, 0.6, disturbance=mp.Vibration.paper(), backend="python")
    for other in (runs["plain"], python_loop):
        for name in ("q", "nu", "nu_dot", "tau"):
            a, b = getattr(runs["compiled"], name), getattr(other, name)
            assert np.abs(a - b).max() <= REL * max(1.0, float(np.abs(a).max())), name
        for name, a in runs["compiled"].signals.items():
            assert np.abs(a - other.signals[name]).max() <= REL * max(1.0, float(np.abs(a).max())), name


def _one_period(robot: mp.MobileManipulator, law: SlidingMode, q: np.ndarray, nu: np.ndarray, t0: float) -> np.ndarray:
    """The plant state after one control period of Simulator.run from (q, nu) at rest-free start, rotating frame."""
    sim = mp.Simulator(robot, dt=1e-3)
    # A run of two samples: the law acts at t = 0 on (q, nu); the state at t = Ts is the one-period map.
    shifted = _ShiftedReference(law.reference, t0)
    res = sim.run(SlidingMode(robot, shifted), q, nu, 1e-3, backend="python")
    q1, nu1 = res.q[-1], res.nu[-1]
    rate, t1 = law.reference.rate, t0 + 1e-3
    c, s = np.cos(-rate * t1), np.sin(-rate * t1)
    return np.array([c * q1[0] - s * q1[1], s * q1[0] + c * q1[1], q1[2] - rate * t1, q1[5], q1[6], *nu1])


class _ShiftedReference(mp.TaskReference):
    """The paper's circle seen from time t0 (so that a run started at t = 0 is at t0 on it)."""

    def __init__(self, reference: mp.TaskReference, t0: float) -> None:
        self._ref, self._t0, self.name = reference, t0, reference.name

    def sample(self, t: float):  # type: ignore[no-untyped-def]
        return self._ref.sample(t + self._t0)


def test_linear_model_is_the_jacobian_of_one_simulated_period(robot: mp.MobileManipulator, law: SlidingMode) -> None:
    """With ideal sensors the sliding-mode law has no state and reads no measured torque or acceleration:
    the closed-loop map of the plant state over one period is s -> Phi s + Gam K s, which must equal the
    central-difference Jacobian of Simulator.run's period (the nonlinear simulator, not the linearisation)."""
    point = mp.operating_point(robot, None, law)
    model = mp.closed_loop(mp.linear_plant(robot, point), law)
    A_model = model.A_cl[:9, :9] + 0.0
    # The command at t_k depends on s_k only, so the map s_k -> s_(k+1) is A_cl's block after folding u_prev.
    n = model.A_cl.shape[0]
    assert n == 13  # s (9) + u_prev (4); no filter, no law state
    A_fd = np.zeros((9, 9))
    for i in range(9):
        h = 1e-6 * max(1.0, abs(point.s[i]))
        out = []
        for sign in (1.0, -1.0):
            s = point.s.copy()
            s[i] += sign * h
            q, nu = world_state(s, point.rate, point.t0)
            out.append(_one_period(robot, law, q, nu, point.t0))
        A_fd[:, i] = (out[0] - out[1]) / (2 * h)
    assert np.abs(A_model - A_fd).max() <= 1e-7 * max(1.0, float(np.abs(A_fd).max()))


def test_margins_predict_the_simulation_on_either_side_of_the_gain_interval(
    robot: mp.MobileManipulator, law: SlidingMode
) -> None:
    """Scale joint 2's torque by 0.9 and 1.1 times the upper end of its gain interval (from the linear model)."""
    report = mp.analyse(mp.linearise(robot, law))
    assert report.stable
    loop = next(m for m in report.loops if m.actuator == "arm_joint_2")
    k_hi = loop.gain_interval[1]
    assert np.isfinite(k_hi) and k_hi > 1.0
    point = mp.operating_point(robot, None, law)
    kick = np.zeros(9)
    kick[4] = 1e-4
    q0, nu0 = world_state(point.s + kick, point.rate, 0.0)
    outcome = {}
    for factor in (0.9, 1.1):
        scaled = _ScaledJoint2(robot, mp.paper_reference(), factor * k_hi)
        try:
            res = mp.Simulator(robot).run(scaled, q0, nu0, 2.0)
        except SimulationDivergedError:
            outcome[factor] = "diverged"
            continue
        # A small deviation from the relative equilibrium grows (unstable) or decays (stable).
        s = np.array([_rotating(res, k, point.rate) for k in range(len(res))])
        late = np.abs(s[res.t > 1.5] - point.s).max()
        outcome[factor] = "stable" if late < 1e-4 else "diverged"
    assert outcome == {0.9: "stable", 1.1: "diverged"}


def _rotating(res: mp.SimResult, k: int, rate: float) -> np.ndarray:
    q, t = res.q[k], res.t[k]
    c, sn = np.cos(-rate * t), np.sin(-rate * t)
    return np.array([c * q[0] - sn * q[1], sn * q[0] + c * q[1], q[2] - rate * t, q[5], q[6], *res.nu[k]])


def _scaled_step(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    from sliding_mode import sliding_mode_step

    tau, x_next, sig = sliding_mode_step(t, y, mq, ref, x, p)
    tau[3] = tau[3] * p.scale
    return tau, x_next, sig


class _ScaledJoint2(SlidingMode):
    """The sliding-mode law with joint 2's command scaled (what the gain interval describes)."""

    jit = False
    parameters = {**SlidingMode.parameters, "scale": 1}
    step = staticmethod(_scaled_step)

    def __init__(self, robot, reference, scale):  # type: ignore[no-untyped-def]
        super().__init__(robot, reference)
        self.scale = scale

    def params(self):  # type: ignore[no-untyped-def]
        return {**super().params(), "scale": self.scale}


def test_compare_and_the_cli_take_the_users_law(robot: mp.MobileManipulator, law: SlidingMode, tmp_path: Path) -> None:
    table = mp.compare([law, "rac-afc"], ["none"], robot=robot)
    assert [r.controller for r in table.rows] == ["sliding-mode", "rac-afc"]
    assert not table.rows[0].diverged
    import subprocess

    exe = str(Path(sys.executable).with_name("mm-pin"))
    spec = f"{ROOT / 'examples' / 'sliding_mode.py'}:SlidingMode"
    out = subprocess.run(
        [exe, "margins", "--json", "--controllers", spec, "--gains", "tuned"], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    records = json.loads(out.stdout)
    assert records[0]["law"] == "sliding-mode" and records[0]["stable"] is True
    bad = subprocess.run([exe, "margins", "--controllers", f"{spec}x"], capture_output=True, text=True)
    assert bad.returncode == 2 and "has no 'SlidingModex'" in bad.stderr


def filtered_afc_step(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    """The README's RAC-AFC variant: Q_hat low-pass filtered (x = Q_f), from the built-in building blocks."""
    nu_dot_ref, error = mp.resolved_acceleration(y, mq, ref, p.Kp, p.Kd, p.w, p.angle)
    Q_f = x + p.alpha * (mp.afc_estimate(y, p.IN) - x)
    return mp.afc_torque(nu_dot_ref, Q_f, p.IN, p.limit), Q_f, np.concatenate((nu_dot_ref, error, Q_f))


class FilteredAFC(mp.RACAFC):
    name = "rac-afc-filtered"
    parameters = {**mp.RACAFC.parameters, "alpha": 1}
    state = {"Qf": "actuator"}
    step = staticmethod(filtered_afc_step)

    def __init__(self, *args, alpha: float = 1.0, **kwargs) -> None:  # type: ignore[no-untyped-def]
        super().__init__(*args, **kwargs)
        self.alpha = alpha

    def params(self) -> dict:
        return {**super().params(), "alpha": self.alpha}


def test_a_subclass_changing_one_step_of_rac_afc_keeps_the_compiled_loop(robot: mp.MobileManipulator) -> None:
    """With alpha = 1 the filter passes Q_hat through: the run is RAC-AFC's; with 0.5 it differs, compiled."""
    q0, nu0 = mp.paper_initial_state(robot)
    g, ref = mp.TUNED_GAINS, mp.paper_reference()
    base = mp.Simulator(robot).run(mp.RACAFC(robot, ref, g.rac, g.IN), q0, nu0, 0.3, disturbance=mp.Vibration.paper())
    same = mp.Simulator(robot).run(FilteredAFC(robot, ref, g.rac, g.IN), q0, nu0, 0.3, disturbance=mp.Vibration.paper())
    assert same.metadata["law_mode"] == "compiled" and same.metadata["backend"] == "native"
    assert np.abs(same.tau - base.tau).max() <= REL * float(np.abs(base.tau).max())
    half = FilteredAFC(robot, ref, g.rac, g.IN, alpha=0.5)
    res = mp.Simulator(robot).run(half, q0, nu0, 0.3, disturbance=mp.Vibration.paper())
    assert res.metadata["law_mode"] == "compiled"
    assert res.signals["law_state"].shape == (len(res), 4)
    assert np.abs(res.tau - base.tau).max() > 1e-3
    model = mp.linearise(robot, FilteredAFC(robot, ref, g.rac, g.IN, alpha=0.5))
    assert "Qf_wheel_left" in model.state_names and model.is_stable()


@pytest.mark.parametrize(("typo", "meant"), [("need", "needs"), ("signal_size", "signal_sizes")])
def test_a_near_miss_of_a_declaration_is_refused_with_the_name_meant(typo: str, meant: str) -> None:
    class Typo(SlidingMode):  # the README's law, with a typo set below
        pass

    setattr(Typo, typo, frozenset({"J"}) if typo == "need" else {"s": "actuator"})
    robot = mp.MobileManipulator.from_urdf()
    law = Typo(robot, mp.paper_reference())
    with pytest.raises(
        InvalidInputError, match=rf"sets '{typo}', which the law protocol does not read; did you mean '{meant}'"
    ):
        law.spec_for(robot.layout)


def test_a_law_that_raises_gets_one_line_naming_where_in_the_users_code(tmp_path: Path) -> None:
    """A plain step that raises: exit 2, one line with the law, the time, the exception and the user's file and line."""
    import subprocess

    (tmp_path / "broken.py").write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(ROOT / 'examples')!r})\n"
        "from sliding_mode import SlidingMode\n\n\n"
        "class Broken(SlidingMode):\n"
        "    name = 'broken'\n"
        "    jit = False\n\n"
        "    @staticmethod\n"
        "    def step(t, y, mq, ref, x, p):\n"
        "        return helper(t)\n\n\n"
        "def helper(t):\n"
        "    return 1.0 / (t - t)\n"
    )
    exe = str(Path(sys.executable).with_name("mm-pin"))
    out = subprocess.run(
        [exe, "simulate", "--controller", "broken.py:Broken", "--duration", "0.1", "-q"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("mm-pin: error: law 'broken' raised ZeroDivisionError at t = 0 s: float division by ")
    assert lines[0].endswith(f"(at {tmp_path / 'broken.py'}:16, in helper)")


def nan_signal_step(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    """filtered_afc_step with its logged Q_f signal NaN once t passes 0.1 s: the torque stays finite."""
    nu_dot_ref, error = mp.resolved_acceleration(y, mq, ref, p.Kp, p.Kd, p.w, p.angle)
    Q_f = x + p.alpha * (mp.afc_estimate(y, p.IN) - x)
    shown = Q_f * np.nan if t > 0.1 else Q_f
    return mp.afc_torque(nu_dot_ref, Q_f, p.IN, p.limit), Q_f, np.concatenate((nu_dot_ref, error, shown))


class NaNSignalAFC(FilteredAFC):
    name = "rac-afc-nan-signal"
    step = staticmethod(nan_signal_step)


@pytest.mark.parametrize("backend", ["native", "python"])
def test_a_signal_that_is_not_finite_is_warned_about_not_silent(robot: mp.MobileManipulator, backend: str) -> None:
    from mm_pin.errors import RunWarning

    g = mp.TUNED_GAINS
    q0, nu0 = mp.paper_initial_state(robot)
    law = NaNSignalAFC(robot, mp.paper_reference(), g.rac, g.IN)
    with pytest.warns(RunWarning, match=r"logged its signal 'Q_hat' not finite from t = 0\.10\d* s on"):
        result = mp.Simulator(robot).run(law, q0, nu0, 0.2, backend=backend)
    assert result.metadata["status"] == "completed"


class UndeclaredDynamics(FilteredAFC):
    """Reads M_r (a computed-torque term) without declaring it in needs."""

    name = "undeclared-dynamics"
    needs = frozenset({"task_position", "J", "Jdot_nu"})
    step = staticmethod(
        lambda t, y, mq, ref, x, p: (mq.M_r @ np.ones(x.size), x, np.zeros(2 * x.size + ref.position.size))
    )


def test_a_law_reading_an_undeclared_quantity_is_told_about_needs(robot: mp.MobileManipulator) -> None:
    g = mp.TUNED_GAINS
    q0, nu0 = mp.paper_initial_state(robot)
    law = UndeclaredDynamics(robot, mp.paper_reference(), g.rac, g.IN)
    result = mp.Simulator(robot).run(law, q0, nu0, 0.05, raise_on_divergence=False)
    assert result.metadata["status"] == "diverged"
    reason = result.metadata["reason"]
    assert "is not finite (law 'undeclared-dynamics' declares needs = {J, Jdot_nu, task_position}" in reason
    assert "['M_r', 'h_r'], is NaN" in reason


def test_a_law_file_imports_the_modules_beside_it_and_the_path_is_restored(tmp_path: Path) -> None:
    from mm_pin.experiments.scenarios import load_object

    (tmp_path / "law_constants.py").write_text("GAIN = 2.5\n")
    (tmp_path / "sibling_law.py").write_text("from law_constants import GAIN\n\n\ndef gain():\n    return GAIN\n")
    before = list(sys.path)
    gain = load_object(f"{tmp_path / 'sibling_law.py'}:gain")
    assert gain() == 2.5
    assert sys.path == before


def test_a_law_file_that_exits_on_import_is_refused_not_obeyed(tmp_path: Path) -> None:
    from mm_pin.experiments.scenarios import load_object

    (tmp_path / "quits.py").write_text("import sys\nsys.exit(0)\n")
    with pytest.raises(InvalidInputError, match=r"called sys.exit\(0\); a law file should define the law"):
        load_object(f"{tmp_path / 'quits.py'}:Law")


def test_a_law_file_under_a_folder_whose_name_is_not_utf8_loads(tmp_path: Path) -> None:
    """POSIX names are bytes: a folder named b'\\xff' (surrogate-escaped in Python) is a path like any other."""
    import os

    from mm_pin.experiments.scenarios import load_object

    folder = os.path.join(os.fsencode(tmp_path), b"\xffdir")
    try:
        os.mkdir(folder)
    except OSError as exc:  # a file system that only takes UTF-8 names
        pytest.skip(f"this file system refuses the name: {exc}")
    law_file = Path(os.fsdecode(folder)) / "named_law.py"
    law_file.write_text("def answer():\n    return 42\n")
    assert load_object(f"{law_file}:answer")() == 42


@pytest.mark.parametrize("name", ["law_state", "N", "lambda", "slip", "v_platform"])
def test_a_signal_named_as_one_the_simulator_logs_is_refused(robot: mp.MobileManipulator, name: str) -> None:
    """The law's own state and the plants' signals (loads, constraint forces, slips) would collide in the run."""

    class Clashing(mp.Law):
        parameters: dict = {}
        signal_sizes = {name: "actuator"}
        step = staticmethod(lambda t, y, mq, ref, x, p: (np.zeros(4), x, np.zeros(4)))

        def params(self) -> dict:
            return {}

    with pytest.raises(InvalidInputError, match=rf"declares the signal\(s\) \['{name}'\], which the simulator logs"):
        Clashing().spec_for(robot.layout)


def test_a_signal_a_users_plant_logs_is_refused_when_the_run_starts(robot: mp.MobileManipulator) -> None:
    from mm_pin.plants.rolling import RollingPlant

    class LoggingPlant(RollingPlant):
        def signal_sizes(self):  # type: ignore[no-untyped-def]
            return {"extra": 1}

    class Clashing(mp.Law):
        name = "clashing"
        parameters: dict = {}
        signal_sizes = {"extra": 1}
        jit = False
        step = staticmethod(lambda t, y, mq, ref, x, p: (np.zeros(4), x, np.zeros(1)))

        def params(self) -> dict:
            return {}

    q0, nu0 = mp.paper_initial_state(robot)
    with pytest.raises(InvalidInputError, match=r"law 'clashing' declares the signal\(s\) \['extra'\], which the"):
        mp.Simulator(LoggingPlant(robot)).run(Clashing(), q0, nu0, 0.002)
