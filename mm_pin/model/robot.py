"""The mobile manipulator: URDF loading, coordinates, kinematics of F and E, dynamics.

:class:`MobileManipulator` wraps a Pinocchio model built with a planar root joint
(``pin.buildModelFromUrdf(path, pin.JointModelPlanar())``) and hides Pinocchio's
representation of the configuration:

* physical configuration ``q = (x, y, phi, theta_L, theta_R, theta_1, theta_2)``: (x, y)
  of G (axle midpoint) in the world in [m], heading phi in [rad], wheel and joint angles
  in [rad];
* generalized velocity ``v = (v_x, v_y, omega, dtheta_L, dtheta_R, dtheta_1, dtheta_2)``:
  Pinocchio's convention for the planar joint, i.e. the platform's twist in its *own*
  frame (v_x forward, v_y to the left, in [m/s]; omega in [rad/s]), then the joint rates;
* reduced velocity ``nu = (dtheta_L, dtheta_R, dtheta_1, dtheta_2)``, the paper's eq. 8
  order and the package's single actuator order, with ``v = S nu``.

Pinocchio stores the planar joint as (x, y, cos phi, sin phi) and each continuous wheel
joint as (cos theta, sin theta), and orders its joints its own way; every index is mapped
here by joint name, and no user-facing array carries cos/sin pairs.

The dynamics are those of the rolling platform: the constraint basis S and the reduced
dynamics ``M_r(q) nu_dot + h_r(q, nu) = tau + tau_d`` live in :mod:`mm_pin.model.constraints`
and :mod:`mm_pin.model.dynamics`; this class offers them as methods.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin
import yourdfpy
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError, URDFError, URDFNotFoundError
from mm_pin.files import not_a_file
from mm_pin.model import constraints, dynamics
from mm_pin.model import urdf_checks as _urdf_checks
from mm_pin.validation import FloatArray, as_vector, check_overflow

#: Names of the physical configuration coordinates, in order.
Q_NAMES: tuple[str, ...] = ("x", "y", "phi", "theta_L", "theta_R", "theta_1", "theta_2")
#: Names of the generalized velocity coordinates (Pinocchio's convention), in order.
V_NAMES: tuple[str, ...] = ("v_x", "v_y", "omega", "dtheta_L", "dtheta_R", "dtheta_1", "dtheta_2")
#: The actuators, in the package's single order (nu, tau, tau_d, IN, ...).
ACTUATOR_NAMES: tuple[str, ...] = ("wheel_left", "wheel_right", "arm_joint_1", "arm_joint_2")
#: Names of the task coordinates of the RAC (eq. 12-16), in order.
TASK_NAMES: tuple[str, ...] = ("x_F", "y_F", "phi", "x_E", "y_E")

#: URDF joint names the package relies on, in actuator order.
ACTUATED_JOINTS: tuple[str, ...] = ("wheel_left_joint", "wheel_right_joint", "arm_joint_1", "arm_joint_2")
_ROOT_JOINT = "root_joint"
#: Longest dimension (r, b, d, l1, l2) accepted from a URDF, in [m].
MAX_LENGTH = 1000.0
_TIP_FRAME = "tip"
_BASE_FRAME = "base_link"
_WHEEL_LINKS = ("wheel_left", "wheel_right")


def packaged_urdf_path() -> Path:
    """Return the path of the URDF that ships with the package."""
    return Path(str(resources.files("mm_pin") / "urdf" / "mobile_manipulator.urdf"))


@dataclass(frozen=True)
class RobotGeometry:
    """Dimensions of the robot, read from its URDF.

    Attributes
    ----------
    r : float
        Wheel radius in [m] (radius of the wheel's collision cylinder).
    b : float
        Half track width in [m]: lateral distance from G to each wheel (the paper's b in
        eqs. 3-4).
    d : float
        Distance in [m] from G to F (the arm's first joint), along the platform's x axis.
    l1 : float
        Length of link 1 in [m] (F to the second joint, in the plane).
    l2 : float
        Length of link 2 in [m] (second joint to the tip E, in the plane).
    wheel_sign : tuple of float
        +1 when a positive rate of that wheel joint drives the wheel forward, -1 when
        the joint axis points the other way (-y); order (left, right).
    """

    r: float
    b: float
    d: float
    l1: float
    l2: float
    wheel_sign: tuple[float, float] = (1.0, 1.0)


class MobileManipulator:
    """A nonholonomic mobile manipulator modelled exactly with Pinocchio.

    Build it with :meth:`from_urdf` (a file, or the packaged robot) or
    :meth:`from_urdf_string`; ``__init__`` takes an already built model.

    Parameters
    ----------
    model : pinocchio.Model
        Model with a planar root joint named ``root_joint`` and the joints
        ``wheel_left_joint``, ``wheel_right_joint``, ``arm_joint_1``, ``arm_joint_2``
        and a frame ``tip``.
    geometry : RobotGeometry
        Dimensions read from the same description.
    urdf_xml : str
        The URDF text the model was built from (kept so that variants, such as a
        payload change, can be derived from it).
    source : str
        Where the description came from (a path or ``"<string>"``), for messages.
    """

    def __init__(self, model: pin.Model, geometry: RobotGeometry, urdf_xml: str, source: str) -> None:
        self._model = model
        self._data = model.createData()
        self._geometry = geometry
        self._urdf_xml = urdf_xml
        self._source = source
        missing = [n for n in (_ROOT_JOINT, *ACTUATED_JOINTS) if not model.existJointName(n)]
        if missing:
            raise URDFError(f"{source}: joint(s) {missing} not found; joints are {list(model.names)[1:]}")
        if not model.existFrame(_TIP_FRAME):
            raise URDFError(f"{source}: no frame named {_TIP_FRAME!r} (a link on a fixed joint at the tip E)")
        root = model.getJointId(_ROOT_JOINT)
        if model.joints[root].shortname() != "JointModelPlanar":
            raise URDFError(f"{source}: the root joint must be planar, got {model.joints[root].shortname()}")
        self._iq_root = model.idx_qs[root]
        self._iv_root = model.idx_vs[root]
        ids = [model.getJointId(n) for n in ACTUATED_JOINTS]
        self._joint_ids = tuple(ids)
        expected_nq = (2, 2, 1, 1)
        for name, jid, nq in zip(ACTUATED_JOINTS, ids, expected_nq, strict=True):
            if model.nqs[jid] != nq or model.nvs[jid] != 1:
                kind = "continuous" if nq == 2 else "revolute"
                raise URDFError(f"{source}: joint {name!r} must be {kind} (nq={nq}), got nq={model.nqs[jid]}")
        if model.nq != 10 or model.nv != 7:
            raise URDFError(
                f"{source}: expected nq=10, nv=7 (planar base, 2 wheels, 2 arm joints), got {model.nq}, {model.nv}"
            )
        self._iq = tuple(model.idx_qs[j] for j in ids)
        # Permutation from physical velocity order to Pinocchio's: v_pin[perm[i]] = v[i].
        perm = [self._iv_root, self._iv_root + 1, self._iv_root + 2, *(model.idx_vs[j] for j in ids)]
        self._v_perm = np.array(perm, dtype=int)
        self._S = constraints.constraint_basis(geometry)
        self._A = constraints.constraint_matrix(geometry)
        self._S_pin = np.zeros((7, 4))
        self._S_pin[self._v_perm] = self._S
        self._A_pin = np.zeros((3, 7))
        self._A_pin[:, self._v_perm] = self._A
        self._B_pin = np.zeros((7, 4))
        self._B_pin[self._v_perm[3:], np.arange(4)] = 1.0
        self._fid_F = model.getFrameId("arm_joint_1")
        self._fid_E = model.getFrameId(_TIP_FRAME)
        self._fid_base = model.getFrameId(_BASE_FRAME)
        lower = model.lowerPositionLimit
        upper = model.upperPositionLimit
        self._arm_limits = tuple((float(lower[i]), float(upper[i])) for i in self._iq[2:])
        for name, (lo, hi) in zip(ACTUATED_JOINTS[2:], self._arm_limits, strict=True):
            if not lo < hi:
                raise URDFError(f"{source}: joint {name!r} has limits lower = {lo:g} >= upper = {hi:g} rad")
        for field_name in ("r", "b", "d", "l1", "l2"):
            length = getattr(geometry, field_name)
            if not 0 < length < MAX_LENGTH:
                raise URDFError(
                    f"{source}: {field_name} = {length:g} m read from the URDF, "
                    f"expected a length in (0, {MAX_LENGTH:g}) m"
                )

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(cls, path: str | Path | None = None) -> MobileManipulator:
        """Load a robot from a URDF file.

        Parameters
        ----------
        path : str or Path, optional
            The URDF file. ``None`` loads the robot packaged with mm_pin.

        Raises
        ------
        URDFNotFoundError
            The file does not exist.
        URDFError
            The file is not valid URDF or describes a robot the package cannot use (see
            :meth:`from_urdf_string`).
        """
        file = packaged_urdf_path() if path is None else Path(path)
        if not file.is_file():
            raise URDFNotFoundError(f"URDF file {str(file)!r} {not_a_file(file)}")
        try:
            xml = file.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise URDFError(f"cannot read URDF file {str(file)!r}: {exc}") from exc
        return cls.from_urdf_string(xml, source=str(file))

    @classmethod
    def from_urdf_string(cls, xml: str, source: str = "<string>") -> MobileManipulator:
        """Build a robot from URDF text (for example a variant edited with yourdfpy).

        Before Pinocchio builds the model, every link's ``<inertial>`` is checked in the
        text (finite numbers, mass >= 0, a positive semi-definite inertia whose principal
        moments satisfy the triangle inequality, no inertia on a zero mass); urdfdom's own
        stderr lines are captured and their message put into the error.

        Raises
        ------
        URDFError
            The text is not valid URDF (with urdfdom's reason), a link's inertial is
            physically impossible, an arm joint's origin is rotated, or it lacks a joint
            or frame the package needs.
        """
        _urdf_checks.check_inertials(_urdf_checks.parse_xml(xml, source), source)
        model = _urdf_checks.build_model(xml, source)
        geometry = _read_geometry(xml, model, source)
        return cls(model, geometry, xml, source)

    # ------------------------------------------------------------------ properties
    @property
    def model(self) -> pin.Model:
        """The Pinocchio model (treat as read-only)."""
        return self._model

    @property
    def geometry(self) -> RobotGeometry:
        """Dimensions r, b, d, l1, l2 read from the URDF."""
        return self._geometry

    @property
    def urdf_xml(self) -> str:
        """The URDF text this robot was built from."""
        return self._urdf_xml

    @property
    def source(self) -> str:
        """Where the description was read from."""
        return self._source

    @property
    def arm_joint_limits(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Position limits (lower, upper) in [rad] of arm joints 1 and 2, from the URDF."""
        return self._arm_limits  # type: ignore[return-value]

    @property
    def effort_limits(self) -> FloatArray:
        """Actuator torque limits in [N m], actuator order, from the URDF ``effort``."""
        return np.array([self._model.effortLimit[self._model.idx_vs[j]] for j in self._joint_ids])

    @property
    def velocity_limits(self) -> FloatArray:
        """Actuator speed limits in [rad/s], actuator order, from the URDF ``velocity``."""
        return np.array([self._model.velocityLimit[self._model.idx_vs[j]] for j in self._joint_ids])

    def __repr__(self) -> str:
        g = self._geometry
        return f"MobileManipulator(source={self._source!r}, r={g.r}, b={g.b}, d={g.d}, l1={g.l1}, l2={g.l2})"

    # ------------------------------------------------------------------ coordinates
    def check_q(self, q: ArrayLike) -> FloatArray:
        """Validate a physical configuration, shape (7,); return it as a float array."""
        return as_vector(q, 7, "q", Q_NAMES)

    def check_nu(self, nu: ArrayLike, name: str = "nu") -> FloatArray:
        """Validate a reduced velocity (or any actuator-order vector), shape (4,)."""
        return as_vector(nu, 4, name, ACTUATOR_NAMES)

    def q_to_pinocchio(self, q: ArrayLike) -> FloatArray:
        """Physical configuration (7,) to Pinocchio's configuration vector (nq = 10,)."""
        return self._q_to_pin(self.check_q(q))

    def q_from_pinocchio(self, q_pin: ArrayLike) -> FloatArray:
        """Pinocchio's configuration (10,) to the physical configuration (7,).

        Angles stored as (cos, sin) come back in (-pi, pi]; unwrap a time series with
        :func:`numpy.unwrap` if turn counts matter.
        """
        qp = as_vector(q_pin, self._model.nq, "q_pin")
        return self._q_from_pin(qp)

    def v_to_pinocchio(self, v: ArrayLike) -> FloatArray:
        """Generalized velocity (7,), physical order, to Pinocchio's joint order."""
        out = np.empty(7)
        out[self._v_perm] = as_vector(v, 7, "v", V_NAMES)
        return out

    def v_from_pinocchio(self, v_pin: ArrayLike) -> FloatArray:
        """Pinocchio-ordered generalized velocity (7,) to the physical order."""
        return as_vector(v_pin, 7, "v_pin")[self._v_perm]

    def _q_to_pin(self, q: FloatArray) -> FloatArray:
        out = np.empty(10)
        i = self._iq_root
        out[i] = q[0]
        out[i + 1] = q[1]
        out[i + 2] = np.cos(q[2])
        out[i + 3] = np.sin(q[2])
        iL, iR, i1, i2 = self._iq
        out[iL] = np.cos(q[3])
        out[iL + 1] = np.sin(q[3])
        out[iR] = np.cos(q[4])
        out[iR + 1] = np.sin(q[4])
        out[i1] = q[5]
        out[i2] = q[6]
        return out

    def _q_to_pin_rows(self, q: FloatArray) -> FloatArray:
        """:meth:`_q_to_pin` of every row of ``q`` (N, 7): shape (N, 10)."""
        out = np.empty((q.shape[0], 10))
        i = self._iq_root
        iL, iR, i1, i2 = self._iq
        out[:, i] = q[:, 0]
        out[:, i + 1] = q[:, 1]
        for j, col in ((i + 2, 2), (iL, 3), (iR, 4)):
            out[:, j] = np.cos(q[:, col])
            out[:, j + 1] = np.sin(q[:, col])
        out[:, i1] = q[:, 5]
        out[:, i2] = q[:, 6]
        return out

    def _q_from_pin(self, qp: FloatArray) -> FloatArray:
        i = self._iq_root
        iL, iR, i1, i2 = self._iq
        return np.array(
            [
                qp[i],
                qp[i + 1],
                np.arctan2(qp[i + 3], qp[i + 2]),
                np.arctan2(qp[iL + 1], qp[iL]),
                np.arctan2(qp[iR + 1], qp[iR]),
                qp[i1],
                qp[i2],
            ]
        )

    # ------------------------------------------------------------------ constraint
    def constraint_basis(self, q: ArrayLike | None = None) -> FloatArray:
        """The constraint basis S (7, 4) with v = S nu (physical velocity order).

        In Pinocchio's body-frame velocity convention S does not depend on q; ``q`` is
        accepted (and validated) for symmetry with the other methods. See
        :func:`mm_pin.model.constraints.constraint_basis`.
        """
        if q is not None:
            self.check_q(q)
        return self._S.copy()

    def constraint_matrix(self, q: ArrayLike | None = None) -> FloatArray:
        """The constraint matrix A (3, 7) with A v = 0; rows (lateral, rolling L, rolling R).

        Constant in the body-frame convention; see :func:`mm_pin.model.constraints.constraint_matrix`.
        """
        if q is not None:
            self.check_q(q)
        return self._A.copy()

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """The joint-space mass matrix M(q) (7, 7) in physical velocity order [SI]."""
        qp = self._q_to_pin(self.check_q(q))
        M = pin.crba(self._model, self._data, qp)
        return M[np.ix_(self._v_perm, self._v_perm)]

    def nonlinear_effects(self, q: ArrayLike, v: ArrayLike) -> FloatArray:
        """Coriolis and centrifugal terms h(q, v) (7,), physical order, in [N] / [N m]."""
        qp = self._q_to_pin(self.check_q(q))
        vp = np.empty(7)
        vp[self._v_perm] = as_vector(v, 7, "v", V_NAMES)
        return pin.nonLinearEffects(self._model, self._data, qp, vp)[self._v_perm]

    def reduced_dynamics(self, q: ArrayLike, nu: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The reduced dynamics ``M_r(q) nu_dot + h_r(q, nu) = tau + tau_d``.

        Returns
        -------
        M_r : ndarray, shape (4, 4)
            ``S^T M S``, symmetric positive definite, in [kg m^2].
        h_r : ndarray, shape (4,)
            ``S^T h(q, S nu)`` in [N m].
        """
        qp = self._q_to_pin(self.check_q(q))
        nu = self.check_nu(nu)
        out = dynamics.reduced_dynamics(self._model, self._data, self._S_pin, qp, nu)
        check_overflow("reduced_dynamics", out, [("nu", nu, 2)])
        return out

    def forward_dynamics(
        self, q: ArrayLike, nu: ArrayLike, tau: ArrayLike, tau_d: ArrayLike | None = None
    ) -> FloatArray:
        """Reduced acceleration ``nu_dot = M_r^-1 (tau + tau_d - h_r)``, shape (4,), [rad/s^2].

        Parameters
        ----------
        q : array_like, shape (7,)
            Physical configuration.
        nu : array_like, shape (4,)
            Reduced velocity in [rad/s].
        tau : array_like, shape (4,)
            Actuator torques in [N m], actuator order.
        tau_d : array_like, shape (4,), optional
            Additive disturbance torques in [N m], actuator order.
        """
        qp = self._q_to_pin(self.check_q(q))
        total = self.check_nu(tau, "tau")
        if tau_d is not None:
            total = total + self.check_nu(tau_d, "tau_d")
        nu = self.check_nu(nu)
        nu_dot = dynamics.forward_dynamics(self._model, self._data, self._S_pin, qp, nu, total)
        check_overflow("forward_dynamics", nu_dot, [("nu", nu, 2), ("tau + tau_d", total, 1)])
        return nu_dot

    def constraint_forces(
        self, q: ArrayLike, nu: ArrayLike, tau: ArrayLike, tau_d: ArrayLike | None = None
    ) -> FloatArray:
        """Lagrange multipliers of the rolling constraint, shape (3,), in [N].

        Order (lateral, rolling_left, rolling_right), in the platform frame:

        * ``lateral``: the total ground force along the axle (+y, to the left). A rigid
          model determines only the sum of the two wheels' lateral forces: both act
          along y on the axle line, so their split is statically indeterminate.
        * ``rolling_left``, ``rolling_right``: the longitudinal (traction) ground force
          at each wheel's contact point, along +x.

        They satisfy ``M v_dot + h = B (tau + tau_d) + A^T lambda`` with ``v_dot = S nu_dot``.
        """
        qp = self._q_to_pin(self.check_q(q))
        total = self.check_nu(tau, "tau")
        if tau_d is not None:
            total = total + self.check_nu(tau_d, "tau_d")
        nu = self.check_nu(nu)
        lam = dynamics.constraint_forces(self._model, self._data, self._S_pin, self._A_pin, self._B_pin, qp, nu, total)
        check_overflow("constraint_forces", lam, [("nu", nu, 2), ("tau + tau_d", total, 1)])
        return lam

    def kinetic_energy(self, q: ArrayLike, nu: ArrayLike) -> float:
        """Kinetic energy ``0.5 nu^T M_r nu`` in [J]."""
        M_r, _ = self.reduced_dynamics(q, nu)
        n = self.check_nu(nu)
        energy = float(0.5 * n @ M_r @ n)
        check_overflow("kinetic_energy", energy, [("nu", n, 2)])
        return energy

    # ------------------------------------------------------------------ kinematics
    def configuration_from_task(
        self, F: ArrayLike, phi: float, E: ArrayLike, elbow: int = 1, wheels: ArrayLike = (0.0, 0.0)
    ) -> FloatArray:
        """Physical q placing F at ``F`` with heading ``phi`` and the tip at ``E``.

        Closed-form inverse kinematics of the planar two-link arm (lengths from the
        URDF), in the platform frame: ``E - F = R(phi) [l1 c1 + l2 c12, l1 s1 + l2 s12]``.

        Parameters
        ----------
        F, E : array_like, shape (2,)
            World positions of F and of the tip in [m].
        phi : float
            Heading in [rad].
        elbow : {1, -1}
            Sign of theta_2 (the elbow branch).
        wheels : array_like, shape (2,)
            Wheel angles (theta_L, theta_R) in [rad].

        Raises
        ------
        InvalidInputError
            The tip is out of the arm's reach, or ``elbow`` is not +/-1.
        """
        F = as_vector(F, 2, "F")
        E = as_vector(E, 2, "E")
        phi = float(as_vector([phi], 1, "phi")[0])
        if elbow not in (1, -1):
            raise InvalidInputError(f"elbow = {elbow!r}, expected 1 or -1")
        g = self._geometry
        c, s = np.cos(phi), np.sin(phi)
        dx, dy = E - F
        x, y = c * dx + s * dy, -s * dx + c * dy
        reach = np.hypot(x, y)
        c2 = (x * x + y * y - g.l1**2 - g.l2**2) / (2 * g.l1 * g.l2)
        if not -1.0 <= c2 <= 1.0:
            raise InvalidInputError(
                f"tip {E.tolist()} is {reach:.4f} m from F; "
                f"the arm reaches [{abs(g.l1 - g.l2):.4f}, {g.l1 + g.l2:.4f}] m"
            )
        t2 = elbow * float(np.arccos(c2))
        t1 = float(np.arctan2(y, x) - np.arctan2(g.l2 * np.sin(t2), g.l1 + g.l2 * np.cos(t2)))
        t1 = (t1 + np.pi) % (2 * np.pi) - np.pi
        G = F - g.d * np.array([c, s])
        wl, wr = as_vector(wheels, 2, "wheels")
        return np.array([G[0], G[1], phi, wl, wr, t1, t2])

    def point_F(self, q: ArrayLike) -> FloatArray:
        """Position (x_F, y_F) in [m] of F, the arm's base joint, in the world plane."""
        qp = self._q_to_pin(self.check_q(q))
        pin.forwardKinematics(self._model, self._data, qp)
        return pin.updateFramePlacement(self._model, self._data, self._fid_F).translation[:2].copy()

    def tip(self, q: ArrayLike) -> FloatArray:
        """Position (x_E, y_E) in [m] of the end effector E in the world plane."""
        qp = self._q_to_pin(self.check_q(q))
        pin.forwardKinematics(self._model, self._data, qp)
        return pin.updateFramePlacement(self._model, self._data, self._fid_E).translation[:2].copy()

    def task_position(self, q: ArrayLike) -> FloatArray:
        """Task coordinates (x_F, y_F, phi, x_E, y_E) of the RAC, eq. 12-16; [m], [rad]."""
        q = self.check_q(q)
        qp = self._q_to_pin(q)
        return dynamics.task_position(self._model, self._data, qp, self._fid_F, self._fid_E, q[2])

    def task_positions(self, q: ArrayLike) -> FloatArray:
        """:meth:`task_position` of every row of ``q`` (N, 7): shape (N, 5), [m] and [rad].

        The input is validated once, not row by row (what makes it cheap on a logged run).
        """
        q = np.asarray(q, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != 7:
            raise InvalidInputError(f"q has shape {q.shape}, expected (N, 7)")
        if not np.isfinite(q).all():
            row = int(np.flatnonzero(~np.isfinite(q).all(axis=1))[0])
            raise InvalidInputError(f"q[{row}] = {q[row]} is not finite")
        model, data, fid_F, fid_E = self._model, self._data, self._fid_F, self._fid_E
        out = np.empty((q.shape[0], 5))
        out[:, 2] = q[:, 2]
        for k, qp in enumerate(self._q_to_pin_rows(q)):
            pin.forwardKinematics(model, data, qp)
            out[k, 0:2] = pin.updateFramePlacement(model, data, fid_F).translation[:2]
            out[k, 3:5] = pin.updateFramePlacement(model, data, fid_E).translation[:2]
        return out

    def task_jacobian(self, q: ArrayLike, nu: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Task Jacobian of (x_F, y_F, phi, x_E, y_E) with respect to nu, and J_dot nu.

        ``d/dt task = J nu`` and ``d2/dt2 task = J nu_dot + J_dot nu``.

        Returns
        -------
        J : ndarray, shape (5, 4)
            In world axes; rows ``TASK_NAMES``, columns ``ACTUATOR_NAMES``.
        J_dot_nu : ndarray, shape (5,)
            The velocity-product acceleration in [m/s^2] and [rad/s^2].

        Notes
        -----
        The rows for F and E equal the paper's eq. 8 after three changes: the paper's
        rows are ordered (x_E, y_E, x_F, y_F) and it has no heading row; and eq. 8 uses b
        as the *full* track, writing r/b where eqs. 3-4 (with the half track b) give
        r/(2b). With b the half track, as in eqs. 3-4 and in this package, the platform
        columns of eq. 8 read ``r/2 -/+ J11 r/(2b)`` and ``-/+ (d + J21) r/(2b)``.
        """
        _, J, J_dot_nu = self.task_kinematics(q, nu)
        return J, J_dot_nu

    def task_kinematics(self, q: ArrayLike, nu: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Task position (5,), task Jacobian (5, 4) and J_dot nu (5,) in one kinematics pass.

        See :meth:`task_position` and :meth:`task_jacobian`.
        """
        q = self.check_q(q)
        return self._task_kinematics(q, self.check_nu(nu))

    def _task_kinematics(self, q: FloatArray, nu: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return dynamics.task_kinematics(
            self._model, self._data, self._S_pin, self._q_to_pin(q), nu, self._fid_F, self._fid_E, self._S[2], q[2]
        )


def _read_geometry(xml: str, model: pin.Model, source: str) -> RobotGeometry:
    """Read r, b, d, l1, l2 and the wheel axis signs from the URDF (yourdfpy) and model.

    d, l1 and l2 are the planar offsets base_link -> arm_joint_1 -> arm_joint_2 ->
    tip_joint; the closed-form kinematics (:meth:`MobileManipulator.configuration_from_task`)
    hold only if none of these joint origins, nor any fixed joint between them, is
    rotated (see :func:`_arm_mount_offset`).

    Raises
    ------
    URDFError
        yourdfpy cannot parse the text, a joint the package needs is missing, or a
        wheel or arm joint is placed, oriented or chained otherwise than assumed.
    """
    try:
        urdf = yourdfpy.URDF.load(io.BytesIO(xml.encode("utf-8")), build_scene_graph=False, load_meshes=False)
    except Exception as exc:  # yourdfpy raises a variety of parser errors
        raise URDFError(f"{source}: yourdfpy cannot parse the URDF ({exc})") from exc
    joints = urdf.joint_map
    for name in (*ACTUATED_JOINTS, "tip_joint"):
        if name not in joints:
            raise URDFError(f"{source}: joint {name!r} not found; joints are {sorted(joints)}")

    radii = []
    for link_name in _WHEEL_LINKS:
        link = urdf.link_map.get(link_name)
        cylinders = [c.geometry.cylinder for c in (link.collisions if link else []) if c.geometry.cylinder is not None]
        if not cylinders:
            raise URDFError(
                f"{source}: link {link_name!r} needs a collision cylinder (its radius is the wheel radius r)"
            )
        radii.append(float(cylinders[0].radius))
    if abs(radii[0] - radii[1]) > 1e-12 or radii[0] <= 0:
        raise URDFError(f"{source}: wheel radii must be equal and positive, got {radii}")

    signs = []
    offsets = []
    for name in ACTUATED_JOINTS[:2]:
        joint = joints[name]
        origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin)
        axis = origin[:3, :3] @ np.asarray(joint.axis, dtype=float)
        if not np.allclose(np.abs(axis), [0.0, 1.0, 0.0], atol=1e-9):
            raise URDFError(f"{source}: {name} axis in base_link is {axis.tolist()}, expected +/-y (the axle)")
        signs.append(float(np.sign(axis[1])))
        offsets.append(origin[:3, 3])
    (xl, yl, _), (xr, yr, _) = offsets
    if abs(xl) > 1e-12 or abs(xr) > 1e-12 or abs(yl + yr) > 1e-12 or yl <= 0:
        raise URDFError(
            f"{source}: wheels must sit at (0, +b) (left) and (0, -b) (right) of base_link (G), "
            f"got left {offsets[0].tolist()}, right {offsets[1].tolist()}"
        )

    def planar_offset(joint_name: str, ancestor: str) -> float:
        x, y, _ = _arm_mount_offset(joints, joint_name, ancestor, source)
        if abs(y) > 1e-12 or x <= 0:
            raise URDFError(f"{source}: {joint_name} origin must lie on the +x axis of {ancestor}, got ({x}, {y})")
        return float(x)

    for name in ACTUATED_JOINTS[2:]:
        axis = np.asarray(joints[name].axis, dtype=float)
        if not np.allclose(axis, [0.0, 0.0, 1.0], atol=1e-9):
            raise URDFError(f"{source}: {name} axis is {axis.tolist()}, expected vertical (0 0 1)")
    return RobotGeometry(
        r=radii[0],
        b=float(yl),
        d=planar_offset("arm_joint_1", _BASE_FRAME),
        l1=planar_offset("arm_joint_2", joints["arm_joint_1"].child),
        l2=planar_offset("tip_joint", joints["arm_joint_2"].child),
        wheel_sign=(signs[0], signs[1]),
    )


#: Largest |R - I| entry accepted as "unrotated" for an arm joint origin.
_MOUNT_ROTATION_ATOL = 1e-9


def _arm_mount_offset(joints: dict[str, yourdfpy.Joint], joint_name: str, ancestor: str, source: str) -> FloatArray:
    """Translation (3,) in [m] from link ``ancestor``'s frame to joint ``joint_name``'s frame.

    Walks from the joint up through fixed joints to ``ancestor`` (base_link for
    arm_joint_1, the previous arm joint's child link otherwise). Every origin on the way,
    the joint's own included, must be unrotated, ``rpy = 0`` to within
    ``_MOUNT_ROTATION_ATOL`` (``|R - I| <= 1e-9``): the closed-form inverse kinematics
    read d, l1 and l2 as translations and assume the arm joints' frames are parallel to
    base_link's; a yawed mount would rotate the whole arm and a rolled one mirror it.
    The translations then simply add.

    Raises
    ------
    URDFError
        The joint does not descend from ``ancestor`` through fixed joints only, or an
        origin on the way is rotated (naming that joint and its rpy).
    """
    by_child = {joint.child: joint for joint in joints.values()}
    path = [joints[joint_name]]
    link = path[0].parent
    while link != ancestor:
        parent = by_child.get(link)
        if parent is None or len(path) > len(joints):
            names = " <- ".join(j.name for j in path)
            raise URDFError(
                f"{source}: {joint_name} must descend from link {ancestor!r}, but its chain ({names}) "
                f"starts at link {link!r}"
            )
        if parent.type != "fixed":
            raise URDFError(
                f"{source}: only fixed joints may sit between link {ancestor!r} and {joint_name}, "
                f"got {parent.type} joint {parent.name!r}"
            )
        path.append(parent)
        link = parent.parent
    offset = np.zeros(3)
    for joint in path:
        origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)
        rotation = origin[:3, :3]
        if np.abs(rotation - np.eye(3)).max() > _MOUNT_ROTATION_ATOL:
            rpy = ", ".join(f"{a + 0.0:.6g}" for a in pin.rpy.matrixToRpy(rotation))  # + 0.0: no "-0"
            raise URDFError(
                f"{source}: joint {joint.name!r} origin is rotated, rpy = ({rpy}) rad; the planar arm's "
                "closed-form kinematics assume every origin from base_link to the tip (arm_joint_1, "
                f"arm_joint_2, tip_joint and any fixed joint between them) is unrotated, expected rpy = 0 0 0 "
                f"(|R - I| <= {_MOUNT_ROTATION_ATOL:g})"
            )
        offset += origin[:3, 3]
    return offset
