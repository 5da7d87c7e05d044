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
is physically possible while it is below 1 (:func:`friction_use`). Their history along a
run is :mod:`mm_pin.experiments.support`'s.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError
from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import FloatArray, as_vector

__all__ = ["SupportLoads", "friction_use"]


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
        names = robot.casters
        missing = [c for c in names if not model.existFrame(c)]
        if missing:
            raise InvalidInputError(f"{robot.source}: caster link(s) {missing} not found")
        if not names:
            raise InvalidInputError(
                f"{robot.source}: no link named 'caster*'; the support loads need the casters (casters=[...], "
                "--casters)"
            )
        casters = [model.frames[model.getFrameId(c)] for c in names]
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
        #: The relative contact stiffness (n_contacts,) the loads are distributed with.
        self.stiffness: FloatArray = np.array(k, dtype=np.float64)
        self.stiffness.setflags(write=False)
        basis = np.column_stack([np.ones(n), self.positions[:, 0], self.positions[:, 1]])
        moments = basis.T @ (k[:, None] * basis)  # rows: sum N, sum x N, sum y N of N = k (basis c)
        if np.linalg.matrix_rank(moments) < 3:
            raise InvalidInputError(
                f"{robot.source}: the contacts are collinear; their normal loads are not determined"
            )
        self.distribution: FloatArray = (k[:, None] * basis) @ np.linalg.inv(moments)
        self.distribution.setflags(write=False)
        self._hull = _convex_hull(self.positions)
        ff = robot.free_flyer_model()
        self.free_flyer: pin.Model = ff
        self._ff_data = ff.createData()
        #: For each actuated joint (actuator order): its free-flyer q index, whether it is stored as
        #: (cos, sin), and its v index.
        ids = [ff.getJointId(name) for name in robot.layout.actuated_joints]
        self.ff_q: tuple[int, ...] = tuple(int(ff.idx_qs[i]) for i in ids)
        self.ff_angle: tuple[bool, ...] = tuple(bool(ff.nqs[i] == 2) for i in ids)
        self.ff_v: tuple[int, ...] = tuple(int(ff.idx_vs[i]) for i in ids)

    @property
    def robot(self) -> MobileManipulator:
        return self._robot

    def wrench(self, q: ArrayLike, nu: ArrayLike, nu_dot: ArrayLike) -> FloatArray:
        """The ground's total wrench ``(F, M)`` (6,) on the robot in the platform frame about G, [N], [N m]."""
        robot = self._robot
        S = robot.constraint_basis()
        n = robot.layout.n
        return self.wrench_full(q, S @ as_vector(nu, n, "nu"), S @ as_vector(nu_dot, n, "nu_dot"))

    def wrench_full(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> FloatArray:
        """:meth:`wrench` at a motion that need not roll: ``v``, ``a`` (nv,) in the physical order.

        ``v = (v_x, v_y, omega)`` of the platform frame, the wheels' and the arm's rates (the
        slip plant's state, :mod:`mm_pin.plants.slip`); ``a`` its time derivative.
        """
        robot = self._robot
        nv = robot.layout.nv
        q = robot.check_q(q)
        v = as_vector(v, nv, "v")
        a = as_vector(a, nv, "a")
        ff = self.free_flyer
        qf, vf, af = np.zeros(ff.nq), np.zeros(ff.nv), np.zeros(ff.nv)
        qf[0:2] = q[0:2]
        qf[3:7] = (0.0, 0.0, np.sin(0.5 * q[2]), np.cos(0.5 * q[2]))
        vf[0:2], vf[5] = v[0:2], v[2]
        af[0:2], af[5] = a[0:2], a[2]
        for j, (iq, angle, iv) in enumerate(zip(self.ff_q, self.ff_angle, self.ff_v, strict=True)):
            value = q[3 + j]
            if angle:
                qf[iq : iq + 2] = (np.cos(value), np.sin(value))
            else:
                qf[iq] = value
            vf[iv], af[iv] = v[3 + j], a[3 + j]
        return np.array(pin.rnea(ff, self._ff_data, qf, vf, af)[0:6])

    def normal_forces_full(self, q: ArrayLike, v: ArrayLike, a: ArrayLike) -> FloatArray:
        """:meth:`normal_forces` at a motion that need not roll (:meth:`wrench_full`)."""
        return self.distribution @ self.resultant(self.wrench_full(q, v, a))

    def normal_forces(self, q: ArrayLike, nu: ArrayLike, nu_dot: ArrayLike) -> FloatArray:
        """``N_i`` (n_contacts,) in [N] at the motion ``(q, nu, nu_dot)``, in :attr:`contacts` order."""
        return self.distribution @ self.resultant(self.wrench(q, nu, nu_dot))

    def rolling_signals(
        self, q: ArrayLike, nu: ArrayLike, nu_dot: ArrayLike, tau_total: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """What a rolling run logs at a sample: ``N`` (n_contacts,) and the constraint's ``lambda`` (3,), in [N].

        At the motion ``(q, nu, nu_dot)`` under the total torque ``tau_total`` (n,): the normal
        loads (:meth:`normal_forces`) and the multipliers (lateral, long left, long right) of
        :meth:`MobileManipulator.constraint_forces`. The one definition the Python rolling plant
        logs and :func:`mm_pin.experiments.support.load_history` recomputes (the compiled plant's
        twin is tested against it).
        """
        return self.normal_forces(q, nu, nu_dot), self._robot.constraint_forces(q, nu, tau_total)

    def resultant(self, W: FloatArray) -> FloatArray:
        """(sum N, sum x N, sum y N) of the normal forces that carry the wrench ``W``."""
        h = self._robot.geometry.root_height  # the moments about the ground, below the platform frame
        return np.array([W[2], -W[4] - h * W[0], W[3] - h * W[1]])

    def tip_margin(self, q: ArrayLike, nu: ArrayLike, nu_dot: ArrayLike) -> float:
        """Signed distance [m] of the centre of pressure inside the support polygon (any distribution model)."""
        total, mx, my = self.resultant(self.wrench(q, nu, nu_dot))
        return self.margin(total, mx, my)

    def margin(self, total: float, mx: float, my: float) -> float:
        """The tip-over margin [m] of normal forces of total ``total`` and moments ``mx``, ``my`` (sums x N, y N)."""
        return float(self.margins(np.array([[total, mx, my]], dtype=np.float64))[0])

    def margins(self, sums: ArrayLike) -> FloatArray:
        """:meth:`margin` of each row ``(sum N, sum x N, sum y N)`` of ``sums`` (k, 3): shape (k,), [m].

        ``-inf`` where the total is not positive (the ground would have to pull).
        """
        sums = np.asarray(sums, dtype=np.float64).reshape(-1, 3)
        total = sums[:, 0]
        positive = total > 0
        cop = sums[:, 1:3] / np.where(positive, total, 1.0)[:, None]
        normals = np.array([n for n, _ in self._hull])
        offsets = np.array([c for _, c in self._hull])
        distance = (cop @ normals.T + offsets).min(axis=1)
        return np.where(positive, distance, -np.inf)


def friction_use(
    long_L: ArrayLike, long_R: ArrayLike, lateral: ArrayLike, N_L: ArrayLike, N_R: ArrayLike, mu: float
) -> tuple[FloatArray, FloatArray]:
    """Each wheel's ``|F_t| / (mu N)``, the lateral force split in proportion to the normal loads.

    Element by element over arrays of equal shape (or scalars): both wheels' use is inf
    wherever either wheel's normal load is not positive (its support is lost).
    """
    long_L, long_R, lateral, N_L, N_R = (np.asarray(x, dtype=np.float64) for x in (long_L, long_R, lateral, N_L, N_R))
    loaded = (N_L > 0) & (N_R > 0)
    safe_L, safe_R = np.where(loaded, N_L, 1.0), np.where(loaded, N_R, 1.0)
    lat_L = lateral * safe_L / (safe_L + safe_R)
    use_L = np.where(loaded, np.hypot(long_L, lat_L) / (mu * safe_L), np.inf)
    use_R = np.where(loaded, np.hypot(long_R, lateral - lat_L) / (mu * safe_R), np.inf)
    return use_L, use_R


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
