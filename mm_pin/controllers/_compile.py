"""A law's step compiled by numba, as a C function pointer for the compiled loop.

The same Python source the loops run as plain Python (:mod:`mm_pin.controllers.law`) is
compiled with ``numba.njit(cache=True, nogil=True)`` and wrapped in a ``numba.cfunc``
adapter of the loop's C ABI::

    int32 law(float64 t, float64* y, float64* mq, float64* ref, float64* x, int64 n_x,
              float64* p, int64 n_p, float64* tau_out, float64* x_next_out, float64* sig_out,
              int64 n_sig)

which returns 0, or 1 when the step's outputs do not have the declared sizes. No
``fastmath``: the compiled and plain forms must agree to round-off. The step is compiled
once per process and kept (the njit's machine code is cached on disk by numba, keyed by
the step's file; the small adapter is rebuilt per process, about 0.3 s). numba's disk
cache does not see changes to helpers in *other* files; :func:`clear_cache` drops it.

numba is optional: without it every law runs as plain Python (:func:`available`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

from mm_pin.controllers.law import StepFunction, jitable_helpers
from mm_pin.errors import InvalidInputError

numba: Any
try:  # pragma: no cover - depends on the environment
    import numba

    _NUMBA_ERROR = ""
except ImportError as exc:  # pragma: no cover
    numba = None
    _NUMBA_ERROR = f"numba is not installed ({exc})"

_REGISTERED: set[int] = set()
_COMPILED: dict[StepFunction, CompiledStep | str] = {}


def available() -> bool:
    """True when numba is importable."""
    return numba is not None


def unavailable_reason() -> str:
    return _NUMBA_ERROR


@dataclass(frozen=True)
class CompiledStep:
    """A compiled step: the njit dispatcher, the cfunc adapter (kept alive) and its address."""

    jitted: Any
    adapter: Any
    address: int


def _register_helpers() -> None:
    from numba.extending import register_jitable

    for fn in jitable_helpers():
        if id(fn) not in _REGISTERED:
            register_jitable(fn)
            _REGISTERED.add(id(fn))


def _build(step: StepFunction) -> CompiledStep:
    from numba import carray, cfunc, njit, types

    _register_helpers()
    f64p = types.CPointer(types.float64)
    signature = types.int32(
        types.float64, f64p, f64p, f64p, f64p, types.int64, f64p, types.int64, f64p, f64p, f64p, types.int64
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", numba.NumbaWarning)  # a step that cannot be cached still compiles
        jitted = njit(cache=True, nogil=True)(step)

        def adapter(t, y, mq, ref, x, n_x, p, n_p, tau_out, x_next_out, sig_out, n_sig):
            tau, x_next, sig = jitted(
                t,
                carray(y, (19,)),
                carray(mq, (50,)),
                carray(ref, (15,)),
                carray(x, (n_x,)),
                carray(p, (n_p,)),
            )
            if tau.shape[0] != 4 or x_next.shape[0] != n_x or sig.shape[0] != n_sig:
                return 1
            for i in range(4):
                tau_out[i] = tau[i]
            for i in range(n_x):
                x_next_out[i] = x_next[i]
            for i in range(n_sig):
                sig_out[i] = sig[i]
            return 0

        compiled = cfunc(signature)(adapter)  # nopython: cfunc has no object mode
    return CompiledStep(jitted, compiled, int(compiled.address))  # type: ignore[arg-type]


def compiled_step(step: StepFunction, name: str, required: bool) -> CompiledStep | None:
    """The compiled form of ``step`` (built on first use), or None where it cannot be compiled.

    ``required`` (the law's ``jit = True``) turns a failure into an error; otherwise a
    failure warns once per step and the law runs as plain Python.

    Raises
    ------
    InvalidInputError
        ``required`` and numba is missing or cannot compile the step.
    """
    if numba is None:
        if required:
            raise InvalidInputError(f"law {name!r} asks to be compiled (jit = True) but {_NUMBA_ERROR}")
        return None
    known = _COMPILED.get(step)
    if known is None:
        try:
            known = _build(step)
        except Exception as exc:  # numba's errors have no common base class worth naming
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            known = f"{type(exc).__name__}: {first}"
            if not required:
                warnings.warn(
                    f"law {name!r}: numba cannot compile its step ({known}); it runs as plain Python "
                    "(set jit = False on the law to skip the attempt)",
                    RuntimeWarning,
                    stacklevel=3,
                )
        _COMPILED[step] = known
    if isinstance(known, str):
        if required:
            raise InvalidInputError(f"law {name!r}: numba cannot compile its step ({known})")
        return None
    return known


def clear_cache(step: StepFunction) -> None:
    """Forget the compiled form of ``step`` in this process and drop numba's disk cache of it."""
    known = _COMPILED.pop(step, None)
    if isinstance(known, CompiledStep):
        cache = getattr(known.jitted, "_cache", None)
        if cache is not None:
            cache.flush()
