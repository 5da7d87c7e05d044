"""The AFC's estimated inertia IN, designed with a certificate over the arm's whole joint box.

The AFC estimates the disturbance as ``tau_m - IN a_m`` from the measured acceleration of
the sample before; on the reduced dynamics ``M_r(q) nu_dot + h_r = tau + tau_d`` that
estimator's error obeys ``e_(k+1) = (I - IN M_r^-1) e_k`` (one sample of delay), so the
estimator is stable exactly when every eigenvalue of ``M_r^-1 IN`` lies in (0, 2), and its
error contracts at least by the factor ``gamma`` per sample when

    rho(I - M_r^-1 IN) <= gamma   <=>   (1 - gamma) M_r  <=  IN  <=  (1 + gamma) M_r

(the eigenvalues of ``M_r^-1 IN`` are those of the symmetric ``M_r^-1/2 IN M_r^-1/2``).
That pair is linear in the diagonal IN and in gamma together: minimising gamma is a
semidefinite program (cvxpy, solved by Clarabel; :mod:`mm_pin.design.programs`).

What the program is asked to hold for, and why finitely many constraints suffice:

* **Every arm configuration in the URDF's joint box**, for an arm of any number of revolute
  and (bounded) prismatic joints. M_r depends on the arm's coordinates only, and it is a
  trigonometric polynomial in each angle (a polynomial in each prismatic offset):
  :func:`mass_matrix_model` finds each coordinate's degree, fits the coefficients exactly
  on a tensor grid and checks the fit at random configurations (the check is part of the
  certificate: a robot whose M_r is not of that form is refused). From the coefficients,
  every entry's derivatives are bounded over the whole box (:mod:`mm_pin.design.mass_model`),
  so on a cell of widths ``h`` M_r differs from the multilinear interpolation of its values
  at the cell's corners by at most ``E_ab = sum_i K_i,ab h_i^2 / 8`` entrywise, hence by at
  most a diagonal D in the positive semi-definite order
  (:meth:`MassMatrixModel.interpolation_bound`). The conditions are linear in M: imposed at
  a cell's corners on ``M_lo - D`` and ``M_hi + D``, they hold everywhere in the cell
  (:mod:`mm_pin.design.certificate`). The cells are either a **grid** (``method="grid"``:
  ``grid^n_arm`` corners, the original method, kept for two joints) or **adaptive**
  (``method="branch-and-bound"``: the box split only where the design binds, and the
  design solved over a small active set of corners, then verified over every cell).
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

This module keeps every name it had: the model (:mod:`mm_pin.design.mass_model`), the
programs (:mod:`mm_pin.design.programs`) and the cells (:mod:`mm_pin.design.certificate`)
live in their own modules and are imported from here too.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from mm_pin.design.certificate import (
    DEFAULT_CELL_MARGIN,
    DEFAULT_MAX_CELLS,
    DEFAULT_SLACK,
    AFCLaw,
    CellPartition,
    CertifiedSet,
    PIAFCLaw,
    branch_and_bound,
    certified_set,
    extremes,
    grid_corners,
)
from mm_pin.design.mass_model import MassMatrixModel, joint_box, mass_matrix_model
from mm_pin.design.programs import (
    InfeasibleDesignError,
    certified_gamma,
    design_inertia,
    design_piafc,
    estimator_radius,
    full_loop_ceiling,
    pair_gamma,
    piafc_certified_radius,
    piafc_estimator_matrix,
    piafc_lmis,
    with_margins,
)
from mm_pin.errors import InvalidInputError
from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import FloatArray, as_positive

__all__ = [
    "METHODS",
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
    "grid_corners",
    "joint_box",
    "mass_matrix_model",
    "piafc_certified_radius",
    "piafc_estimator_matrix",
    "piafc_inertia",
    "piafc_lmis",
]

#: How the joint box is covered: a uniform grid of corners, or adaptive cells.
METHODS: tuple[str, ...] = ("grid", "branch-and-bound")


@dataclass(frozen=True)
class InertiaDesign:
    """A diagonal IN and its certificate.

    Attributes
    ----------
    IN : ndarray, shape (n,)
        The designed inertia estimate in [kg m^2], actuator order (IN_P for RAC-PIAFC).
    gamma : float
        Certified bound on the estimator's spectral radius over the whole set (stable
        when < 1): ``rho(I - M_r^-1 IN)`` for RAC-AFC, that of
        :func:`piafc_estimator_matrix` for RAC-PIAFC.
    gamma_grid : float
        The largest spectral radius at the certificate's corners themselves (the grid's,
        or every cell's), at the set's extremes.
    joint_box : tuple of (float, float)
        Each arm coordinate's range the certificate covers, [rad] (revolute) or [m] (prismatic).
    payload_kg : float
        The largest payload at the tip covered (from 0).
    inertia_error : float
        The relative error of every body's inertial parameters covered (+/-).
    grid : tuple of int
        Grid corners along each arm coordinate (the box's edges included); empty for
        branch and bound.
    cell_margin : float
        The largest relative interpolation margin ``max_a D_a / s_a`` of a cell (the same for
        every grid cell).
    fit_residual : float
        How well M_r's trigonometric model was checked, in [kg m^2].
    law : str
        ``"rac-afc"`` or ``"rac-piafc"``.
    IN_I : ndarray, shape (n,), or None
        RAC-PIAFC's integral inertia in [kg m^2/s]; None for RAC-AFC.
    method : str
        ``"grid"`` or ``"branch-and-bound"``.
    cells : int
        The certified cells: ``prod(grid_i - 1)`` for the grid.
    sdp_points : int
        The pairs the program was given: every grid corner, or branch and bound's active set.
    joint_names : tuple of str
        The arm joints' names, base to tip (for :meth:`toml`).
    joint_kinds : tuple of str
        ``"revolute"`` or ``"prismatic"`` per arm joint.
    partition : CellPartition or None
        Branch and bound's certified cells and active set; None for the grid.
    gain_margin : float
        RAC-AFC: the factor by which the loop gain of every mode may grow before the loop's
        fast boundary, certified over the set: the boundary (:func:`full_loop_ceiling` at
        ``Kd``, else the estimator's 2) over the largest eigenvalue of ``M_r^-1 IN``
        (1.35 is a symmetric disk margin of 0.3 on that boundary, ``1.15 / 0.85``). NaN for RAC-PIAFC.
    """

    IN: FloatArray
    gamma: float
    gamma_grid: float
    joint_box: tuple[tuple[float, float], ...]
    payload_kg: float
    inertia_error: float
    grid: tuple[int, ...]
    cell_margin: float
    fit_residual: float
    law: str = "rac-afc"
    IN_I: FloatArray | None = None
    method: str = "grid"
    cells: int = 0
    sdp_points: int = 0
    joint_names: tuple[str, ...] = ()
    joint_kinds: tuple[str, ...] = ()
    partition: CellPartition | None = field(default=None, repr=False, compare=False)
    gain_margin: float = float("nan")

    def toml(self) -> str:
        """The design as the ``[gains]`` lines a ``--config`` file accepts (IN, or IN_P and IN_I)."""

        def vector(v: FloatArray) -> str:
            return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"

        what = "rho(I - M_r^-1 IN)" if self.IN_I is None else "PIAFC estimator radius"
        lines = (
            "IN = " + vector(self.IN) if self.IN_I is None else f"IN_P = {vector(self.IN)}\nIN_I = {vector(self.IN_I)}"
        )
        names = self.joint_names or tuple(f"theta_{i + 1}" for i in range(len(self.joint_box)))
        kinds = self.joint_kinds or ("revolute",) * len(self.joint_box)
        box = ", ".join(
            f"{name} in [{lo:g}, {hi:g}] {'m' if kind == 'prismatic' else 'rad'}"
            for name, kind, (lo, hi) in zip(names, kinds, self.joint_box, strict=True)
        )
        return (
            f"# {self.law}, certified: {what} <= {self.gamma:.4f} over {box}, "
            f"payload 0-{self.payload_kg:g} kg, inertia +/-{100 * self.inertia_error:g} %\n"
            f"[gains]\n{lines}\n"
        )


def _method(robot: MobileManipulator, method: str | None) -> str:
    """``method``, or the default: the grid for an arm of at most two joints, branch and bound beyond."""
    if method is None:
        return "grid" if robot.layout.n_arm <= 2 else "branch-and-bound"
    if method not in METHODS:
        raise InvalidInputError(f"method = {method!r}, expected one of {METHODS}")
    return method


def afc_inertia(
    robot: MobileManipulator,
    *,
    payload_kg: float = 2.0,
    inertia_error: float = 0.2,
    grid: int | Sequence[int] = 25,
    gamma: float | None = None,
    Kd: float | None = None,
    Ts: float = 1e-3,
    method: str | None = None,
    cell_margin: float = DEFAULT_CELL_MARGIN,
    slack: float = DEFAULT_SLACK,
    max_cells: int = DEFAULT_MAX_CELLS,
    box: Sequence[tuple[float, float]] | None = None,
    gain_margin: float | None = None,
) -> InertiaDesign:
    """Design the AFC's diagonal IN for ``robot``, certified over the joint box, payloads and inertia errors.

    Parameters
    ----------
    robot : MobileManipulator
        The nominal robot (its URDF's arm joint limits give the box; an unbounded revolute
        joint covers [-pi, pi]).
    payload_kg : float, optional
        Largest payload at the tip, from 0 (default 2 kg).
    inertia_error : float, optional
        Relative error of every body's inertial parameters, in [0, 1) (default 0.2).
    grid : int or sequence of int, optional
        ``method="grid"``: corners along each arm coordinate, the box's edges included, >= 2.
    gamma : float, optional
        Ask for this contraction factor instead of the least.
    Kd, Ts : float, optional
        The RAC's arm velocity gain [1/s] and the sampling period [s]: keep every
        eigenvalue of ``M_r^-1 IN`` below :func:`full_loop_ceiling` ``(Kd, Ts)`` too.
    method : {"grid", "branch-and-bound"}, optional
        How the box is covered (:mod:`mm_pin.design.certificate`); default the grid for an
        arm of at most two joints, branch and bound beyond (a grid costs ``grid^n_arm`` corners).
    cell_margin : float, optional
        Branch and bound: the largest relative margin of a cell whose corners enter the
        program (about that part of ``1 - gamma`` is lost to it).
    slack : float, optional
        Branch and bound: a cell is certified when its corners hold at the program's gamma
        plus ``slack (1 - gamma)``, the certified gamma is then at most that.
    max_cells : int, optional
        Branch and bound: give up beyond this many cells.
    box : sequence of (float, float), optional
        The part of the joint box to certify over, one ``(lo, hi)`` per arm coordinate,
        within the URDF's limits (default all of it): for example the range a task holds
        the arm in (an arm of many joints costs many cells over its whole box).
    gain_margin : float, optional
        A robustness target, > 1: the least-gamma IN is scaled so that the loop keeps exactly
        this gain margin to its fast boundary over the whole set (:attr:`InertiaDesign.gain_margin`).
        The least-gamma IN sits as low as the largest payload needs; a larger IN under the
        boundary raises the full loop's margins (docs/design.md: on the paper's circle
        with the tuned RAC gains, scaling the grid-25 design by 1, 2, 4, 6 gave disk margins
        0.040, 0.082, 0.171, 0.267, and by 8 an unstable loop), but the target here is the
        certified one to the fast boundary: scaling down to meet it lowers the sampled margin.
        The certified gamma is then that of the scaled IN.

    Returns
    -------
    InertiaDesign
        IN and its certificate: ``rho(I - M_r^-1 IN) <= gamma`` for every arm configuration
        in the box, every payload in [0, payload_kg] and every body's inertia within
        ``+/-inertia_error`` (the estimator only; see the module's docstring).

    Raises
    ------
    InfeasibleDesignError
        The requested gamma is not achievable (not certified, for branch and bound), or
        the grid is too coarse.
    InvalidInputError
        The robot's M_r is not captured by the model, or a prismatic joint is unbounded.
    """
    method = _method(robot, method)
    if gain_margin is not None and not as_positive(gain_margin, "gain_margin") > 1.0:
        raise InvalidInputError(f"gain_margin = {gain_margin:g}, expected a factor > 1")
    if gain_margin is not None and gamma is not None:
        raise InvalidInputError(
            "gamma and gain_margin both given: scaling IN to the gain margin changes its gamma; ask for one"
        )
    ceiling = None if Kd is None else full_loop_ceiling(Kd, Ts)
    if method == "grid":
        corners = certified_set(robot, payload_kg=payload_kg, inertia_error=inertia_error, grid=grid, box=box)
        margins = [corners.margin] * len(corners.M_lo)
        IN, best = design_inertia(corners.M_lo, corners.M_hi, margins, gamma=gamma, ceiling=ceiling)
        lo, hi = with_margins(corners.M_lo, corners.M_hi, margins)
        IN, best, reached = _to_gain_margin(
            IN, best, lambda: iter([(np.array(lo), np.array(hi))]), ceiling, gain_margin
        )
        at_grid = max(
            max(estimator_radius(a, IN), estimator_radius(b, IN))
            for a, b in zip(corners.M_lo, corners.M_hi, strict=True)
        )
        return replace(_grid_design(robot, corners, "rac-afc", IN, None, best, at_grid), gain_margin=reached)
    low, high, residual, joints = extremes(robot, payload_kg, inertia_error, box)
    law = AFCLaw(ceiling=ceiling, slack=as_positive(slack, "slack", allow_zero=True))
    cells = branch_and_bound(low, high, joints, law, cell_margin=cell_margin, max_cells=max_cells)
    best = max(float(pair_gamma(law.IN, lo, hi)[0].max()) for lo, hi in cells.pairs())
    if gamma is not None and best > gamma:
        raise InfeasibleDesignError(
            f"gamma = {gamma:g} is not certified by a diagonal IN over this set: the least certified is {best:.6g}"
        )
    IN, best, reached = _to_gain_margin(law.IN, best, cells.pairs, ceiling, gain_margin)
    r = 1.0 / np.sqrt(IN)
    mu = np.linalg.eigvalsh(np.concatenate([cells.M_lo, cells.M_hi]) * np.outer(r, r))
    at_corners = float(np.max(np.maximum(np.abs(1.0 - 1.0 / mu[:, 0]), np.abs(1.0 - 1.0 / mu[:, -1]))))
    design = _cell_design(
        robot, cells, joints, payload_kg, inertia_error, residual, "rac-afc", IN, None, best, at_corners
    )
    return replace(design, gain_margin=reached)


def _to_gain_margin(
    IN: FloatArray,
    gamma: float,
    pairs: Callable[[], Iterator[tuple[FloatArray, FloatArray]]],
    ceiling: float | None,
    target: float | None,
) -> tuple[FloatArray, float, float]:
    """``IN`` scaled to the gain margin ``target`` (if given) over the certificate's ``pairs()``: (IN, gamma, margin).

    The pairs are the certificate's ``(M_lo - D, M_hi + D)`` stacks, chunk by chunk: an
    eigenvalue bound there holds over the whole set (the conditions are linear in M). The
    margin is the loop's boundary (``ceiling``, else the estimator's 2) over the largest
    eigenvalue of ``M_r^-1 IN`` there; scaling IN scales every eigenvalue, so the target is
    met exactly.
    """
    boundary = 2.0 if ceiling is None else ceiling
    top = max(float(pair_gamma(IN, lo, hi)[1].max()) for lo, hi in pairs())
    if target is None:
        return IN, gamma, boundary / top
    scale = boundary / target / top
    IN = IN * scale
    gamma = max(float(pair_gamma(IN, lo, hi)[0].max()) for lo, hi in pairs())
    return IN, gamma, boundary / (top * scale)


def piafc_inertia(
    robot: MobileManipulator,
    *,
    payload_kg: float = 2.0,
    inertia_error: float = 0.2,
    grid: int | Sequence[int] = 25,
    rho: float | None = None,
    Kd: float | None = None,
    Ts: float = 1e-3,
    method: str | None = None,
    cell_margin: float = DEFAULT_CELL_MARGIN,
    slack: float = DEFAULT_SLACK,
    max_cells: int = DEFAULT_MAX_CELLS,
    box: Sequence[tuple[float, float]] | None = None,
) -> InertiaDesign:
    """Design RAC-PIAFC's diagonal IN_P and IN_I for ``robot``, certified like :func:`afc_inertia`.

    The certificate is :func:`piafc_lmis` at every corner of the certificate's cells (with
    the cell's interpolation margin, payloads and inertia errors): the PIAFC estimator's
    spectral radius is at most ``gamma`` over the whole set. The integral cannot beat the
    AFC's estimator in a slow direction: for one mode with ``p = IN_P/J``, the product of the
    two roots is ``1 - p``, so the radius is at least ``sqrt(1 - p)`` however IN_I is chosen.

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
    robot, payload_kg, inertia_error, grid, method, cell_margin, slack, max_cells, box
        As for :func:`afc_inertia` (the slack applies to the radius).
    rho : float, optional
        Ask for this radius instead of the least.
    Kd : float, optional
        The RAC's arm velocity gain [1/s]: add the full loop's upper boundary.
    Ts : float, optional
        Sampling period in [s] (default 1 ms).
    """
    method = _method(robot, method)
    ceiling = None if Kd is None else full_loop_ceiling(Kd, Ts)
    if method == "grid":
        corners = certified_set(robot, payload_kg=payload_kg, inertia_error=inertia_error, grid=grid, box=box)
        margins = [corners.margin] * len(corners.M_lo)
        IN_P, IN_I, best = design_piafc(corners.M_lo, corners.M_hi, margins, Ts=Ts, rho=rho, ceiling=ceiling)
        at_grid = max(
            max(np.abs(np.linalg.eigvals(piafc_estimator_matrix(M, IN_P, IN_I, Ts))))
            for M in (*corners.M_lo, *corners.M_hi)
        )
        return _grid_design(robot, corners, "rac-piafc", IN_P, IN_I, best, float(at_grid))
    Ts = as_positive(Ts, "Ts")
    low, high, residual, joints = extremes(robot, payload_kg, inertia_error, box)
    law = PIAFCLaw(ceiling=ceiling, slack=as_positive(slack, "slack", allow_zero=True))
    cells = branch_and_bound(low, high, joints, law, cell_margin=cell_margin, max_cells=max_cells)
    best = law.bound  # every cell's corner pairs hold at it: branch and bound's last pass verified them all
    if rho is not None and best > rho:
        raise InfeasibleDesignError(
            f"rho = {rho:g} is not certified for PIAFC by diagonal IN_P, IN_I over this set: the least "
            f"certified is {best:.6g}"
        )
    IN_P, IN_I = law.P, law.Q / Ts
    at_corners = _piafc_radius_at(np.concatenate([cells.M_lo, cells.M_hi]), IN_P, IN_I, Ts)
    return _cell_design(
        robot, cells, joints, payload_kg, inertia_error, residual, "rac-piafc", IN_P, IN_I, best, at_corners
    )


def _piafc_radius_at(M: FloatArray, IN_P: FloatArray, IN_I: FloatArray, Ts: float) -> float:
    """The largest spectral radius of :func:`piafc_estimator_matrix` over a stack of inertias (p, n, n)."""
    n = M.shape[-1]
    P, I_ = np.diag(IN_P), np.diag(IN_I)
    out = 0.0
    for start in range(0, len(M), 4096):
        part = M[start : start + 4096]
        top = np.concatenate([np.eye(n) - np.linalg.solve(part, P + Ts * I_), -np.linalg.solve(part, I_)], axis=2)
        bottom = np.broadcast_to(np.hstack([Ts * np.eye(n), np.eye(n)]), top.shape)
        out = max(out, float(np.abs(np.linalg.eigvals(np.concatenate([top, bottom], axis=1))).max()))
    return out


def _joint_names(robot: MobileManipulator) -> tuple[str, ...]:
    return tuple(j.name for j in robot.layout.arm)


def _joint_kinds(robot: MobileManipulator) -> tuple[str, ...]:
    return tuple(j.kind for j in robot.layout.arm)


def _grid_design(
    robot: MobileManipulator,
    box: CertifiedSet,
    law: str,
    IN: FloatArray,
    IN_I: FloatArray | None,
    gamma: float,
    at_grid: float,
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
        method="grid",
        cells=int(np.prod([c - 1 for c in box.grid])),
        sdp_points=len(box.M_lo),
        joint_names=_joint_names(robot),
        joint_kinds=_joint_kinds(robot),
    )


def _cell_design(
    robot: MobileManipulator,
    cells: CellPartition,
    joints: tuple[tuple[float, float], ...],
    payload_kg: float,
    inertia_error: float,
    residual: float,
    law: str,
    IN: FloatArray,
    IN_I: FloatArray | None,
    gamma: float,
    at_corners: float,
) -> InertiaDesign:
    return InertiaDesign(
        IN=IN,
        gamma=gamma,
        gamma_grid=at_corners,
        joint_box=joints,
        payload_kg=float(payload_kg),
        inertia_error=float(inertia_error),
        grid=(),
        cell_margin=float(cells.relative_margins.max()),
        fit_residual=residual,
        law=law,
        IN_I=IN_I,
        method="branch-and-bound",
        cells=cells.cells,
        sdp_points=cells.sdp_points,
        joint_names=_joint_names(robot),
        joint_kinds=_joint_kinds(robot),
        partition=cells,
    )
