"""M_r over the arm's joint box as an exact trigonometric-polynomial model, with proven derivative bounds.

The reduced inertia ``M_r`` (n x n, n = 2 wheels + n_arm joints) depends on the arm's
coordinates only. Along a revolute coordinate ``theta_i`` every entry is a trigonometric
polynomial (the joint's rotation enters through ``cos theta_i`` and ``sin theta_i``, at most
squared when a body's inertia is seen through two rotations: degree 1 for a planar chain,
2 for a pitch joint after a yaw joint); along a prismatic coordinate ``d_i`` it is a polynomial
(the offset enters a body's position, at most squared). So

    M_r(theta) = sum_k C_k prod_i phi_(i, k_i)(theta_i)

with ``phi = exp(1j k theta)``, ``k = -d_i .. d_i`` for a revolute coordinate and
``phi = u^k``, ``u = (d - centre_i) / half_i`` in [-1, 1] over the box, ``k = 0 .. d_i``, for a
prismatic one. :func:`mass_matrix_model` finds each coordinate's degree ``d_i`` (the least
one that reproduces M_r along that coordinate, up to :data:`MAX_DEGREE`), samples M_r on the
tensor grid of ``2 d_i + 1`` equispaced angles (``d_i + 1`` Chebyshev nodes for a prismatic
coordinate), computes the coefficients exactly (a discrete Fourier transform along a
revolute axis, the Vandermonde inverse along a prismatic one) and checks the model against
Pinocchio at random configurations (1e-10 relative): a robot whose M_r is not captured is
refused, naming the coordinate when one is at fault.

From the coefficients, since ``|exp(1j k theta)| = 1`` and ``|u^k| <= 1`` in the box, every
entry's derivatives are bounded over the whole box by::

    |d M_ab / dx_i|     <= sum_k |C_k,ab| w1_i(k_i),   w1 = |k|  (revolute),  k / half_i      (prismatic)
    |d2 M_ab / dx_i^2|  <= sum_k |C_k,ab| w2_i(k_i),   w2 = k^2  (revolute),  k (k-1) / half_i^2 (prismatic)

(:attr:`MassMatrixModel.gradient_bounds`, :attr:`MassMatrixModel.curvature_bounds`). For the
packaged two-joint arm the model and its curvature bounds are those of the original
``cos(k . theta)`` form: the pair ``k, -k`` contributes ``2 |C_k| = hypot(a_k, b_k)``.

The same holds in the positive semi-definite order, matrix by matrix: with ``psi`` the
coordinate's derivative of a basis function (``|psi| <= w``) and ``|A|`` the matrix absolute
value of a symmetric ``A`` (``-|A| <= a A <= |A|`` for ``|a| <= 1``),
``Re(C_k psi) = Re C_k Re psi - Im C_k Im psi`` lies between ``-+ w (|Re C_k| + |Im C_k|)``, so::

    -G_i <= d M / dx_i <= G_i,      G_i = sum_k w1_i(k_i) (|Re C_k| + |Im C_k|)
    -H_i <= d2 M / dx_i^2 <= H_i,   H_i = sum_k w2_i(k_i) (|Re C_k| + |Im C_k|)

everywhere in the box (:attr:`MassMatrixModel.gradient_matrices`,
:attr:`MassMatrixModel.curvature_matrices`). Unlike an entrywise bound these follow the
directions: ``x^T H_i x`` is small where M barely curves along ``x_i``, however large it
curves in other directions.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mm_pin.errors import InvalidInputError
from mm_pin.model.payload import with_payload
from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import FloatArray

__all__ = [
    "MAX_DEGREE",
    "MassMatrixModel",
    "box_around",
    "continuous_joints",
    "joint_box",
    "mass_matrix_model",
    "set_extremes",
]

#: The largest degree sought along one coordinate, per joint kind.
MAX_DEGREE: dict[str, int] = {"revolute": 4, "prismatic": 4}
#: The model must reproduce M_r to this, relative to M_r's largest entry.
FIT_TOLERANCE = 1e-10
#: The most complex numbers :meth:`MassMatrixModel.evaluate` holds at once (256 MB).
_EVALUATION_NUMBERS = 2**24
#: A frequency (a power) counts along a coordinate when its coefficient exceeds this, relative.
_PRESENT = 1e-12

ComplexArray = NDArray[np.complex128]


def joint_box(
    robot: MobileManipulator, box: Sequence[tuple[float, float]] | None = None
) -> tuple[tuple[float, float], ...]:
    """The arm's joint box a certificate covers: the URDF's limits, [rad] or [m], per arm joint.

    An unbounded revolute joint (a continuous one) covers ``[-pi, pi]``: M_r is 2 pi-periodic
    in its angle, so that is every configuration. A given ``box`` (one ``(lo, hi)`` per arm
    coordinate) is checked to lie within that and returned: a certificate over part of
    the joint space (the part a task uses). A continuous joint's range may lie anywhere, at
    most one turn wide (``[2.6, 3.4]`` is the arc through pi, the same configurations as
    ``[2.6, pi]`` and ``[-pi, -2.88]`` together).

    Raises
    ------
    InvalidInputError
        A prismatic joint is unbounded (no box to certify over), or a range is empty, or
        ``box`` is not a box within the limits.
    """
    full = _urdf_box(robot)
    if box is None:
        return full
    names = robot.layout.arm_coordinates
    try:
        given = [(float(lo), float(hi)) for lo, hi in box]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"box = {box!r}, expected one (lo, hi) per arm coordinate {list(names)}") from exc
    if len(given) != len(full):
        raise InvalidInputError(f"box has {len(given)} ranges, expected {len(full)} ({', '.join(names)})")
    for name, (lo, hi), (a, b), turn in zip(names, given, full, continuous_joints(robot), strict=True):
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise InvalidInputError(f"box range of {name} = [{lo:g}, {hi:g}], expected finite lo < hi")
        if turn:
            if hi - lo > 2.0 * np.pi + 1e-12:
                raise InvalidInputError(
                    f"box range of {name} = [{lo:g}, {hi:g}] is more than one turn of a continuous joint; "
                    "[-pi, pi] is every configuration"
                )
        elif lo < a - 1e-12 or hi > b + 1e-12:
            raise InvalidInputError(f"box range of {name} = [{lo:g}, {hi:g}] leaves the joint's limits [{a:g}, {b:g}]")
    return tuple(given)


def continuous_joints(robot: MobileManipulator) -> tuple[bool, ...]:
    """Per arm coordinate, whether it is an unbounded revolute joint (M_r is 2 pi-periodic in it)."""
    return tuple(
        joint.kind != "prismatic" and not (np.isfinite(float(lo)) and np.isfinite(float(hi)))
        for joint, (lo, hi) in zip(robot.layout.arm, robot.arm_joint_limits, strict=True)
    )


def box_around(robot: MobileManipulator, q_arm: ArrayLike, half: float) -> tuple[tuple[float, float], ...]:
    """The box ``q_arm +/- half`` per arm coordinate [rad or m], within the URDF's limits (:func:`joint_box`).

    A limited joint's range is clipped to its limits; a continuous joint's is not (its angle
    may cross pi: the arc is kept whole), and is the whole turn ``[-pi, pi]`` when ``2 half``
    is a turn or more.
    """
    x = np.asarray(q_arm, dtype=float).reshape(-1)
    limits = _urdf_box(robot)
    if x.shape != (len(limits),) or not np.isfinite(x).all():
        raise InvalidInputError(f"q_arm = {x.tolist()}, expected {len(limits)} finite arm coordinates")
    if not (np.isfinite(half) and half > 0):
        raise InvalidInputError(f"half = {half!r}, expected a positive half-width")
    out = []
    for xi, (lo, hi), turn in zip(x, limits, continuous_joints(robot), strict=True):
        if turn:
            out.append((-np.pi, np.pi) if 2.0 * half >= 2.0 * np.pi else (xi - half, xi + half))
        else:
            out.append((max(lo, xi - half), min(hi, xi + half)))
    return joint_box(robot, out)


def _urdf_box(robot: MobileManipulator) -> tuple[tuple[float, float], ...]:
    """The box of the URDF's limits (:func:`joint_box` without a box)."""
    out = []
    for joint, (lo, hi), name in zip(
        robot.layout.arm, robot.arm_joint_limits, robot.layout.arm_coordinates, strict=True
    ):
        lo, hi = float(lo), float(hi)
        if not (np.isfinite(lo) and np.isfinite(hi)):
            if joint.kind == "prismatic":
                raise InvalidInputError(
                    f"{robot.source}: prismatic joint {joint.name!r} ({name}) has limits [{lo:g}, {hi:g}] m; "
                    "the inertia certificate needs a bounded travel (give the URDF joint finite lower and upper limits)"
                )
            lo, hi = -np.pi, np.pi
        if not lo < hi:
            raise InvalidInputError(f"{robot.source}: joint {joint.name!r} ({name}) has an empty range [{lo}, {hi}]")
        out.append((lo, hi))
    return tuple(out)


@dataclass(frozen=True)
class MassMatrixModel:
    """M_r over the arm coordinates as a trigonometric polynomial (module docstring), fitted and checked.

    Attributes
    ----------
    coefficients : ndarray of complex, shape (N_1, ..., N_n_arm, n, n)
        ``C_k`` in [kg m^2] (revolute: ``N_i = 2 d_i + 1``, index ``k_i + d_i``; prismatic:
        ``N_i = d_i + 1``, the power of ``u_i``).
    kinds : tuple of str
        Each arm coordinate's kind, ``"revolute"`` or ``"prismatic"``.
    centre, half_width : ndarray, shape (n_arm,)
        The box's centre and half-width per coordinate, [rad] or [m] (the prismatic
        coordinates' normalisation ``u = (x - centre) / half_width``).
    gradient_bounds : ndarray, shape (n_arm, n, n)
        ``L_i,ab``: the largest ``|d M_ab / dx_i|`` can be anywhere in the box, [kg m^2 / rad] or [kg m].
    curvature_bounds : ndarray, shape (n_arm, n, n)
        ``K_i,ab``: the largest ``|d2 M_ab / dx_i^2|`` can be anywhere in the box, [kg m^2/rad^2] or [kg].
    gradient_matrices : ndarray, shape (n_arm, n, n)
        ``G_i``, positive semi-definite: ``-G_i <= d M / dx_i <= G_i`` anywhere in the box.
    curvature_matrices : ndarray, shape (n_arm, n, n)
        ``H_i``, positive semi-definite: ``-H_i <= d2 M / dx_i^2 <= H_i`` anywhere in the box.
    fit_residual : float
        Largest difference between the model and M_r at the check configurations, [kg m^2].
    coefficient_bounds : ndarray, shape like ``coefficients``
        ``|Re C_k| + |Im C_k|`` (matrix absolute values), positive semi-definite, [kg m^2].
    """

    coefficients: ComplexArray
    kinds: tuple[str, ...]
    centre: FloatArray
    half_width: FloatArray
    gradient_bounds: FloatArray
    curvature_bounds: FloatArray
    gradient_matrices: FloatArray
    curvature_matrices: FloatArray
    fit_residual: float
    coefficient_bounds: FloatArray = field(repr=False, default_factory=lambda: np.zeros(0))

    @property
    def degrees(self) -> tuple[int, ...]:
        """The degree per coordinate (trigonometric for a revolute one, polynomial for a prismatic one)."""
        shape = self.coefficients.shape[: len(self.kinds)]
        return tuple((s - 1) // 2 if k == "revolute" else s - 1 for s, k in zip(shape, self.kinds, strict=True))

    @property
    def n_arm(self) -> int:
        return len(self.kinds)

    def __call__(self, theta: ArrayLike) -> FloatArray:
        """M_r at arm coordinates ``theta``: (n_arm,) gives (n, n); (p, n_arm) gives (p, n, n)."""
        x = np.asarray(theta, dtype=float)
        if x.ndim == 1:
            return self.evaluate(x[None, :])[0]
        return self.evaluate(x)

    def evaluate(self, points: ArrayLike, orders: Sequence[int] | None = None) -> FloatArray:
        """M_r (or its partial derivative of ``orders`` (n_arm,)) at ``points`` (p, n_arm), shape (p, n, n).

        Contracts one coordinate at a time; the units are [kg m^2] per [rad] (or [m]) of each derivative.
        """
        x = np.atleast_2d(np.asarray(points, dtype=float))
        if x.shape[1] != self.n_arm:
            raise InvalidInputError(f"points of shape {x.shape}, expected (p, {self.n_arm})")
        order = [0] * self.n_arm if orders is None else [int(o) for o in orders]
        # A chunk of points at a time: the first contraction holds (chunk, N_2, ..., n, n) numbers.
        per_point = self.coefficients.size // self.coefficients.shape[0]
        chunk = max(1, _EVALUATION_NUMBERS // per_point)
        n = self.coefficients.shape[-1]
        out = np.empty((len(x), n, n))
        for start in range(0, len(x), chunk):
            part = x[start : start + chunk]
            T = np.tensordot(self._basis(0, part[:, 0], order[0]), self.coefficients, axes=([1], [0]))
            for i in range(1, self.n_arm):
                T = np.einsum("pk,pk...->p...", self._basis(i, part[:, i], order[i]), T)
            out[start : start + chunk] = T.real
        return out

    def evaluate_grid(self, axes: Sequence[ArrayLike]) -> FloatArray:
        """M_r at every point of the tensor grid ``axes`` (one 1-D array per coordinate), shape (prod g_i, n, n).

        The points in :func:`itertools.product` order (the last coordinate fastest), the same
        numbers as :meth:`evaluate` on them to round-off, but the contraction is done one
        coordinate at a time over the grid's own values: ``sum_i prod_(j<i) g_j prod_(j>=i) N_j``
        products instead of ``prod g_i prod N_i``. For an arm of eight coordinates on a grid
        of 3 that is seconds instead of hours: the whole cost of a grid certificate's corners.
        """
        values = [np.asarray(a, dtype=float).reshape(-1) for a in axes]
        if len(values) != self.n_arm or any(v.size == 0 or not np.isfinite(v).all() for v in values):
            raise InvalidInputError(f"axes: {len(values)} arrays, expected {self.n_arm} non-empty finite ones")
        T = self.coefficients  # (N_1, ..., N_k, n, n)
        for i, v in enumerate(values):  # axis i becomes the grid's (g_i), the axes before it already are
            T = np.moveaxis(np.tensordot(T, self._basis(i, v), axes=([i], [1])), -1, i)
        n = self.coefficients.shape[-1]
        return np.ascontiguousarray(T.real.reshape(-1, n, n))

    def _basis(self, i: int, x: FloatArray, order: int = 0) -> ComplexArray:
        """Coordinate ``i``'s basis functions at ``x`` (p,), differentiated ``order`` times, shape (p, N_i)."""
        d = self.degrees[i]
        if self.kinds[i] == "revolute":
            k = np.arange(-d, d + 1)
            return (1j * k) ** order * np.exp(1j * np.outer(x, k))
        u = (x - self.centre[i]) / self.half_width[i]
        k = np.arange(d + 1)
        falling = np.prod([k - j for j in range(order)], axis=0) if order else np.ones(d + 1)
        power = np.power.outer(u, np.maximum(k - order, 0)) * (k >= order)
        return (falling / self.half_width[i] ** order * power).astype(complex)

    def derivative_bound(self, orders: Sequence[int]) -> FloatArray:
        """A positive semi-definite ``B`` (n, n) with ``-B <= d^orders M <= B`` anywhere in the box (module docstring).

        ``B = sum_k prod_i w_(orders_i)(k_i) (|Re C_k| + |Im C_k|)`` with ``w_m = |k|^m`` (revolute) and
        ``k (k-1) ... (k-m+1) / half^m`` (prismatic).
        """
        B = self.coefficient_bounds
        for kind, degree, half, m in zip(self.kinds, self.degrees, self.half_width, orders, strict=True):
            B = np.tensordot(_order_weights(kind, degree, float(half), int(m)), B, axes=([0], [0]))
        return B

    def interpolation_bound(self, widths: ArrayLike, scale: ArrayLike) -> FloatArray:
        """A diagonal ``D`` (n,) bounding M_r minus its multilinear interpolation on a cell: ``-D <= R <= D``.

        On a cell of widths ``widths`` (n_arm,) [rad or m], the interpolation of the cell's
        ``2^n_arm`` corner values misses each entry by at most ``E_ab = sum_i K_i,ab h_i^2 / 8``
        (the 1-D error ``h^2 f'' / 8`` along each coordinate in turn; each 1-D interpolation
        averages, so the errors add). With ``s = scale > 0`` (any positive vector; the bound is
        tightest when ``s`` is the scale of the matrix M_r is compared to),
        ``|x^T R x| <= sum_ab E_ab |x_a| |x_b| = sum_ab (E_ab / sqrt(s_a s_b)) |y_a| |y_b| <= ||E~||_2 y^T y``
        with ``y_a = sqrt(s_a) x_a``: ``D = ||E~||_2 s``, in [kg m^2].
        """
        h = np.asarray(widths, dtype=float)
        s = np.asarray(scale, dtype=float)
        E = np.tensordot(h**2 / 8.0, self.curvature_bounds, axes=1) / np.sqrt(np.outer(s, s))
        return float(np.linalg.norm(E, 2)) * s

    def interpolation_margin(self, widths: ArrayLike) -> FloatArray:
        """A positive semi-definite ``D`` bounding M_r minus its multilinear interpolation on cells: ``-D <= R <= D``.

        ``D = sum_i H_i h_i^2 / 8`` for cells of widths ``h`` (n_arm,) or (c, n_arm), shape
        (n, n) or (c, n, n), in [kg m^2]. The 1-D lemma holds for matrices in the PSD order
        (``f - I f = -int G f''`` with a kernel ``G >= 0`` of integral at most ``h^2 / 8``), and
        the interpolation along the other coordinates averages (keeps the order): the errors add.
        """
        h = np.asarray(widths, dtype=float)
        return np.tensordot(h**2 / 8.0, self.curvature_matrices, axes=1)


def _order_weights(kind: str, degree: int, half: float, order: int) -> FloatArray:
    """The bound of one coordinate's basis functions differentiated ``order`` times, per index (N_i,)."""
    if kind == "revolute":
        return np.abs(np.arange(-degree, degree + 1, dtype=float)) ** order
    k = np.arange(degree + 1, dtype=float)
    falling = np.prod([k - j for j in range(order)], axis=0) if order else np.ones(degree + 1)
    return np.maximum(falling, 0.0) / half**order


def _weights(kind: int | str, degree: int, half: float) -> tuple[FloatArray, FloatArray]:
    """The first- and second-derivative weights ``w1``, ``w2`` of one coordinate's basis (module docstring)."""
    if kind == "revolute":
        k = np.arange(-degree, degree + 1, dtype=float)
        return np.abs(k), k**2
    k = np.arange(degree + 1, dtype=float)
    return k / half, k * (k - 1) / half**2


def _model(
    coefficients: ComplexArray, kinds: Sequence[str], centre: FloatArray, half: FloatArray, residual: float
) -> MassMatrixModel:
    """The model of these coefficients, with its derivative bounds ``sum_k |C_k| w_i(k_i)``."""
    n_arm = len(kinds)
    n = coefficients.shape[-1]
    magnitude = np.abs(coefficients)
    flat = coefficients.reshape(-1, n, n)
    absolute = (_absolute(flat.real) + _absolute(flat.imag)).reshape(magnitude.shape)  # |Re C_k| + |Im C_k|
    shape = coefficients.shape[:n_arm]
    bounds: dict[str, list[FloatArray]] = {"g": [], "k": [], "G": [], "H": []}
    for i, kind in enumerate(kinds):
        others = tuple(j for j in range(n_arm) if j != i)
        along, along_psd = magnitude.sum(axis=others), absolute.sum(axis=others)  # (N_i, n, n)
        degree = (shape[i] - 1) // 2 if kind == "revolute" else shape[i] - 1
        w1, w2 = _weights(kind, degree, float(half[i]))
        bounds["g"].append(np.tensordot(w1, along, axes=1))
        bounds["k"].append(np.tensordot(w2, along, axes=1))
        bounds["G"].append(np.tensordot(w1, along_psd, axes=1))
        bounds["H"].append(np.tensordot(w2, along_psd, axes=1))
    return MassMatrixModel(
        coefficients=coefficients,
        kinds=tuple(kinds),
        centre=np.asarray(centre, dtype=float),
        half_width=np.asarray(half, dtype=float),
        gradient_bounds=np.array(bounds["g"]),
        curvature_bounds=np.array(bounds["k"]),
        gradient_matrices=np.array(bounds["G"]),
        curvature_matrices=np.array(bounds["H"]),
        fit_residual=float(residual),
        coefficient_bounds=absolute,
    )


def _absolute(A: FloatArray) -> FloatArray:
    """The matrix absolute values ``U |Lambda| U^T`` of a stack of symmetric matrices (p, n, n)."""
    lam, U = np.linalg.eigh(0.5 * (A + np.swapaxes(A, -1, -2)))
    return (U * np.abs(lam)[:, None, :]) @ np.swapaxes(U, -1, -2)


def _nodes(kind: str, degree: int, box: tuple[float, float]) -> FloatArray:
    """Where to sample one coordinate: ``2d+1`` equispaced angles, or ``d+1`` Chebyshev nodes of the box."""
    if kind == "revolute":
        count = 2 * degree + 1
        return 2.0 * np.pi * np.arange(count) / count
    count = degree + 1
    lo, hi = box
    return 0.5 * (lo + hi) + 0.5 * (hi - lo) * np.cos(np.pi * (np.arange(count) + 0.5) / count)


def _to_coefficients(
    values: ComplexArray | FloatArray, axis: int, kind: str, nodes: FloatArray, centre: float, half: float
) -> ComplexArray:
    """Sample values along ``axis`` to that coordinate's coefficients, exactly for a model of that degree."""
    count = len(nodes)
    if kind == "revolute":
        return np.fft.fftshift(np.fft.fft(values, axis=axis) / count, axes=axis)  # k = -d .. d
    V = np.power.outer((nodes - centre) / half, np.arange(count))
    return np.moveaxis(np.tensordot(np.linalg.inv(V), values, axes=([1], [axis])), 0, axis)


class _Sampler:
    """M_r of ``robot`` at arm coordinates (the platform's and wheels' coordinates do not enter)."""

    def __init__(self, robot: MobileManipulator) -> None:
        self.robot = robot
        self.nq, self.n = robot.layout.nq, robot.layout.n

    def __call__(self, theta: FloatArray) -> FloatArray:
        q = np.zeros(self.nq)
        q[self.robot.layout.arm_q] = theta
        return self.robot.reduced_dynamics(q, np.zeros(self.n))[0]


def _axis_degree(
    sample: Callable[[FloatArray], FloatArray],
    i: int,
    kind: str,
    box: Sequence[tuple[float, float]],
    rng: np.random.Generator,
    name: str,
    source: str,
) -> int:
    """The least degree that reproduces M_r along coordinate ``i``, at three random configurations of the box."""
    top = MAX_DEGREE[kind]
    lo_i, hi_i = box[i]
    centre, half = 0.5 * (lo_i + hi_i), 0.5 * (hi_i - lo_i)
    nodes = _nodes(kind, top, box[i])
    found = 0
    for _ in range(3):
        base = np.array([rng.uniform(lo, hi) for lo, hi in box])

        def along(x: float, base: FloatArray = base) -> FloatArray:
            point = base.copy()
            point[i] = x
            return sample(point)

        values = np.array([along(x) for x in nodes])
        scale = float(np.abs(values).max())
        coefficients = _to_coefficients(values, 0, kind, nodes, centre, half)
        line = _model(coefficients, (kind,), np.array([centre]), np.array([half]), 0.0)
        checks = rng.uniform(-np.pi, np.pi, 3) if kind == "revolute" else rng.uniform(lo_i, hi_i, 3)
        miss = max(float(np.abs(line(np.array([x])) - along(x)).max()) for x in checks)
        if miss > FIT_TOLERANCE * scale:
            unit = "trigonometric polynomial" if kind == "revolute" else "polynomial"
            raise InvalidInputError(
                f"{source}: M_r is not a {unit} of degree <= {top} in {name} (the fit misses it by {miss:.3g} "
                f"kg m^2): the inertia certificate cannot capture it"
            )
        size = np.abs(coefficients).max(axis=(1, 2))
        if kind == "revolute":
            size = np.maximum(size[top:], size[top::-1])  # |k| = 0 .. top
        present = np.nonzero(size > _PRESENT * scale)[0]
        found = max(found, int(present.max()) if present.size else 0)
    return found


def mass_matrix_model(robot: MobileManipulator, *, checks: int = 64, seed: int = 0) -> MassMatrixModel:
    """Fit M_r of ``robot`` over its arm coordinates exactly (module docstring), and check it.

    Parameters
    ----------
    robot : MobileManipulator
        Any arm of revolute and (bounded) prismatic joints.
    checks : int, optional
        Random configurations the fitted model is checked at.
    seed : int, optional
        Seed of those configurations and of the degree probes.

    Raises
    ------
    InvalidInputError
        M_r is not of that form (along one coordinate it needs a degree above
        :data:`MAX_DEGREE`, or the model misses it by more than 1e-10 relative at one of
        ``checks`` random configurations), or a prismatic joint is unbounded.
    """
    box = joint_box(robot)
    kinds = tuple(j.kind for j in robot.layout.arm)
    names = tuple(f"{c} ({j.name})" for c, j in zip(robot.layout.arm_coordinates, robot.layout.arm, strict=True))
    centre = np.array([0.5 * (lo + hi) for lo, hi in box])
    half = np.array([0.5 * (hi - lo) for lo, hi in box])
    sample = _Sampler(robot)
    rng = np.random.default_rng(seed)
    degrees = [_axis_degree(sample, i, k, box, rng, names[i], robot.source) for i, k in enumerate(kinds)]
    axes = [_nodes(k, d, b) for k, d, b in zip(kinds, degrees, box, strict=True)]
    values = np.array([sample(np.array(point)) for point in itertools.product(*axes)])
    n = values.shape[-1]
    coefficients = values.reshape(*(len(a) for a in axes), n, n).astype(complex)
    for i, (kind, nodes) in enumerate(zip(kinds, axes, strict=True)):
        coefficients = _to_coefficients(coefficients, i, kind, nodes, float(centre[i]), float(half[i]))
    model = _model(coefficients, kinds, centre, half, 0.0)
    scale = float(np.abs(values).max())
    # Revolute coordinates are checked over the whole circle (the model is periodic), prismatic ones in the box.
    lower = np.array([-np.pi if k == "revolute" else lo for k, (lo, _) in zip(kinds, box, strict=True)])
    upper = np.array([np.pi if k == "revolute" else hi for k, (_, hi) in zip(kinds, box, strict=True)])
    points = rng.uniform(lower, upper, size=(checks, len(kinds)))
    fitted = model.evaluate(points)
    residual = max(float(np.abs(f - sample(p)).max()) for f, p in zip(fitted, points, strict=True))
    if residual > FIT_TOLERANCE * scale:
        described = ", ".join(f"{name}: {d}" for name, d in zip(names, degrees, strict=True))
        raise InvalidInputError(
            f"{robot.source}: M_r is not captured by a trigonometric polynomial of degrees ({described}) "
            f"(the fit misses it by {residual:.3g} kg m^2); the inertia certificate assumes it is"
        )
    return _model(coefficients, kinds, centre, half, residual)


def _combine(terms: Sequence[tuple[float, MassMatrixModel]], residual: float) -> MassMatrixModel:
    """``sum_j w_j model_j`` as a model of its own (coefficients padded to the largest degree per coordinate)."""
    first = terms[0][1]
    kinds = first.kinds
    degrees = [max(m.degrees[i] for _, m in terms) for i in range(first.n_arm)]
    total: ComplexArray | None = None
    for weight, model in terms:
        pad = [
            ((degrees[i] - d, degrees[i] - d) if k == "revolute" else (0, degrees[i] - d))
            for i, (k, d) in enumerate(zip(kinds, model.degrees, strict=True))
        ]
        padded = weight * np.pad(model.coefficients, [*pad, (0, 0), (0, 0)])
        total = padded if total is None else total + padded
    assert total is not None
    return _model(total, kinds, first.centre, first.half_width, residual)


def set_extremes(
    robot: MobileManipulator, payload_kg: float, inertia_error: float
) -> tuple[MassMatrixModel, MassMatrixModel, float]:
    """The set's extremes in the PSD order as models: ``M_lo = (1-e) M_r``, ``M_hi = (1+e) M_r + M_payload``.

    Returns
    -------
    low, high : MassMatrixModel
    fit_residual : float
        The larger of the nominal's and the loaded robot's fit residuals, [kg m^2].
    """
    nominal = mass_matrix_model(robot)
    loaded = mass_matrix_model(with_payload(robot, payload_kg)) if payload_kg > 0 else nominal
    low = _combine([(1.0 - inertia_error, nominal)], nominal.fit_residual)
    high = _combine([(1.0 + inertia_error, nominal), (1.0, loaded), (-1.0, nominal)], loaded.fit_residual)
    return low, high, max(nominal.fit_residual, loaded.fit_residual)
