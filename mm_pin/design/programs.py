"""The design programs: the diagonal IN (RAC-AFC) or IN_P, IN_I (RAC-PIAFC) over finitely many inertia pairs.

Each program is given pairs ``(M_lo_g - D_g, M_hi_g + D_g)``: the least and the largest inertia
of the set at a point ``g`` with the point's margin ``D_g`` (where the pairs come from, and why
they cover a whole joint box, is :mod:`mm_pin.design.certificate`'s business). The programs are
semidefinite (cvxpy, solved by Clarabel), solved over a few pairs at a time with the pairs the
answer violates added (a cutting-plane loop), and every answer is verified with
``numpy.linalg.eigvalsh`` independently of the solver's tolerances: the value reported is
the verified one.

The estimator conditions are derived in :func:`piafc_lmis` and :func:`full_loop_ceiling`; the
AFC's is ``rho(I - M_r^-1 IN) <= gamma  <=>  (1 - gamma) M_r <= IN <= (1 + gamma) M_r``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from mm_pin.errors import DesignSolverError, InvalidInputError, MMPinError
from mm_pin.validation import FloatArray, as_positive

__all__ = [
    "InfeasibleDesignError",
    "certified_gamma",
    "design_inertia",
    "design_piafc",
    "estimator_radius",
    "full_loop_ceiling",
    "piafc_certified_radius",
    "piafc_estimator_matrix",
    "piafc_lmis",
]


class InfeasibleDesignError(MMPinError, ValueError):
    """No diagonal IN meets the requested contraction ``gamma`` over the requested set."""


def design_inertia(
    M_lo: Sequence[FloatArray],
    M_hi: Sequence[FloatArray],
    margins: Sequence[ArrayLike] | None = None,
    *,
    gamma: float | None = None,
    ceiling: float | None = None,
) -> tuple[FloatArray, float]:
    """The diagonal IN minimising gamma with ``IN <= (1+gamma)(M_lo_g - D_g)``, ``(1-gamma)(M_hi_g + D_g) <= IN``.

    Parameters
    ----------
    M_lo, M_hi : sequence of ndarray, shape (n, n)
        The least and the largest inertia at each point (``M_lo_g <= M_hi_g``), symmetric
        positive definite.
    margins : sequence of array_like, optional
        The diagonal ``D_g >= 0`` per point, each a scalar or (n,) (default 0).
    gamma : float, optional
        Ask for this gamma instead of the least: IN is then any feasible one (the
        analytic centre is not sought).
    ceiling : float, optional
        Also ``IN <= ceiling (M_lo_g - D_g)``: every eigenvalue of ``M^-1 IN`` below it.

    Returns
    -------
    IN : ndarray, shape (n,)
    gamma : float

    Raises
    ------
    InfeasibleDesignError
        ``gamma`` is below the least achievable, or a margin exceeds M_lo's smallest
        eigenvalue (the grid is too coarse for a certificate).
    """
    if len(M_lo) != len(M_hi) or not M_lo:
        raise InvalidInputError(f"M_lo and M_hi must be equally long and not empty, got {len(M_lo)} and {len(M_hi)}")
    lo, hi = with_margins(M_lo, M_hi, margins)

    failures: list[str] = []
    solve = afc_program(lo, hi, gamma=gamma, ceiling=ceiling, failures=failures)

    def excess(solution: tuple[FloatArray, float]) -> FloatArray:
        IN, g = solution
        own = np.array([certified_gamma(IN, [a], [b]) for a, b in zip(lo, hi, strict=True)]) - g
        if ceiling is not None:
            top = np.array([_top_eigenvalue(IN, a) for a in lo]) / ceiling - 1.0
            own = np.maximum(own, top)
        return own

    solution = _with_cuts(len(lo), solve, excess, tol=1e-7)
    if solution is None:
        if gamma is not None:
            _, best = design_inertia(M_lo, M_hi, margins, ceiling=ceiling)
            raise infeasible(
                f"gamma = {gamma:g} is not achievable by a diagonal IN over this set: the least is {best:.6g}", failures
            )
        raise infeasible("the inertia design program has no solution", failures)
    IN = solution[0]
    return IN, certified_gamma(IN, lo, hi)


def afc_program(
    lo: Sequence[FloatArray],
    hi: Sequence[FloatArray],
    *,
    gamma: float | None = None,
    ceiling: float | None = None,
    failures: list[str] | None = None,
) -> Callable[[Sequence[int]], tuple[FloatArray, float] | None]:
    """The RAC-AFC program over the pairs ``active`` of ``lo``, ``hi`` (margins included): ``(IN, gamma)`` or None.

    Minimises gamma subject to ``IN <= (1+gamma) lo_g``, ``(1-gamma) hi_g <= IN`` (and
    ``IN <= ceiling lo_g``) at each active pair; with ``gamma`` given, any feasible IN. The
    gamma returned is the solver's (verify it with :func:`certified_gamma`). Solver failures
    (None too) are appended to ``failures``.
    """

    def solve(active: Sequence[int]) -> tuple[FloatArray, float] | None:
        cp = _cvxpy()

        n = lo[0].shape[0]
        d = cp.Variable(n)
        g = cp.Variable() if gamma is None else cp.Constant(float(gamma))
        constraints = [d >= 1e-9]
        for i in active:
            if ceiling is not None:
                constraints.append(_psd(ceiling * lo[i] - cp.diag(d)))
            constraints += [_psd((1 + g) * lo[i] - cp.diag(d)), _psd(cp.diag(d) - (1 - g) * hi[i])]
        problem = cp.Problem(cp.Minimize(g if gamma is None else 0), constraints)
        if not _solved(problem, failures):
            return None
        return np.asarray(d.value, dtype=float), float(np.asarray(g.value))

    return solve


def piafc_program(
    lo: Sequence[FloatArray],
    hi: Sequence[FloatArray],
    radius: float,
    *,
    ceiling: float | None = None,
    failures: list[str] | None = None,
) -> Callable[[Sequence[int]], tuple[FloatArray, FloatArray] | None]:
    """The RAC-PIAFC feasibility program at ``radius`` over the pairs ``active``: ``(P, Q)`` or None.

    :func:`piafc_lmis` at every active pair (and ``2 P + Q <= 2 ceiling lo_g``), with
    ``P = IN_P`` and ``Q = Ts IN_I`` positive. Solver failures (None too) are appended to ``failures``.
    """

    def solve(active: Sequence[int]) -> tuple[FloatArray, FloatArray] | None:
        cp = _cvxpy()

        n = lo[0].shape[0]
        p, q = cp.Variable(n), cp.Variable(n)
        constraints = [p >= 1e-9, q >= 1e-9]
        for i in active:
            constraints += [_psd(X) for X in piafc_lmis(lo[i], hi[i], cp.diag(p), cp.diag(q), radius)]
            if ceiling is not None:
                constraints.append(_psd(2 * ceiling * lo[i] - 2 * cp.diag(p) - cp.diag(q)))
        problem = cp.Problem(cp.Minimize(0), constraints)
        solved = _solved(problem, failures)
        return (np.asarray(p.value, dtype=float), np.asarray(q.value, dtype=float)) if solved else None

    return solve


def with_margins(
    M_lo: Sequence[FloatArray], M_hi: Sequence[FloatArray], margins: Sequence[ArrayLike] | None
) -> tuple[list[FloatArray], list[FloatArray]]:
    """``M_lo - D`` and ``M_hi + D``, refused when a margin leaves M_lo - D indefinite."""
    n = np.asarray(M_lo[0]).shape[0]
    eps = [np.zeros(n)] * len(M_lo) if margins is None else [np.broadcast_to(m, (n,)) for m in margins]
    lo = [np.asarray(m, dtype=float) - np.diag(e) for m, e in zip(M_lo, eps, strict=True)]
    hi = [np.asarray(m, dtype=float) + np.diag(e) for m, e in zip(M_hi, eps, strict=True)]
    worst = min(float(np.linalg.eigvalsh(m)[0]) for m in lo)
    if worst <= 0:
        raise InfeasibleDesignError(
            f"a grid cell's margin exceeds the least inertia there (M_lo - D has eigenvalue {worst:.3g}); "
            "use a finer grid"
        )
    return lo, hi


def _psd(expression: Any) -> Any:
    """The cvxpy constraint ``sym(expression) >= 0``."""
    return 0.5 * (expression + expression.T) >> 0


def _solved(problem: Any, failures: list[str] | None = None) -> bool:
    """Solve with Clarabel; whether a solution came back (accuracy is verified by the caller).

    A solver failure counts as no solution here (the searches step past it: near the edge of
    feasibility Clarabel fails now and then), and its message goes to ``failures``, so that a
    design that ends without a solution says the solver failed rather than that none exists
    (:func:`infeasible`).
    """
    cp = _cvxpy()

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "may be inaccurate": every answer is verified
        try:
            problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError as exc:
            if failures is not None:
                failures.append(str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__)
            return False
    if failures is not None and problem.status not in ("optimal", "optimal_inaccurate", "infeasible", "unbounded"):
        failures.append(f"status {problem.status}")  # user_limit (iterations, time), infeasible_inaccurate, ...
    return problem.status in ("optimal", "optimal_inaccurate")


def infeasible(message: str, failures: Sequence[str] = ()) -> InfeasibleDesignError:
    """The error of a design without a solution, saying so when the solver failed on the way.

    Where the solver failed, "no solution" is not established: the message says how often it failed
    and its first message, and that a solution it could not find may exist.
    """
    if not failures:
        return InfeasibleDesignError(message)
    return InfeasibleDesignError(
        f"{message}, as far as the solver found: it failed on {len(failures)} of the programs on the way "
        f"({failures[0]!r}), so a solution it could not find may exist; a finer or coarser grid, or another box, "
        "changes the programs"
    )


def _cvxpy() -> Any:
    """cvxpy, or DesignSolverError saying that this environment lacks it (the ``design`` extra)."""
    try:
        import cvxpy
    except ImportError as exc:
        raise DesignSolverError(
            f"the design's semidefinite programs need cvxpy (with its Clarabel solver), mm_pin's 'design' extra, "
            f"which this environment lacks ({exc}): pip install 'mm_pin[design]' (from a checkout: "
            "pip install -e '.[design]')"
        ) from exc
    return cvxpy


def _with_cuts(
    count: int, solve: Callable[[list[int]], Any | None], excess: Callable[[Any], FloatArray], tol: float
) -> Any | None:
    """Solve over a few points, add the points the answer violates, repeat (a cutting-plane loop).

    ``solve(active)`` solves the program on those points only (``None`` when infeasible: then
    so is the whole); ``excess(solution)`` is each point's violation, ``<= tol`` when it holds.
    The loop ends when no point is violated, so the answer is that of the whole program while
    the solver sees a few dozen points rather than every grid corner.
    """
    active = sorted({0, count - 1, *np.linspace(0, count - 1, min(count, 9)).astype(int).tolist()})
    while True:
        solution = solve(active)
        if solution is None:
            return None
        violation = excess(solution)
        worst = [int(i) for i in np.argsort(violation)[::-1][:8] if violation[i] > tol and int(i) not in active]
        if not worst:
            return solution
        active += worst


def _top_eigenvalue(IN: FloatArray, M: FloatArray) -> float:
    return float(scipy.linalg.eigh(np.diag(IN), M, eigvals_only=True)[-1])


def certified_gamma(IN: ArrayLike, lower: Sequence[FloatArray], upper: Sequence[FloatArray]) -> float:
    """The least gamma with ``IN <= (1+gamma) L`` and ``(1-gamma) U <= IN`` for every pair, computed exactly.

    The generalised eigenvalues of ``(diag(IN), L)`` must stay below ``1 + gamma`` and those
    of ``(diag(IN), U)`` above ``1 - gamma``: this verifies a solver's answer independently
    of its tolerances (the value reported is this one).
    """
    D = np.diag(np.asarray(IN, dtype=float))
    above = max(float(scipy.linalg.eigh(D, L, eigvals_only=True)[-1]) for L in lower) - 1.0
    below = 1.0 - min(float(scipy.linalg.eigh(D, U, eigvals_only=True)[0]) for U in upper)
    return max(above, below)


def full_loop_ceiling(Kd: float, Ts: float) -> float:
    """The largest eigenvalue of ``M_r^-1 IN`` the RAC-AFC loop tolerates: ``2 / (1 + Kd Ts / 2)``.

    Derivation (one mode, ``p`` an eigenvalue of ``M_r^-1 IN``, ``u = tau / M``): the AFC
    holds ``u_k = -p Kd v_k + (1 - p) u_(k-1)`` (its estimate uses the previous sample's
    torque and acceleration; the position gain is neglected, ``Kp Ts^2 << Kd Ts``) and
    the zero-order hold gives ``v_(k+1) = v_k + Ts u_k``. The characteristic polynomial
    is ``z^2 - (2 - p - p Kd Ts) z + (1 - p)``; Jury's conditions are ``0 < p < 2``,
    ``P(1) = p Kd Ts > 0`` and ``P(-1) = 4 - 2p - p Kd Ts > 0``, i.e.
    ``p < 2 / (1 + Kd Ts / 2)``. With ``Kd = 0`` it is the estimator's bound 2.

    Checked against the full linear model (``tests/test_design.py``): at the paper's start
    held at rest, with the arm's task-space Kd, the full-loop boundary of ``c diag(M_r)``
    and of ``c IN_tuned`` over the estimator's agrees with this ratio to 1 % for Kd x 0.5-4.

    Parameters
    ----------
    Kd : float
        The task velocity gain of the mode that crosses first, in [1/s], >= 0: the arm's (260 for the
        tuned gains), whose joints have the least inertia.
    Ts : float
        Sampling period in [s].
    """
    Kd = as_positive(Kd, "Kd", allow_zero=True)
    Ts = as_positive(Ts, "Ts")
    return 2.0 / (1.0 + 0.5 * Kd * Ts)


def estimator_radius(M_r: FloatArray, IN: ArrayLike) -> float:
    """``rho(I - M_r^-1 IN)``: the estimator's error factor per sample at one configuration."""
    eig = np.linalg.eigvals(np.linalg.solve(np.asarray(M_r, dtype=float), np.diag(np.asarray(IN, dtype=float))))
    return float(np.max(np.abs(1.0 - eig)))


def piafc_estimator_matrix(M_r: ArrayLike, IN_P: ArrayLike, IN_I: ArrayLike, Ts: float) -> FloatArray:
    """The PIAFC estimator's error map on the state ``(e_k, sigma_(k-1))``, shape (2n, 2n).

    From eq. 21 with the one-sample delay (``M_r (e_(k+1) - e_k) = -(IN_P e_k + IN_I sigma_k)``,
    ``sigma_k = sigma_(k-1) + Ts e_k``, at a constant disturbance and reference): its spectral
    radius is the PIAFC estimator's error factor per sample at one configuration.
    """
    M = np.asarray(M_r, dtype=float)
    n = M.shape[0]
    P, I_ = np.diag(np.asarray(IN_P, dtype=float)), np.diag(np.asarray(IN_I, dtype=float))
    top = np.hstack([np.eye(n) - np.linalg.solve(M, P + Ts * I_), -np.linalg.solve(M, I_)])
    return np.vstack([top, np.hstack([Ts * np.eye(n), np.eye(n)])])


def piafc_lmis(M_lo: Any, M_hi: Any, P: Any, Q: Any, rho: float) -> tuple[Any, Any, Any]:
    """The three matrices whose positive definiteness certifies the PIAFC estimator's radius ``<= rho``.

    The estimator's characteristic matrix polynomial is ``L(z) = M z^2 + (P + Q - 2M) z + (M - P)``
    with ``P = IN_P`` and ``Q = Ts IN_I`` (for one inertia ``J`` and ``p = P/J``, ``q = Q/J``:
    ``z^2 + (p + q - 2) z + (1 - p)``). Its roots lie in ``|z| < rho`` when, with
    ``f(z) = L(rho z)`` and the Moebius map ``z = (1 + w)/(1 - w)``, the matrix polynomial
    ``(1 - w)^2 f = A w^2 + B w + C`` has every root in ``Re w < 0``, and that holds when ``A``,
    ``B`` and ``C`` are positive definite: for a root ``w`` with ``(A w^2 + B w + C) v = 0``,
    ``w`` is a root of the scalar ``(v*Av) w^2 + (v*Bv) w + v*Cv`` with positive coefficients.

        C = L(rho)  = (1 - rho)^2 M - (1 - rho) P + rho Q
        B / 2       = P - (1 - rho^2) M
        A = L(-rho) = (1 + rho)^2 M - (1 + rho) P - rho Q

    ``C`` and ``A`` are also necessary: if every root lies in ``|z| < rho``, the symmetric
    ``L(z)`` is nonsingular for real ``z >= rho`` and ``z <= -rho`` and tends to ``z^2 M > 0``,
    so it keeps M's inertia there, and ``L(rho)``, ``L(-rho)`` are positive definite. Only
    ``B`` (``IN_P > (1 - rho^2) M``) is sufficient alone: ``tests/test_design.py`` shows a
    coupled M, P, Q with radius 0.83 that fails it at ``rho = 0.9``.

    **At ``rho = 1`` the three read ``Q > 0``, ``P > 0`` and ``2P + Q < 4M``: the matrix
    analogue of ``q > 0``, ``0 < p < 2``, ``2p + q < 4``,** and since the law requires
    ``IN_P > 0`` it is exact: the PIAFC estimator is stable iff ``IN_I > 0`` and
    ``2 IN_P + Ts IN_I < 4 M_r`` (``p < 2`` follows, as for one inertia). For a radius below
    1 the set is inner-approximated, through ``B`` only. ``M`` enters ``C`` and
    ``A`` with a positive factor and ``B`` with a negative one, so over inertias between
    ``M_lo`` and ``M_hi`` in the PSD order they are imposed on ``M_lo`` (C, A) and ``M_hi`` (B).
    Works on numpy arrays and on cvxpy expressions alike.
    """
    C = (1 - rho) ** 2 * M_lo - (1 - rho) * P + rho * Q
    B = P - (1 - rho**2) * M_hi
    A = (1 + rho) ** 2 * M_lo - (1 + rho) * P - rho * Q
    return C, B, A


def _piafc_excess(lo: FloatArray, hi: FloatArray, P: FloatArray, Q: FloatArray, rho: float) -> float:
    """How far the three matrices of :func:`piafc_lmis` are from positive semi-definite, relative to M."""
    scale = float(np.linalg.eigvalsh(hi)[-1])
    return max(-float(np.linalg.eigvalsh(0.5 * (X + X.T))[0]) for X in piafc_lmis(lo, hi, P, Q, rho)) / scale


def piafc_certified_radius(
    IN_P: ArrayLike, IN_I: ArrayLike, Ts: float, lower: Sequence[FloatArray], upper: Sequence[FloatArray]
) -> float:
    """The least radius (to 1e-7, bisection) that :func:`piafc_lmis` certifies at every pair; inf if none < 1.

    Computed with ``numpy.linalg.eigvalsh``, independently of the solver's tolerances.
    """
    P, Q = np.diag(np.asarray(IN_P, dtype=float)), Ts * np.diag(np.asarray(IN_I, dtype=float))

    def holds(rho: float) -> bool:
        return all(_piafc_excess(a, b, P, Q, rho) < 0 for a, b in zip(lower, upper, strict=True))

    if not holds(1.0):
        return float("inf")
    lo_r, hi_r = 0.0, 1.0
    if holds(0.0):
        return 0.0
    while hi_r - lo_r > 1e-7:
        mid = 0.5 * (lo_r + hi_r)
        lo_r, hi_r = (lo_r, mid) if holds(mid) else (mid, hi_r)
    return hi_r


def design_piafc(
    M_lo: Sequence[FloatArray],
    M_hi: Sequence[FloatArray],
    margins: Sequence[ArrayLike] | None = None,
    *,
    Ts: float,
    rho: float | None = None,
    ceiling: float | None = None,
    tol: float = 1e-4,
) -> tuple[FloatArray, FloatArray, float]:
    """The diagonal IN_P, IN_I with the least certified PIAFC estimator radius (:func:`piafc_lmis`).

    For a fixed radius the three matrix inequalities are linear in ``P = IN_P`` and
    ``Q = Ts IN_I``: a feasibility SDP. The least radius is found by bisection on it (to
    ``tol``), and the answer's radius is then verified by :func:`piafc_certified_radius`.

    Parameters
    ----------
    M_lo, M_hi, margins
        As for :func:`design_inertia`.
    Ts : float
        Sampling period in [s] (IN_I multiplies the integral ``Ts sum e``).
    rho : float, optional
        Ask for this radius instead of the least.
    ceiling : float, optional
        Also ``2 IN_P + Ts IN_I <= 2 ceiling (M_lo - D)``: the full loop's upper boundary
        (:func:`piafc_inertia`), with ``ceiling`` from :func:`full_loop_ceiling`.
    tol : float, optional
        Bisection tolerance on the radius.

    Returns
    -------
    IN_P : ndarray, shape (n,)
        In [kg m^2].
    IN_I : ndarray, shape (n,)
        In [kg m^2/s].
    rho : float
        The certified radius, < 1.

    Raises
    ------
    InfeasibleDesignError
        ``rho`` is below the least certifiable one, or no radius < 1 is certifiable.
    """
    Ts = as_positive(Ts, "Ts")
    if len(M_lo) != len(M_hi) or not M_lo:
        raise InvalidInputError(f"M_lo and M_hi must be equally long and not empty, got {len(M_lo)} and {len(M_hi)}")
    lo, hi = with_margins(M_lo, M_hi, margins)

    failures: list[str] = []

    def at(radius: float) -> tuple[FloatArray, FloatArray] | None:
        solve = piafc_program(lo, hi, radius, ceiling=ceiling, failures=failures)

        def excess(solution: tuple[FloatArray, FloatArray]) -> FloatArray:
            P, Q = np.diag(solution[0]), np.diag(solution[1])
            out = np.array([_piafc_excess(a, b, P, Q, radius) for a, b in zip(lo, hi, strict=True)])
            if ceiling is not None:
                top = [
                    -float(np.linalg.eigvalsh(2 * ceiling * a - 2 * P - Q)[0]) / float(np.linalg.eigvalsh(a)[-1])
                    for a in lo
                ]
                out = np.maximum(out, top)
            return out

        return _with_cuts(len(lo), solve, excess, tol=1e-9)

    if rho is not None:
        found = at(float(rho))
        if found is None:
            _, _, best = design_piafc(M_lo, M_hi, margins, Ts=Ts, ceiling=ceiling, tol=tol)
            raise infeasible(
                f"rho = {rho:g} is not certifiable for PIAFC by diagonal IN_P, IN_I over this set: the least "
                f"is {best:.6g}",
                failures,
            )
    else:
        found = at(1.0 - tol)
        if found is None:
            raise infeasible("no diagonal IN_P, IN_I certifies a PIAFC estimator radius below 1 here", failures)
        lo_r, hi_r = 0.0, 1.0 - tol
        while hi_r - lo_r > tol:
            mid = 0.5 * (lo_r + hi_r)
            attempt = at(mid)
            if attempt is None:
                lo_r = mid
            else:
                hi_r, found = mid, attempt
    P, Q = found
    IN_I = Q / Ts
    return P, IN_I, piafc_certified_radius(P, IN_I, Ts, lo, hi)


# ------------------------------------------------------------------ batched verification
def _eigvalsh(stack: FloatArray) -> FloatArray:
    """Eigenvalues (ascending) of a stack of symmetric matrices (p, n, n), of their symmetric parts."""
    return np.asarray(np.linalg.eigvalsh(0.5 * (stack + np.swapaxes(stack, -1, -2))), dtype=np.float64)


def pair_gamma(IN: ArrayLike, lo: FloatArray, hi: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Per pair, the least gamma with ``IN <= (1+gamma) lo_g`` and ``(1-gamma) hi_g <= IN``, exactly.

    Batched :func:`certified_gamma`: the generalised eigenvalues of ``(diag(IN), lo_g)`` are
    the reciprocals of those of ``IN^-1/2 lo_g IN^-1/2``.

    Parameters
    ----------
    IN : array_like, shape (n,)
        Positive.
    lo, hi : ndarray, shape (p, n, n)

    Returns
    -------
    gamma : ndarray, shape (p,)
        inf where ``lo_g`` is not positive definite.
    top : ndarray, shape (p,)
        The largest eigenvalue of ``lo_g^-1 IN`` (inf likewise), for the full loop's ceiling.
    """
    r = 1.0 / np.sqrt(np.asarray(IN, dtype=float))
    weight = np.outer(r, r)
    least = _eigvalsh(lo * weight)[:, 0]
    largest = _eigvalsh(hi * weight)[:, -1]
    with np.errstate(divide="ignore"):
        top = np.where(least > 0, 1.0 / np.where(least > 0, least, 1.0), np.inf)
    return np.maximum(top - 1.0, 1.0 - 1.0 / largest), top


def piafc_pair_excess(
    P: ArrayLike, Q: ArrayLike, lo: FloatArray, hi: FloatArray, rho: float, ceiling: float | None = None
) -> FloatArray:
    """Per pair, how far :func:`piafc_lmis` at ``rho`` is from holding (< 0: it holds), relative to M.

    Batched ``_piafc_excess`` for ``P = IN_P`` and ``Q = Ts IN_I`` (vectors (n,)); with
    ``ceiling``, also ``-lambda_min(2 ceiling lo_g - 2P - Q) / lambda_max(lo_g) - 1e-9`` (the
    tolerance :func:`design_piafc` holds the ceiling to).
    """
    Pm, Qm = np.diag(np.asarray(P, dtype=float)), np.diag(np.asarray(Q, dtype=float))
    C, B, A = piafc_lmis(lo, hi, Pm, Qm, rho)
    least = np.min([_eigvalsh(X)[:, 0] for X in (C, B, A)], axis=0)
    out = -least / _eigvalsh(hi)[:, -1]
    if ceiling is not None:
        top = -_eigvalsh(2 * ceiling * lo - 2 * Pm - Qm)[:, 0] / _eigvalsh(lo)[:, -1] - 1e-9
        out = np.maximum(out, top)
    return out


def piafc_pair_radius(P: ArrayLike, Q: ArrayLike, lo: FloatArray, hi: FloatArray) -> float:
    """Batched :func:`piafc_certified_radius` (with ``Q = Ts IN_I``): the least radius certified at every pair."""

    def holds(rho: float) -> bool:
        return bool(np.all(piafc_pair_excess(P, Q, lo, hi, rho) < 0))

    if not holds(1.0):
        return float("inf")
    if holds(0.0):
        return 0.0
    lo_r, hi_r = 0.0, 1.0
    while hi_r - lo_r > 1e-7:
        mid = 0.5 * (lo_r + hi_r)
        lo_r, hi_r = (lo_r, mid) if holds(mid) else (mid, hi_r)
    return hi_r


def piafc_radius_search(
    feasible: Callable[[float], tuple[FloatArray, FloatArray] | None],
    *,
    tol: float,
    lower: float | None = None,
    failures: Sequence[str] = (),
) -> tuple[tuple[FloatArray, FloatArray], float]:
    """The least radius (to ``tol``) at which ``feasible`` has a solution, by bisection: ``(solution, radius)``.

    ``lower``, when given, is a radius known to be within ``tol`` of the least or below it
    (the previous answer of a program that has since only gained constraints): it is tried
    first, and the bisection starts from it. ``failures``: the solver failures ``feasible`` collects
    (said in the error when no radius is found).

    Raises
    ------
    InfeasibleDesignError
        No radius below 1 is feasible.
    """
    if lower is not None:
        found = feasible(lower)
        if found is not None:
            return found, lower
    top = 1.0 - tol
    found = feasible(top)
    if found is None:
        raise infeasible("no diagonal IN_P, IN_I certifies a PIAFC estimator radius below 1 here", failures)
    lo_r, hi_r = (0.0 if lower is None else lower), top
    while hi_r - lo_r > tol:
        mid = 0.5 * (lo_r + hi_r)
        attempt = feasible(mid)
        if attempt is None:
            lo_r = mid
        else:
            hi_r, found = mid, attempt
    return found, hi_r
