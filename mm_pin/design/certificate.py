"""Finitely many inertia pairs that certify a design over the arm's whole joint box: a grid, or adaptive cells.

Both methods rest on one lemma. On a cell (a box of widths ``h`` in the arm's coordinates),
M_r differs from the multilinear interpolation of its values at the cell's ``2^n_arm`` corners
by at most a diagonal ``D`` in the positive semi-definite order
(:meth:`~mm_pin.design.mass_model.MassMatrixModel.interpolation_bound`, from the proven
curvature bounds of M_r's exact model). Every condition the designs impose is linear in M
(``IN <= (1 + gamma) M_lo``, ``(1 - gamma) M_hi <= IN``, :func:`~mm_pin.design.programs.piafc_lmis`),
so imposed at the cell's corners on ``M_lo - D`` and ``M_hi + D`` it holds on the convex
combinations of the corners, and so everywhere in the cell. A set of cells covering the box,
each with its corners' pairs holding, certifies the box: that is a proof, not sampling.

* :func:`certified_set`, the **grid**: the corners of ``grid`` points per coordinate, one margin
  for every cell (the scale ``s`` of the margin being the least diagonal of M_lo over the
  corners). It costs ``grid^n_arm`` corners: 625 for two joints at ``grid = 25``, 15 625 for
  three, 390 625 for four.
* :func:`branch_and_bound`, **adaptive cells**: the design is solved over a small active set
  of pairs, then verified cell by cell over a partition of the box that starts as the box
  itself; a cell whose corners' pairs hold is certified; a cell where the design fails at a
  corner itself gives that corner (a point with no margin: a necessary condition of any
  design) to the active set; a cell where only the margin fails is split in two along the
  coordinate that contributes most to its margin, or, once its relative margin is below
  ``cell_margin``, gives its corners (with its margin) to the active set. The program is
  re-solved and the partition re-verified until every cell is certified. A cell's margin is
  fixed when it is made, with ``s`` the current design's scale (IN for RAC-AFC; the matrix
  M_lo is compared to in :func:`~mm_pin.design.programs.piafc_lmis`'s ``A`` for RAC-PIAFC): in
  that scale a relative margin ``beta`` costs about ``2 beta`` of ``1 - gamma``, however badly
  M_r is conditioned. The loop ends: cells below ``cell_margin`` are not split, so there are
  finitely many cells and corners, and every pass adds a pair the active set did not hold
  (the pairs it holds are satisfied by the program's answer, exactly, by construction of
  the reported gamma). Only the cells near where the design binds are refined, so the cost
  follows the binding region, not ``grid^n_arm``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from mm_pin.design.mass_model import MassMatrixModel, joint_box, set_extremes
from mm_pin.design.programs import (
    InfeasibleDesignError,
    afc_program,
    infeasible,
    pair_gamma,
    piafc_pair_excess,
    piafc_pair_radius,
    piafc_program,
    piafc_radius_search,
)
from mm_pin.errors import InvalidInputError
from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import FloatArray, as_positive

__all__ = [
    "CellPartition",
    "CertifiedSet",
    "branch_and_bound",
    "certified_set",
    "grid_corners",
]

#: The default largest relative margin of a cell whose corners enter the program (branch and bound).
DEFAULT_CELL_MARGIN = 2e-3
#: The default slack of the certificate, as a part of ``1 - gamma`` (branch and bound).
DEFAULT_SLACK = 0.02
#: The default largest number of cells before branch and bound gives up.
DEFAULT_MAX_CELLS = 200_000
#: The most corners a grid design takes (``grid^n_arm``): 1e8 would not fit in memory.
MAX_CORNERS = 1_000_000
#: Finest subdivision level per coordinate: cells' corners are integers in units of width / 2^LEVELS.
LEVELS = 60


@dataclass(frozen=True)
class CertifiedSet:
    """The inertias a design must hold for, as the corners of a grid over the joint box.

    Attributes
    ----------
    M_lo, M_hi : list of ndarray, shape (n, n)
        At each grid corner, the least (``(1 - e) M_r``) and the largest
        (``(1 + e) M_r + M_payload``) inertia of the set, in [kg m^2].
    margin : ndarray, shape (n,)
        The diagonal interpolation margin D of every corner (the same everywhere).
    points : list of tuple of float
        The corners' arm coordinates (n_arm each) in [rad] or [m].
    joint_box : tuple of (float, float)
        Each arm coordinate's range the certificate covers, [rad] or [m].
    payload_kg, inertia_error : float
        The largest payload at the tip and the relative inertia error covered.
    grid : tuple of int
        Grid corners along each arm coordinate (the box's edges included).
    cell_margin : float
        The relative interpolation margin ``max_a D_a / s_a`` used (the same at every corner).
    fit_residual : float
        How well M_r's model was checked, in [kg m^2].
    """

    M_lo: list[FloatArray]
    M_hi: list[FloatArray]
    margin: FloatArray
    points: list[tuple[float, ...]]
    joint_box: tuple[tuple[float, float], ...]
    payload_kg: float
    inertia_error: float
    grid: tuple[int, ...]
    cell_margin: float
    fit_residual: float


def validated_set(payload_kg: float, inertia_error: float) -> tuple[float, float]:
    """``payload_kg >= 0`` and ``inertia_error`` in [0, 1), validated."""
    payload_kg = as_positive(payload_kg, "payload_kg", allow_zero=True)
    inertia_error = as_positive(inertia_error, "inertia_error", allow_zero=True)
    if inertia_error >= 1:
        raise InvalidInputError(f"inertia_error = {inertia_error!r}, expected a fraction in [0, 1)")
    return payload_kg, inertia_error


def grid_corners(box: Sequence[tuple[float, float]], grid: int | Sequence[int]) -> int:
    """How many corners :func:`certified_set` would impose for this box: ``prod(grid_i)``."""
    counts = [grid] * len(box) if isinstance(grid, int) else list(grid)
    return int(np.prod(counts))


def certified_set(
    robot: MobileManipulator,
    *,
    payload_kg: float = 2.0,
    inertia_error: float = 0.2,
    grid: int | Sequence[int] = 25,
    box: Sequence[tuple[float, float]] | None = None,
) -> CertifiedSet:
    """The grid corners and margins over which a certificate for ``robot`` is imposed (module docstring).

    Parameters
    ----------
    robot : MobileManipulator
        Any arm of revolute and bounded prismatic joints.
    payload_kg, inertia_error : float, optional
        The set: payloads 0 - ``payload_kg`` at the tip, body inertias within ``+/-inertia_error``.
    grid : int or sequence of int, optional
        Corners per arm coordinate (>= 2), the box's edges included: ``grid^n_arm`` in all.
    box : sequence of (float, float), optional
        The joint box covered (default the URDF's limits; :func:`joint_box`).
    """
    payload_kg, inertia_error = validated_set(payload_kg, inertia_error)
    box = joint_box(robot, box)
    counts = (grid,) * len(box) if isinstance(grid, int) else tuple(grid)
    if len(counts) != len(box) or any(not isinstance(c, int) or c < 2 for c in counts):
        raise InvalidInputError(f"grid = {grid!r}, expected an integer >= 2 or {len(box)} of them")
    total = math.prod(counts)
    if total > MAX_CORNERS:
        raise InvalidInputError(
            f"grid = {grid!r} makes {total:.3g} corners over {len(box)} arm coordinate(s), expected at most "
            f"{MAX_CORNERS:.0e} (each is one inertia matrix in memory and one constraint of the program); "
            "use a coarser grid or method='branch-and-bound', which refines only where it must"
        )
    low, high, residual = set_extremes(robot, payload_kg, inertia_error)
    # The corners of an even partition of the box, and the cells' widths.
    axes = [np.linspace(lo, hi, c) for (lo, hi), c in zip(box, counts, strict=True)]
    widths = [(hi - lo) / (c - 1) for (lo, hi), c in zip(box, counts, strict=True)]
    points = [tuple(float(x) for x in p) for p in itertools.product(*axes)]
    M_lo = list(low.evaluate_grid(axes))  # the corners in the order of points
    M_hi = list(high.evaluate_grid(axes))
    # One diagonal margin for every corner: scaled by the least diagonal of M_lo over the corners.
    scale = np.min([np.diag(a) for a in M_lo], axis=0)
    margin = np.maximum(low.interpolation_bound(widths, scale), high.interpolation_bound(widths, scale))
    return CertifiedSet(
        M_lo=M_lo,
        M_hi=M_hi,
        margin=margin,
        points=points,
        joint_box=box,
        payload_kg=payload_kg,
        inertia_error=inertia_error,
        grid=counts,
        cell_margin=float(np.max(margin / scale)),
        fit_residual=residual,
    )


# ------------------------------------------------------------------ branch and bound
class Law(Protocol):
    """A design program as branch and bound drives it: solve over pairs, then judge other pairs."""

    def solve(self, lo: FloatArray, hi: FloatArray) -> None:
        """Solve over the pairs ``lo``, ``hi`` (p, n, n), margins included; keep the answer."""

    def hi_scale(self) -> FloatArray:
        """The positive diagonal (n,) that M_hi is compared to in the answer (for M_hi's margins)."""

    def violation(self, lo: FloatArray, hi: FloatArray) -> FloatArray:
        """Per pair (p,), > 0 where the answer fails it; <= 0 at every pair it was solved over."""


@dataclass
class AFCLaw:
    """RAC-AFC's program (:func:`~mm_pin.design.programs.afc_program`): least gamma, then gamma per pair.

    A pair holds when its gamma is at most the answer's ``gamma`` plus the slack
    ``slack (1 - gamma)`` (and 1e-9): the certificate then bounds gamma by that, a small part of
    ``1 - gamma`` above the program's value (exactly at the pairs the program held).
    """

    ceiling: float | None = None
    slack: float = 0.0
    IN: FloatArray = field(default_factory=lambda: np.zeros(0))
    gamma: float = float("nan")

    def solve(self, lo: FloatArray, hi: FloatArray) -> None:
        failures: list[str] = []
        solution = afc_program(list(lo), list(hi), ceiling=self.ceiling, failures=failures)(range(len(lo)))
        if solution is None:
            raise infeasible("the inertia design program has no solution", failures)
        self.IN = solution[0]
        self.gamma = float(pair_gamma(self.IN, lo, hi)[0].max())

    @property
    def bound(self) -> float:
        """The gamma every pair is held to."""
        return self.gamma + self.slack * abs(1.0 - self.gamma) + 1e-9

    def hi_scale(self) -> FloatArray:
        """``IN / (1 - gamma)``: the answer holds ``M_hi <= IN / (1 - gamma)``."""
        return self.IN / max(1.0 - self.gamma, 1e-12)

    def violation(self, lo: FloatArray, hi: FloatArray) -> FloatArray:
        gamma, top = pair_gamma(self.IN, lo, hi)
        out = gamma - self.bound
        if self.ceiling is not None:
            out = np.maximum(out, top / self.ceiling - 1.0 - 1e-7)  # design_inertia's tolerance
        return out


@dataclass
class PIAFCLaw:
    """RAC-PIAFC's program (:func:`~mm_pin.design.programs.piafc_program`): least radius by bisection.

    Each solve starts its bisection from the previous radius (the active set only grows, so
    the least radius only rises); the radius kept is the one certified exactly at the pairs.
    A pair holds when :func:`~mm_pin.design.programs.piafc_lmis` holds at it at the radius plus
    the slack ``slack (1 - rho)``: the certified radius.
    """

    ceiling: float | None = None
    slack: float = 0.0
    tol: float = 1e-4
    P: FloatArray = field(default_factory=lambda: np.zeros(0))
    Q: FloatArray = field(default_factory=lambda: np.zeros(0))
    rho: float = float("nan")
    hint: float | None = None

    def solve(self, lo: FloatArray, hi: FloatArray) -> None:
        pairs_lo, pairs_hi, every = list(lo), list(hi), range(len(lo))

        failures: list[str] = []

        def feasible(radius: float) -> tuple[FloatArray, FloatArray] | None:
            return piafc_program(pairs_lo, pairs_hi, radius, ceiling=self.ceiling, failures=failures)(every)

        (self.P, self.Q), self.hint = piafc_radius_search(feasible, tol=self.tol, lower=self.hint, failures=failures)
        self.rho = piafc_pair_radius(self.P, self.Q, lo, hi)
        if not self.bound < 1.0:
            raise InfeasibleDesignError("no diagonal IN_P, IN_I certifies a PIAFC estimator radius below 1 here")

    @property
    def bound(self) -> float:
        """The radius every pair is held to."""
        return self.rho + self.slack * (1.0 - self.rho)

    def hi_scale(self) -> FloatArray:
        """``P / (1 - rho^2)``: the answer holds ``M_hi <= IN_P / (1 - rho^2)`` (:func:`piafc_lmis`'s B)."""
        return self.P / max(1.0 - self.rho**2, 1e-12)

    def violation(self, lo: FloatArray, hi: FloatArray) -> FloatArray:
        excess = piafc_pair_excess(self.P, self.Q, lo, hi, self.bound, self.ceiling)
        return np.where(excess < 0, excess, np.maximum(excess, np.finfo(float).tiny))


@dataclass(frozen=True)
class CellPartition:
    """The cells branch and bound certified, and the program's active set.

    Attributes
    ----------
    lower, widths : ndarray, shape (cells, n_arm)
        Each cell's lowest corner and its widths, [rad] or [m].
    lo_margins : ndarray, shape (cells, n, n)
        Each cell's margin of M_lo, ``D_lo`` (positive semi-definite), [kg m^2].
    hi_margins : ndarray, shape (cells, n, n)
        Each cell's margin of M_hi, ``D_hi``, [kg m^2].
    relative_margins : ndarray, shape (cells,)
        ``max(beta_lo, beta_hi)`` per cell: about the relative part of ``1 - gamma`` it costs.
    cell_corners : ndarray of int, shape (cells, 2^n_arm)
        Each cell's corners, as rows of ``corners``.
    corners : ndarray, shape (corners, n_arm)
        Every cell's corners, once each, [rad] or [m].
    M_lo, M_hi : ndarray, shape (corners, n, n)
        The set's extremes at those corners, [kg m^2].
    points : ndarray, shape (sdp_points, n_arm)
        The active set's points (a corner may enter more than once, with different margins).
    active_lo, active_hi : ndarray, shape (sdp_points, n, n)
        The active set's pairs, margins included, [kg m^2].
    passes : int
        Programs solved.
    """

    lower: FloatArray
    widths: FloatArray
    lo_margins: FloatArray
    hi_margins: FloatArray
    relative_margins: FloatArray
    cell_corners: np.ndarray
    corners: FloatArray
    M_lo: FloatArray
    M_hi: FloatArray
    points: FloatArray
    active_lo: FloatArray
    active_hi: FloatArray
    passes: int

    @property
    def cells(self) -> int:
        return int(self.lower.shape[0])

    @property
    def sdp_points(self) -> int:
        return int(self.points.shape[0])

    def pairs(self, chunk: int = 4096) -> Iterator[tuple[FloatArray, FloatArray]]:
        """Every cell's corner pairs ``(M_lo - D_lo, M_hi + D_hi)``, as stacks (p, n, n) of at most ``chunk`` cells."""
        for start in range(0, self.cells, chunk):
            rows = slice(start, start + chunk)
            yield _cell_pairs(
                self.M_lo, self.M_hi, self.cell_corners[rows], self.lo_margins[rows], self.hi_margins[rows]
            )


def _cell_pairs(
    M_lo: FloatArray, M_hi: FloatArray, corner: np.ndarray, lo_margin: FloatArray, hi_margin: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The pairs ``(M_lo - D_lo, M_hi + D_hi)`` at the corners of cells, as stacks (c 2^n_arm, n, n)."""
    n = M_lo.shape[-1]
    lo = (M_lo[corner] - lo_margin[:, None]).reshape(-1, n, n)
    hi = (M_hi[corner] + hi_margin[:, None]).reshape(-1, n, n)
    return lo, hi


class _Corners:
    """The set's extremes at cell corners, each evaluated once (corners are integers on the box's dyadic lattice)."""

    def __init__(self, low: MassMatrixModel, high: MassMatrixModel, box: Sequence[tuple[float, float]]) -> None:
        self.low, self.high = low, high
        self.origin = np.array([lo for lo, _ in box])
        self.span = np.array([hi - lo for lo, hi in box])
        self.index: dict[bytes, int] = {}
        n = low.coefficients.shape[-1]
        self.M_lo = np.zeros((0, n, n))
        self.M_hi = np.zeros((0, n, n))
        self.points = np.zeros((0, len(box)))

    def __len__(self) -> int:
        return len(self.index)

    def lookup(self, keys: np.ndarray) -> np.ndarray:
        """The rows of these corners (int64 lattice keys (p, n_arm)), evaluating the new ones."""
        raw = [row.tobytes() for row in np.ascontiguousarray(keys, dtype=np.int64)]
        new = {}
        for j, k in enumerate(raw):
            if k not in self.index and k not in new:
                new[k] = j
        if new:
            x = self.origin + keys[list(new.values())].astype(float) * self.span / 2.0**LEVELS
            start = len(self.index)
            self.index.update({k: start + j for j, k in enumerate(new)})
            self.M_lo = np.concatenate([self.M_lo, self.low.evaluate(x)])
            self.M_hi = np.concatenate([self.M_hi, self.high.evaluate(x)])
            self.points = np.concatenate([self.points, x])
        return np.array([self.index[k] for k in raw], dtype=np.int64)


@dataclass
class _Cells:
    """Cells as parallel arrays: dyadic position, corners, margins."""

    origin: np.ndarray  # (c, n_arm) int64: lowest corner, in units of span / 2^level
    level: np.ndarray  # (c, n_arm) int64
    corner: np.ndarray  # (c, 2^n_arm) rows of _Corners
    lo_margin: FloatArray  # (c, n, n)
    hi_margin: FloatArray  # (c, n, n)
    relative: FloatArray  # (c,)
    definite: np.ndarray  # (c,) bool: M_lo - D_lo positive definite at every corner
    uid: np.ndarray  # (c,) int64
    curvature: FloatArray  # (c, 2, n_arm, n, n): the parts of M_lo's and M_hi's curvature that hurt; (c, 0) once kept

    def take(self, rows: np.ndarray) -> _Cells:
        return _Cells(**{f: getattr(self, f)[rows] for f in _CELL_FIELDS})

    def settled(self) -> _Cells:
        """These cells without their curvature (kept in the partition, never split again in this pass)."""
        kept = {f: getattr(self, f) for f in _CELL_FIELDS[:-1]}
        return _Cells(**kept, curvature=np.zeros((len(self.uid), 0)))

    @staticmethod
    def join(parts: Sequence[_Cells]) -> _Cells:
        return _Cells(**{f: np.concatenate([getattr(p, f) for p in parts]) for f in _CELL_FIELDS})


_CELL_FIELDS = ("origin", "level", "corner", "lo_margin", "hi_margin", "relative", "definite", "uid", "curvature")


class _Maker:
    """Makes cells: their corners (shared, cached) and their one-sided margins from M's local curvature.

    On a cell of centre ``c`` and widths ``h``, along coordinate ``i`` the second derivative of M
    deviates from its value at ``c`` by at most ``T_i = sum_k (h_k / 2) T_ik`` (``-T_ik <= d_k d2_i M <= T_ik``
    anywhere: :meth:`~mm_pin.design.mass_model.MassMatrixModel.derivative_bound`), so
    ``d2_i M <= (d2_i M(c))+ + T_i`` and ``d2_i M >= -(d2_i M(c))- - T_i`` on the cell (``A+``, ``A-``: the
    positive and negative parts of a symmetric A). The interpolation lemma, one-sided
    (``f - I f = -int G f''``, ``G >= 0``, ``int G <= h^2 / 8``), gives

        M_lo >= I(M_lo) - D_lo,   D_lo = sum_i (h_i^2 / 8) ((d2_i M_lo(c))+ + T_i,lo)
        M_hi <= I(M_hi) + D_hi,   D_hi = sum_i (h_i^2 / 8) ((d2_i M_hi(c))- + T_i,hi)

    on the cell, ``I`` the multilinear interpolation of the corners' values. Only the curvature
    that can hurt enters: none for M_lo where it is concave. A cell's relative margin is the
    larger of ``lambda_max(W^-1/2 D_lo W^-1/2)``, W the mean of M_lo over its corners, and
    ``lambda_max(S^-1/2 D_hi S^-1/2)``, S the diagonal M_hi is compared to (:meth:`Law.hi_scale`):
    about the relative part of ``1 - gamma`` each costs.
    """

    def __init__(self, corners: _Corners, low: MassMatrixModel, high: MassMatrixModel) -> None:
        self.corners = corners
        self.low, self.high = low, high
        self.n_arm = low.n_arm
        unit = np.eye(self.n_arm, dtype=int)
        self.third_lo = np.array(
            [[low.derivative_bound(2 * unit[i] + unit[k]) for k in range(self.n_arm)] for i in range(self.n_arm)]
        )
        self.third_hi = np.array(
            [[high.derivative_bound(2 * unit[i] + unit[k]) for k in range(self.n_arm)] for i in range(self.n_arm)]
        )
        self.bits = np.array(list(itertools.product((0, 1), repeat=self.n_arm)), dtype=np.int64)
        self.next_uid = 0

    def curvature(self, origin: np.ndarray, level: np.ndarray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Per cell: widths (c, n_arm) and the parts that can hurt of M_lo's and M_hi's curvature (n_arm, c, n, n)."""
        widths = self.corners.span / 2.0 ** level.astype(float)
        centre = self.corners.origin + (origin + 0.5) * widths
        unit = np.eye(self.n_arm, dtype=int)
        lo = np.array([_positive(self.low.evaluate(centre, 2 * unit[i])) for i in range(self.n_arm)])
        hi = np.array([_positive(-self.high.evaluate(centre, 2 * unit[i])) for i in range(self.n_arm)])
        return widths, lo, hi

    def margins(self, widths: FloatArray, lo: FloatArray, hi: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``D_lo`` and ``D_hi`` (c, n, n) of cells of ``widths`` with these curvature parts (class docstring)."""
        D_lo = np.zeros(lo.shape[1:])
        D_hi = np.zeros(hi.shape[1:])
        for i in range(self.n_arm):
            weight = (widths[:, i] ** 2 / 8.0)[:, None, None]
            D_lo += weight * (lo[i] + np.tensordot(widths / 2.0, self.third_lo[i], axes=1))
            D_hi += weight * (hi[i] + np.tensordot(widths / 2.0, self.third_hi[i], axes=1))
        return D_lo, D_hi

    def make(self, origin: np.ndarray, level: np.ndarray, hi_scale: FloatArray) -> _Cells:
        keys = (origin[:, None, :] + self.bits[None, :, :]) << (LEVELS - level[:, None, :])
        corner = self.corners.lookup(keys.reshape(-1, self.n_arm)).reshape(len(origin), len(self.bits))
        M_lo = self.corners.M_lo[corner]  # (c, 2^n_arm, n, n)
        widths, lo, hi = self.curvature(origin, level)
        lo_margin, hi_margin = self.margins(widths, lo, hi)
        Li = np.linalg.inv(np.linalg.cholesky(M_lo.mean(axis=1)))
        beta_lo = np.linalg.eigvalsh(Li @ lo_margin @ np.swapaxes(Li, -1, -2))[:, -1]
        r = 1.0 / np.sqrt(np.asarray(hi_scale, dtype=float))
        beta_hi = np.linalg.eigvalsh(hi_margin * np.outer(r, r))[:, -1]
        least = np.linalg.eigvalsh(M_lo - lo_margin[:, None])[..., 0]
        uid = np.arange(self.next_uid, self.next_uid + len(origin), dtype=np.int64)
        self.next_uid += len(origin)
        return _Cells(
            origin=origin,
            level=level,
            corner=corner,
            lo_margin=lo_margin,
            hi_margin=hi_margin,
            relative=np.maximum(beta_lo, beta_hi),
            definite=np.all(least > 0, axis=1),
            uid=uid,
            curvature=np.stack([np.swapaxes(lo, 0, 1), np.swapaxes(hi, 0, 1)], axis=1),
        )

    def split_axis(self, cells: _Cells, law: Law, violation: FloatArray) -> np.ndarray:
        """Per cell, the coordinate whose halving lowers the cell's worst violation most.

        For each coordinate ``i`` the cell's margins are recomputed with ``h_i`` halved (its own
        curvature kept) and the answer's violation evaluated with them at the corner where it
        is worst (``violation``, (c, 2^n_arm), the cells' violations with their own margins).
        Where no halving lowers it (an infinite violation: M_lo - D_lo indefinite), the
        coordinate whose halving lowers M_lo's margin most, relative to M_lo.
        """
        if cells.curvature.shape[1]:
            widths = self.corners.span / 2.0 ** cells.level.astype(float)
            lo, hi = np.swapaxes(cells.curvature[:, 0], 0, 1), np.swapaxes(cells.curvature[:, 1], 0, 1)
        else:  # cells of an earlier pass
            widths, lo, hi = self.curvature(cells.origin, cells.level)
        rows = np.arange(len(cells.uid))
        worst = np.argmax(violation, axis=1)  # (c,): the corner where the cell fails most
        corner = cells.corner[rows, worst][:, None]
        current = violation[rows, worst]
        Li = np.linalg.inv(np.linalg.cholesky(self.corners.M_lo[cells.corner].mean(axis=1)))
        gain, part = [], []
        for i in range(self.n_arm):
            halved = widths.copy()
            halved[:, i] /= 2.0
            D_lo, D_hi = self.margins(halved, lo, hi)
            with np.errstate(invalid="ignore"):
                after = self._violation(cells, law, D_lo, D_hi, corner)[:, 0]
                gain.append(np.nan_to_num(current - after, nan=0.0, posinf=0.0, neginf=0.0))
            part.append(np.linalg.eigvalsh(Li @ (cells.lo_margin - D_lo) @ np.swapaxes(Li, -1, -2))[:, -1])
        gains, parts = np.array(gain), np.array(part)
        return np.where(gains.max(axis=0) > 0, np.argmax(gains, axis=0), np.argmax(parts, axis=0))

    def _violation(
        self,
        cells: _Cells,
        law: Law,
        lo_margin: FloatArray,
        hi_margin: FloatArray,
        corner: np.ndarray | None = None,
    ) -> FloatArray:
        """Per cell and corner (c, k): the answer's violation there with these margins (every corner by default)."""
        corner = cells.corner if corner is None else corner
        lo, hi = _cell_pairs(self.corners.M_lo, self.corners.M_hi, corner, lo_margin, hi_margin)
        return law.violation(lo, hi).reshape(corner.shape)


def _positive(A: FloatArray) -> FloatArray:
    """The positive parts ``U max(Lambda, 0) U^T`` of a stack of symmetric matrices (c, n, n)."""
    lam, U = np.linalg.eigh(0.5 * (A + np.swapaxes(A, -1, -2)))
    return (U * np.maximum(lam, 0.0)[:, None, :]) @ np.swapaxes(U, -1, -2)


def branch_and_bound(
    low: MassMatrixModel,
    high: MassMatrixModel,
    box: Sequence[tuple[float, float]],
    law: Law,
    *,
    cell_margin: float = DEFAULT_CELL_MARGIN,
    max_cells: int = DEFAULT_MAX_CELLS,
    cuts_per_pass: int = 16,
) -> CellPartition:
    """Solve ``law`` over an active set and certify its answer over ``box`` with adaptive cells (module docstring).

    Parameters
    ----------
    low, high : MassMatrixModel
        The set's extremes M_lo and M_hi.
    box : sequence of (float, float)
        The arm coordinates' ranges, [rad] or [m].
    law : Law
        The program (:class:`AFCLaw`, :class:`PIAFCLaw`); it holds the certified answer on return.
    cell_margin : float, optional
        The largest relative margin of a cell whose corners enter the program.
    max_cells : int, optional
        Give up beyond this many cells.
    cuts_per_pass : int, optional
        The most points, and the most cells' pairs, added to the active set per pass.

    Returns
    -------
    CellPartition
        The certified cells; ``law``'s answer holds at every cell's corners with its margins.

    Raises
    ------
    InfeasibleDesignError
        The program has no solution, or more than ``max_cells`` cells would be needed.
    """
    if not cell_margin > 0:
        raise InvalidInputError(f"cell_margin = {cell_margin!r}, expected > 0")
    n_arm = len(box)
    corners = _Corners(low, high, box)
    maker = _Maker(corners, low, high)
    # The active set: pairs (M_lo - D_lo, M_hi + D_hi), keyed by (corner, cell), cell -1 for a point on its own.
    active_lo: list[FloatArray] = []
    active_hi: list[FloatArray] = []
    active_points: list[FloatArray] = []
    keys: set[tuple[int, int]] = set()
    imposed = np.zeros(0, dtype=bool)  # per corner: imposed on its own

    def impose(key: tuple[int, int], lo: FloatArray, hi: FloatArray) -> None:
        keys.add(key)
        active_lo.append(lo)
        active_hi.append(hi)
        active_points.append(corners.points[key[0]])

    centre = corners.lookup(np.full((1, n_arm), 1 << (LEVELS - 1), dtype=np.int64))[0]  # seed: the box's centre
    impose((int(centre), -1), corners.M_lo[centre], corners.M_hi[centre])
    law.solve(np.array(active_lo), np.array(active_hi))
    passes = 1
    zeros = np.zeros((1, n_arm), np.int64)
    leaves = maker.make(zeros, zeros, law.hi_scale())

    point_violation = np.zeros(0)  # per corner, for the current answer (extended as corners are made)

    def failing_points() -> np.ndarray:
        """Per corner: the answer fails it on its own, and it is not imposed on its own yet."""
        nonlocal imposed, point_violation
        new = slice(len(point_violation), len(corners))
        point_violation = np.concatenate([point_violation, law.violation(corners.M_lo[new], corners.M_hi[new])])
        imposed = np.concatenate([imposed, np.zeros(len(corners) - len(imposed), dtype=bool)])
        return (point_violation > 0) & ~imposed

    def cell_violation(cells: _Cells) -> FloatArray:
        """Per cell and corner (c, 2^n_arm): the answer's violation of the corner's pair with the cell's margins."""
        out: list[FloatArray] = [np.zeros((0, len(maker.bits)))]
        for start in range(0, len(cells.uid), 4096):
            rows = slice(start, start + 4096)
            lo, hi = _cell_pairs(
                corners.M_lo, corners.M_hi, cells.corner[rows], cells.lo_margin[rows], cells.hi_margin[rows]
            )
            out.append(law.violation(lo, hi).reshape(cells.corner[rows].shape))
        return np.concatenate(out)

    while True:
        bad = failing_points()
        settled = not np.any(bad)  # the answer holds at every corner on its own: margins next
        queue, kept, candidates, stalled = leaves, [], [], 0
        while len(queue.uid):
            violation = cell_violation(queue)
            failing = np.any(violation > 0, axis=1)
            if settled:
                bad = failing_points()  # the corners made in this pass
            pointwise = failing & np.any(bad[queue.corner], axis=1)  # cut there first, split later
            small = failing & ~pointwise & (queue.relative <= cell_margin) & queue.definite
            hold = ~failing | pointwise | small if settled else np.ones(len(failing), dtype=bool)
            kept.append(queue.take(np.nonzero(hold)[0]).settled())
            for row in np.nonzero(small)[0]:
                lo, hi = queue.lo_margin[row], queue.hi_margin[row]
                new = [
                    (float(violation[row, j]), (int(queue.corner[row, j]), int(queue.uid[row])), lo, hi)
                    for j in np.nonzero(violation[row] > 0)[0]
                    if (int(queue.corner[row, j]), int(queue.uid[row])) not in keys
                ]
                candidates += new
                stalled += not new
            split = ~hold
            if not np.any(split):
                break
            parent = queue.take(np.nonzero(split)[0])
            if int(parent.level.max()) >= LEVELS:
                raise InfeasibleDesignError("branch and bound reached its finest cells without a certificate")
            axis = maker.split_axis(parent, law, violation[split])
            step = np.eye(n_arm, dtype=np.int64)[axis]
            origin = np.concatenate([parent.origin * (1 + step), parent.origin * (1 + step) + step])
            level = np.concatenate([parent.level + step] * 2)
            queue = maker.make(origin, level, law.hi_scale())
            if sum(len(k.uid) for k in kept) + len(queue.uid) > max_cells:
                raise InfeasibleDesignError(
                    f"branch and bound needs more than {max_cells} cells; raise cell_margin (now {cell_margin:g})"
                )
        leaves = _Cells.join(kept)
        bad = failing_points()
        points = sorted(np.nonzero(bad)[0], key=lambda i: -point_violation[i])[:cuts_per_pass]
        for i in points:
            impose((int(i), -1), corners.M_lo[i], corners.M_hi[i])
            imposed[i] = True
        for _, key, lo, hi in sorted(candidates, key=lambda c: -c[0])[:cuts_per_pass]:
            impose(key, corners.M_lo[key[0]] - lo, corners.M_hi[key[0]] + hi)
        if not points and not candidates:
            if stalled or not settled:
                raise InfeasibleDesignError(
                    "branch and bound cannot certify the program's answer: it fails pairs the program holds "
                    "(the solver's accuracy); a grid of corners (method='grid', mm-pin tune --method grid) "
                    "certifies the same set by another route"
                )
            break  # every cell is certified
        law.solve(np.array(active_lo), np.array(active_hi))
        passes += 1
        point_violation = np.zeros(0)  # a new answer
    widths = corners.span / 2.0 ** leaves.level.astype(float)
    return CellPartition(
        lower=corners.origin + leaves.origin * widths,
        widths=widths,
        lo_margins=leaves.lo_margin,
        hi_margins=leaves.hi_margin,
        relative_margins=leaves.relative,
        cell_corners=leaves.corner,
        corners=corners.points,
        M_lo=corners.M_lo,
        M_hi=corners.M_hi,
        points=np.array(active_points),
        active_lo=np.array(active_lo),
        active_hi=np.array(active_hi),
        passes=passes,
    )


def extremes(
    robot: MobileManipulator,
    payload_kg: float,
    inertia_error: float,
    box: Sequence[tuple[float, float]] | None = None,
) -> tuple[MassMatrixModel, MassMatrixModel, float, tuple[tuple[float, float], ...]]:
    """The validated set's extremes as models (:func:`~mm_pin.design.mass_model.set_extremes`) and the box."""
    payload_kg, inertia_error = validated_set(payload_kg, inertia_error)
    box = joint_box(robot, box)
    low, high, residual = set_extremes(robot, payload_kg, inertia_error)
    return low, high, residual, box
