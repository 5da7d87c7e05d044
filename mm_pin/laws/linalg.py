"""The small arithmetic law steps share, callable from plain Python and from numba alike.

:func:`jitable` marks a helper that law steps call, so that numba compiles it into them;
:func:`compiled_form` gives a linear-algebra primitive a loop form that the compiled steps
use instead of NumPy's call (for the tiny operands of a law step, NumPy's and numba's
BLAS/LAPACK calls cost far more than their arithmetic). Only these primitives have two
forms, never a law: in plain Python the NumPy/LAPACK call runs, in a compiled step the
loops (the two agree to round-off, as the tests of the laws check on whole runs).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from mm_pin.plants.kernels import solve as _fast_solve
from mm_pin.validation import FloatArray

F = TypeVar("F", bound=Callable[..., Any])
_JITABLE: list[Callable[..., Any]] = []


def jitable(fn: F) -> F:
    """Mark a helper that law steps call, so that numba can compile it into them.

    It stays a plain Python function when called from Python; numba registers it
    (``numba.extending.register_jitable``) the first time a law is compiled.
    """
    _JITABLE.append(fn)
    return fn


def jitable_helpers() -> tuple[Callable[..., Any], ...]:
    """Every helper marked with :func:`jitable` so far."""
    return tuple(_JITABLE)


_COMPILED_FORMS: list[tuple[Callable[..., Any], Callable[..., Any]]] = []


def compiled_form(numba_impl: Callable[..., Any]) -> Callable[[F], F]:
    """Give a small linear-algebra primitive the loops numba compiles instead of its NumPy call.

    For 4 x 4 and 5 x 4 operands NumPy's and numba's BLAS/LAPACK calls cost far more than
    their arithmetic (numba: about 0.2 us per ``dot``, 0.4 us per ``solve``); the same
    mathematics as plain loops costs some 20 ns. Only these primitives have two forms,
    never a law: in plain Python the NumPy/LAPACK call runs, in a compiled step the loops
    (the two agree to round-off, as the tests of the laws check on whole runs).
    """

    def decorate(fn: F) -> F:
        _COMPILED_FORMS.append((fn, numba_impl))
        return fn

    return decorate


def compiled_forms() -> tuple[tuple[Callable[..., Any], Callable[..., Any]], ...]:
    """The (primitive, its numba form) pairs of :func:`compiled_form`."""
    return tuple(_COMPILED_FORMS)


def _matvec_loops(A: FloatArray, b: FloatArray) -> FloatArray:
    out = np.empty(A.shape[0])
    for i in range(A.shape[0]):
        acc = 0.0
        for j in range(A.shape[1]):
            acc += A[i, j] * b[j]
        out[i] = acc
    return out


def _matmul_loops(A: FloatArray, b: FloatArray) -> FloatArray:
    out = np.empty((A.shape[0], b.shape[1]))
    for i in range(A.shape[0]):
        for j in range(b.shape[1]):
            acc = 0.0
            for k in range(A.shape[1]):
                acc += A[i, k] * b[k, j]
            out[i, j] = acc
    return out


@jitable
def _eliminate(M: FloatArray, x: FloatArray) -> None:
    """``x = M^-1 x`` in place by Gaussian elimination with partial pivoting (LAPACK's dgetf2 order), ``M``
    overwritten; ``x`` all NaN when ``M`` is singular. The elimination of the compiled forms below."""
    n = M.shape[0]
    for k in range(n):
        p = k
        big = abs(M[k, k])
        for i in range(k + 1, n):
            if abs(M[i, k]) > big:
                big = abs(M[i, k])
                p = i
        if big == 0.0 or big != big:
            for i in range(n):
                x[i] = np.nan
            return
        if p != k:
            for j in range(n):
                M[k, j], M[p, j] = M[p, j], M[k, j]
            x[k], x[p] = x[p], x[k]
        for i in range(k + 1, n):
            f = M[i, k] / M[k, k]
            for j in range(k + 1, n):
                M[i, j] -= f * M[k, j]
            x[i] -= f * x[k]
    for i in range(n - 1, -1, -1):
        acc = x[i]
        for j in range(i + 1, n):
            acc -= M[i, j] * x[j]
        x[i] = acc / M[i, i]


def _solve_loops(A: FloatArray, b: FloatArray) -> FloatArray:
    """Gaussian elimination with partial pivoting (:func:`_eliminate`) on copies; NaN when singular."""
    n = A.shape[0]
    M = np.empty((n, n))
    x = np.empty(n)
    for i in range(n):
        x[i] = b[i]
        for j in range(n):
            M[i, j] = A[i, j]
    _eliminate(M, x)
    return x


def _weighted_resolution_loops(J: FloatArray, w: FloatArray, b: FloatArray, out: FloatArray, A: FloatArray) -> None:
    """The NumPy form's arithmetic in the compiled forms' order (``J^T W`` entry by entry, then
    :func:`_matmul_loops`, :func:`_matvec_loops` and :func:`_solve_loops`), in place: no allocation."""
    n, m = J.shape[1], J.shape[0]
    for r in range(n):
        for c in range(n):
            acc = 0.0
            for i in range(m):
                acc += (J[i, r] * w[i]) * J[i, c]
            A[r, c] = acc
        acc = 0.0
        for i in range(m):
            acc += (J[i, r] * w[i]) * b[i]
        out[r] = acc
    _eliminate(A, out)


@compiled_form(_matvec_loops)
def matvec(A: FloatArray, b: FloatArray) -> FloatArray:
    """``A b`` for a small matrix and a vector (NumPy's ``dot``; plain loops when compiled)."""
    return A.dot(b)


@compiled_form(_matmul_loops)
def matmul(A: FloatArray, b: FloatArray) -> FloatArray:
    """``A b`` for small matrices (NumPy's ``dot``; plain loops when compiled)."""
    return A.dot(b)


@compiled_form(_solve_loops)
def solve_linear(A: FloatArray, b: FloatArray) -> FloatArray:
    """``A^-1 b`` for a small square system: LAPACK's LU with partial pivoting (``dgesv``).

    Compiled, the same elimination as loops; a singular matrix gives NaN there (the loop
    then stops the run as diverged) and raises ``LinAlgError`` in plain Python.
    """
    return _fast_solve(A, b)


@compiled_form(_weighted_resolution_loops)
def weighted_resolution_into(J: FloatArray, w: FloatArray, b: FloatArray, out: FloatArray, A: FloatArray) -> None:
    """``out = argmin || W^(1/2) (J x - b) ||^2`` (n,) by the normal equations ``J^T W J x = J^T W b``.

    ``J`` (m, n), ``w`` (m,) the diagonal of W, ``b`` (m,); ``A`` (n, n) is scratch (overwritten).
    In plain Python NumPy's products and LAPACK's solve (a singular system raises
    ``LinAlgError``); compiled, the same arithmetic as loops in place, allocating nothing
    (a singular system gives NaN, which stops the run as diverged).
    """
    JW = J.T * w
    out[:] = solve_linear(matmul(JW, J), matvec(JW, b))


@jitable
def saturated(value: float, limit: float) -> float:
    """``value`` clipped to ``[-limit, limit]`` (an infinite limit leaves it as it is); NaN when it is not finite.

    A torque that is not finite (an overflow to inf) becomes NaN rather than the limit: the
    simulator then stops the run and says so, where a clipped inf would run on as bang-bang.
    """
    if not math.isfinite(value):
        return math.nan
    return min(max(value, -limit), limit)


@jitable
def wrap_angle(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi) (Python's float modulo, as numba compiles it)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


__all__ = [
    "compiled_form",
    "compiled_forms",
    "jitable",
    "jitable_helpers",
    "matmul",
    "matvec",
    "saturated",
    "solve_linear",
    "weighted_resolution_into",
    "wrap_angle",
]
