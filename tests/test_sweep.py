"""The sweep API: the same rows serially, on processes and on Dask; seeded inputs; errors named."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from mm_pin.errors import InvalidInputError, MMPinError
from mm_pin.experiments.sweep import SweepError, SweepTable, grid, item_seeds, monte_carlo, simulate_point, sweep


def noisy_square(params: dict, seed: int) -> dict:
    """Cheap, seeded, and slower for early items (so that processes finish out of order)."""
    x = params["x"]
    time.sleep(0.002 * max(0, 5 - x))
    rng = np.random.default_rng(seed)
    return {"y": x * x + params.get("offset", 0.0), "noise": float(rng.normal()), "big": x > 2, "np": np.float64(x)}


def no_seed(params: dict) -> dict:
    return {"twice": 2 * params["x"]}


def fails_on_three(params: dict, seed: int) -> dict:
    if params["x"] == 3:
        raise ValueError("three is not allowed")
    return {"y": params["x"]}


def returns_array(params: dict, seed: int) -> dict:
    return {"y": np.arange(3)}


def same_rows(a: SweepTable, b: SweepTable) -> bool:
    """Row for row, key for key, the same values (NaN equal to NaN) of the same types."""

    def same(u: object, v: object) -> bool:
        if isinstance(u, float) and isinstance(v, float) and math.isnan(u) and math.isnan(v):
            return True
        return type(u) is type(v) and u == v

    return len(a) == len(b) and all(
        list(r) == list(s) and all(same(r[k], s[k]) for k in r) for r, s in zip(a.rows, b.rows, strict=True)
    )


POINTS = [
    {"controller": "rac-piafc", "duration": 0.4, "settle": 0.2},
    {"controller": "rac", "duration": 0.4, "settle": 0.2, "payload_kg": 1.0, "phase_joint1": 0.7},
    {"controller": "computed-torque", "duration": 0.4, "settle": 0.2, "inertia_error": 0.2},
    {"controller": "rac-piafc", "duration": 0.4, "settle": 0.2, "IN_wheel": 2.4, "limits": False},  # diverges
]


def test_grid_is_the_cartesian_product_last_axis_fastest() -> None:
    g = grid(a=[1, 2], b=np.array([10.0, 20.0]))
    assert g == [{"a": 1, "b": 10.0}, {"a": 1, "b": 20.0}, {"a": 2, "b": 10.0}, {"a": 2, "b": 20.0}]
    assert all(type(p["b"]) is float for p in g)  # NumPy scalars become Python numbers
    with pytest.raises(InvalidInputError, match="empty"):
        grid(a=[])
    with pytest.raises(InvalidInputError, match="list of values"):
        grid(a=3)


def test_monte_carlo_is_reproducible_with_a_seed() -> None:
    spec = {"payload_kg": (0.0, 2.0), "error": ("normal", 0.0, 0.1), "c": ("choice", ["a", "b"]), "k": 5}
    a, b = monte_carlo(20, seed=3, **spec), monte_carlo(20, seed=3, **spec)
    assert a == b
    assert monte_carlo(20, seed=4, **spec) != a
    assert all(0.0 <= s["payload_kg"] < 2.0 and s["k"] == 5 and s["c"] in ("a", "b") for s in a)
    assert monte_carlo(2, seed=0, f=lambda rng: int(rng.integers(10, 20)))[0]["f"] in range(10, 20)
    with pytest.raises(InvalidInputError, match="unknown distribution"):
        monte_carlo(2, x=("poisson", 3))
    with pytest.raises(InvalidInputError, match="n = 0"):
        monte_carlo(0, x=(0, 1))


def test_item_seeds_depend_only_on_the_root_and_the_index() -> None:
    assert item_seeds(7, 5) == item_seeds(7, 5)
    assert item_seeds(7, 5)[:3] == item_seeds(7, 3)
    assert item_seeds(7, 5) != item_seeds(8, 5)


def test_serial_and_two_processes_give_identical_rows_in_input_order() -> None:
    samples = grid(x=[0, 1, 2, 3, 4, 5], offset=[0.0, 0.5])
    serial = sweep(noisy_square, samples, progress=False, seed=11)
    parallel = sweep(noisy_square, samples, workers=2, progress=False, seed=11)
    assert same_rows(serial, parallel)
    assert [r["x"] for r in parallel.rows] == [p["x"] for p in samples]
    assert [r["seed"] for r in serial.rows] == item_seeds(11, len(samples))
    assert serial.rows[3] == {"x": 1, "offset": 0.5, "seed": serial.rows[3]["seed"], "y": 1.5,
                              "noise": serial.rows[3]["noise"], "big": False, "np": 1.0}  # fmt: skip
    assert type(serial.rows[0]["np"]) is float
    # A different root seed changes the seeded output only.
    other = sweep(noisy_square, samples, progress=False, seed=12)
    assert other.column("y").tolist() == serial.column("y").tolist()
    assert other.column("noise").tolist() != serial.column("noise").tolist()


def test_a_function_without_seed_and_a_dict_of_axes() -> None:
    table = sweep(no_seed, {"x": [1, 2, 3]}, progress=False)
    assert table.column("twice").tolist() == [2.0, 4.0, 6.0]


def test_simulate_point_rows_are_identical_serially_and_on_processes() -> None:
    serial = sweep(simulate_point, POINTS, progress=False)
    parallel = sweep(simulate_point, POINTS, workers=2, progress=False)
    assert same_rows(serial, parallel)
    diverged = serial.column("diverged")
    assert diverged.tolist() == [0.0, 0.0, 0.0, 1.0]
    tip = serial.column("tip_error_mean_m")
    assert np.all(np.isfinite(tip[:3])) and math.isnan(tip[3])
    assert serial.rows[3]["t_end_s"] < 0.1
    assert all(isinstance(v, bool | int | float | str) for row in serial.rows for v in row.values())


def test_simulate_point_matches_run_one() -> None:
    from mm_pin.disturbances import Vibration
    from mm_pin.experiments.compare import run_one
    from mm_pin.experiments.scenarios import Scenario
    from mm_pin.model.robot import MobileManipulator

    row = simulate_point({"duration": 0.4, "settle": 0.2})
    ref = run_one(MobileManipulator.from_urdf(), "rac-piafc", Scenario("vibration", Vibration.paper(), 0.4, settle=0.2))
    assert row["tip_error_mean_m"] == ref.metrics.tip_error_mean_m
    assert row["peak_torque_Nm"] == ref.metrics.peak_torque_Nm
    with pytest.raises(InvalidInputError, match="unknown parameter"):
        simulate_point({"IN_wheels": 0.3})


@pytest.mark.parametrize("workers", [1, 2], ids=["serial", "processes"])
def test_an_error_in_fn_is_reraised_naming_the_parameters(workers: int) -> None:
    with pytest.raises(SweepError) as info:
        sweep(fails_on_three, grid(x=[1, 2, 3, 4]), workers=workers, progress=False)
    err = info.value
    assert isinstance(err, MMPinError)
    assert err.index == 2 and err.params == {"x": 3}
    assert "{'x': 3}" in str(err) and "ValueError: three is not allowed" in str(err)
    assert "fails_on_three" in err.remote_traceback
    assert isinstance(err.__cause__, ValueError)


def test_bad_outputs_and_inputs_are_reported() -> None:
    with pytest.raises(SweepError, match="values must be numbers"):
        sweep(returns_array, [{"x": 1}], progress=False)
    with pytest.raises(InvalidInputError, match="workers"):
        sweep(no_seed, [{"x": 1}], workers=0)
    with pytest.raises(InvalidInputError, match="no items"):
        sweep(no_seed, [])
    with pytest.raises(InvalidInputError, match="expected a dict"):
        sweep(no_seed, [1, 2])
    with pytest.raises(InvalidInputError, match="cannot be pickled"):
        sweep(lambda p, s: {"y": 1}, [{"x": 1}], workers=2, progress=False)


def test_sweep_table_outputs() -> None:
    table = SweepTable(({"a": 1, "b": 0.5, "ok": True, "s": "x"}, {"a": 2, "b": float("nan"), "ok": False}))
    assert table.columns == ("a", "b", "ok", "s")
    assert table.column("b")[0] == 0.5 and math.isnan(table.column("b")[1])
    assert table.column("ok").tolist() == [1.0, 0.0]
    assert table.column("s").tolist() == ["x", None]
    assert json.loads(table.to_json()) == [{"a": 1, "b": 0.5, "ok": True, "s": "x"}, {"a": 2, "b": None, "ok": False}]
    md = table.to_markdown(["a", "b", "ok"])
    assert md.splitlines()[2] == "| 1 | 0.5 | yes |" and md.splitlines()[3] == "| 2 | — | no |"
    with pytest.raises(InvalidInputError, match="no column"):
        table.column("zz")
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pandas"):
            table.to_pandas()
    else:
        assert list(table.to_pandas().columns) == ["a", "b", "ok", "s"]


# --------------------------------------------------------------------------- Dask
@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip(
        "distributed", reason="dask.distributed is not installed (pip install 'mm_pin[dask]')"
    )
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None, silence_logs=40
    )
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_dask_local_cluster_gives_identical_rows(dask_client) -> None:
    samples = grid(x=[0, 1, 2, 3, 4, 5], offset=[0.0, 0.5])
    serial = sweep(noisy_square, samples, progress=False, seed=11)
    on_dask = sweep(noisy_square, samples, scheduler=dask_client, progress=False, seed=11)
    assert same_rows(on_dask, serial)
    sims = sweep(simulate_point, POINTS, scheduler=dask_client, progress=False)
    assert same_rows(sims, sweep(simulate_point, POINTS, progress=False))


def test_dask_by_scheduler_address(dask_client) -> None:
    address = dask_client.scheduler.address
    table = sweep(no_seed, {"x": [1, 2]}, scheduler=address, progress=False)
    assert table.column("twice").tolist() == [2.0, 4.0]


def test_dask_error_is_reraised_naming_the_parameters(dask_client) -> None:
    with pytest.raises(SweepError, match=r"\{'x': 3\}") as info:
        sweep(fails_on_three, grid(x=[1, 2, 3]), scheduler=dask_client, progress=False)
    assert info.value.index == 2


# --------------------------------------------------------------------------- the analysis scripts
@pytest.mark.parametrize("script", ["in_sweep.py", "monte_carlo.py"])
def test_analysis_sweep_scripts_run_in_quick_mode(script: str, tmp_path) -> None:
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run(
        [sys.executable, str(root / "analysis" / script), "--quick", "--workers", "2", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=root,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    stem = script.removesuffix(".py")
    for suffix in (".md", ".json", ".png"):
        assert (tmp_path / f"{stem}{suffix}").stat().st_size > 0
    assert json.loads((tmp_path / f"{stem}.json").read_text())["rows"]


def _square(params: dict) -> dict:
    return {"y": float(params["x"]) ** 2}


def test_timed_sweep_measures_the_speedup_on_identical_rows() -> None:
    from mm_pin.experiments.sweep import timed_sweep

    timing = timed_sweep(_square, grid(x=[1, 2, 3, 4]), 2, speedup=True)
    assert [r["y"] for r in timing.table.rows] == [1.0, 4.0, 9.0, 16.0]
    assert timing.wall_1_worker_s is not None and timing.speedup == timing.wall_1_worker_s / timing.wall_s
    assert timed_sweep(_square, grid(x=[1]), 1).speedup is None
