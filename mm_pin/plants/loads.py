"""Dynamic support loads: the normal force at every ground contact, from 3-D Newton-Euler.

The planar model says nothing about how the weight is carried. Here the same URDF is
built a second time on a free-flyer root, and Pinocchio's recursive Newton-Euler
(``pin.rnea``) gives, at the planar motion ``(q, nu, nu_dot)`` (roll, pitch and height
held at zero), the whole wrench ``W = (F, M)`` the ground must apply, in the platform's
frame about G. Every contact lies on the ground plane ``z = -r``: the wheels at
``(0, +/-b)``, the casters (links named ``caster*``) under their origins. The casters
carry normal force only, so with the totals ``F_x``, ``F_y`` of the tangential forces,
the normal forces ``N_i`` obey three equations (vertical force, roll and pitch moment):

    sum N_i = F_z,     sum y_i N_i = M_x - r F_y,     sum x_i N_i = -M_y - r F_x

Four contacts make that statically indeterminate. **Distribution model:** the platform
is rigid and every contact a vertical spring of stiffness ``k_i`` (relative, default
equal), so the deflections form a plane and ``N_i = k_i (c_0 + c_1 x_i + c_2 y_i)``; the
three equations fix ``c``. What does not depend on the model: the total, the centre of
pressure ``(sum x_i N_i, sum y_i N_i) / sum N_i``, and so the **tip-over margin**, its
signed distance to the support polygon's edge (positive inside). A negative ``N_i`` is
a contact the springs would have to pull: four-point support is lost there.

The tangential forces are the rolling constraint's multipliers
(:meth:`MobileManipulator.constraint_forces`): the longitudinal force per wheel and the
total lateral one, split between the wheels in proportion to their normal loads. A
wheel's **friction use** is ``sqrt(F_long^2 + F_lat^2) / (mu N)``; rolling without slip
is physically possible while it is below 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError
from mm_pin.model import dynamics
from mm_pin.model import urdf_checks as _urdf_checks
from mm_pin.model.robot import MobileManipulator
from mm_pin.sim.simulator import SimResult
from mm_pin.validation import FloatArray, as_positive, as_vector

__all__ = ["LoadHistory", "SupportLoads", "support_loads"]


@dataclass(frozen=True)
class LoadHistory:
    """Support loads along a run.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Time in [s].
    contacts : tuple of str
        Contact names: ``wheel_left``, ``wheel_right``, then the casters.
    N : ndarray, shape (N, n_contacts)
        Normal forces in [N] (negative: that contact would lift off).
    tip_margin : ndarray, shape (N,)
        Distance of the centre of pressure inside the support polygon in [m] (negative: outside).
    friction_use : ndarray, shape (N, 2)
        ``|F_t| / (mu N)`` at the left and right wheel (inf where N <= 0).
    mu : float
        The friction coefficient used.
    """

    t: FloatArray
    contacts: tuple[str, ...]
    N: FloatArray
    tip_margin: FloatArray
    friction_use: FloatArray
    mu: float

    @property
    def supported(self) -> np.ndarray:
        """Per sample: every contact loaded (four-point support holds), shape (N,) bool."""
        return np.all(self.N > 0, axis=1)

    @property
    def rolling(self) -> np.ndarray:
        """Per sample: both wheels within friction (rolling without slip is possible), shape (N,) bool."""
        return np.all(self.friction_use < 1, axis=1)

    @property
    def valid(self) -> np.ndarray:
        """Per sample: support and rolling both hold, shape (N,) bool."""
        return self.supported & self.rolling

    def valid_intervals(self) -> list[tuple[float, float]]:
        """The time intervals ``(start, end)`` in [s] over which :attr:`valid` holds, in order."""
        out = []
        ok = self.valid
        k = 0
        while k < len(ok):
            if ok[k]:
                j = k
                while j + 1 < len(ok) and ok[j + 1]:
                    j += 1
                out.append((float(self.t[k]), float(self.t[j])))
                k = j + 1
            else:
                k += 1
        return out


class SupportLoads:
    """Normal loads of one robot at given planar motions (module docstring).

    Parameters
    ----------
    robot : MobileManipulator
        The robot; its URDF is rebuilt on a free-flyer root.
    stiffness : array_like, shape (n_contacts,), optional
        Relative vertical stiffness of each contact, > 0, in :attr:`contacts` order
        (default all equal).
    """

    def __init__(self, robot: MobileManipulator, stiffness: ArrayLike | None = None) -> None:
        self._robot = robot
        g = robot.geometry
        model = robot.model
        casters = [f for f in model.frames if f.name.startswith("caster") and f.type == pin.FrameType.BODY]
        if not casters:
            raise InvalidInputError(f"{robot.source}: no link named 'caster*'; the support loads need the casters")
        self.contacts: tuple[str, ...] = ("wheel_left", "wheel_right", *(f.name for f in casters))
        xy = [(0.0, g.b), (0.0, -g.b)] + [
            (float(f.placement.translation[0]), float(f.placement.translation[1])) for f in casters
        ]
        self.positions: FloatArray = np.array(xy)
        n = len(self.contacts)
        k = np.ones(n) if stiffness is None else as_vector(stiffness, n, "stiffness")
        if not np.all(k > 0):
            raise InvalidInputError(
                f"stiffness = {k.tolist()}, expected {n} positive values ({', '.join(self.contacts)})"
            )
        basis = np.column_stack([np.ones(n), self.positions[:, 0], self.positions[:, 1]])
        moments = basis.T @ (k[:, None] * basis)  # rows: sum N, sum x N, sum y N of N = k (basis c)
        if np.linalg.matrix_rank(moments) < 3:
            raise InvalidInputError(
                f"{robot.source}: the contacts are collinear; their normal loads are not determined"
            )
        self._distribute = (k[:, None] * basis) @ np.linalg.inv(moments)
        self._hull = _convex_hull(self.positions)
        self._ff = _urdf_checks.build_model(robot.urdf_xml, robot.source, pin.JointModelFreeFlyer())
        self._ff_data = self._ff.createData()
        ids = [
            self._ff.getJointId(name)
            for name in ("wheel_left_joint", "wheel_right_joint", "arm_joint_1", "arm_joint_2")
        ]
        self._iq = [self._ff.idx_qs[i] for i in ids]
        self._iv = [self._ff.idx_vs[i] for i in ids]
        self._data = model.createData()

    def wrench(self, q: ArrayLike, nu: ArrayLike, nu_dot: ArrayLike) -> FloatArray:
        """The ground's total wrench ``(F, M)`` (6,) on the robot in the platform frame about G, [N], [N m]."""
        robot = self._robot
        S = robot.constraint_basis()
        return self.wrench_full(q, S @ as_vector(nu, 4, "nu"), S @ as_vector(nu_dot, 4, "nu_dot"))

    def wrench_full(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> FloatArray:
        """:meth:`wrench` at a motion that need not roll: ``v``, ``a`` (7,) in the physical order.

        ``v = (v_x, v_y, omega)`` of the platform frame, the wheels' and the arm's rates (the
        slip plant's state, :mod:`mm_pin.plants.slip`); ``a`` its time derivative.
        """
        robot = self._robot
        q = robot.check_q(q)
        v = as_vector(v, 7, "v")
        a = as_vector(a, 7, "a")
        ff = self._ff
        qf, vf, af = np.zeros(ff.nq), np.zeros(ff.nv), np.zeros(ff.nv)
        qf[0:2] = q[0:2]
        qf[3:7] = (0.0, 0.0, np.sin(0.5 * q[2]), np.cos(0.5 * q[2]))
        vf[0:2], vf[5] = v[0:2], v[2]
        af[0:2], af[5] = a[0:2], a[2]
        iL, iR, i1, i2 = self._iq
        qf[iL : iL + 2] = (np.cos(q[3]), np.sin(q[3]))
        qf[iR : iR + 2] = (np.cos(q[4]), np.sin(q[4]))
        qf[i1], qf[i2] = q[5], q[6]
        for j, iv in enumerate(self._iv):
            vf[iv], af[iv] = v[3 + j], a[3 + j]
        return np.array(pin.rnea(ff, self._ff_data, qf, vf, af)[0:6])

    def normal_forces_full(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> FloatArray:
        """:meth:`normal_forces` at a motion that need not roll (:meth:`wrench_full`)."""
        return self._distribute @ self._resultant(self.wrench_full(q, v, a))

    def normal_forces(self, q: ArrayLike, nu: ArrayLike, nu_dot: ArrayLike) -> FloatArray:
        """``N_i`` (n_contacts,) in [N] at the motion ``(q, nu, nu_dot)``, in :attr:`contacts` order."""
        return self._distribute @ self._resultant(self.wrench(q, nu, nu_dot))

    def _resultant(self, W: FloatArray) -> FloatArray:
        """(sum N, sum x N, sum y N) of the normal forces that carry the wrench ``W``."""
        r = self._robot.geometry.r
        return np.array([W[2], -W[4] - r * W[0], W[3] - r * W[1]])

    def tip_margin(self, q: ArrayLike, nu: ArrayLike, nu_dot: ArrayLike) -> float:
        """Signed distance [m] of the centre of pressure inside the support polygon (any distribution model)."""
        total, mx, my = self._resultant(self.wrench(q, nu, nu_dot))
        return self._margin(total, mx, my)

    def _margin(self, total: float, mx: float, my: float) -> float:
        if total <= 0:
            return -np.inf  # the ground would have to pull
        cop = np.array([mx, my]) / total
        return float(min(n @ cop + c for n, c in self._hull))

    def history(self, result: SimResult, mu: float = 0.6, stride: int = 1) -> LoadHistory:
        """Loads, tip-over margin and friction use at every ``stride``-th sample of a run."""
        mu = as_positive(mu, "mu")
        if not isinstance(stride, int) or stride < 1:
            raise InvalidInputError(f"stride = {stride!r}, expected an integer >= 1")
        robot = self._robot
        if result.metadata.get("plant") == "slip":
            return self._slip_history(result, stride)
        rows = range(0, len(result), stride)
        N = np.zeros((len(rows), len(self.contacts)))
        margin, use = np.zeros(len(rows)), np.zeros((len(rows), 2))
        model, S, A, B = robot.model, robot._S_pin, robot._A_pin, robot._B_pin
        for out, k in enumerate(rows):
            q, nu = result.q[k], result.nu[k]
            total_tau = result.tau[k] + result.tau_d[k]
            nu_dot = robot.forward_dynamics(q, nu, total_tau)
            sums = self._resultant(self.wrench(q, nu, nu_dot))
            N[out] = self._distribute @ sums
            margin[out] = self._margin(*sums)
            lateral, long_L, long_R = dynamics.constraint_forces(
                model, self._data, S, A, B, robot._q_to_pin(q), nu, total_tau
            )
            N_L, N_R = N[out, 0], N[out, 1]
            if N_L <= 0 or N_R <= 0:
                use[out] = np.inf
                continue
            lat_L = lateral * N_L / (N_L + N_R)
            use[out] = (np.hypot(long_L, lat_L) / (mu * N_L), np.hypot(long_R, lateral - lat_L) / (mu * N_R))
        return LoadHistory(result.t[::stride].copy(), self.contacts, N, margin, use, mu)

    def _slip_history(self, result: SimResult, stride: int) -> LoadHistory:
        """The history of a slip-plant run, from the loads and slips it logged (:mod:`mm_pin.plants.slip`).

        Its friction use is ``|F| / (mu N)`` of the run's own friction law, below 1 by construction;
        a wheel counts as sliding (rolling does not hold) where it exceeds 0.99, a slip of about
        7 times the law's regularisation ``mu N / k``.
        """
        from mm_pin.plants.slip import SlipModel

        law = SlipModel(float(result.metadata["slip_stiffness"]), float(result.metadata["mu"]))
        N = np.asarray(result.signals["N"])[::stride]
        slip = np.asarray(result.signals["slip"])[::stride]
        use = np.zeros((len(N), 2))
        margin = np.zeros(len(N))
        for k in range(len(N)):
            for wheel in range(2):
                force, _ = law.wheel_force(np.array([slip[k, 1 + wheel], slip[k, 0]]), float(N[k, wheel]))
                use[k, wheel] = np.inf if N[k, wheel] <= 0 else np.hypot(*force) / (law.mu * N[k, wheel])
            sums = np.array([N[k].sum(), self.positions[:, 0] @ N[k], self.positions[:, 1] @ N[k]])
            margin[k] = self._margin(*sums)
        rolling_use = np.where(use > 0.99, np.maximum(use, 1.0), use)  # sliding counts as friction exhausted
        return LoadHistory(result.t[::stride].copy(), self.contacts, N, margin, rolling_use, law.mu)


def support_loads(
    robot: MobileManipulator, result: SimResult, *, mu: float = 0.6, stride: int = 1, stiffness: ArrayLike | None = None
) -> LoadHistory:
    """:meth:`SupportLoads.history` of a run in one call."""
    return SupportLoads(robot, stiffness).history(result, mu=mu, stride=stride)


def _convex_hull(points: FloatArray) -> list[tuple[FloatArray, float]]:
    """The hull's edges as inward unit normals ``n`` and offsets ``c``: inside iff ``n . p + c >= 0``."""
    pts = sorted(map(tuple, points))

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and _turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    ring = lower[:-1] + upper[:-1]  # counter-clockwise
    edges = []
    for a, b in zip(ring, ring[1:] + ring[:1], strict=True):
        d = np.subtract(b, a)
        n = np.array([-d[1], d[0]]) / np.hypot(*d)  # left of a counter-clockwise edge: inward
        edges.append((n, float(-n @ np.asarray(a))))
    return edges


def _turn(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    """The z-component of ``(a - o) x (b - o)``: > 0 for a left turn."""
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
