"""Linear models of the sampled closed loop: plant + any control law + sensors, about an operating point.

State of the plant, in a frame that rotates with the reference at its angular rate
``rate`` (zero at rest), sized by the robot's layout (n actuators, n_arm = n - 2 arm joints):

    s = (x_r, y_r, phi_r, arm coordinates (n_arm), nu (n))        (2 n + 1 states)

for the packaged robot ``(x_r, y_r, phi_r, theta_1, theta_2, nu_L, nu_R, nu_1, nu_2)``,

where ``(x_r, y_r) = R(-rate t) (x, y)`` is G in the rotating frame and
``phi_r = phi - rate t``. On the paper's circle the reference is a relative equilibrium:
rotating the world about the origin and shifting time maps the task, a law that is
invariant under that rotation (checked by :func:`operating_point`; the package's RAC family
is, with equal gains within the F pair and within the tip pair) and the dynamics onto themselves, so in these
coordinates the closed loop is time-invariant and one LTI model describes the whole run
(:func:`linear_plant` at two times gives the same matrices; tested). The wheel angles
are left out: the plant does not depend on them, and a law that does is refused.

The linear model is the Jacobian of the loop's one-control-period map, and it knows the
law protocol only (:mod:`mm_pin.laws.protocol`), never a law by name:

* ``d nu_dot / d(theta, nu, tau)``: Pinocchio's analytic RNEA derivatives
  (``computeRNEADerivatives``) projected through S (:func:`plant_jacobians`), with the
  exact zero-order-hold discretisation (``control.sample_system``);
* the platform kinematics in the rotating frame: by hand (three lines, below);
* the law, ``(s, a_m, tau_m, x) -> (tau, x_next)``: central finite differences of its one
  ``step`` (the code both loops run), ``h_i = 1e-6 max(1, |v_i|)``, with the model
  quantities recomputed at each perturbed state (:func:`law_jacobians`).

The sampled loop reproduces :class:`~mm_pin.sensors.ActuatorSensors` sample for sample:
at t_k the sensors read the torque ``u_(k-1)`` held over the previous period and the
acceleration at its end, ``a = F_s s_k + M_r^-1 u_(k-1)`` (one sample of delay by
construction), pass both through the same first-order filter
``f_k = f_(k-1) + alpha (raw_k - f_(k-1))`` and ``extra_delay_samples`` more samples of
delay; the plant is held at ``u_k`` over ``[t_k, t_k + Ts)``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

import control
import numpy as np
import pinocchio as pin
import scipy.optimize
from numpy.typing import NDArray

from mm_pin.errors import InvalidInputError, MMPinError, NoEquilibriumError
from mm_pin.laws import compile as law_compile
from mm_pin.laws.protocol import (
    DYNAMIC_QUANTITIES,
    KINEMATIC_QUANTITIES,
    MODEL_QUANTITIES,
    Law,
    LawSpec,
    ModelQuantitiesKernel,
    call_step,
    first_state,
    flat_params,
    is_law,
    reference_sample,
)
from mm_pin.model.layout import Layout
from mm_pin.model.robot import MobileManipulator
from mm_pin.references.base import TaskReference
from mm_pin.references.circle import CircleReference
from mm_pin.references.line import LineReference
from mm_pin.sensors import SensorSpec
from mm_pin.stability.poles import POLE_TOL, count_poles, structural
from mm_pin.validation import FloatArray, as_positive


def state_names(layout: Layout) -> tuple[str, ...]:
    """Names of the linear model's plant states: ``x_r, y_r, phi_r``, the arm coordinates, ``nu_L, nu_R, nu_1, ...``."""
    return (
        "x_r",
        "y_r",
        "phi_r",
        *layout.arm_coordinates,
        "nu_L",
        "nu_R",
        *(f"nu_{i + 1}" for i in range(layout.n_arm)),
    )


def n_states(layout: Layout) -> int:
    """Size of the linear model's plant state: 3 + n_arm + n."""
    return 3 + layout.n_arm + layout.n


_FD_STEP = 1e-6


@dataclass(frozen=True)
class PlantJacobians:
    """Partial derivatives of the reduced forward dynamics ``nu_dot = f(q, nu, tau)``.

    Attributes
    ----------
    dq : ndarray, shape (n, nv)
        With respect to the configuration, in the tangent space of Pinocchio's
        configuration, physical order (platform body-frame displacement, then joints).
    dnu : ndarray, shape (n, n)
        With respect to nu.
    dtau : ndarray, shape (n, n)
        With respect to tau: ``M_r^-1``.
    """

    dq: FloatArray
    dnu: FloatArray
    dtau: FloatArray


def plant_jacobians(robot: MobileManipulator, q: FloatArray, nu: FloatArray, tau: FloatArray) -> PlantJacobians:
    """Analytic Jacobians of ``nu_dot`` from Pinocchio's RNEA derivatives, projected through S.

    From ``S^T rnea(q, S nu, S nu_dot) = tau``:
    ``d nu_dot = M_r^-1 (d tau - S^T drnea/dq dq - S^T drnea/dv S d nu)``.
    """
    q = robot.check_q(q)
    nu = robot.check_nu(nu)
    tau = robot.check_nu(tau, "tau")
    model = robot.model
    data = model.createData()
    S_pin = robot.S_pin
    q_pin = robot.q_to_pinocchio(q)
    nu_dot = robot.forward_dynamics(q, nu, tau)
    dtau_dq, dtau_dv, M = pin.computeRNEADerivatives(model, data, q_pin, S_pin @ nu, S_pin @ nu_dot)
    M_r = S_pin.T @ M @ S_pin
    M_r_inv = np.linalg.inv(0.5 * (M_r + M_r.T))
    perm = robot.v_perm
    dq = -M_r_inv @ (S_pin.T @ np.asarray(dtau_dq))[:, perm]
    dnu = -M_r_inv @ S_pin.T @ np.asarray(dtau_dv) @ S_pin
    return PlantJacobians(dq=dq, dnu=dnu, dtau=M_r_inv)


@dataclass(frozen=True)
class OperatingPoint:
    """A (relative) equilibrium of the closed loop.

    Attributes
    ----------
    s : ndarray, shape (2 n + 1,)
        Plant state in the rotating frame at ``t0`` (:func:`state_names`).
    tau : ndarray, shape (n,)
        Equilibrium torque in [N m] (``h_r`` of the steady motion).
    rate : float
        Angular rate of the rotating frame in [rad/s] (0 at rest).
    t0 : float
        Time in [s] at which the rotating frame is expressed.
    residual : float
        Norm of the equilibrium equations at ``s`` (a check of the solve).
    x : ndarray, shape (n_x,)
        The law's state at the equilibrium.
    law : str
        Name of the law whose equilibrium this is.
    velocity : tuple of float
        Velocity in [m/s] of the translating frame (a straight line at constant speed).
    a_m, tau_m : ndarray, shape (n,), optional
        What the sensors read there (default: 0 and ``tau``, as at an equilibrium); a
        frozen-time point along a run (:func:`mm_pin.stability.margins_along`) sets them.
    wheels : tuple of float
        Wheel angles in [rad] (the plant does not depend on them).
    """

    s: FloatArray
    tau: FloatArray
    rate: float
    t0: float
    residual: float
    x: FloatArray = field(default_factory=lambda: np.zeros(0))
    law: str = ""
    velocity: tuple[float, float] = (0.0, 0.0)
    a_m: FloatArray | None = None
    tau_m: FloatArray | None = None
    wheels: tuple[float, float] = (0.0, 0.0)

    def world(self, s: FloatArray, t: float | None = None) -> tuple[FloatArray, FloatArray]:
        """Physical q (nq,) and nu (n,) of the moving-frame state ``s`` at ``t`` (default ``t0``)."""
        return world_state(s, self.rate, self.t0 if t is None else t, self.velocity, self.wheels)

    def measured(self) -> tuple[FloatArray, FloatArray]:
        """The measured acceleration and torque at the point: (0, tau) at an equilibrium."""
        a_m = np.zeros(self.tau.size) if self.a_m is None else np.asarray(self.a_m, dtype=float)
        tau_m = np.asarray(self.tau if self.tau_m is None else self.tau_m, dtype=float)
        return a_m, tau_m


def frame_motion(reference: TaskReference | None, t0: float) -> tuple[float, tuple[float, float]]:
    """The moving frame in which ``reference`` is at rest: (rate about the origin, translation velocity).

    A circle about the origin rotates at its rate, a straight line at constant speed
    translates at its velocity, a reference at rest gives (0, (0, 0)); any other is refused.
    """
    if reference is None:
        return 0.0, (0.0, 0.0)
    if isinstance(reference, CircleReference):
        return float(reference.rate), (0.0, 0.0)
    if isinstance(reference, LineReference):
        c, sn = np.cos(reference.direction), np.sin(reference.direction)
        return 0.0, (float(reference.speed * c), float(reference.speed * sn))
    return _rate(reference, t0), (0.0, 0.0)


def _rate(reference: TaskReference, t0: float) -> float:
    """0 for a reference at rest; other references are refused."""
    first = reference.sample(t0)
    for t in (t0, t0 + 0.5, t0 + 1.0, t0 + 10.0, t0 + 100.0):
        probe = reference.sample(t)
        if (
            np.any(probe.velocity != 0.0)
            or np.any(probe.acceleration != 0.0)
            or np.any(probe.position != first.position)
        ):
            raise InvalidInputError(
                f"reference {reference.name!r} moves at t = {t:g} s: it is neither a circle about the origin, a "
                "straight line at constant speed nor at rest, so the closed loop has no time-invariant linearisation "
                "along it (use mm_pin.stability.margins_along on a run)"
            )
    return 0.0


def world_state(
    s: FloatArray,
    rate: float,
    t: float,
    velocity: tuple[float, float] = (0.0, 0.0),
    wheels: tuple[float, float] = (0.0, 0.0),
) -> tuple[FloatArray, FloatArray]:
    """Physical q (nq,) and nu (n,) of the moving-frame state ``s`` (2 n + 1,) at time ``t``.

    The frame rotates about the origin at ``rate`` and translates at ``velocity``:
    ``(x, y) = R(rate t) (x_r, y_r) + velocity t``, ``phi = phi_r + rate t``.
    """
    n = (len(s) - 1) // 2
    n_arm = n - 2
    c, sn = np.cos(rate * t), np.sin(rate * t)
    x = c * s[0] - sn * s[1] + velocity[0] * t
    y = sn * s[0] + c * s[1] + velocity[1] * t
    q = np.array([x, y, s[2] + rate * t, wheels[0], wheels[1], *s[3 : 3 + n_arm]])
    return q, np.array(s[3 + n_arm :])


def moving_state(
    q: FloatArray, nu: FloatArray, rate: float, t: float, velocity: tuple[float, float] = (0.0, 0.0)
) -> FloatArray:
    """The moving-frame state s (2 n + 1,) of physical ``q``, ``nu`` at time ``t`` (inverse of :func:`world_state`)."""
    c, sn = np.cos(-rate * t), np.sin(-rate * t)
    x, y = q[0] - velocity[0] * t, q[1] - velocity[1] * t
    return np.array([c * x - sn * y, sn * x + c * y, q[2] - rate * t, *q[5:], *nu])


_ALL_QUANTITIES = frozenset(MODEL_QUANTITIES)


class LinearPlant:
    """The plant linearised at an operating point (the expensive part), for any law.

    Build with :func:`linear_plant`; :func:`closed_loop` then combines it with a law and
    a sensor model cheaply (for maps over gains): the model quantities at the perturbed
    states the law's differentiation visits are computed once per model and kept.

    Attributes
    ----------
    A, B : ndarray
        Continuous plant ``s_dot = A s + B tau`` (ns x ns, ns x n; ns = 2 n + 1).
    F_s : ndarray, shape (n, ns)
        Acceleration ``nu_dot = F_s s + M_r^-1 tau`` (rows of A).
    M_r_inv : ndarray, shape (n, n)
        ``M_r^-1`` at the operating point.
    M_r : ndarray, shape (n, n)
        The reduced inertia at the operating point.
    point : OperatingPoint
        Where the linearisation was made.
    robot : MobileManipulator or None
        The plant (None for a bare inertia, whose laws then may need no model quantities).
    layout : Layout
        The sizes and names (the robot's, or given for a bare inertia).
    """

    def __init__(
        self,
        A: FloatArray,
        B: FloatArray,
        M_r: FloatArray,
        point: OperatingPoint,
        robot: MobileManipulator | None,
        layout: Layout | None = None,
    ) -> None:
        if layout is None:
            if robot is None:
                raise InvalidInputError("a LinearPlant without a robot needs its layout (the sizes and names)")
            layout = robot.layout
        self.layout = layout
        nu_rows = slice(3 + layout.n_arm, 3 + layout.n_arm + layout.n)
        self.A, self.B = A, B
        self.F_s = A[nu_rows]
        self.M_r = M_r
        self.M_r_inv = B[nu_rows]
        self.point = point
        self.robot = robot
        self._mq: dict[tuple[Any, ...], FloatArray] = {}
        self._kernels: dict[int, ModelQuantitiesKernel] = {}  # keeps the models whose ids key _mq alive
        self._sampled: dict[float, tuple[FloatArray, FloatArray]] = {}

    def continuous(self) -> control.StateSpace:
        """The continuous plant as a named ``control.StateSpace``: inputs tau_*, outputs s and nu_dot."""
        layout = self.layout
        ns, n = n_states(layout), layout.n
        names = list(state_names(layout))
        C = np.vstack([np.eye(ns), self.F_s])
        D = np.vstack([np.zeros((ns, n)), self.M_r_inv])
        return control.ss(
            self.A,
            self.B,
            C,
            D,
            states=names,
            inputs=[f"tau_{a}" for a in layout.actuator_names],
            outputs=[*names, *(f"nu_dot_{a}" for a in layout.actuator_names)],
            name="plant",
        )

    def kernel(self, model: MobileManipulator) -> ModelQuantitiesKernel:
        """The model-quantities kernel of ``model`` (a Pinocchio data of its own), made once and kept."""
        kernel = self._kernels.get(id(model))
        if kernel is None:
            kernel = self._kernels[id(model)] = ModelQuantitiesKernel(model)
        return kernel

    def model_quantities_at(self, model: MobileManipulator | None, i: int, sign: int, s: FloatArray) -> FloatArray:
        """All model quantities of ``model`` at the perturbed state ``s`` (keyed by (i, sign)), kept."""
        if model is None:  # a law that needs no model quantities
            return np.full(self.layout.mq_size, np.nan)
        mq = self._mq.get((id(model), i, sign))  # known: the state need not be rebuilt
        if mq is None:
            q, nu = self.point.world(s)
            mq = self.model_quantities_of(model, (i, sign), np.concatenate((q, nu, np.zeros(2 * self.layout.n))))
        return mq

    def model_quantities_of(self, model: MobileManipulator, key: tuple[Any, ...], y: FloatArray) -> FloatArray:
        """All model quantities of ``model`` at ``y`` (y_size,), kept under ``key`` (the caller's name for y)."""
        full = (id(model), *key)
        mq = self._mq.get(full)
        if mq is None:
            mq = self._mq[full] = self.kernel(model)(y, _ALL_QUANTITIES)
        return mq

    def sampled(self, Ts: float) -> tuple[FloatArray, FloatArray]:
        """``(Phi, Gamma)``: the plant's exact zero-order-hold discretisation over ``Ts`` [s], kept per ``Ts``.

        Not checked: an overflow gives non-finite matrices (:func:`closed_loop` says so).
        """
        known = self._sampled.get(Ts)
        if known is None:
            ns, n = self.B.shape
            with np.errstate(over="ignore", invalid="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                plant = control.ss(self.A, self.B, np.eye(ns), np.zeros((ns, n)))
                discrete = control.sample_system(plant, Ts, method="zoh")
            known = self._sampled[Ts] = (np.asarray(discrete.A), np.asarray(discrete.B))
        return known


def _step_size(value: float) -> float:
    return _FD_STEP * max(1.0, abs(value))


def _kinematic_rates(
    robot: MobileManipulator, s: FloatArray, rate: float, velocity: tuple[float, float] = (0.0, 0.0)
) -> FloatArray:
    """The time derivative of the moving-frame pose and arm coordinates: the rows of the plant state before nu."""
    layout = robot.layout
    S = robot.constraint_basis()
    nu = s[3 + layout.n_arm :]
    vx, omega = S[0] @ nu, S[2] @ nu
    return np.array(
        [
            np.cos(s[2]) * vx + rate * s[1] - velocity[0],
            np.sin(s[2]) * vx - rate * s[0] - velocity[1],
            omega - rate,
            *nu[2:],
        ]
    )


def _masked(mq: FloatArray, needs: frozenset[str], layout: Layout) -> FloatArray:
    """``mq`` as the loops hand it: the kinematic group (position, J, J_dot nu) and the dynamic group
    (M_r, h_r) are computed when any of their members is declared, the rest is NaN."""
    out = mq.copy()
    if not needs & KINEMATIC_QUANTITIES:
        for key in ("task_position", "J", "Jdot_nu"):
            out[layout.mq_slice(key)] = np.nan
    if not needs & DYNAMIC_QUANTITIES:
        for key in ("M_r", "h_r"):
            out[layout.mq_slice(key)] = np.nan
    return out


def _law_call(
    law: Law,
    spec: LawSpec,
    t: float,
    q: FloatArray,
    nu: FloatArray,
    a_m: FloatArray,
    tau_m: FloatArray,
    mq: FloatArray,
    x: FloatArray,
    p: FloatArray,
    compiled: tuple[law_compile.FlatStep, FloatArray] | None = None,
) -> FloatArray:
    """(tau, x_next) of the law's step at one input, concatenated.

    ``compiled``: the law's compiled step and its reference sample at ``t``, called first
    (the same arithmetic, about twenty times faster from Python: :class:`mm_pin.laws.compile.FlatStep`); where it
    gives no finite answer, the plain step is called and says why.
    """
    y = np.concatenate((q, nu, a_m, tau_m))
    mq = _masked(mq, spec.needs, spec.layout)
    if compiled is not None:
        out = compiled[0](t, y, mq, compiled[1], np.asarray(x, dtype=float), p)
        if out is not None:
            return np.concatenate(out)
    try:
        tau, x_next, _ = call_step(law, spec, t, y, np.array(x), p, mq=mq)
    except np.linalg.LinAlgError as exc:
        raise InvalidInputError(
            f"law {spec.name!r} cannot be evaluated at q = {np.array2string(q, precision=4)} ({exc}): "
            "a singular configuration of its task (the stretched arm, theta_2 = 0, for the RAC); "
            "linearise elsewhere"
        ) from exc
    return np.concatenate((tau, x_next))


def operating_point(
    robot: MobileManipulator,
    reference: TaskReference | None,
    law: Law,
    t0: float = 0.0,
    guess: FloatArray | None = None,
    elbow: int = 1,
) -> OperatingPoint:
    """The closed loop's (relative) equilibrium under ``law`` on ``reference``.

    At it the plant state is constant in the rotating frame, so ``nu_dot = 0``, the
    measured acceleration is 0 and the torque is ``h_r``; the law must command that
    torque and keep its state: ``step(s, a_m = 0, tau_m = h_r, x) = (h_r, x)``.

    Parameters
    ----------
    robot : MobileManipulator
        The plant.
    reference : TaskReference or None
        The task (a circle about the origin, or a reference at rest); default: the law's.
    law : Law
        The control law (any law of the protocol).
    t0 : float
        Time at which the rotating frame is expressed.
    guess : ndarray, shape (2 n + 1,), optional
        Start of the solve (default: the reference's configuration with the arm
        reaching the tip reference, by the closed-form inverse kinematics of a planar
        two-link arm or from the arm's home posture otherwise, and nu from the task velocities).
    elbow : {1, -1}
        The arm's branch of that default start (the sign of theta_2): a tip reference is
        reached by two arm configurations, and the solve stays on the branch it starts on.

    Raises
    ------
    InvalidInputError
        ``law`` is not a law of the protocol, or it is not invariant under the circle's
        rotation (then no LTI model describes it: use :func:`mm_pin.stability.margins_along`).
    NoEquilibriumError
        The equilibrium equations could not be solved.
    """
    law = _as_law(law)
    reference = law.reference if reference is None else reference
    rate, velocity = frame_motion(reference, t0)
    moving = rate != 0.0 or velocity != (0.0, 0.0)
    layout = robot.layout
    spec = law.spec_for(layout)
    kernel = ModelQuantitiesKernel(law.model if law.model is not None else robot)
    p = flat_params(law, spec)
    if reference is None:
        raise InvalidInputError(f"law {spec.name!r} has no reference: pass one to operating_point")
    ref = reference.sample(t0)
    ns, n = n_states(layout), layout.n
    task = layout.task
    if guess is None:
        heading = ref.position[task.index("phi")]
        F = ref.position[[task.index("x_F"), task.index("y_F")]]
        E = ref.position[[task.index("x_E"), task.index("y_E")]]
        if rate != 0.0:  # heading set by F's velocity (the paper's heading reference is not realisable)
            v_F = ref.velocity[[task.index("x_F"), task.index("y_F")]]
            speed = np.linalg.norm(v_F)
            heading = np.arctan2(v_F[1], v_F[0]) - np.arctan(robot.geometry.d * rate / speed)
        q_guess = _configuration_guess(robot, F, heading, E, elbow, ref.position)
        J, _ = robot.task_jacobian(q_guess, np.zeros(n))
        rows = [i for i, r in enumerate(task.rows) if r != "phi"]
        nu_guess = np.linalg.lstsq(J[rows], ref.velocity[rows], rcond=None)[0]
        guess = moving_state(q_guess, np.asarray(nu_guess, dtype=np.float64), rate, t0, velocity)
    n_x = spec.n_state
    zeros = np.zeros(n)

    def output(z: FloatArray, t: float) -> tuple[FloatArray, FloatArray]:
        q, nu = world_state(z[:ns], rate, t, velocity)
        _, h_r = robot.reduced_dynamics(q, nu)
        y = np.concatenate((q, nu, zeros, h_r))
        mq = kernel(y, spec.needs)
        return _law_call(law, spec, t, q, nu, zeros, h_r, mq, z[ns:], p), h_r

    def equations(z: FloatArray) -> FloatArray:
        out, h_r = output(z, t0)
        return np.concatenate([_kinematic_rates(robot, z[:ns], rate, velocity), out[:n] - h_r, out[n:] - z[ns:]])

    z0 = np.concatenate((np.asarray(guess, dtype=float), np.zeros(n_x)))
    if not moving:  # at rest the heading is free (a continuum of equilibria): the nearest one
        solution = scipy.optimize.least_squares(equations, z0, xtol=1e-15, ftol=1e-15, gtol=1e-15)
        z = solution.x
    else:
        z, _info, ok, message = scipy.optimize.fsolve(equations, z0, full_output=True, xtol=1e-13)
        # fsolve's own status is advisory: at xtol = 1e-13 it can report "not making good progress"
        # on a solution already at round-off (a 5e-17 change of the URDF's inertias did that);
        # the residual decides.
        if ok != 1 and float(np.linalg.norm(equations(np.asarray(z, dtype=float)))) > 1e-8:
            raise NoEquilibriumError(f"no relative equilibrium found for {spec.name!r}: {message}")
    z = np.array(z, dtype=float)
    z[2] = (z[2] + np.pi) % (2 * np.pi) - np.pi  # heading in the rotating frame, in (-pi, pi]
    residual = float(np.linalg.norm(equations(z)))
    if residual > 1e-8:
        raise NoEquilibriumError(f"equilibrium solve for {spec.name!r} left a residual of {residual:.3g}")
    if moving:  # the moving-frame model needs a law that is invariant under the reference's symmetry
        _check_invariance(spec.name, output, z, t0)
    q, nu = world_state(z[:ns], rate, t0, velocity)
    _, h_r = robot.reduced_dynamics(q, nu)
    return OperatingPoint(
        s=z[:ns], tau=h_r, rate=rate, t0=float(t0), residual=residual, x=z[ns:], law=spec.name, velocity=velocity
    )


#: The probe sizes of :func:`_check_invariance`, relative to each coordinate (at least 1).
INVARIANCE_PROBES = (1e-4, 1e-5)


def _check_invariance(name: str, output: Callable[[FloatArray, float], Any], z: FloatArray, t0: float) -> None:
    """Refuse a law whose linearisation at the relative equilibrium ``z`` is not invariant under the rotation.

    What the moving-frame model needs is the law's first-order response near the point, the
    same at every phase of the circle. Probed: the law's output at ``z + e p`` at ``t0`` and at a
    later phase, for two probe sizes ``e`` ten times apart (random direction ``p``). The
    difference of the two is first order in ``e`` for a law that is not invariant (unequal gains
    within an x/y pair: it shrinks ten-fold), and second order or higher for one whose first
    order is invariant while its higher orders are not (a componentwise tanh, a saturation near
    the point: a hundred-fold or more). The law passes when the difference shrinks at least 30-fold,
    or stays at round-off (1e-10 of its output), as the package's laws are exactly invariant.
    """
    direction = np.random.default_rng(0).standard_normal(z.size) * np.maximum(1.0, np.abs(z))
    differences, scale = [], 1.0
    for size in INVARIANCE_PROBES:
        here, _ = output(z + size * direction, t0)
        later, _ = output(z + size * direction, t0 + 0.37)
        differences.append(float(np.abs(here - later).max()))
        scale = max(scale, float(np.abs(here).max()))
    coarse, fine = differences
    floor = 1e-10 * scale
    if coarse <= floor or fine <= floor or fine * 30.0 <= coarse:
        return
    raise InvalidInputError(
        f"law {name!r} is not invariant under the reference's rotation to first order (its output at a point and "
        f"at the same point 0.37 s later on the circle differ by {coarse:.3g} and {fine:.3g} at probes "
        f"{INVARIANCE_PROBES[0]:g} and {INVARIANCE_PROBES[1]:g}: first order; e.g. unequal gains within the x/y "
        "pairs): no time-invariant model in the rotating frame describes it; use margins_along on a run"
    )


def _configuration_guess(
    robot: MobileManipulator, F: FloatArray, heading: float, E: FloatArray, elbow: int, position: FloatArray
) -> FloatArray:
    """F at ``F`` with ``heading``, the arm reaching ``E`` (closed form), else at the reference's posture rows.

    An arm without the closed form takes each coordinate the task holds as a posture row
    from the reference ``position`` (n_task,), and the home posture for the others.
    """
    try:
        return robot.configuration_from_task(F, heading, E, elbow=elbow)
    except InvalidInputError:
        if len(robot.geometry.links) == 2:
            raise  # a planar two-link arm out of reach: say so
    q = robot.home_configuration(F, heading)
    layout = robot.layout
    rows = layout.task_names
    for i, name in enumerate(layout.q_names[5:]):
        if name in rows:
            q[5 + i] = position[rows.index(name)]
    return q


def linear_plant(robot: MobileManipulator, point: OperatingPoint, *_legacy: object) -> LinearPlant:
    """Linearise the plant at ``point``: Pinocchio's analytic derivatives and the rotating-frame kinematics."""
    if _legacy:  # the older linear_plant(robot, reference, gains, point)
        point = _legacy[-1]  # type: ignore[assignment]
    if not isinstance(point, OperatingPoint):
        raise InvalidInputError(f"point = {point!r}, expected an OperatingPoint (from operating_point)")
    rate, s0 = point.rate, point.s
    layout = robot.layout
    n, n_arm, ns = layout.n, layout.n_arm, n_states(layout)
    if s0.shape != (ns,):
        raise InvalidInputError(f"the operating point has {s0.size} states, expected {ns} for {layout.describe()}")
    q, nu = point.world(s0)
    check_joint_limits(robot, q, f"the operating point of {point.law!r}")
    jac = plant_jacobians(robot, q, nu, point.tau)
    S = robot.constraint_basis()
    arm, vel = slice(3, 3 + n_arm), slice(3 + n_arm, ns)
    vx = S[0] @ s0[vel]
    A = np.zeros((ns, ns))
    B = np.zeros((ns, n))
    c, sn = np.cos(s0[2]), np.sin(s0[2])
    A[0, 1], A[0, 2], A[0, vel] = rate, -sn * vx, c * S[0]
    A[1, 0], A[1, 2], A[1, vel] = -rate, c * vx, sn * S[0]
    A[2, vel] = S[2]
    for j in range(n_arm):
        A[3 + j, 3 + n_arm + 2 + j] = 1.0
    A[vel, arm] = jac.dq[:, 5 : 5 + n_arm]
    A[vel, vel] = jac.dnu
    B[vel] = jac.dtau
    if not (np.isfinite(A).all() and np.isfinite(B).all()):
        raise InvalidInputError(
            f"the plant linearised at the operating point (q = {np.array2string(q, precision=4)}, "
            f"nu = {np.array2string(nu, precision=4)}) is not finite; expected a state of physical size"
        )
    M_r, _ = robot.reduced_dynamics(q, nu)
    return LinearPlant(A, B, M_r, point, robot)


#: Slack in [rad] of the joint-limit check of operating points (an equilibrium on a limit is solved to round-off).
JOINT_LIMIT_TOL = 1e-8
#: Shortest sampling period the linearisation accepts, in [s].
MIN_TS = 1e-7


def check_joint_limits(robot: MobileManipulator, q: FloatArray, what: str) -> None:
    """Raise :class:`NoEquilibriumError` (an ``InvalidInputError``) when the arm angles of ``q`` lie outside the limits.

    A linearisation there describes a configuration the robot cannot take.
    """
    layout = robot.layout
    names = layout.arm_coordinates
    for j, (angle, (lo, hi)) in enumerate(zip(q[layout.arm_q], robot.arm_joint_limits, strict=True)):
        if not lo - JOINT_LIMIT_TOL <= angle <= hi + JOINT_LIMIT_TOL:  # the equilibrium solve's round-off
            unit = "rad" if layout.arm[j].kind == "revolute" else "m"
            raise NoEquilibriumError(
                f"{what} has {names[j]} = {angle:.4f} {unit}, outside {layout.arm[j].name}'s limits "
                f"[{lo:.4f}, {hi:.4f}] {unit} in the URDF; a linear model there is not one of the robot"
            )


@dataclass(frozen=True)
class LawJacobians:
    """The law's step linearised at the operating point: ``[tau; x_next] = D [s; a_m; tau_m; x]``.

    Attributes
    ----------
    D_s, D_a, D_t, D_x : ndarray
        Torque rows: with respect to the plant state s (n x ns), the measured acceleration
        (n x n), the measured torque (n x n) and the law state (n x n_x).
    E_s, E_a, E_t, E_x : ndarray
        The same for the next law state (n_x rows).
    """

    D_s: FloatArray
    D_a: FloatArray
    D_t: FloatArray
    D_x: FloatArray
    E_s: FloatArray
    E_a: FloatArray
    E_t: FloatArray
    E_x: FloatArray


def _as_law(law: object) -> Law:
    if not is_law(law):
        raise InvalidInputError(
            f"{law!r} is not a law of the law protocol (mm_pin.Law): a controller written against "
            "Controller.compute keeps its state hidden, so it cannot be linearised; declare the state"
        )
    return law  # type: ignore[return-value]


#: Largest difference, relative to the step's outputs, between the compiled and the plain step at the
#: operating point (and at the first column's states) for the linearisation to difference the compiled
#: one (they agree to about 1e-13 at a regular point of the built-in laws).
COMPILED_AGREEMENT = 1e-9
#: The same for the first column's difference quotient (what the Jacobians are made of).
SLOPE_AGREEMENT = 1e-7


def law_jacobians(plant: LinearPlant, law: Law) -> LawJacobians:
    """Central differences of the law's one step at ``plant.point`` (the code the loops run).

    The model quantities are recomputed at each perturbed plant state (on the law's own
    model); the wheel angles, which the rotating-frame state leaves out, are checked to
    matter to the law no more than round-off. Where this process has the law's step compiled
    already (a compiled run, or :func:`mm_pin.stability.maps.stability_map`), and it agrees
    with the plain step at the point and on the first column (:data:`COMPILED_AGREEMENT`,
    :data:`SLOPE_AGREEMENT`), the compiled step is differenced: the same source, so the same
    Jacobians to about 1e-7 relative.

    Raises
    ------
    InvalidInputError
        The law depends on the wheel angles.
    """
    law = _as_law(law)
    point = plant.point
    layout = plant.layout
    spec = law.spec_for(layout)
    n_x, n, ns = spec.n_state, layout.n, n_states(layout)
    model = (law.model if law.model is not None else plant.robot) if spec.needs else None
    p = flat_params(law, spec)
    t0, s0 = point.t0, point.s
    a0, tm0 = point.measured()
    q0, nu0 = point.world(s0)
    mq0 = plant.model_quantities_at(model, -1, 0, s0)
    x0 = np.asarray(point.x, dtype=float)
    if x0.shape != (n_x,) or (point.law and point.law != spec.name):
        # a point made for another law (maps over laws): this law's own initial state there
        y0 = np.concatenate((q0, nu0, a0, tm0))
        x0 = first_state(law, spec, t0, y0, mq=_masked(mq0, spec.needs, layout))

    built = law_compile.built_step(type(law).step, spec) if spec.jit is not False else None
    compiled = None
    if built is not None:
        compiled = (law_compile.FlatStep(built, spec), reference_sample(law.reference, t0, layout))

    def at(i: int, sign: int, s: FloatArray, a: FloatArray, tm: FloatArray, x: FloatArray, use: Any) -> FloatArray:
        if i >= 0:
            q, nu = point.world(s)
            mq = plant.model_quantities_at(model, i, sign, s)
        else:
            q, nu, mq = q0, nu0, mq0
        return _law_call(law, spec, t0, q, nu, a, tm, mq, x, p, use)

    def differences(use: Any) -> FloatArray:
        columns = []
        for i in range(ns):
            h = _step_size(s0[i])
            ds = np.zeros(ns)
            ds[i] = h
            columns.append((at(i, 1, s0 + ds, a0, tm0, x0, use) - at(i, -1, s0 - ds, a0, tm0, x0, use)) / (2 * h))
        for block, value in (("a", a0), ("t", tm0), ("x", x0)):
            for i in range(value.size):
                h = _step_size(value[i])
                dv = np.zeros(value.size)
                dv[i] = h
                args = {"a": a0, "t": tm0, "x": x0}
                plus, minus = dict(args), dict(args)
                plus[block], minus[block] = value + dv, value - dv
                columns.append(
                    (
                        at(-1, 0, s0, plus["a"], plus["t"], plus["x"], use)
                        - at(-1, 0, s0, minus["a"], minus["t"], minus["x"], use)
                    )
                    / (2 * h)
                )
        return np.array(columns).T  # (n + n_x, ns + 2 n + n_x)

    # The compiled step is differenced where it agrees with the plain one at the point and at the first
    # column's two states. It does not at a singular task (the stretched arm for the RAC): there the two
    # eliminations' round-off is amplified without bound (or LAPACK finds a zero pivot); the plain step
    # is then differenced, as when nothing is compiled, and says so.
    if compiled is not None:
        h0 = _step_size(s0[0])
        values = {}
        for i, side in ((-1, 0), (0, 1), (0, -1)):
            s_i = s0 + side * h0 * np.eye(ns)[0]
            values[side] = (at(i, side, s_i, a0, tm0, x0, None), at(i, side, s_i, a0, tm0, x0, compiled))
        plain_slope, fast_slope = ((values[1][k] - values[-1][k]) / (2 * h0) for k in (0, 1))
        agree = all(
            np.abs(fast - plain).max(initial=0.0) <= COMPILED_AGREEMENT * max(1.0, np.abs(plain).max(initial=0.0))
            for plain, fast in values.values()
        ) and np.abs(fast_slope - plain_slope).max(initial=0.0) <= SLOPE_AGREEMENT * max(
            1.0, np.abs(plain_slope).max(initial=0.0)
        )
        compiled = compiled if agree else None
    D = differences(compiled)
    # The wheel angles: the rotating-frame model leaves them out, so the law must not use them.
    for j in (3, 4):
        dq = np.zeros(layout.nq)
        dq[j] = _FD_STEP
        y_terms = []
        for sign in (1.0, -1.0):
            q = q0 + sign * dq
            y = np.concatenate((q, nu0, a0, tm0))
            mq = np.full(layout.mq_size, np.nan)
            if model is not None:
                mq = plant.model_quantities_of(model, ("wheel", j, sign), y)
            y_terms.append(_law_call(law, spec, t0, q, nu0, a0, tm0, mq, x0, p, compiled))
        slope = np.abs(y_terms[0] - y_terms[1]).max() / (2 * _FD_STEP)
        if slope > 1e-6 * max(1.0, float(np.abs(y_terms[0]).max())):
            raise InvalidInputError(
                f"law {spec.name!r} depends on the wheel angle {('theta_L', 'theta_R')[j - 3]} "
                f"(d/d theta = {slope:.3g}): the rotating-frame linear model leaves the wheel angles out"
            )
    rows_t, rows_x = slice(0, n), slice(n, n + n_x)
    c_s, c_a, c_t = slice(0, ns), slice(ns, ns + n), slice(ns + n, ns + 2 * n)
    c_x = slice(ns + 2 * n, ns + 2 * n + n_x)
    return LawJacobians(
        D[rows_t, c_s],
        D[rows_t, c_a],
        D[rows_t, c_t],
        D[rows_t, c_x],
        D[rows_x, c_s],
        D[rows_x, c_a],
        D[rows_x, c_t],
        D[rows_x, c_x],
    )


@dataclass(frozen=True)
class ClosedLoopModel:
    """A sampled closed loop, and the loop opened at the plant input.

    Attributes
    ----------
    law : str
        The control law's name.
    Ts : float
        Control period in [s].
    A_cl : ndarray
        Closed-loop state matrix (discrete, deviations).
    open_loop : control.StateSpace
        ``L(z)`` with the loop broken at the plant input, negative-feedback convention
        (the closed loop is ``u = -L u``): inputs ``u_*`` (torque entering the plant),
        outputs ``-tau_cmd_*``.
    state_names : tuple of str
        Names of the states of ``A_cl``.
    plant : LinearPlant
        The linearised plant it was built from.
    smooth : bool
        False when the law declares kinks (saturation, sign): the model then holds only
        where no branch switches near the operating point.
    """

    law: str
    Ts: float
    A_cl: FloatArray
    open_loop: control.StateSpace
    state_names: tuple[str, ...]
    plant: LinearPlant
    smooth: bool = True

    def poles(self) -> NDArray[np.complex128]:
        """Closed-loop poles z (complex)."""
        return np.asarray(np.linalg.eigvals(self.A_cl), dtype=np.complex128)

    def spectral_radius(self) -> float:
        """Largest ``|z|`` over all poles."""
        return float(np.abs(self.poles()).max())

    def marginal_poles(self, tol: float = POLE_TOL) -> int:
        """Number of poles within ``tol`` of the unit circle (:mod:`mm_pin.stability.poles`).

        They include the structural poles at z = 1: at rest the nonholonomic platform can
        sit at any heading that keeps the tasks' weighted error stationary, which leaves one
        pole exactly at z = 1 (:meth:`structural_poles`).
        """
        return count_poles(self.poles(), tol=tol).marginal

    def structural_poles(self) -> int:
        """Number of poles at z = 1 (within :data:`~mm_pin.stability.poles.STRUCTURAL_TOL`)."""
        return int(np.sum(structural(self.poles())))

    def growth_radius(self) -> float:
        """Largest ``|z|`` over the poles that are not structural (z = 1)."""
        z = self.poles()
        return float(np.abs(z[~structural(z)]).max(initial=0.0))

    def verdict(self, tol: float = POLE_TOL) -> str:
        """``"stable"``, ``"marginal"`` or ``"unstable"``: the growth radius below ``1 - tol``, within it, above.

        A marginal loop is one whose slowest non-structural pole lies so close to the unit
        circle that round-off decides its side (:mod:`mm_pin.stability.poles`).
        """
        rho = self.growth_radius()
        return "stable" if rho < 1.0 - tol else ("unstable" if rho > 1.0 + tol else "marginal")

    def is_stable(self) -> bool:
        """Every non-structural pole inside ``|z| < 1 - POLE_TOL`` (:meth:`verdict` is ``"stable"``)."""
        return self.verdict() == "stable"


def closed_loop(
    plant: LinearPlant,
    law: Law,
    Ts: float | None = None,
    sensors: SensorSpec | None = None,
) -> ClosedLoopModel:
    """The sampled closed loop of ``law`` with ``sensors`` on ``plant``, for any law of the protocol.

    Noise and quantisation of the sensor model are ignored (they are not linear); its
    filter and extra delay are modelled exactly. The encoder acceleration (a second
    backward difference of quantised angles) is not modelled and is refused.

    Parameters
    ----------
    plant : LinearPlant
        From :func:`linear_plant` at the law's operating point.
    law : Law
        The control law.
    Ts : float, optional
        Control period in [s] (default: the law's, or 1 ms).
    sensors : SensorSpec, optional
        The measurement model (default: ideal).

    Raises
    ------
    InvalidInputError
        Not a law of the protocol, bad or conflicting Ts, or ``sensors.acceleration == "encoder"``.
    """
    law = _as_law(law)
    layout = plant.layout
    spec = law.spec_for(layout)
    n, ns = layout.n, n_states(layout)
    actuators = layout.actuator_names
    if Ts is None:
        Ts = spec.Ts if spec.Ts is not None else 1e-3
    Ts = as_positive(Ts, "Ts")
    if Ts < MIN_TS:
        raise InvalidInputError(
            f"Ts = {Ts:g} s, expected a sampling period of at least {MIN_TS:g} s: below it every pole of the "
            "sampled loop is 1 to within round-off and its margins mean nothing"
        )
    if spec.Ts is not None and abs(spec.Ts - Ts) > 1e-12 * Ts:
        raise InvalidInputError(f"law {spec.name!r} is built for Ts = {spec.Ts:g} s, not Ts = {Ts:g} s")
    sensors = SensorSpec.ideal() if sensors is None else sensors
    if sensors.acceleration == "encoder":
        raise InvalidInputError(
            "sensors.acceleration = 'encoder' has no linear model here (its double difference adds lag); "
            "use 'true' or 'accelerometer' (noise is ignored by the linear model)"
        )
    J = law_jacobians(plant, law)
    cutoff = sensors.filter_cutoff_hz
    alpha = 1.0 if cutoff is None else 1.0 - float(np.exp(-2.0 * np.pi * cutoff * Ts))
    D = sensors.extra_delay_samples
    Phi, Gam = plant.sampled(Ts)  # an overflow is reported below, in a sentence
    if not (np.isfinite(Phi).all() and np.isfinite(Gam).all()):
        fastest = float(np.max(np.abs(np.linalg.eigvals(plant.A)), initial=0.0))
        raise InvalidInputError(
            f"Ts = {Ts:g} s: the plant sampled over one period overflows (exp(A Ts) is not finite; "
            f"the plant's fastest rate is {fastest:.3g} 1/s); expected a sampling period well below "
            f"the plant's time scales, such as 1e-3 s"
        )
    bad = [f.name for f in fields(J) if not np.isfinite(getattr(J, f.name)).all()]
    if bad:
        raise InvalidInputError(
            f"law {spec.name!r} has non-finite Jacobians {bad} at this operating point; "
            "expected finite gains and a finite law state (a law that overflows here cannot be linearised)"
        )
    F_s, M_inv = plant.F_s, plant.M_r_inv
    n_x = spec.n_state

    # State X = [s (ns), u_prev (n), f_tau (n), f_a (n), delay line tau (n D), delay line a (n D), law state (n_x)].
    names = [*state_names(layout), *(f"u_prev_{a}" for a in actuators)]
    names += [f"f_tau_{a}" for a in actuators] + [f"f_a_{a}" for a in actuators]
    names += [f"delay{j}_tau_{a}" for j in range(D) for a in actuators]
    names += [f"delay{j}_a_{a}" for j in range(D) for a in actuators]
    names += list(spec.state_names)
    size = len(names)
    i_s, i_up, i_ft, i_fa = slice(0, ns), slice(ns, ns + n), slice(ns + n, ns + 2 * n), slice(ns + 2 * n, ns + 3 * n)
    i_dt, i_da = slice(ns + 3 * n, ns + 3 * n + n * D), slice(ns + 3 * n + n * D, ns + 3 * n + 2 * n * D)
    i_x = slice(ns + 3 * n + 2 * n * D, size)

    def step(X: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """One period of the loop on k columns at once: X (size, k), u (n, k) -> X_next, command."""
        k = X.shape[1]
        s, up, x = X[i_s], X[i_up], X[i_x]
        f_tau = X[i_ft] + alpha * (up - X[i_ft])
        f_a = X[i_fa] + alpha * (F_s @ s + M_inv @ up - X[i_fa])
        line_t, line_a = X[i_dt].reshape(D, n, k), X[i_da].reshape(D, n, k)
        tau_m, a_m = (line_t[0], line_a[0]) if D else (f_tau, f_a)
        new_line_t = np.concatenate([line_t[1:], f_tau[None]]) if D else line_t
        new_line_a = np.concatenate([line_a[1:], f_a[None]]) if D else line_a
        cmd = J.D_s @ s + J.D_a @ a_m + J.D_t @ tau_m + J.D_x @ x
        x_next = J.E_s @ s + J.E_a @ a_m + J.E_t @ tau_m + J.E_x @ x
        lines = [new_line_t.reshape(n * D, k), new_line_a.reshape(n * D, k)]
        return np.concatenate([Phi @ s + Gam @ u, u, f_tau, f_a, *lines, x_next]), cmd

    # The update is linear: its matrices are its images of the unit vectors (exact).
    A, C = step(np.eye(size), np.zeros((n, size)))
    B, cmd = step(np.zeros((size, n)), np.eye(n))
    if np.any(cmd != 0.0):  # pragma: no cover - structural: the command uses u_(k-1) only
        raise MMPinError("the control law has a direct feedthrough of the current torque")
    # Drop the filter memory without a filter (alpha = 1 overwrites it): it changes no pole but zeros.
    unused = list(range(i_ft.start, i_fa.stop)) if alpha == 1.0 else []
    if unused:
        if np.abs(A[np.ix_([i for i in range(size) if i not in unused], unused)]).max(initial=0.0) > 0:
            raise MMPinError("internal error: a dropped state is used")  # pragma: no cover
        keep = [i for i in range(size) if i not in unused]
        A, B, C = A[np.ix_(keep, keep)], B[keep], C[:, keep]
        names = [names[i] for i in keep]
    del n_x
    open_loop = control.ss(
        A,
        B,
        -C,
        np.zeros((n, n)),
        dt=Ts,
        states=names,
        inputs=[f"u_{a}" for a in actuators],
        outputs=[f"-tau_cmd_{a}" for a in actuators],
        name=f"L_{spec.name}",
    )
    return ClosedLoopModel(spec.name, Ts, A + B @ C, open_loop, tuple(names), plant, spec.smooth)


def stability_boundary(
    plant: LinearPlant,
    law_at: Callable[[float], Law],
    lo: float,
    hi: float,
    Ts: float | None = None,
    sensors: SensorSpec | None = None,
    tol: float = 1e-6,
) -> float:
    """The scale c in (lo, hi) where the closed loop with the law ``law_at(c)`` loses stability.

    Bisection on the growth radius's crossing of 1; ``lo`` must be stable and ``hi`` unstable.

    Raises
    ------
    InvalidInputError
        ``lo`` is unstable or ``hi`` stable.
    """

    def stable(c: float) -> bool:  # the boundary is where a pole crosses |z| = 1 itself
        return closed_loop(plant, law_at(c), Ts, sensors).growth_radius() < 1.0

    if not stable(lo) or stable(hi):
        raise InvalidInputError(f"the boundary is not bracketed by [{lo}, {hi}] (need stable at lo, unstable at hi)")
    while hi - lo > tol * max(1.0, abs(lo)):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return 0.5 * (lo + hi)
