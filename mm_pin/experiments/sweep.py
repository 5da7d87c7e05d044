"""Parameter sweeps: one function over a grid or a list of samples, on one core, many, or a cluster.

:func:`sweep` evaluates ``fn(params, seed)`` for every parameter dict of a grid (the
cartesian product of :func:`grid`) or a list of samples (:func:`monte_carlo`, or any list
of dicts) and returns a :class:`SweepTable`, one row per input, **in the order of the
inputs**, whatever executor ran them:

* ``workers=1`` (default): serially, in this process;
* ``workers=k``: on a :class:`concurrent.futures.ProcessPoolExecutor` of k processes;
* ``scheduler=ADDRESS`` or ``scheduler=client``: on Dask (``dask.distributed``, the
  ``dask`` extra), through a :class:`distributed.Client` connected to that scheduler,
  or the client given (e.g. on a :class:`distributed.LocalCluster`).

The call is the same; only the executor changes. Each item gets its own seed, derived
from ``seed`` and its index only (``numpy.random.SeedSequence(seed).spawn``), so a
seeded function gives the same rows serially, on processes and on Dask. An exception
inside ``fn`` stops the sweep and is re-raised as :class:`SweepError`, which names the
item's index and parameters (and carries the worker's traceback).

``fn`` must be picklable for processes (a module-level function; Dask also takes
lambdas and closures) and return a mapping of names to numbers (bools, ints, floats;
strings and None are kept as they are). :func:`simulate_point` is a ready one: it runs
the paper's scenario with the parameters of a point (IN per actuator group, payload,
inertia error, vibration phases) and returns the run's metrics.

Example::

    from mm_pin.experiments.sweep import grid, simulate_point, sweep

    table = sweep(simulate_point, grid(IN_wheel=[0.2, 0.3, 0.4], duration=[6.0]), workers=2)
    print(table.to_markdown(["IN_wheel", "diverged", "tip_error_mean_m"]))
"""

from __future__ import annotations

import inspect
import itertools
import json
import math
import multiprocessing
import os
import pickle
import re
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from dataclasses import dataclass, fields
from typing import Any, NoReturn

import numpy as np

from mm_pin.errors import InvalidInputError, MMPinError

__all__ = [
    "SweepError",
    "SweepTable",
    "grid",
    "monte_carlo",
    "simulate_point",
    "sweep",
]

#: What ``fn`` may return per key.
Scalar = bool | int | float | str | None
#: A sweep function: parameters (and a per-item seed) to named numbers.
SweepFn = Callable[..., Mapping[str, Any]]


class SweepError(MMPinError, RuntimeError):
    """An item of a sweep failed; the message names its index and parameters.

    Attributes
    ----------
    index : int
        Position of the failing item in the inputs.
    params : dict
        Its parameters.
    cause : str
        ``"ExceptionType: message"`` of the original exception.
    remote_traceback : str
        The traceback where ``fn`` raised (in a worker process, when it ran in one).
    """

    def __init__(self, message: str, *, index: int, params: Mapping[str, Any], cause: str, remote_traceback: str):
        super().__init__(message)
        self.index = index
        self.params = dict(params)
        self.cause = cause
        self.remote_traceback = remote_traceback

    def __reduce__(self) -> tuple[Any, ...]:  # picklable, like the package's other errors
        return (_rebuild_sweep_error, (str(self), self.index, self.params, self.cause, self.remote_traceback))


def _rebuild_sweep_error(message: str, index: int, params: dict[str, Any], cause: str, tb: str) -> SweepError:
    return SweepError(message, index=index, params=params, cause=cause, remote_traceback=tb)


# --------------------------------------------------------------------------- inputs
def grid(**axes: Iterable[Any]) -> list[dict[str, Any]]:
    """The cartesian product of named axes, as a list of parameter dicts.

    The last axis varies fastest: ``grid(a=[1, 2], b=[10, 20])`` is
    ``[{a: 1, b: 10}, {a: 1, b: 20}, {a: 2, b: 10}, {a: 2, b: 20}]``.
    """
    if not axes:
        raise InvalidInputError("grid() needs at least one axis, e.g. grid(IN_wheel=[0.2, 0.3])")
    names = list(axes)
    values = []
    for name in names:
        axis = axes[name]
        if isinstance(axis, str | bytes) or not isinstance(axis, Iterable):
            raise InvalidInputError(f"grid axis {name!r} must be a list of values, got {axis!r}")
        items = [_plain(v) for v in axis]
        if not items:
            raise InvalidInputError(f"grid axis {name!r} is empty")
        values.append(items)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*values)]


def monte_carlo(n: int, seed: int = 0, **distributions: Any) -> list[dict[str, Any]]:
    """``n`` reproducible random parameter dicts.

    Each keyword is a parameter and its distribution:

    * ``(low, high)``: uniform on [low, high);
    * ``("normal", mean, std)``, ``("uniform", low, high)``, ``("choice", [v1, v2, ...])``;
    * a callable ``f(rng) -> value`` with a :class:`numpy.random.Generator`;
    * any other value: that constant.

    The draws depend only on ``seed``, ``n`` and the keywords (in their order): the same
    call gives the same samples, on any machine with the same NumPy.
    """
    if not isinstance(n, int | np.integer) or isinstance(n, bool) or n < 1:
        raise InvalidInputError(f"monte_carlo: n = {n!r}, expected an integer >= 1")
    if not distributions:
        raise InvalidInputError("monte_carlo() needs at least one parameter, e.g. payload_kg=(0.0, 2.0)")
    rng = np.random.default_rng(_check_seed(seed))
    columns: dict[str, list[Any]] = {}
    for name, spec in distributions.items():
        columns[name] = [_plain(v) for v in _draw(name, spec, rng, int(n))]
    return [{name: columns[name][i] for name in columns} for i in range(int(n))]


def _draw(name: str, spec: Any, rng: np.random.Generator, n: int) -> list[Any]:
    if callable(spec):
        return [spec(rng) for _ in range(n)]
    if isinstance(spec, tuple) and spec and isinstance(spec[0], str):
        kind, *args = spec
        try:
            if kind == "uniform" and len(args) == 2:
                return list(rng.uniform(float(args[0]), float(args[1]), n))
            if kind == "normal" and len(args) == 2:
                return list(rng.normal(float(args[0]), float(args[1]), n))
            if kind == "choice" and len(args) == 1 and len(args[0]) > 0:
                options = list(args[0])
                return [options[i] for i in rng.integers(0, len(options), n)]
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"monte_carlo: bad distribution {spec!r} for {name!r}: {exc}") from exc
        raise InvalidInputError(
            f"monte_carlo: unknown distribution {spec!r} for {name!r}; use ('uniform', lo, hi), "
            "('normal', mean, std), ('choice', [values]), (lo, hi), a callable or a constant"
        )
    if isinstance(spec, tuple) and len(spec) == 2:
        lo, hi = float(spec[0]), float(spec[1])
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise InvalidInputError(f"monte_carlo: range {spec!r} for {name!r} must be finite with low <= high")
        return list(rng.uniform(lo, hi, n))
    return [spec] * n


def _plain(value: Any) -> Any:
    """NumPy scalars as Python numbers (so that rows print, compare and serialise plainly)."""
    if isinstance(value, np.generic):
        return value.item()
    return value


def _check_seed(seed: Any) -> int:
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool) or seed < 0:
        raise InvalidInputError(f"seed = {seed!r}, expected an integer >= 0")
    return int(seed)


def item_seeds(seed: int, n: int) -> list[int]:
    """The per-item seeds of a sweep of ``n`` items: 32-bit integers from ``SeedSequence(seed).spawn(n)``."""
    children = np.random.SeedSequence(_check_seed(seed)).spawn(n)
    return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in children]


# --------------------------------------------------------------------------- the table
@dataclass(frozen=True)
class SweepTable:
    """The rows of a sweep, in the order of its inputs.

    Attributes
    ----------
    rows : tuple of dict
        One dict per input: its parameters, ``seed`` (the item's seed, unless a
        parameter is called so) and what ``fn`` returned.
    """

    rows: tuple[dict[str, Any], ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "rows", tuple(dict(r) for r in self.rows))

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def columns(self) -> tuple[str, ...]:
        """Every key of the rows, in order of first appearance."""
        seen: dict[str, None] = {}
        for row in self.rows:
            for key in row:
                seen.setdefault(key, None)
        return tuple(seen)

    def column(self, name: str) -> np.ndarray:
        """One column as an array (float for numbers and bools, NaN where a row lacks it or has None).

        Columns of strings come back as an object array.
        """
        if name not in self.columns:
            raise InvalidInputError(f"no column {name!r}; columns are {list(self.columns)}")
        values = [row.get(name) for row in self.rows]
        if all(v is None or isinstance(v, bool | int | float | np.number | np.bool_) for v in values):
            return np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)
        return np.array(values, dtype=object)

    def records(self) -> list[dict[str, Any]]:
        """The rows as JSON-ready dicts (non-finite floats as None)."""
        return [{k: _json_value(v) for k, v in row.items()} for row in self.rows]

    def to_json(self) -> str:
        """The rows as a JSON array of objects (NaN and infinities as null)."""
        return json.dumps(self.records())

    def to_markdown(self, columns: Sequence[str] | None = None, floatfmt: str = ".4g") -> str:
        """A Markdown table of ``columns`` (default: all), floats formatted with ``floatfmt``."""
        cols = list(self.columns if columns is None else columns)
        unknown = [c for c in cols if c not in self.columns]
        if unknown:
            raise InvalidInputError(f"unknown column(s) {unknown}; columns are {list(self.columns)}")

        def cell(v: Any) -> str:
            if v is None:
                return ""
            if isinstance(v, bool | np.bool_):
                return "yes" if v else "no"
            if isinstance(v, float | np.floating):
                return "—" if not math.isfinite(v) else format(float(v), floatfmt)
            return str(v)

        lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        lines += ["| " + " | ".join(cell(row.get(c)) for c in cols) + " |" for row in self.rows]
        return "\n".join(lines)

    def to_pandas(self) -> Any:
        """The rows as a :class:`pandas.DataFrame` (needs pandas, which mm_pin does not require)."""
        try:
            import pandas as pd
        except ImportError as exc:
            raise ImportError("SweepTable.to_pandas() needs pandas: pip install pandas") from exc
        return pd.DataFrame(list(self.rows), columns=list(self.columns))


def _json_value(v: Any) -> Any:
    v = _plain(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


# --------------------------------------------------------------------------- running
@dataclass(frozen=True)
class _Failure:
    """What a worker sends back when ``fn`` raised (always picklable)."""

    cause: str
    traceback: str
    exception: bytes | None  # the pickled exception, when it pickles


def _call(fn: SweepFn, params: dict[str, Any], seed: int, with_seed: bool) -> Mapping[str, Any] | _Failure:
    """Run one item; never raises (a failure comes back as a value, the same on every executor)."""
    try:
        return fn(params, seed) if with_seed else fn(params)
    except Exception as exc:
        try:
            blob: bytes | None = pickle.dumps(exc)
        except Exception:
            blob = None
        return _Failure(f"{type(exc).__name__}: {exc}", traceback.format_exc(), blob)


def _call_item(fn: SweepFn, params: dict[str, Any], seed: int, with_seed: bool) -> dict[str, Any] | _Failure:
    """:func:`_call`, with the output checked and made plain (in the worker, so that it travels small)."""
    out = _call(fn, params, seed, with_seed)
    if isinstance(out, _Failure):
        return out
    if not isinstance(out, Mapping):
        return _Failure(f"TypeError: fn returned {type(out).__name__}, expected a dict of numbers", "", None)
    clean: dict[str, Any] = {}
    for key, value in out.items():
        value = _plain(value)
        if not isinstance(key, str) or not (value is None or isinstance(value, bool | int | float | str)):
            return _Failure(
                f"TypeError: fn returned {key!r}: {type(value).__name__}; values must be numbers, bools, "
                "strings or None",
                "",
                None,
            )
        clean[key] = value
    return clean


def _accepts_seed(fn: SweepFn) -> bool:
    """True when ``fn(params, seed)`` binds (else ``fn(params)`` is called)."""
    try:
        signature = inspect.signature(fn)
    except (TypeError, ValueError):
        return True
    try:
        signature.bind({}, 0)
    except TypeError:
        return False
    return True


def _default_context() -> multiprocessing.context.BaseContext:
    # fork where the platform has it: workers start in milliseconds and inherit the
    # imported modules (numpy, pinocchio, mm_pin); spawn elsewhere.
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def _progress(total: int, enabled: bool, desc: str) -> Any:
    from tqdm.auto import tqdm

    stream = sys.stderr
    silent = not enabled or not (hasattr(stream, "isatty") and stream.isatty())
    return tqdm(total=total, desc=desc, disable=silent, file=stream, leave=False)


def sweep(
    fn: SweepFn,
    grid_or_samples: Mapping[str, Iterable[Any]] | Iterable[Mapping[str, Any]],
    workers: int = 1,
    scheduler: Any = None,
    progress: bool = True,
    seed: int = 0,
    *,
    mp_context: str | multiprocessing.context.BaseContext | None = None,
) -> SweepTable:
    """Evaluate ``fn`` on every parameter dict and tabulate the results.

    Parameters
    ----------
    fn : callable
        ``fn(params, seed) -> dict`` (or ``fn(params)``): a parameter dict and the item's
        seed in, a mapping of names to numbers out. Picklable for ``workers > 1``.
    grid_or_samples : dict of list, or list of dict
        A dict of axes (their cartesian product, as :func:`grid`) or the parameter
        dicts themselves (e.g. :func:`monte_carlo`).
    workers : int
        Local worker processes; 1 runs serially in this process.
    scheduler : str or distributed.Client, optional
        Run on Dask instead: a scheduler address (``"tcp://host:8786"``; a client is
        opened and closed here) or a connected client. ``workers`` is then ignored.
    progress : bool
        Show a tqdm progress bar on stderr (only when it is a terminal).
    seed : int
        Root of the per-item seeds (:func:`item_seeds`).
    mp_context : str or multiprocessing context, optional
        Start method of the worker processes (default: ``fork`` where available).

    Returns
    -------
    SweepTable
        One row per input, in input order: the parameters, ``seed`` and fn's outputs.

    Raises
    ------
    SweepError
        ``fn`` raised (or returned something other than a dict of numbers) on an item.
    InvalidInputError
        Bad inputs (no items, workers < 1, outputs that shadow parameters, ...).
    """
    items = _items(grid_or_samples)
    root = _check_seed(seed)
    if not isinstance(workers, int | np.integer) or isinstance(workers, bool) or workers < 1:
        raise InvalidInputError(f"workers = {workers!r}, expected an integer >= 1")
    seeds = item_seeds(root, len(items))
    with_seed = _accepts_seed(fn)
    if scheduler is not None:
        outputs = _run_dask(fn, items, seeds, with_seed, scheduler, progress)
    elif workers == 1:
        outputs = _run_serial(fn, items, seeds, with_seed, progress)
    else:
        outputs = _run_processes(fn, items, seeds, with_seed, int(workers), progress, mp_context)
    rows = []
    for params, item_seed, out in zip(items, seeds, outputs, strict=True):
        clash = sorted(set(out) & set(params))
        if clash:
            raise InvalidInputError(f"fn returned {clash}, which are also parameter names; rename them")
        row = dict(params)
        if "seed" not in params and "seed" not in out:
            row["seed"] = item_seed
        row.update(out)
        rows.append(row)
    return SweepTable(tuple(rows))


def _items(grid_or_samples: Any) -> list[dict[str, Any]]:
    if isinstance(grid_or_samples, Mapping):
        return grid(**grid_or_samples)
    if isinstance(grid_or_samples, str | bytes) or not isinstance(grid_or_samples, Iterable):
        raise InvalidInputError(
            f"expected a dict of axes or a list of parameter dicts, got {type(grid_or_samples).__name__}"
        )
    items = []
    for i, item in enumerate(grid_or_samples):
        if not isinstance(item, Mapping) or not all(isinstance(k, str) for k in item):
            raise InvalidInputError(f"sample {i} is {item!r}, expected a dict of parameter names to values")
        items.append({k: _plain(v) for k, v in item.items()})
    if not items:
        raise InvalidInputError("the sweep has no items")
    return items


def _raise_failure(index: int, params: Mapping[str, Any], failure: _Failure) -> NoReturn:
    cause: BaseException | None = None
    if failure.exception is not None:
        try:
            cause = pickle.loads(failure.exception)
        except Exception:
            cause = None
    message = f"sweep item {index} with parameters {dict(params)!r} failed: {failure.cause}"
    if failure.traceback:
        message += "\n--- traceback in the worker ---\n" + failure.traceback.rstrip()
    raise SweepError(
        message, index=index, params=params, cause=failure.cause, remote_traceback=failure.traceback
    ) from cause


def _run_serial(
    fn: SweepFn, items: list[dict[str, Any]], seeds: list[int], with_seed: bool, progress: bool
) -> list[dict[str, Any]]:
    outputs = []
    with _progress(len(items), progress, "sweep") as bar:
        for i, (params, item_seed) in enumerate(zip(items, seeds, strict=True)):
            out = _call_item(fn, params, item_seed, with_seed)
            if isinstance(out, _Failure):
                _raise_failure(i, params, out)
            outputs.append(out)
            bar.update(1)
    return outputs


def _run_processes(
    fn: SweepFn,
    items: list[dict[str, Any]],
    seeds: list[int],
    with_seed: bool,
    workers: int,
    progress: bool,
    mp_context: str | multiprocessing.context.BaseContext | None,
) -> list[dict[str, Any]]:
    if mp_context is None:
        context = _default_context()
    elif isinstance(mp_context, str):
        context = multiprocessing.get_context(mp_context)
    else:
        context = mp_context
    try:
        pickle.dumps(fn)
    except Exception as exc:
        raise InvalidInputError(
            f"fn {fn!r} cannot be pickled for worker processes ({type(exc).__name__}: {exc}); "
            "use a module-level function (or workers=1, or Dask)"
        ) from exc
    results: list[dict[str, Any] | None] = [None] * len(items)
    # The pool is started (and its workers forked) before the progress bar's thread exists.
    with ProcessPoolExecutor(max_workers=min(workers, len(items)), mp_context=context) as pool:
        futures = {
            pool.submit(_call_item, fn, params, item_seed, with_seed): i
            for i, (params, item_seed) in enumerate(zip(items, seeds, strict=True))
        }
        pending = set(futures)
        with _progress(len(items), progress, f"sweep ({workers} processes)") as bar:
            while pending:
                done, pending = wait(pending, return_when=FIRST_EXCEPTION, timeout=0.5)
                for future in done:
                    i = futures[future]
                    out = future.result()  # a pool failure (a worker killed) raises here
                    if isinstance(out, _Failure):
                        pool.shutdown(wait=False, cancel_futures=True)
                        _raise_failure(i, items[i], out)
                    results[i] = out
                    bar.update(1)
    return results  # type: ignore[return-value]


def _run_dask(
    fn: SweepFn, items: list[dict[str, Any]], seeds: list[int], with_seed: bool, scheduler: Any, progress: bool
) -> list[dict[str, Any]]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:
        raise ImportError("sweep(scheduler=...) needs Dask: pip install 'mm_pin[dask]'") from exc
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        futures = client.map(_call_item, [fn] * len(items), items, seeds, [with_seed] * len(items), pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        results: list[dict[str, Any] | None] = [None] * len(items)
        with _progress(len(items), progress, "sweep (dask)") as bar:
            for future in as_completed(futures):
                i = index[future.key]
                out = future.result()
                if isinstance(out, _Failure):
                    client.cancel(futures)
                    _raise_failure(i, items[i], out)
                results[i] = out
                bar.update(1)
    finally:
        if own:
            client.close()
    return results  # type: ignore[return-value]


# --------------------------------------------------------------------------- a ready template
_LOCAL = threading.local()  # per thread: Dask's threaded workers must not share a robot's Pinocchio data

#: Parameters :func:`simulate_point` understands, with their defaults (and, for a robot of more arm
#: joints, ``IN_joint<k>``, ``IN_joint<k>_scale`` and ``phase_joint<k>`` for each of its joints k).
POINT_DEFAULTS: dict[str, Any] = {
    "urdf": None,
    "controller": "rac-piafc",
    "disturbance": "vibration",
    "gains": None,
    "duration": 15.0,
    "settle": 5.0,
    "dt": 1e-3,
    "Ts": 1e-3,
    "IN_wheel": None,
    "IN_joint1": None,
    "IN_joint2": None,
    "IN_wheel_scale": 1.0,
    "IN_joint1_scale": 1.0,
    "IN_joint2_scale": 1.0,
    "payload_kg": 0.0,
    "inertia_error": 0.0,
    "phase_wheel_left": 0.0,
    "phase_wheel_right": 0.0,
    "phase_joint1": 0.0,
    "phase_joint2": 0.0,
    "limits": True,
}


def _robot(urdf: str | None = None) -> Any:
    """The robot of a URDF file (the packaged one for None), loaded once per thread and path."""
    from mm_pin.model.robot import MobileManipulator

    robots = getattr(_LOCAL, "robots", None)
    if robots is None:
        robots = _LOCAL.robots = {}
    robot = robots.get(urdf)
    if robot is None:
        robot = robots[urdf] = MobileManipulator.from_urdf(urdf)
    return robot


_JOINT_KEY = re.compile(r"(IN_joint(\d+)(_scale)?|phase_joint(\d+))$")


def simulate_point(params: Mapping[str, Any], seed: int = 0) -> dict[str, Any]:
    """One run of the paper's task with the parameters of a sweep point; its metrics as plain numbers.

    Parameters (all optional; :data:`POINT_DEFAULTS`):

    * ``urdf``: the robot's URDF file (default: the packaged robot);
    * ``controller``: a name of :data:`mm_pin.experiments.scenarios.CONTROLLERS` (``"rac-piafc"``), or a
      user's law as ``"path/to/file.py:Name"`` or ``"package.module:Name"``;
    * ``disturbance``: ``"none"``, ``"vibration"`` or ``"impact"`` (the paper's, carried by kind to
      another robot's actuators);
    * ``gains``: base gain set, ``"tuned"``, ``"paper"`` or ``"default"`` (default: the tuned ones
      where they fit the robot, :meth:`GainSet.for_robot` otherwise);
    * ``duration``, ``settle``, ``dt``, ``Ts`` in [s];
    * ``IN_wheel``, ``IN_joint1``, ``IN_joint2``, ...: the fixed inertia of an actuator group
      in [kg m^2] (both wheels share ``IN_wheel``; one key per arm joint), replacing the
      base's IN and IN_P; ``IN_<group>_scale``: a factor on it instead;
    * ``payload_kg``: mass at the tip of the plant (the controllers keep the nominal model);
    * ``inertia_error``: relative error e of the controller's inertia, ``(1 + e)`` times
      IN and IN_P for the RAC family and ``inertia_scale = 1 + e`` for computed torque
      (every inertia of its model wrong by e);
    * ``phase_wheel_left``, ``phase_wheel_right``, ``phase_joint<k>``: phase shift in [rad] of the
      vibration on that actuator;
    * ``limits``: the drives' limits (default True, :mod:`mm_pin.model.actuators`); False for the
      paper's unlimited runs (stability studies compared with linear models use that).

    ``seed`` seeds the sensors' noise (ideal sensors here: unused, kept for the sweep
    signature). Returns the fields of :class:`mm_pin.experiments.metrics.RunMetrics` that are
    numbers (errors in [m], NaN when diverged), ``diverged`` and ``slip`` as bools, and
    ``t_end_s``, the last simulated time.
    """
    from mm_pin.disturbances import Impact, NoDisturbance, Vibration
    from mm_pin.experiments.compare import run_one, scenario_gains
    from mm_pin.experiments.config import GAIN_SET_NAMES
    from mm_pin.experiments.scenarios import (
        GAIN_SETS,
        GainSet,
        Scenario,
        default_gains,
        make_controller,
        task_reference,
    )
    from mm_pin.laws import ComputedTorque, Controller

    unknown = sorted(k for k in set(params) - set(POINT_DEFAULTS) if not _JOINT_KEY.match(k))
    if unknown:
        raise InvalidInputError(f"simulate_point: unknown parameter(s) {unknown}; known: {sorted(POINT_DEFAULTS)}")
    p = {**POINT_DEFAULTS, **params}
    robot = _robot(p["urdf"])
    layout = robot.layout
    joints = [f"joint{k + 1}" for k in range(layout.n_arm)]
    beyond = sorted(k for k in params if _JOINT_KEY.match(k) and k.split("_")[1] not in joints)
    if beyond:
        raise InvalidInputError(f"simulate_point: parameter(s) {beyond} name arm joints the robot lacks ({joints})")
    if p["gains"] is not None and p["gains"] not in GAIN_SET_NAMES:
        raise InvalidInputError(f"simulate_point: gains = {p['gains']!r}, choose from {sorted(GAIN_SET_NAMES)}")
    if p["gains"] is None:
        base: GainSet = default_gains(robot)
    else:
        base = GainSet.for_robot(robot) if p["gains"] == "default" else GAIN_SETS[p["gains"]]
    base.check(layout)
    error = float(p["inertia_error"])
    if not error > -1.0:
        raise InvalidInputError(f"simulate_point: inertia_error = {error}, expected > -1")
    scale = np.ones(layout.n)
    IN, IN_P = np.array(base.IN, dtype=float), np.array(base.IN_P, dtype=float)
    groups = [("wheel", [0, 1])] + [(name, [2 + k]) for k, name in enumerate(joints)]
    for group, idx in groups:
        absolute = p.get(f"IN_{group}")
        if absolute is not None:
            IN[idx] = IN_P[idx] = float(absolute)
        scale[idx] = float(p.get(f"IN_{group}_scale", 1.0))
    scale = scale * (1.0 + error)
    gains = GainSet(rac=base.rac, IN=IN * scale, IN_P=IN_P * scale, IN_I=base.IN_I, name=f"{base.name} (sweep)")
    if not isinstance(p["limits"], bool | np.bool_):
        raise InvalidInputError(f"simulate_point: limits = {p['limits']!r}, expected True or False")
    phases = [float(p.get(f"phase_{a}", 0.0)) for a in ("wheel_left", "wheel_right", *joints)]
    vibration = Vibration.paper().for_layout(layout)
    disturbances = {
        "none": NoDisturbance(layout.n),
        "vibration": Vibration(vibration.amplitude, vibration.omega, vibration.phase + np.array(phases)),
        "impact": Impact.paper().for_layout(layout),
    }
    if p["disturbance"] not in disturbances:
        raise InvalidInputError(
            f"simulate_point: disturbance = {p['disturbance']!r}, choose from {sorted(disturbances)}"
        )
    scenario = Scenario(
        str(p["disturbance"]),
        disturbances[p["disturbance"]],
        duration=float(p["duration"]),
        dt=float(p["dt"]),
        Ts=float(p["Ts"]),
        payload_kg=float(p["payload_kg"]),
        settle=float(p["settle"]),
        limits=bool(p["limits"]),
    )
    gains = scenario_gains(gains, robot, scenario)
    reference = task_reference(robot)
    name = str(p["controller"])
    controller: Controller
    if name in ("computed-torque", "computed-torque-120") and error != 0.0:
        nominal = 1.2 if name == "computed-torque-120" else 1.0
        controller = ComputedTorque(
            robot, reference, gains.rac, inertia_scale=nominal * (1.0 + error), torque_limit=gains.torque_limit
        )
        controller.name = name
    else:
        controller = make_controller(name, robot, reference, gains, scenario.Ts)
    outcome = run_one(robot, controller, scenario, gains=gains, reference=reference)
    metrics, result = outcome.metrics, outcome.result
    out: dict[str, Any] = {}
    for key, value in ((f.name, getattr(metrics, f.name)) for f in fields(metrics)):
        if isinstance(value, bool | np.bool_):
            out[key] = bool(value)
        elif isinstance(value, int | float | np.number):
            out[key] = float(value)
    out["t_end_s"] = float(result.t[-1]) if len(result) else 0.0
    return out


def default_workers() -> int:
    """The number of CPUs this process may use (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class TimedSweep:
    """A sweep with its wall time, and, if asked, the 1-worker reference and the speed-up.

    Attributes
    ----------
    table : SweepTable
        The rows (from the ``workers`` run).
    wall_s : float
        Wall time of that run in [s].
    workers : int
        Worker processes used.
    wall_1_worker_s : float or None
        Wall time of the same sweep on 1 worker, when measured.
    """

    table: SweepTable
    wall_s: float
    workers: int
    wall_1_worker_s: float | None = None

    @property
    def speedup(self) -> float | None:
        """``wall_1_worker_s / wall_s`` when the 1-worker run was measured."""
        return None if self.wall_1_worker_s is None else self.wall_1_worker_s / self.wall_s


def timed_sweep(
    fn: Callable[..., Mapping[str, Any]], items: Sequence[Mapping[str, Any]], workers: int, *, speedup: bool = False
) -> TimedSweep:
    """Run :func:`sweep` on ``workers`` processes and time it; with ``speedup``, also on 1.

    Raises
    ------
    MMPinError
        The two runs' rows differ (they must be identical on every executor).
    """
    t0 = time.perf_counter()
    table = sweep(fn, list(items), workers=workers)
    wall = time.perf_counter() - t0
    if not speedup:
        return TimedSweep(table, wall, workers)
    t0 = time.perf_counter()
    serial = sweep(fn, list(items), workers=1)
    wall_1 = time.perf_counter() - t0
    if serial.to_json() != table.to_json():
        raise MMPinError("the 1-worker and the parallel sweeps gave different rows")
    return TimedSweep(table, wall, workers, wall_1)
