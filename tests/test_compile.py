"""Compiling a law's step with numba: the cache key, and what a user sees when a step is wrong."""

from __future__ import annotations

import importlib.util
import pickle
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import mm_pin as mp
from mm_pin.laws import compile as _compile

pytestmark = pytest.mark.skipif(not _compile.available(), reason="numba is not installed")


def _module(path: Path, body: str, beside: bool = False):  # type: ignore[no-untyped-def]
    """``body`` written to ``path`` and imported; ``beside``: with its folder on sys.path (it imports a sibling)."""
    path.write_text("import numpy as np\n\n" + body)
    spec = importlib.util.spec_from_file_location(f"user_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    if beside:
        sys.path.insert(0, str(path.parent))
    try:
        spec.loader.exec_module(module)
    finally:
        if beside:
            sys.path.remove(str(path.parent))
    return module


def test_the_cache_key_changes_with_the_steps_file_and_the_layout(tmp_path: Path, robot: mp.MobileManipulator) -> None:
    body = "def step(t, y, mq, ref, x, p):\n    return np.zeros(4), x, np.zeros(0)\n"
    spec = _law(lambda *a: None).spec_for(robot.layout)
    first = _compile._digest(_module(tmp_path / "law_a.py", body).step, spec)
    again = _compile._digest(_module(tmp_path / "law_a.py", body).step, spec)
    changed = _compile._digest(_module(tmp_path / "law_a.py", body + "# a change\n").step, spec)
    assert first == again and first != changed
    other = mp.Layout((mp.ArmJoint("arm_joint_1"),), mp.TaskSpec.planar())
    elsewhere = _compile._digest(_module(tmp_path / "law_a.py", body).step, _law(lambda *a: None).spec_for(other))
    assert elsewhere != first


def _law(step, jit=None, name="user-law"):  # type: ignore[no-untyped-def]
    class UserLaw(mp.Law):
        parameters: dict = {}

        def params(self) -> dict:
            return {}

    UserLaw.step = staticmethod(step)  # type: ignore[assignment]
    UserLaw.jit = jit
    UserLaw.name = name
    return UserLaw()


def uses_python_objects(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    """Plain Python is fine; numba has no type for ``object()``."""
    return np.zeros(4) + float(object() is None), x, np.zeros(0)


def wrong_size(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    return np.zeros(3), x, np.zeros(0)


def raises(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    raise ValueError("my law is broken")


def test_a_step_numba_cannot_compile_warns_and_runs_plain_or_is_refused(robot: mp.MobileManipulator) -> None:
    q0, nu0 = mp.paper_initial_state(robot)
    with pytest.warns(RuntimeWarning, match="numba cannot compile its step"):
        res = mp.Simulator(robot).run(_law(uses_python_objects), q0, nu0, 0.005)
    assert res.metadata["law_mode"] == "python"
    with pytest.raises(mp.MMPinError, match="law 'strict-law': numba cannot compile its step"):
        mp.Simulator(robot).run(_law(uses_python_objects, jit=True, name="strict-law"), q0, nu0, 0.005)


@pytest.mark.parametrize("jit", [None, False])
def test_outputs_of_the_wrong_size_are_named(robot: mp.MobileManipulator, jit: bool | None) -> None:
    q0, nu0 = mp.paper_initial_state(robot)
    with pytest.raises(mp.MMPinError, match=r"law 'user-law' returned|outputs of other sizes"):
        mp.Simulator(robot).run(_law(wrong_size, jit=jit), q0, nu0, 0.005)


@pytest.mark.parametrize("backend", ["auto", "python"])
def test_an_exception_in_a_plain_step_stops_the_run_naming_the_law_time_and_message(
    robot: mp.MobileManipulator, backend: str
) -> None:
    from mm_pin.errors import LawStepError

    q0, nu0 = mp.paper_initial_state(robot)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(LawStepError) as caught:
            mp.Simulator(robot).run(_law(raises, jit=False), q0, nu0, 0.005, backend=backend)
    error = caught.value
    assert error.law == "user-law" and error.t == 0.0
    assert isinstance(error.__cause__, ValueError)
    assert str(error).startswith("law 'user-law' raised ValueError at t = 0 s: my law is broken (at ")
    assert str(error).endswith(", in raises)")
    assert pickle.loads(pickle.dumps(error)).t == 0.0  # crosses process boundaries (sweeps)


def gravity_free_hold_step(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    """Declares M_r only, reads h_r too: the dynamic group comes whole, in every consumer."""
    return mq.h_r - p.gain * y.nu + 0.0 * mq.M_r[0], x, np.zeros(0)


class HoldLaw(mp.Law):
    name = "hold"
    needs = frozenset({"M_r"})
    parameters = {"gain": 1}
    step = staticmethod(gravity_free_hold_step)

    def __init__(self, robot: mp.MobileManipulator, reference: mp.TaskReference) -> None:
        self.model, self.reference = robot, reference

    def params(self) -> dict:
        return {"gain": 2.0}


def test_model_quantities_come_by_group_in_both_loops_and_the_linearisation(robot: mp.MobileManipulator) -> None:
    q0, _ = mp.paper_initial_state(robot)
    task = robot.task_position(q0)
    hold = mp.PointToPointReference(task, task, 1.0)
    law = HoldLaw(robot, hold)
    nu0 = np.array([0.5, 0.4, 0.1, -0.1])
    runs = [mp.Simulator(robot).run(law, q0, nu0, 0.2, backend=b) for b in ("auto", "python")]
    assert runs[0].metadata["law_mode"] == "compiled"
    assert np.isfinite(runs[0].tau).all()
    assert np.abs(runs[0].tau - runs[1].tau).max() <= 1e-12 * max(1.0, float(np.abs(runs[1].tau).max()))
    model = mp.linearise(robot, law)
    assert np.isfinite(model.A_cl).all()


def test_a_path_or_name_in_the_generated_adapter_is_data_never_code() -> None:
    """A folder named with three quotes (or a URDF joint name) would close a docstring written as text."""
    import ast

    from mm_pin.laws.compile import adapter_source

    law = mp.RACAFC(mp.MobileManipulator.from_urdf(), mp.paper_reference(), mp.TUNED_GAINS.rac, mp.TUNED_GAINS.IN)
    spec = law.spec
    payload = '/tmp/evil"""\nimport os; os.environ["MM_PIN_PWNED"] = "1"\n"""/law.py'
    benign = ast.parse(adapter_source(type(law).step, spec, "0" * 20, "/tmp/law.py"))
    tree = ast.parse(adapter_source(type(law).step, spec, "0" * 20, payload))
    assert payload in (ast.get_docstring(tree) or "")
    assert len(tree.body) == len(benign.body)  # no statement added
    assert not any(isinstance(n, ast.Import) and n.names[0].name == "os" for n in ast.walk(tree))


def singular_solve(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    """numba raises inside its machine code here: the C adapter catches it and returns 1."""
    return np.linalg.solve(np.zeros((4, 4)), np.ones(4)), x, np.zeros(0)


def _flat_inputs(robot: mp.MobileManipulator, law: mp.Law):  # type: ignore[no-untyped-def]
    from mm_pin.laws.protocol import flat_params, model_quantities, reference_sample

    spec = law.spec_for(robot.layout)
    q0, nu0 = mp.paper_initial_state(robot)
    rng = np.random.default_rng(3)
    y = np.concatenate((q0, nu0 + 0.1 * rng.standard_normal(nu0.size), rng.standard_normal(2 * robot.layout.n)))
    x = rng.standard_normal(spec.n_state)
    mq = model_quantities(robot, y, spec.needs, robot.layout)
    return spec, y, mq, reference_sample(law.reference, 0.37, robot.layout), x, flat_params(law, spec)


@pytest.mark.parametrize("name", ["rac-afc", "rac-piafc", "computed-torque"])
def test_the_flat_compiled_step_equals_the_plain_step(robot: mp.MobileManipulator, name: str) -> None:
    """What the linearisation differences: the compiled step through its C adapter, called from Python."""
    from mm_pin.experiments.scenarios import TUNED_GAINS, resolve_law
    from mm_pin.laws.protocol import call_step

    law = resolve_law(name, robot, mp.paper_reference(), TUNED_GAINS, 1e-3)
    spec, y, mq, ref, x, p = _flat_inputs(robot, law)
    compiled = _compile.compiled_step(type(law).step, spec, required=True)
    assert compiled is not None and _compile.built_step(type(law).step, spec) is compiled
    tau, x_next = _compile.FlatStep(compiled, spec)(0.37, y, mq, ref, x, p)  # type: ignore[misc]
    tau_py, x_next_py, _ = call_step(law, spec, 0.37, y, x.copy(), p, mq=mq)
    np.testing.assert_allclose(tau, tau_py, rtol=1e-12, atol=1e-12 * np.abs(tau_py).max())
    np.testing.assert_allclose(x_next, x_next_py, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(x_next_py).max(initial=0)))


@pytest.mark.parametrize("step", [singular_solve, wrong_size])
def test_a_flat_compiled_step_that_fails_gives_none(robot: mp.MobileManipulator, step) -> None:  # type: ignore[no-untyped-def]
    """No stale or partial output: the caller then runs the plain step, which says what is wrong."""
    law = _law(step, name=f"failing-{step.__name__}")
    spec, y, mq, ref, x, p = _flat_inputs(robot, law)
    compiled = _compile.compiled_step(step, spec, required=True)
    assert compiled is not None
    assert _compile.FlatStep(compiled, spec)(0.0, y, mq, ref, x, p) is None


def singular_after_two_ms(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    A = np.zeros((4, 4)) if t >= 0.002 else np.eye(4)
    return np.linalg.solve(A, np.ones(4)), x, np.zeros(0)


def test_a_compiled_step_that_raises_stops_the_run_with_the_plain_steps_message(robot: mp.MobileManipulator) -> None:
    """numba cannot pass the exception through the C loop: the plain step, rerun on the same inputs, names it."""
    from mm_pin.errors import LawStepError

    q0, nu0 = mp.paper_initial_state(robot)
    with pytest.raises(LawStepError) as caught:
        mp.Simulator(robot).run(_law(singular_after_two_ms, name="late-singular"), q0, nu0, 0.01)
    error = caught.value
    assert error.law == "late-singular" and error.t == pytest.approx(0.002)
    assert isinstance(error.__cause__, np.linalg.LinAlgError)
    assert "raised LinAlgError at t = 0.002 s: Singular matrix" in str(error)
    line = singular_after_two_ms.__code__.co_firstlineno + 2
    assert str(error).endswith(f"(at {__file__}:{line}, in singular_after_two_ms)")


def complex_torque(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    return np.zeros(4) + 1j, x, np.zeros(0)


@pytest.mark.parametrize("backend", ["auto", "python"])
def test_a_complex_torque_is_refused_not_cast(robot: mp.MobileManipulator, backend: str) -> None:
    q0, nu0 = mp.paper_initial_state(robot)
    with pytest.raises(mp.MMPinError, match=r"law 'user-law' returned a complex tau = .*expected a real array"):
        mp.Simulator(robot).run(_law(complex_torque, jit=False), q0, nu0, 0.005, backend=backend)


def test_a_law_without_a_step_is_refused_with_what_to_define(robot: mp.MobileManipulator) -> None:
    class NoStep(mp.Law):
        name = "no-step"
        parameters: dict = {}

        def params(self) -> dict:
            return {}

    with pytest.raises(mp.MMPinError, match=r"law 'no-step' \(NoStep\) has no step: define .*staticmethod"):
        NoStep().spec_for(robot.layout)


#: A law file small enough to compile in a few seconds.
HOLD_LAW = (
    "import numpy as np\nimport mm_pin as mp\n\n\n"
    "def hold_step(t, y, mq, ref, x, p):\n    return -p.gain * y.nu, x, np.zeros(0)\n\n\n"
    "class Hold(mp.Law):\n    name = 'hold'\n    parameters = {'gain': 1}\n    step = staticmethod(hold_step)\n\n"
    "    def params(self):\n        return {'gain': 2.0}\n"
)


def test_a_cold_compile_says_so_and_a_cached_load_does_not(tmp_path: Path) -> None:
    """INFO on mm_pin's logger (mm-pin shows it on a terminal): the first process compiles, the next loads."""
    import os
    import subprocess

    (tmp_path / "hold_law.py").write_text(HOLD_LAW)
    code = (
        "import logging, sys\n"
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "logging.basicConfig(level=logging.INFO, format='%(name)s: %(message)s')\n"
        "import mm_pin as mp\nfrom mm_pin.laws import compile as c\nfrom hold_law import Hold\n"
        "robot = mp.MobileManipulator.from_urdf()\n"
        "assert c.compiled_step(Hold.step, Hold().spec_for(robot.layout), required=True) is not None\n"
    )
    env = {**os.environ, "MM_PIN_CACHE_DIR": str(tmp_path / "cache")}
    runs = [
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
        for _ in range(2)
    ]
    assert all(r.returncode == 0 for r in runs), [r.stderr for r in runs]
    notice = "mm_pin.laws.compile: compiling law 'hold' with numba for 4 actuators"
    assert notice in runs[0].stderr and "(cached after)" in runs[0].stderr
    assert "compiling law" not in runs[1].stderr


def test_without_a_writable_cache_the_temporary_folder_goes_with_the_process(tmp_path: Path) -> None:
    """No cache folder (its path runs through a file): compiled in a folder of the process, removed at its exit."""
    import os
    import subprocess

    (tmp_path / "a_file").write_text("not a folder\n")
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    (tmp_path / "hold_law.py").write_text(HOLD_LAW)
    code = (
        "import logging, sys\nlogging.basicConfig(level=logging.INFO, format='%(message)s')\n"
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "import mm_pin as mp\nfrom mm_pin.laws import compile as c\nfrom hold_law import Hold\n"
        "assert c.cache_dir() is None\n"
        "robot = mp.MobileManipulator.from_urdf()\n"
        "assert c.compiled_step(Hold.step, Hold().spec_for(robot.layout), required=True) is not None\n"
        "import tempfile, pathlib\n"
        "assert list(pathlib.Path(tempfile.gettempdir()).glob('mm_pin_laws_*'))\n"
    )
    env = {**os.environ, "MM_PIN_CACHE_DIR": str(tmp_path / "a_file" / "cache"), "TMPDIR": str(temporary)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr
    assert "not cached: no writable cache folder" in out.stderr
    assert list(temporary.glob("mm_pin_laws_*")) == []


def test_the_bounds_checked_development_mode_names_an_index_past_the_end(tmp_path: Path) -> None:
    """Compiled, y.nu[40] reads past the array silently; with NUMBA_BOUNDSCHECK=1 (own cache entry) the run stops."""
    import os
    import subprocess

    (tmp_path / "oob_law.py").write_text(
        "import numpy as np\nimport mm_pin as mp\n\n\n"
        "def oob_step(t, y, mq, ref, x, p):\n    return -p.gain * y.nu + 0.0 * y.nu[int(p.index)], x, np.zeros(0)\n\n\n"
        "class OOB(mp.Law):\n    name = 'oob'\n    parameters = {'gain': 1, 'index': 1}\n"
        "    step = staticmethod(oob_step)\n\n    def params(self):\n        return {'gain': 2.0, 'index': 40.0}\n"
    )
    code = (
        f"import sys\nsys.path.insert(0, {str(tmp_path)!r})\n"
        "import mm_pin as mp\nfrom mm_pin.errors import LawStepError\nfrom oob_law import OOB\n"
        "robot = mp.MobileManipulator.from_urdf()\nq0, nu0 = mp.paper_initial_state(robot)\n"
        "try:\n    run = mp.Simulator(robot).run(OOB(), q0, nu0, 0.005)\n"
        "    print('completed', run.metadata['law_mode'])\n"
        "except LawStepError as e:\n    print('stopped:', e)\n"
        "except mp.MMPinError as e:\n    print('went wrong later:', type(e).__name__)\n"
    )
    env = {**os.environ, "MM_PIN_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("NUMBA_BOUNDSCHECK", None)
    plain = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    checked = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env={**env, "NUMBA_BOUNDSCHECK": "1"}, timeout=600
    )
    assert plain.returncode == 0 and checked.returncode == 0, (plain.stderr, checked.stderr)
    # Unchecked, the read is silent: whatever lies past the array is used (a finite value: the run completes; a
    # NaN found there on another machine: the run diverges later). Never the IndexError the checked mode raises.
    assert plain.stdout.strip() in ("completed compiled", "went wrong later: SimulationDivergedError"), plain.stdout
    assert checked.stdout.startswith("stopped: law 'oob' raised IndexError at t = 0 s: index 40 is out of bounds")


# ---------------------------------------------------------------------------------------------- the cache key

WRAP_LAW = (
    "import numpy as np\nimport mm_pin as mp\n\n\n"
    "def wrap_step(t, y, mq, ref, x, p):\n    return -p.gain * mp.wrap_angle(y.nu), x, np.zeros(0)\n\n\n"
    "class Wrap(mp.Law):\n    name = 'wrap'\n    parameters = {'gain': 1}\n    step = staticmethod(wrap_step)\n\n"
    "    def params(self):\n        return {'gain': 2.0}\n"
)


def test_the_key_is_the_same_whatever_was_compiled_or_imported_before(
    tmp_path: Path, robot: mp.MobileManipulator, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The key of a law depends on what it calls, not on what the process did: compiling a law that calls
    wrap_angle (numba then holds it), or importing a file with an unrelated jitable helper, changes nothing."""
    monkeypatch.setenv("MM_PIN_CACHE_DIR", str(tmp_path / "cache"))
    g = mp.TUNED_GAINS
    rac = mp.RACAFC(robot, mp.paper_reference(), g.rac, g.IN)
    spec = rac.spec_for(robot.layout)
    before = _compile._digest(type(rac).step, spec)
    wrap = _module(tmp_path / "wrap_law.py", WRAP_LAW.replace("import numpy as np\n", "", 1)).Wrap()
    assert _compile.compiled_step(type(wrap).step, wrap.spec_for(robot.layout), required=True) is not None
    helper = "import mm_pin as mp\n\n\n@mp.jitable\ndef unrelated(x):\n    return 3.0 * x\n"
    _module(tmp_path / "other_helpers.py", helper)
    assert _compile._digest(type(rac).step, spec) == before
    assert "unrelated" not in [f.__name__ for f in _compile.dependencies(type(rac).step)[0]]


def test_a_helper_without_a_source_file_is_keyed_by_its_code(tmp_path: Path, robot: mp.MobileManipulator) -> None:
    """A helper made by exec (a notebook's, a generated one): the law is still cached, keyed by the helper's code."""
    law = (
        "import mm_pin as mp\n\nns = {}\nexec('def twice(v):\\n    return FACTOR * v\\n', {'FACTOR': 2.0}, ns)\n"
        "twice = mp.jitable(ns['twice'])\n\n\n"
        "def step(t, y, mq, ref, x, p):\n    return twice(y.nu), x, np.zeros(0)\n"
    )
    module = _module(tmp_path / "exec_law.py", law)
    spec = _law(module.step).spec_for(robot.layout)
    first = _compile._digest(module.step, spec)
    assert first is not None
    assert [f.__name__ for f in _compile.dependencies(module.step)[0]] == ["twice"]
    changed = _module(tmp_path / "exec_law2.py", law.replace("return FACTOR * v", "return FACTOR * v + 0.0"))
    assert _compile._digest(changed.step, spec) != first  # (another file too: the helper's code differs)


def test_a_numba_helper_in_another_file_is_in_the_key(tmp_path: Path, robot: mp.MobileManipulator) -> None:
    """An @numba.njit helper beside the law: editing its file changes the key (the old machine code never runs)."""
    (tmp_path / "njit_helper.py").write_text("import numba\n\n\n@numba.njit\ndef scale(v):\n    return -1.5 * v\n")
    module = _module(
        tmp_path / "njit_law.py",
        "from njit_helper import scale\n\n\ndef step(t, y, mq, ref, x, p):\n    return scale(y.nu), x, np.zeros(0)\n",
        beside=True,
    )
    spec = _law(module.step).spec_for(robot.layout)
    first = _compile._digest(module.step, spec)
    assert [f.__name__ for f in _compile.dependencies(module.step)[0]] == ["scale"]
    (tmp_path / "njit_helper.py").write_text("import numba\n\n\n@numba.njit\ndef scale(v):\n    return -0.5 * v\n")
    assert _compile._digest(module.step, spec) != first
    sys.modules.pop("njit_helper", None)


def test_one_file_compiles_once_however_it_was_imported(
    tmp_path: Path, robot: mp.MobileManipulator, monkeypatch: pytest.MonkeyPatch
) -> None:
    """As a module (``sliding_mode``) and as ``file.py:Name``: one key, one compile, one adapter."""
    from mm_pin.experiments.scenarios import load_object

    monkeypatch.setenv("MM_PIN_CACHE_DIR", str(tmp_path / "cache"))
    path = tmp_path / "once_law.py"
    path.write_text(WRAP_LAW.replace("'wrap'", "'once'"))
    monkeypatch.syspath_prepend(str(tmp_path))
    as_module = importlib.import_module("once_law").Wrap
    as_file = load_object(f"{path}:Wrap")
    assert as_module is not as_file
    specs = [cls().spec_for(robot.layout) for cls in (as_module, as_file)]
    assert _compile._digest(as_module.step, specs[0]) == _compile._digest(as_file.step, specs[1])
    first = _compile.compiled_step(as_module.step, specs[0], required=True)
    second = _compile.compiled_step(as_file.step, specs[1], required=True)
    assert first is not None and second is not None and first.address == second.address
    sys.modules.pop("once_law", None)


def test_two_laws_compiled_in_either_order_in_fresh_processes_hit_the_cache(tmp_path: Path) -> None:
    """The issue's criterion: a process compiles a built-in law and a user's (both call wrap_angle), a fresh one
    using them in the other order, with another user file imported first, compiles none. The first loads the
    user's law as ``file.py:Name``, the second imports its module: the cache must not refer to the first's
    module (it did: the second then failed with ModuleNotFoundError and ran the law as plain Python)."""
    import os
    import subprocess

    (tmp_path / "wrap_law.py").write_text(WRAP_LAW)
    (tmp_path / "other_helpers.py").write_text("import mm_pin as mp\n\n\n@mp.jitable\ndef other(x):\n    return x\n")
    code = (
        "import logging, sys\n"
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "logging.basicConfig(level=logging.INFO, format='%(name)s: %(message)s')\n"
        "import mm_pin as mp\nfrom mm_pin.laws import compile as c\n"
        "robot = mp.MobileManipulator.from_urdf()\n"
        "g = mp.TUNED_GAINS\n"
        "for name in sys.argv[1:]:\n"
        "    if name.startswith('import '):\n"
        "        __import__(name.split()[1])\n"
        "        continue\n"
        "    if name == 'rac-afc':\n"
        "        law = mp.RACAFC(robot, mp.paper_reference(), g.rac, g.IN)\n"
        "    elif name.startswith('file '):\n"
        "        from mm_pin.experiments.scenarios import load_object\n"
        "        law = load_object(name.split()[1])()\n"
        "    else:\n"
        "        module, cls = name.split(':')\n"
        "        law = getattr(__import__(module), cls)()\n"
        "    assert c.compiled_step(type(law).step, law.spec_for(robot.layout), required=True) is not None\n"
    )
    env = {**os.environ, "MM_PIN_CACHE_DIR": str(tmp_path / "cache")}
    # The user's law loaded as a file first (a module of that load's name), then imported as a module.
    as_file = f"file {tmp_path / 'wrap_law.py'}:Wrap"
    orders = (("rac-afc", as_file), ("import other_helpers", "wrap_law:Wrap", "rac-afc"))
    runs = [
        subprocess.run([sys.executable, "-c", code, *order], capture_output=True, text=True, env=env, timeout=900)
        for order in orders
    ]
    assert all(r.returncode == 0 for r in runs), [r.stderr for r in runs]
    assert runs[0].stderr.count("compiling law") == 2
    assert "compiling law" not in runs[1].stderr, runs[1].stderr


def test_a_helper_without_its_jitable_mark_is_an_error_naming_it(
    tmp_path: Path, robot: mp.MobileManipulator, monkeypatch: pytest.MonkeyPatch
) -> None:
    """It ran the whole law as plain Python (about 3 times slower) after one RuntimeWarning; now it says which helper
    lacks its mark and where it is called; jit = False still runs the law as plain Python, and the mark compiles it."""
    monkeypatch.setenv("MM_PIN_CACHE_DIR", str(tmp_path / "cache"))
    law_source = (
        "import mm_pin as mp\n\n\ndef {helper_decorator}scale(v):\n    return 2.0 * v\n\n\n"
        "def step(t, y, mq, ref, x, p):\n    return -scale(y.nu), x, np.zeros(0)\n\n\n"
        "class Needs(mp.Law):\n    name = 'needs-jitable'\n    parameters = {{}}\n    jit = {jit}\n"
        "    step = staticmethod(step)\n\n    def params(self):\n        return {{}}\n"
    )
    q0, nu0 = mp.paper_initial_state(robot)
    plain = _module(tmp_path / "needs_law.py", law_source.format(helper_decorator="", jit="None")).Needs()
    with pytest.raises(
        mp.MMPinError, match=r"law 'needs-jitable': its step calls scale\(\) \(at .*needs_law\.py:\d+\), a plain"
    ):
        mp.Simulator(robot).run(plain, q0, nu0, 0.002)
    # the Python loop, the reference, calls the plain step as it always does
    assert mp.Simulator(robot).run(plain, q0, nu0, 0.002, backend="python").metadata["law_mode"] == "python"
    opted = _module(tmp_path / "opted_law.py", law_source.format(helper_decorator="", jit="False")).Needs()
    assert mp.Simulator(robot).run(opted, q0, nu0, 0.002).metadata["law_mode"] == "python"
    marked = _module(
        tmp_path / "marked_law.py",
        law_source.format(helper_decorator="", jit="None").replace("def scale", "@mp.jitable\ndef scale"),
    ).Needs()
    assert mp.Simulator(robot).run(marked, q0, nu0, 0.002).metadata["law_mode"] == "compiled"


def test_the_key_of_a_law_reading_a_tuple_of_functions_is_the_same_in_every_process(tmp_path: Path) -> None:
    """A global constant holding functions is keyed by their names, not by a repr with a per-process address."""
    import subprocess

    (tmp_path / "table_law.py").write_text(
        "import numpy as np\nimport mm_pin as mp\n\n\ndef one(v):\n    return v\n\n\nTABLE = (one, 2.0)\n\n\n"
        "def table_step(t, y, mq, ref, x, p):\n    return TABLE[1] * y.nu, x, np.zeros(0)\n\n\n"
        "class Table(mp.Law):\n    name = 'table'\n    parameters = {}\n    step = staticmethod(table_step)\n\n"
        "    def params(self):\n        return {}\n"
    )
    code = (
        f"import sys\nsys.path.insert(0, {str(tmp_path)!r})\n"
        "import mm_pin as mp\nfrom mm_pin.laws import compile as c\nfrom table_law import Table\n"
        "robot = mp.MobileManipulator.from_urdf()\nprint(c._digest(Table.step, Table().spec_for(robot.layout)))\n"
    )
    keys = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300) for _ in range(2)]
    assert all(k.returncode == 0 for k in keys), [k.stderr for k in keys]
    assert keys[0].stdout == keys[1].stdout and len(keys[0].stdout.strip()) == 20


def test_what_numba_freezes_into_the_code_is_in_the_key(tmp_path: Path, robot: mp.MobileManipulator) -> None:
    """A closure's numbers, default arguments, and a constant read as a module's attribute are compiled into the
    machine code: each must change the key (a closure of gain 2 ran the cached code of gain 1)."""
    (tmp_path / "gains_mod.py").write_text("KP = 2.0\n")
    module = _module(
        tmp_path / "frozen_law.py",
        "import gains_mod\n\n\ndef make(g):\n    def step(t, y, mq, ref, x, p):\n"
        "        return -g * y.nu, x, np.zeros(0)\n    return step\n\n\n"
        "def with_default(t, y, mq, ref, x, p, k=3.0):\n    return -k * y.nu, x, np.zeros(0)\n\n\n"
        "def from_module(t, y, mq, ref, x, p):\n    return -gains_mod.KP * y.nu, x, np.zeros(0)\n",
        beside=True,
    )
    spec = _law(module.make(1.0)).spec_for(robot.layout)
    assert _compile._digest(module.make(1.0), spec) == _compile._digest(module.make(1.0), spec)
    assert _compile._digest(module.make(1.0), spec) != _compile._digest(module.make(2.0), spec)
    first = _compile._digest(module.with_default, spec)
    module.with_default.__defaults__ = (4.0,)
    assert _compile._digest(module.with_default, spec) != first
    before = _compile._digest(module.from_module, spec)
    sys.modules["gains_mod"].KP = 5.0
    assert _compile._digest(module.from_module, spec) != before
    sys.modules.pop("gains_mod", None)


def test_a_law_file_with_constants_compiles_once_however_it_was_imported(
    tmp_path: Path, robot: mp.MobileManipulator, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Constants are keyed by the file they come from, not by the module name an import gave it."""
    from mm_pin.experiments.scenarios import load_object

    path = tmp_path / "const_law.py"
    path.write_text(WRAP_LAW.replace("'wrap'", "'const'").replace("-p.gain", "-GAIN * p.gain") + "\nGAIN = 2.0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    as_module = importlib.import_module("const_law").Wrap
    as_file = load_object(f"{path}:Wrap")
    spec = as_module().spec_for(robot.layout)
    assert _compile._digest(as_module.step, spec) == _compile._digest(as_file.step, spec)
    sys.modules.pop("const_law", None)
