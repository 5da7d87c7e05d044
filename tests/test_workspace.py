"""A law's workspace (``Law.workspace``): scratch the step writes into, so that compiled it allocates nothing.

* the package's laws allocate nothing per step, compiled (numba's own allocation counter, in a
  fresh process with ``NUMBA_NRT_STATS=1``), on the packaged robot and on a spatial four-joint
  arm, where RAC-PIAFC written with NumPy expressions allocates at every step (23 arrays);
* RAC-PIAFC written into its workspace gives the run of its NumPy-expression form (the step as
  it was written before the workspace, kept here as the reference) to 1e-12, on both loops;
* a user's law may declare a workspace; bad declarations and a ``p`` of the wrong size are
  refused with errors naming them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import mm_pin as mp
from mm_pin.errors import InvalidInputError
from mm_pin.laws import compile as law_compile
from mm_pin.laws.protocol import param_view
from mm_pin.sim import native

ROOT = Path(__file__).resolve().parents[1]
REL = 1e-12


def numpy_piafc_step(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
    """RAC-PIAFC as written before the workspace: NumPy expressions, each a fresh array."""
    nu_dot_ref, error = mp.resolved_acceleration(y, mq, ref, p.Kp, p.Kd, p.w, p.angle)
    tau_m, a_m = y.tau, y.nu_dot
    e = nu_dot_ref - a_m
    sigma = x + p.Ts * e
    command = tau_m + p.IN_P * e + p.IN_I * sigma
    clipped = np.minimum(np.maximum(command, -p.limit), p.limit)
    tau = np.where(np.isfinite(command), clipped, np.nan)
    pushing = (command != tau) & (np.sign(e) == np.sign(command))
    sigma = np.where(pushing, x, sigma)
    return tau, sigma, np.concatenate((nu_dot_ref, error, tau_m - p.IN_P * a_m, sigma))


class NumpyPIAFC(mp.RACPIAFC):
    name = "rac-piafc-numpy"
    workspace: dict[str, Any] = {}
    step = staticmethod(numpy_piafc_step)


def _piafc_pair(robot: mp.MobileManipulator, limit: float | None) -> tuple[mp.RACPIAFC, NumpyPIAFC]:
    g = mp.TUNED_GAINS
    torque_limit = None if limit is None else np.full(robot.layout.n, limit)
    args = (robot, mp.paper_reference(), g.rac, g.IN_P, g.IN_I, 1e-3, torque_limit)
    return mp.RACPIAFC(*args), NumpyPIAFC(*args)


@pytest.mark.parametrize("limit", [None, 2.0])
@pytest.mark.parametrize("backend", ["auto", "python"])
def test_piafc_into_its_workspace_gives_the_run_of_its_numpy_form(
    robot: mp.MobileManipulator, backend: str, limit: float | None
) -> None:
    """With a torque limit of 2 N m the clip and the held integral are active (checked below)."""
    q0, nu0 = mp.paper_initial_state(robot)
    runs = [
        mp.Simulator(robot).run(law, q0, nu0, 0.4, disturbance=mp.Vibration.paper(), backend=backend)
        for law in _piafc_pair(robot, limit)
    ]
    if limit is not None:
        assert np.isclose(np.abs(runs[0].tau).max(), limit)
    for name in ("q", "nu", "nu_dot", "tau"):
        a, b = getattr(runs[0], name), getattr(runs[1], name)
        assert np.abs(a - b).max() <= REL * max(1.0, float(np.abs(a).max())), name
    for name, a in runs[0].signals.items():
        b = runs[1].signals[name]
        assert np.abs(a - b).max() <= REL * max(1.0, float(np.abs(a).max())), name


_COUNT_ALLOCATIONS = textwrap.dedent(
    """
    import json, sys
    from numba.core.runtime import rtsys
    import mm_pin as mp
    from mm_pin.experiments.scenarios import CONTROLLERS, default_gains, make_controller, paper_initial_state
    from mm_pin.model.generated import generated_robot, spatial_arm
    from mm_pin.references import PointToPointReference
    sys.path.insert(0, {tests!r})
    from test_workspace import NumpyPIAFC

    robots = {{"packaged": mp.MobileManipulator.from_urdf(), "spatial 4": generated_robot(spatial_arm())}}
    out = {{}}
    for label, robot in robots.items():
        q0, nu0 = paper_initial_state(robot)
        task = robot.task_position(q0)
        reference = PointToPointReference(task, task, 1.0)
        gains = default_gains(robot)
        laws = {{name: make_controller(name, robot, reference, gains, 1e-3) for name in CONTROLLERS}}
        if label == "packaged":
            base = laws["rac-piafc"]
            laws["numpy-piafc"] = NumpyPIAFC(robot, reference, base.gains, base.IN_P, base.IN_I, 1e-3)
        for name, law in laws.items():
            sim = mp.Simulator(robot)
            sim.run(law, q0, nu0, 0.01)  # compiles (and starts numba's runtime)
            counts = []
            for duration in (0.05, 0.25):
                start = rtsys.get_allocation_stats().alloc
                result = sim.run(law, q0, nu0, duration)
                counts.append(rtsys.get_allocation_stats().alloc - start)
                assert result.metadata["law_mode"] == "compiled", (name, result.metadata)
            out[f"{{label}}/{{name}}"] = (counts[1] - counts[0]) / 200  # per step: 200 more steps
    print(json.dumps(out))
    """
)


def test_the_package_laws_allocate_nothing_per_step_where_numpy_expressions_do() -> None:
    pytest.importorskip("numba")
    if not native.available():
        pytest.skip("the compiled loop is not built")
    script = _COUNT_ALLOCATIONS.format(tests=str(ROOT / "tests"))
    env = {**os.environ, "NUMBA_NRT_STATS": "1"}
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    per_step = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(per_step) == 2 * 6 + 1
    for key, count in per_step.items():
        if key.endswith("numpy-piafc"):
            assert count >= 10, (key, count)  # the reference form allocates at every step
        else:
            assert count == 0, (key, count)


class _JointDamping(mp.Law):
    """tau = -Kv nu into the workspace (a user's allocation-free law)."""

    name = "joint-damping"
    parameters = {"Kv": "actuator"}
    workspace = {"tau": "actuator", "sig": "signals"}
    signal_sizes = {"power": 1}

    def __init__(self, Kv: np.ndarray) -> None:
        self.Kv = Kv
        self.reset()

    def params(self) -> dict[str, Any]:
        return {"Kv": self.Kv}

    @staticmethod
    def step(t, y, mq, ref, x, p):  # type: ignore[no-untyped-def]
        power = 0.0
        for i in range(p.tau.shape[0]):
            p.tau[i] = -p.Kv[i] * y.nu[i]
            power += p.tau[i] * y.nu[i]
        p.sig[0] = power
        return p.tau, x, p.sig


def test_a_users_law_declares_a_workspace_and_both_loops_agree(robot: mp.MobileManipulator) -> None:
    law = _JointDamping(np.full(robot.layout.n, 0.5))
    spec = law.spec_for(robot.layout)
    assert spec.workspace == {"tau": (robot.layout.n,), "sig": (1,)}
    assert spec.n_p == spec.n_params + robot.layout.n + 1
    q0, _ = mp.paper_initial_state(robot)
    nu0 = np.array([1.0, -0.5, 0.2, 0.1])
    runs = [mp.Simulator(robot).run(law, q0, nu0, 0.2, backend=b) for b in ("auto", "python")]
    if law_compile.available() and native.available():
        assert runs[0].metadata["law_mode"] == "compiled"
    for res in runs:
        # The torque of each sample is -Kv times the velocity (ideal sensors) at it: an exact product.
        assert np.array_equal(res.tau, -0.5 * res.nu)
        power = (res.tau * res.nu).sum(axis=1)
        assert np.abs(res.signals["power"][:, 0] - power).max() <= 1e-15 * np.abs(power).max()
    assert np.abs(runs[0].q - runs[1].q).max() <= REL * float(np.abs(runs[0].q).max())


@pytest.mark.parametrize(
    ("workspace", "match"),
    [
        ({"Kv": "actuator"}, r"names \['Kv'\] both a parameter block and a workspace block"),
        ({"tmp": "actuators"}, r"workspace block 'tmp': size 'actuators', expected an integer or one of"),
        ({"tmp": ("actuator", "task", 2)}, r"workspace block 'tmp' has size .*expected a size or a pair"),
        ({"tmp": "state"}, r"workspace block 'tmp' is sized 'state', but the law has no state"),
        ({"tmp": 0}, r"workspace block 'tmp'.*expected an integer >= 1"),
    ],
)
def test_a_bad_workspace_declaration_is_refused_naming_the_block(
    robot: mp.MobileManipulator, workspace: dict[str, Any], match: str
) -> None:
    bad = type("Bad", (_JointDamping,), {"workspace": workspace})
    with pytest.raises(InvalidInputError, match=match):
        bad(np.ones(robot.layout.n)).spec_for(robot.layout)


def test_a_parameter_vector_of_the_wrong_size_is_refused(robot: mp.MobileManipulator) -> None:
    law = _JointDamping(np.ones(robot.layout.n))
    spec = law.spec_for(robot.layout)
    view = param_view(spec, law.param_vector(spec))
    assert view.tau.shape == (robot.layout.n,) and view.sig.shape == (1,)
    with pytest.raises(InvalidInputError, match=rf"p has shape \({spec.n_params},\), expected \({spec.n_p},\)"):
        param_view(spec, np.ones(spec.n_params))
