"""The AFC's estimated inertia IN, designed with a certificate over the arm's whole joint box.

The AFC estimates the disturbance as ``tau_m - IN a_m`` from the measured acceleration of
the sample before; on the reduced dynamics ``M_r(q) nu_dot + h_r = tau + tau_d`` that
estimator's error obeys ``e_(k+1) = (I - IN M_r^-1) e_k`` (one sample of delay), so the
estimator is stable exactly when every eigenvalue of ``M_r^-1 IN`` lies in (0, 2), and its
error contracts at least by the factor ``gamma`` per sample when

    rho(I - M_r^-1 IN) <= gamma   <=>   (1 - gamma) M_r  <=  IN  <=  (1 + gamma) M_r

(the eigenvalues of ``M_r^-1 IN`` are those of the symmetric ``M_r^-1/2 IN M_r^-1/2``).
That pair is linear in the diagonal IN and in gamma together: minimising gamma is a
semidefinite program (cvxpy, solved by Clarabel).

What the program is asked to hold for, and why finitely many constraints suffice:

* **Every arm configuration in the URDF's joint box.** M_r depends on the arm angles
  (theta_1, theta_2) only. Its entries are trigonometric polynomials of degree one in each
  angle: :func:`mass_matrix_model` fits them exactly on a 3 x 3 grid of the angles and
  checks the fit at random configurations (the check is part of the certificate: a robot
  whose M_r is not of that form is refused). From the coefficients, every entry's second
  derivatives are bounded, ``|d2 M_r,ab / dtheta_i^2| <= K_i,ab``, so on a grid cell of
  widths ``h`` M_r differs from the bilinear interpolation of its values at the cell's four
  corners by at most ``E_ab = sum_i K_i,ab h_i^2 / 8`` entrywise (the 1-D interpolation
  error ``h^2 f'' / 8``, applied along each angle), hence by at most a diagonal D in the
  positive semi-definite order (:meth:`MassMatrixModel.interpolation_bound`). The pair is
  linear in M: imposed at every grid corner on ``M_lo - D`` and ``M_hi + D``, it holds on
  the convex combinations of the corners and so everywhere in the box.
* **Every payload in [0, m_max] at the tip and every link inertia within +/-e of the
  model.** M_r is a sum of positive semi-definite contributions, one per body and one for
  the payload, each linear in that body's inertial parameters. So every admissible M_r
  lies between ``M_lo = (1 - e) M_r`` and ``M_hi = (1 + e) M_r + M_payload(m_max)`` in
  the positive semi-definite order, and the pair holds for all of them when it holds as
  ``IN <= (1 + gamma) M_lo`` and ``(1 - gamma) M_hi <= IN``. This is exact, not a bound.

What is certified is the **estimator** (the AFC's one-sample-delay loop on the plant's
inertia), over that set. The full closed loop's fast boundary lies lower, and
:func:`full_loop_ceiling` gives it: with ``Kd`` given, the design also keeps every
eigenvalue of ``M_r^-1 IN`` below that ceiling (``IN <= c (M_lo - D)``).
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError, MMPinError
from mm_pin.model.payload import with_payload
from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import FloatArray, as_positive

__all__ = [
    "CertifiedSet",
    "InertiaDesign",
    "InfeasibleDesignError",
    "MassMatrixModel",
    "afc_inertia",
    "certified_gamma",
    "certified_set",
    "design_inertia",
    "design_piafc",
    "estimator_radius",
    "full_loop_ceiling",
    "mass_matrix_model",
    "piafc_certified_radius",
    "piafc_estimator_matrix",
    "piafc_inertia",
    "piafc_lmis",
]

#: Frequencies (k1, k2) of the trigonometric polynomial M_r(theta_1, theta_2), one sign of each pair.
FREQUENCIES: tuple[tuple[int, int], ...] = ((0, 0), (1, 0), (0, 1), (1, 1), (1, -1))


class InfeasibleDesignError(MMPinError, ValueError):
    """No diagonal IN meets the requested contraction ``gamma`` over the requested set."""


@dataclass(frozen=True)
class MassMatrixModel:
    """M_r(theta_1, theta_2) as a trigonometric polynomial, fitted and checked.

    Attributes
    ----------
    coefficients : ndarray, shape (9, 4, 4)
        Of the basis ``1, cos(k.theta), sin(k.theta)`` for k in ``FREQUENCIES[1:]``, in [kg m^2].
    curvature_bounds : ndarray, shape (2, 4, 4)
        ``K_i,ab``: the largest ``|d2 M_r,ab / dtheta_i^2|`` can be anywhere, in [kg m^2/rad^2].
    fit_residual : float
        Largest difference between the model and M_r at the check configurations, [kg m^2].
    """

    coefficients: FloatArray
    curvature_bounds: FloatArray
    fit_residual: float

    def __call__(self, theta: ArrayLike) -> FloatArray:
        """M_r at arm angles ``theta`` (2,), from the fitted coefficients, shape (4, 4)."""
        return np.einsum("k,kab->ab", _basis(np.asarray(theta, dtype=float)), self.coefficients)

    def interpolation_bound(self, widths: ArrayLike, scale: ArrayLike) -> FloatArray:
        """A diagonal ``D`` (4,) bounding M_r minus its bilinear interpolation on a cell: ``-D <= R <= D``.

        On a cell of widths ``widths`` (2,) [rad], each entry's interpolation error is at most
        ``E_ab = sum_i K_i,ab h_i^2 / 8``. With ``s = scale > 0`` (a lower bound of M_r's
        diagonal), ``|x^T R x| <= sum_ab E_ab |x_a| |x_b| = sum_ab (E_ab / sqrt(s_a s_b)) |y_a| |y_b|
        <= ||E~||_2 y^T y`` with ``y_a = sqrt(s_a) x_a``: ``D = ||E~||_2 s``, in [kg m^2].
        """
        h = np.asarray(widths, dtype=float)
        s = np.asarray(scale, dtype=float)
        E = np.tensordot(h**2 / 8.0, self.curvature_bounds, axes=1) / np.sqrt(np.outer(s, s))
        return float(np.linalg.norm(E, 2)) * s


def _basis(theta: FloatArray) -> FloatArray:
    out = [1.0]
    for k in FREQUENCIES[1:]:
        angle = k[0] * theta[0] + k[1] * theta[1]
        out += [np.cos(angle), np.sin(angle)]
    return np.array(out)


def _reduced_inertia(robot: MobileManipulator, theta: Sequence[float]) -> FloatArray:
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, float(theta[0]), float(theta[1])])
    return robot.reduced_dynamics(q, np.zeros(4))[0]


def mass_matrix_model(robot: MobileManipulator, *, checks: int = 64, seed: int = 0) -> MassMatrixModel:
    """Fit M_r(theta) of ``robot`` as a trigonometric polynomial of degree one per angle, and check it.

    Raises
    ------
    InvalidInputError
        M_r is not of that form (the fit misses it by more than 1e-10 relative at one of
        ``checks`` random configurations): no certificate can be built on it.
    """
    grid = [(a, b) for a in (0.0, 2 * np.pi / 3, 4 * np.pi / 3) for b in (0.0, 2 * np.pi / 3, 4 * np.pi / 3)]
    A = np.array([_basis(np.array(g)) for g in grid])
    values = np.array([_reduced_inertia(robot, g) for g in grid]).reshape(len(grid), 16)
    coefficients = np.linalg.solve(A, values).reshape(9, 4, 4)
    rng = np.random.default_rng(seed)
    model = MassMatrixModel(coefficients, np.zeros((2, 4, 4)), 0.0)
    residual = 0.0
    scale = float(np.abs(values).max())
    for theta in rng.uniform(-np.pi, np.pi, size=(checks, 2)):
        residual = max(residual, float(np.abs(model(theta) - _reduced_inertia(robot, theta)).max()))
    if residual > 1e-10 * scale:
        raise InvalidInputError(
            f"{robot.source}: M_r is not a trigonometric polynomial of degree one in each arm angle "
            f"(the fit misses it by {residual:.3g} kg m^2); the inertia certificate assumes it is"
        )
    return _model(coefficients, residual)


def _model(coefficients: FloatArray, residual: float) -> MassMatrixModel:
    """The model of these coefficients, with its curvature bounds ``sum_k k_i^2 |(a_k, b_k)|``."""
    curvature = np.zeros((2, 4, 4))
    for j, k in enumerate(FREQUENCIES[1:]):
        amplitude = np.hypot(coefficients[1 + 2 * j], coefficients[2 + 2 * j])
        curvature[0] += k[0] ** 2 * amplitude
        curvature[1] += k[1] ** 2 * amplitude
    return MassMatrixModel(coefficients, curvature, residual)


@dataclass(frozen=True)
class InertiaDesign:
    """A diagonal IN and its certificate.

    Attributes
    ----------
    IN : ndarray, shape (4,)
        The designed inertia estimate in [kg m^2], actuator order (IN_P for RAC-PIAFC).
    gamma : float
        Certified bound on the estimator's spectral radius over the whole set (stable
        when < 1): ``rho(I - M_r^-1 IN)`` for RAC-AFC, that of
        :func:`piafc_estimator_matrix` for RAC-PIAFC.
    gamma_grid : float
        The largest spectral radius at the grid points themselves, at the set's extremes.
    joint_box : tuple of (float, float)
        The arm angles' ranges in [rad] the certificate covers.
    payload_kg : float
        The largest payload at the tip covered (from 0).
    inertia_error : float
        The relative error of every body's inertial parameters covered (+/-).
    grid : tuple of int
        Grid corners along theta_1 and theta_2 (the box's edges included).
    cell_margin : float
        The relative interpolation margin ``max_a D_a / s_a`` used (the same at every corner).
    fit_residual : float
        How well M_r's trigonometric model was checked, in [kg m^2].
    law : str
        ``"rac-afc"`` or ``"rac-piafc"``.
    IN_I : ndarray, shape (4,), or None
        RAC-PIAFC's integral inertia in [kg m^2/s]; None for RAC-AFC.
    """

    IN: FloatArray
    gamma: float
    gamma_grid: float
    joint_box: tuple[tuple[float, float], tuple[float, float]]
    payload_kg: float
    inertia_error: float
    grid: tuple[int, int]
    cell_margin: float
    fit_residual: float
    law: str = "rac-afc"
    IN_I: FloatArray | None = None

    def toml(self) -> str:
        """The design as the ``[gains]`` lines a ``--config`` file accepts (IN, or IN_P and IN_I)."""

        def vector(v: FloatArray) -> str:
            return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"

        what = "rho(I - M_r^-1 IN)" if self.IN_I is None else "PIAFC estimator radius"
        lines = (
            "IN = " + vector(self.IN) if self.IN_I is None else f"IN_P = {vector(self.IN)}\nIN_I = {vector(self.IN_I)}"
        )
        return (
            f"# {self.law}, certified: {what} <= {self.gamma:.4f} over theta_1 in {self.joint_box[0]}, "
            f"theta_2 in {self.joint_box[1]}, payload 0-{self.payload_kg:g} kg, "
            f"inertia +/-{100 * self.inertia_error:g} %\n"
            f"[gains]\n{lines}\n"
        )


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
    lo, hi = _with_margins(M_lo, M_hi, margins)

    def solve(active: list[int]) -> tuple[FloatArray, float] | None:
        import cvxpy as cp

        n = lo[0].shape[0]
        d = cp.Variable(n)
        g = cp.Variable() if gamma is None else cp.Constant(float(gamma))
        constraints = [d >= 1e-9]
        for i in active:
            if ceiling is not None:
                constraints.append(_psd(ceiling * lo[i] - cp.diag(d)))
            constraints += [_psd((1 + g) * lo[i] - cp.diag(d)), _psd(cp.diag(d) - (1 - g) * hi[i])]
        problem = cp.Problem(cp.Minimize(g if gamma is None else 0), constraints)
        if not _solved(problem):
            return None
        return np.asarray(d.value, dtype=float), float(np.asarray(g.value))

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
            raise InfeasibleDesignError(
                f"gamma = {gamma:g} is not achievable by a diagonal IN over this set: the least is {best:.6g}"
            )
        raise InfeasibleDesignError("the inertia design program has no solution")
    IN = solution[0]
    return IN, certified_gamma(IN, lo, hi)


def _with_margins(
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


def _solved(problem: Any) -> bool:
    """Solve with Clarabel; whether a solution came back (accuracy is verified by the caller)."""
    import cvxpy as cp

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "may be inaccurate": every answer is verified
        try:
            problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError:
            return False
    return problem.status in ("optimal", "optimal_inaccurate")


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
    lo, hi = _with_margins(M_lo, M_hi, margins)
    n = lo[0].shape[0]

    def at(radius: float) -> tuple[FloatArray, FloatArray] | None:
        def solve(active: list[int]) -> tuple[FloatArray, FloatArray] | None:
            import cvxpy as cp

            p, q = cp.Variable(n), cp.Variable(n)
            constraints = [p >= 1e-9, q >= 1e-9]
            for i in active:
                constraints += [_psd(X) for X in piafc_lmis(lo[i], hi[i], cp.diag(p), cp.diag(q), radius)]
                if ceiling is not None:
                    constraints.append(_psd(2 * ceiling * lo[i] - 2 * cp.diag(p) - cp.diag(q)))
            problem = cp.Problem(cp.Minimize(0), constraints)
            return (np.asarray(p.value, dtype=float), np.asarray(q.value, dtype=float)) if _solved(problem) else None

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
            raise InfeasibleDesignError(
                f"rho = {rho:g} is not certifiable for PIAFC by diagonal IN_P, IN_I over this set: the least "
                f"is {best:.6g}"
            )
    else:
        found = at(1.0 - tol)
        if found is None:
            raise InfeasibleDesignError("no diagonal IN_P, IN_I certifies a PIAFC estimator radius below 1 here")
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


@dataclass(frozen=True)
class CertifiedSet:
    """The inertias a design must hold for, as the corners of a grid over the joint box.

    Attributes
    ----------
    M_lo, M_hi : list of ndarray, shape (4, 4)
        At each grid corner, the least (``(1 - e) M_r``) and the largest
        (``(1 + e) M_r + M_payload``) inertia of the set, in [kg m^2].
    margin : ndarray, shape (4,)
        The diagonal interpolation margin D of every corner (the same everywhere).
    points : list of (float, float)
        The corners' arm angles in [rad].
    joint_box, payload_kg, inertia_error, grid, cell_margin, fit_residual
        As in :class:`InertiaDesign`.
    """

    M_lo: list[FloatArray]
    M_hi: list[FloatArray]
    margin: FloatArray
    points: list[tuple[float, float]]
    joint_box: tuple[tuple[float, float], tuple[float, float]]
    payload_kg: float
    inertia_error: float
    grid: tuple[int, int]
    cell_margin: float
    fit_residual: float


def certified_set(
    robot: MobileManipulator, *, payload_kg: float = 2.0, inertia_error: float = 0.2, grid: int | tuple[int, int] = 25
) -> CertifiedSet:
    """The grid corners and margins over which a certificate for ``robot`` is imposed (module docstring)."""
    payload_kg = as_positive(payload_kg, "payload_kg", allow_zero=True)
    inertia_error = as_positive(inertia_error, "inertia_error", allow_zero=True)
    if inertia_error >= 1:
        raise InvalidInputError(f"inertia_error = {inertia_error!r}, expected a fraction in [0, 1)")
    counts = (grid, grid) if isinstance(grid, int) else tuple(grid)
    if len(counts) != 2 or any(not isinstance(c, int) or c < 2 for c in counts):
        raise InvalidInputError(f"grid = {grid!r}, expected an integer >= 2 or two of them")
    nominal = mass_matrix_model(robot)
    loaded = mass_matrix_model(with_payload(robot, payload_kg)) if payload_kg > 0 else nominal
    scale_lo, scale_hi = 1.0 - inertia_error, 1.0 + inertia_error
    # The extremes of the set in the PSD order, as trigonometric models of their own.
    low = _model(scale_lo * nominal.coefficients, nominal.fit_residual)
    high = _model(scale_hi * nominal.coefficients + (loaded.coefficients - nominal.coefficients), loaded.fit_residual)
    box = robot.arm_joint_limits
    # The corners of an even partition of the box, and the cells' widths.
    axes = [np.linspace(lo, hi, c) for (lo, hi), c in zip(box, counts, strict=True)]
    widths = [(hi - lo) / (c - 1) for (lo, hi), c in zip(box, counts, strict=True)]
    points = [(float(a), float(b)) for a, b in itertools.product(*axes)]
    M_lo = [low(theta) for theta in points]
    M_hi = [high(theta) for theta in points]
    # One diagonal margin for every corner: scaled by the least diagonal of M_lo over the corners.
    scale = np.min([np.diag(a) for a in M_lo], axis=0)
    margin = np.maximum(low.interpolation_bound(widths, scale), high.interpolation_bound(widths, scale))
    return CertifiedSet(
        M_lo=M_lo,
        M_hi=M_hi,
        margin=margin,
        points=points,
        joint_box=(box[0], box[1]),
        payload_kg=payload_kg,
        inertia_error=inertia_error,
        grid=(counts[0], counts[1]),
        cell_margin=float(np.max(margin / scale)),
        fit_residual=max(nominal.fit_residual, loaded.fit_residual),
    )


def afc_inertia(
    robot: MobileManipulator,
    *,
    payload_kg: float = 2.0,
    inertia_error: float = 0.2,
    grid: int | tuple[int, int] = 25,
    gamma: float | None = None,
    Kd: float | None = None,
    Ts: float = 1e-3,
) -> InertiaDesign:
    """Design the AFC's diagonal IN for ``robot``, certified over the joint box, payloads and inertia errors.

    Parameters
    ----------
    robot : MobileManipulator
        The nominal robot (its URDF's arm joint limits give the box).
    payload_kg : float, optional
        Largest payload at the tip, from 0 (default 2 kg).
    inertia_error : float, optional
        Relative error of every body's inertial parameters, in [0, 1) (default 0.2).
    grid : int or (int, int), optional
        Grid corners along each arm angle, the box's edges included, >= 2.
    gamma : float, optional
        Ask for this contraction factor instead of the least.
    Kd, Ts : float, optional
        The RAC's arm velocity gain [1/s] and the sampling period [s]: keep every
        eigenvalue of ``M_r^-1 IN`` below :func:`full_loop_ceiling` ``(Kd, Ts)`` too.

    Returns
    -------
    InertiaDesign
        IN and its certificate: ``rho(I - M_r^-1 IN) <= gamma`` for every arm angle in the
        box, every payload in [0, payload_kg] and every body's inertia within
        ``+/-inertia_error`` (the estimator only; see the module's docstring).

    Raises
    ------
    InfeasibleDesignError
        The requested gamma is not achievable, or the grid is too coarse.
    """
    box = certified_set(robot, payload_kg=payload_kg, inertia_error=inertia_error, grid=grid)
    ceiling = None if Kd is None else full_loop_ceiling(Kd, Ts)
    margins = [box.margin] * len(box.M_lo)
    IN, best = design_inertia(box.M_lo, box.M_hi, margins, gamma=gamma, ceiling=ceiling)
    at_grid = max(
        max(estimator_radius(a, IN), estimator_radius(b, IN)) for a, b in zip(box.M_lo, box.M_hi, strict=True)
    )
    return _design(box, "rac-afc", IN, None, best, at_grid)


def piafc_inertia(
    robot: MobileManipulator,
    *,
    payload_kg: float = 2.0,
    inertia_error: float = 0.2,
    grid: int | tuple[int, int] = 25,
    rho: float | None = None,
    Kd: float | None = None,
    Ts: float = 1e-3,
) -> InertiaDesign:
    """Design RAC-PIAFC's diagonal IN_P and IN_I for ``robot``, certified like :func:`afc_inertia`.

    The certificate is :func:`piafc_lmis` at every grid corner (with the same interpolation
    margin, payloads and inertia errors): the PIAFC estimator's spectral radius is at most
    ``gamma`` over the whole set. The integral cannot beat the AFC's estimator in a slow
    direction: for one mode with ``p = IN_P/J``, the product of the two roots is ``1 - p``,
    so the radius is at least ``sqrt(1 - p)`` however IN_I is chosen.

    The full loop, for one mode as in :func:`full_loop_ceiling` (``k = Kd Ts``, ``q = Ts IN_I / J``),
    has the characteristic polynomial ``(z - 1)^3 + ((p + q) z - p)((1 + k) z - 1)``. Jury's
    conditions on it are ``P(1) = q k > 0``; ``-P(-1) > 0``, i.e. ``2p + q < 4 / (1 + k/2)``,
    the estimator's ``2p + q < 4`` lowered by the ceiling's factor; and
    ``1 - (p - 1)^2 > |q k + 2p - p (p + q)(1 + k)|``, which for small p and q reads
    ``p^2 k + p q (1 + k) > q k``: **the integral needs roughly ``q < p^2``**, or the RAC's
    velocity loop and the integral together oscillate. With ``Kd`` given, the design adds the
    first (linear) one, ``2 IN_P + Ts IN_I <= 4 (M_lo - D) / (1 + Kd Ts / 2)``; the second is
    not linear in (IN_P, IN_I), and the designed pair is checked against the full linear
    model instead (``analysis/afc_inertia_design.py``, ``tests/test_design.py``).

    Parameters
    ----------
    robot, payload_kg, inertia_error, grid
        As for :func:`afc_inertia`.
    rho : float, optional
        Ask for this radius instead of the least.
    Kd : float, optional
        The RAC's arm velocity gain [1/s]: add the full loop's upper boundary.
    Ts : float, optional
        Sampling period in [s] (default 1 ms).
    """
    box = certified_set(robot, payload_kg=payload_kg, inertia_error=inertia_error, grid=grid)
    margins = [box.margin] * len(box.M_lo)
    ceiling = None if Kd is None else full_loop_ceiling(Kd, Ts)
    IN_P, IN_I, best = design_piafc(box.M_lo, box.M_hi, margins, Ts=Ts, rho=rho, ceiling=ceiling)
    at_grid = max(
        max(np.abs(np.linalg.eigvals(piafc_estimator_matrix(M, IN_P, IN_I, Ts)))) for M in (*box.M_lo, *box.M_hi)
    )
    return _design(box, "rac-piafc", IN_P, IN_I, best, float(at_grid))


def _design(
    box: CertifiedSet, law: str, IN: FloatArray, IN_I: FloatArray | None, gamma: float, at_grid: float
) -> InertiaDesign:
    return InertiaDesign(
        IN=IN,
        gamma=gamma,
        gamma_grid=at_grid,
        joint_box=box.joint_box,
        payload_kg=box.payload_kg,
        inertia_error=box.inertia_error,
        grid=box.grid,
        cell_margin=box.cell_margin,
        fit_residual=box.fit_residual,
        law=law,
        IN_I=IN_I,
    )
