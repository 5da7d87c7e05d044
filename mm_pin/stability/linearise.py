"""Linear models of the sampled closed loop: plant + any control law + sensors, about an operating point.

State of the plant, in a frame that rotates with the reference at its angular rate
``rate`` (zero at rest):

    s = (x_r, y_r, phi_r, theta_1, theta_2, nu_L, nu_R, nu_1, nu_2)

where ``(x_r, y_r) = R(-rate t) (x, y)`` is G in the rotating frame and
``phi_r = phi - rate t``. On the paper's circle the reference is a relative equilibrium:
rotating the world about the origin and shifting time maps the task, the RAC law (its
gains are equal within the F pair and within the tip pair, and the weighted least
squares is invariant under that rotation) and the dynamics onto themselves, so in these
coordinates the closed loop is time-invariant and one LTI model describes the whole run
(:func:`linear_plant` at two times gives the same matrices; tested). The wheel angles
are left out: the plant does not depend on them, and a law that does is refused.

The linear model is the Jacobian of the loop's one-control-period map, and it knows the
law protocol only (:mod:`mm_pin.controllers.law`), never a law by name:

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

from collections.abc import Callable
from dataclasses import dataclass

import control
import numpy as np
import pinocchio as pin
import scipy.optimize
from numpy.typing import NDArray

from mm_pin._validation import FloatArray, as_positive
from mm_pin.controllers.rac import ResolvedAcceleration, check_gain_vector
from mm_pin.errors import InvalidInputError, MMPinError
from mm_pin.references.base import TaskReference
from mm_pin.references.circle import CircleReference
from mm_pin.robot import ACTUATOR_NAMES, MobileManipulator
from mm_pin.scenarios import GainSet
from mm_pin.sensors import Measurement, SensorSpec

#: Names of the linear model's plant states.
STATE_NAMES: tuple[str, ...] = ("x_r", "y_r", "phi_r", "theta_1", "theta_2", "nu_L", "nu_R", "nu_1", "nu_2")
#: Controllers the linear models cover.
LAWS: tuple[str, ...] = ("rac", "rac-afc", "rac-piafc", "computed-torque")

_FD_STEP = 1e-6


@dataclass(frozen=True)
class PlantJacobians:
    """Partial derivatives of the reduced forward dynamics ``nu_dot = f(q, nu, tau)``.

    Attributes
    ----------
    dq : ndarray, shape (4, 7)
        With respect to the configuration, in the tangent space of Pinocchio's
        configuration, physical order (platform body-frame displacement, then joints).
    dnu : ndarray, shape (4, 4)
        With respect to nu.
    dtau : ndarray, shape (4, 4)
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
    S_pin = robot._S_pin
    q_pin = robot._q_to_pin(q)
    nu_dot = robot.forward_dynamics(q, nu, tau)
    dtau_dq, dtau_dv, M = pin.computeRNEADerivatives(model, data, q_pin, S_pin @ nu, S_pin @ nu_dot)
    M_r = S_pin.T @ M @ S_pin
    M_r_inv = np.linalg.inv(0.5 * (M_r + M_r.T))
    perm = robot._v_perm
    dq = -M_r_inv @ (S_pin.T @ np.asarray(dtau_dq))[:, perm]
    dnu = -M_r_inv @ S_pin.T @ np.asarray(dtau_dv) @ S_pin
    return PlantJacobians(dq=dq, dnu=dnu, dtau=M_r_inv)


@dataclass(frozen=True)
class OperatingPoint:
    """A (relative) equilibrium of the closed loop.

    Attributes
    ----------
    s : ndarray, shape (9,)
        Plant state in the rotating frame at ``t0`` (``STATE_NAMES``).
    tau : ndarray, shape (4,)
        Equilibrium torque in [N m] (``h_r`` of the steady motion).
    rate : float
        Angular rate of the rotating frame in [rad/s] (0 at rest).
    t0 : float
        Time in [s] at which the rotating frame is expressed.
    residual : float
        Norm of the equilibrium equations at ``s`` (a check of the solve).
    """

    s: FloatArray
    tau: FloatArray
    rate: float
    t0: float
    residual: float


def _rate(reference: TaskReference, t0: float) -> float:
    """The reference's angular rate about the origin, or 0 at rest; other references are refused."""
    if isinstance(reference, CircleReference):
        return float(reference.rate)
    first = reference.sample(t0)
    for t in (t0, t0 + 0.5, t0 + 1.0, t0 + 10.0, t0 + 100.0):
        probe = reference.sample(t)
        if (
            np.any(probe.velocity != 0.0)
            or np.any(probe.acceleration != 0.0)
            or np.any(probe.position != first.position)
        ):
            raise InvalidInputError(
                f"reference {reference.name!r} moves at t = {t:g} s: it is neither a circle about the origin nor "
                "at rest, so the closed loop has no time-invariant linearisation along it"
            )
    return 0.0


def _check_symmetric_gains(gains: GainSet, rate: float) -> None:
    """On a circle, time-invariance needs equal gains within the F pair and within the tip pair."""
    if rate == 0.0:
        return
    for name in ("Kp", "Kd"):
        k = getattr(gains.rac, name)
        if k[0] != k[1] or k[3] != k[4]:
            raise InvalidInputError(
                f"{name} = {k.tolist()}: on the circle the linear model needs {name}[x_F] == {name}[y_F] and "
                f"{name}[x_E] == {name}[y_E] (otherwise the loop is not time-invariant in the rotating frame)"
            )


def world_state(s: FloatArray, rate: float, t: float) -> tuple[FloatArray, FloatArray]:
    """Physical q (7,) and nu (4,) of the rotating-frame state ``s`` at time ``t``."""
    c, sn = np.cos(rate * t), np.sin(rate * t)
    x = c * s[0] - sn * s[1]
    y = sn * s[0] + c * s[1]
    return np.array([x, y, s[2] + rate * t, 0.0, 0.0, s[3], s[4]]), np.array(s[5:9])


class LinearPlant:
    """The plant and the RAC law linearised at an operating point (the expensive part).

    Build with :func:`linear_plant`; :func:`closed_loop` then combines it with a control
    law, its gains and a sensor model cheaply (for maps over gains).

    Attributes
    ----------
    A, B : ndarray
        Continuous plant ``s_dot = A s + B tau`` (9 x 9, 9 x 4).
    F_s : ndarray, shape (4, 9)
        Acceleration ``nu_dot = F_s s + M_r^-1 tau`` (rows of A).
    M_r_inv : ndarray, shape (4, 4)
        ``M_r^-1`` at the operating point.
    M_r : ndarray, shape (4, 4)
        The reduced inertia at the operating point.
    K_ref : ndarray, shape (4, 9)
        Linearised RAC law: ``nu_dot_ref = K_ref s`` (deviations).
    K_ct : ndarray, shape (4, 9)
        Linearised computed-torque law ``tau = K_ct s``.
    point : OperatingPoint
        Where the linearisation was made.
    """

    def __init__(
        self,
        A: FloatArray,
        B: FloatArray,
        M_r: FloatArray,
        K_ref: FloatArray,
        K_ct: FloatArray,
        point: OperatingPoint,
    ) -> None:
        self.A, self.B = A, B
        self.F_s = A[5:9]
        self.M_r = M_r
        self.M_r_inv = B[5:9]
        self.K_ref = K_ref
        self.K_ct = K_ct
        self.point = point

    def continuous(self) -> control.StateSpace:
        """The continuous plant as a named ``control.StateSpace``: inputs tau_*, outputs s and nu_dot."""
        C = np.vstack([np.eye(9), self.F_s])
        D = np.vstack([np.zeros((9, 4)), self.M_r_inv])
        return control.ss(
            self.A,
            self.B,
            C,
            D,
            states=list(STATE_NAMES),
            inputs=[f"tau_{a}" for a in ACTUATOR_NAMES],
            outputs=[*STATE_NAMES, *(f"nu_dot_{a}" for a in ACTUATOR_NAMES)],
            name="plant",
        )


def _rac_law(robot: MobileManipulator, reference: TaskReference, gains: GainSet) -> ResolvedAcceleration:
    return ResolvedAcceleration(robot, reference, gains.rac)


def _jacobian(fn: Callable[[FloatArray], FloatArray], x: FloatArray) -> FloatArray:
    columns = []
    for i in range(x.size):
        step = _FD_STEP * max(1.0, abs(x[i]))
        dx = np.zeros_like(x)
        dx[i] = step
        columns.append((fn(x + dx) - fn(x - dx)) / (2 * step))
    return np.array(columns).T


def _kinematic_rates(robot: MobileManipulator, s: FloatArray, rate: float) -> FloatArray:
    S = robot._S
    vx, omega = S[0] @ s[5:9], S[2] @ s[5:9]
    return np.array([np.cos(s[2]) * vx + rate * s[1], np.sin(s[2]) * vx - rate * s[0], omega - rate, s[7], s[8]])


def operating_point(
    robot: MobileManipulator,
    reference: TaskReference,
    gains: GainSet,
    law: str = "rac-afc",
    t0: float = 0.0,
    guess: FloatArray | None = None,
) -> OperatingPoint:
    """The closed loop's (relative) equilibrium for ``law`` on ``reference``.

    At it the plant state is constant in the rotating frame, so ``nu_dot = 0`` and the
    torque is ``h_r``. For RAC-AFC, RAC-PIAFC and computed torque this requires
    ``nu_dot_ref = 0``; for RAC only, ``IN nu_dot_ref = h_r``.

    Parameters
    ----------
    robot, reference, gains
        The plant, the task (a circle about the origin, or a reference at rest) and gains.
    law : str
        One of ``LAWS``.
    t0 : float
        Time at which the rotating frame is expressed.
    guess : ndarray, shape (9,), optional
        Start of the solve (default: the reference's configuration with the arm
        reaching the tip reference and nu from the task velocities).

    Raises
    ------
    MMPinError
        The equilibrium equations could not be solved.
    """
    if law not in LAWS:
        raise InvalidInputError(f"unknown control law {law!r}; choose from {list(LAWS)}")
    rate = _rate(reference, t0)
    _check_symmetric_gains(gains, rate)
    rac = _rac_law(robot, reference, gains)
    ref = reference.sample(t0)
    if guess is None:
        heading = ref.position[2]
        if rate != 0.0:  # heading set by F's velocity (the paper's heading reference is not realisable)
            speed = np.linalg.norm(ref.velocity[:2])
            heading = np.arctan2(ref.velocity[1], ref.velocity[0]) - np.arctan(robot.geometry.d * rate / speed)
        q_guess = robot.configuration_from_task(ref.position[:2], heading, ref.position[3:5], elbow=1)
        J, _ = robot.task_jacobian(q_guess, np.zeros(4))
        nu_guess = np.linalg.lstsq(J[[0, 1, 3, 4]], ref.velocity[[0, 1, 3, 4]], rcond=None)[0]
        c, sn = np.cos(-rate * t0), np.sin(-rate * t0)
        guess = np.array(
            [
                c * q_guess[0] - sn * q_guess[1],
                sn * q_guess[0] + c * q_guess[1],
                q_guess[2] - rate * t0,
                q_guess[5],
                q_guess[6],
                *nu_guess,
            ]
        )

    def equations(s: FloatArray) -> FloatArray:
        q, nu = world_state(s, rate, t0)
        y = Measurement(t0, q, nu, np.zeros(4), np.zeros(4))
        nu_dot_ref, _ = rac(t0, y)
        if law == "rac":
            _, h_r = robot.reduced_dynamics(q, nu)
            dyn = gains.IN * nu_dot_ref - h_r
        else:
            dyn = nu_dot_ref
        return np.concatenate([_kinematic_rates(robot, s, rate), dyn])

    if rate == 0.0:
        solution = scipy.optimize.least_squares(equations, guess, xtol=1e-15, ftol=1e-15, gtol=1e-15)
        s = solution.x
    else:
        s, _info, ok, message = scipy.optimize.fsolve(equations, guess, full_output=True, xtol=1e-13)
        if ok != 1:
            raise MMPinError(f"no relative equilibrium found for {law!r}: {message}")
    s = np.array(s, dtype=float)
    s[2] = (s[2] + np.pi) % (2 * np.pi) - np.pi  # heading in the rotating frame, in (-pi, pi]
    residual = float(np.linalg.norm(equations(s)))
    if residual > 1e-8:
        raise MMPinError(f"equilibrium solve for {law!r} left a residual of {residual:.3g}")
    q, nu = world_state(s, rate, t0)
    _, h_r = robot.reduced_dynamics(q, nu)
    return OperatingPoint(s=s, tau=h_r, rate=rate, t0=float(t0), residual=residual)


def linear_plant(
    robot: MobileManipulator, reference: TaskReference, gains: GainSet, point: OperatingPoint
) -> LinearPlant:
    """Linearise the plant (analytic) and the RAC and computed-torque laws (numerical) at ``point``."""
    rate, t0, s0 = point.rate, point.t0, point.s
    q, nu = world_state(s0, rate, t0)
    jac = plant_jacobians(robot, q, nu, point.tau)
    S = robot._S
    vx = S[0] @ s0[5:9]
    A = np.zeros((9, 9))
    B = np.zeros((9, 4))
    c, sn = np.cos(s0[2]), np.sin(s0[2])
    A[0, 1], A[0, 2], A[0, 5:9] = rate, -sn * vx, c * S[0]
    A[1, 0], A[1, 2], A[1, 5:9] = -rate, c * vx, sn * S[0]
    A[2, 5:9] = S[2]
    A[3, 7] = A[4, 8] = 1.0
    A[5:9, 3:5] = jac.dq[:, 5:7]
    A[5:9, 5:9] = jac.dnu
    B[5:9] = jac.dtau
    rac = _rac_law(robot, reference, gains)

    def nu_dot_ref(s: FloatArray) -> FloatArray:
        qq, nn = world_state(s, rate, t0)
        return rac(t0, Measurement(t0, qq, nn, np.zeros(4), np.zeros(4)))[0]

    def computed_torque(s: FloatArray) -> FloatArray:
        qq, nn = world_state(s, rate, t0)
        M_r, h_r = robot.reduced_dynamics(qq, nn)
        return M_r @ nu_dot_ref(s) + h_r

    M_r, _ = robot.reduced_dynamics(q, nu)
    return LinearPlant(A, B, M_r, _jacobian(nu_dot_ref, s0), _jacobian(computed_torque, s0), point)


@dataclass(frozen=True)
class ClosedLoopModel:
    """A sampled closed loop, and the loop opened at the plant input.

    Attributes
    ----------
    law : str
        The control law (``LAWS``).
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
    """

    law: str
    Ts: float
    A_cl: FloatArray
    open_loop: control.StateSpace
    state_names: tuple[str, ...]
    plant: LinearPlant

    def poles(self) -> NDArray[np.complex128]:
        """Closed-loop poles z (complex)."""
        return np.asarray(np.linalg.eigvals(self.A_cl), dtype=np.complex128)

    def spectral_radius(self) -> float:
        """Largest |z| over all poles."""
        return float(np.abs(self.poles()).max())

    def marginal_poles(self, tol: float = 1e-8) -> int:
        """Number of poles at z = 1 (within ``tol``): structural, a continuum of equilibria.

        At rest the nonholonomic platform can sit at any heading that keeps the tasks'
        weighted error stationary, which leaves one pole exactly at z = 1.
        """
        return int(np.sum(np.abs(self.poles() - 1.0) < tol))

    def growth_radius(self, tol: float = 1e-8) -> float:
        """Largest |z| over the poles that are not structural (z = 1): below 1 means stable."""
        z = self.poles()
        z = z[np.abs(z - 1.0) >= tol]
        return float(np.abs(z).max(initial=0.0))

    def is_stable(self) -> bool:
        """Every non-structural pole strictly inside the unit circle."""
        return self.growth_radius() < 1.0


def closed_loop(
    plant: LinearPlant,
    law: str,
    gains: GainSet,
    Ts: float = 1e-3,
    sensors: SensorSpec | None = None,
) -> ClosedLoopModel:
    """The sampled closed loop of ``law`` with ``gains`` and ``sensors`` on ``plant``.

    Noise and quantisation of the sensor model are ignored (they are not linear); its
    filter and extra delay are modelled exactly. The encoder acceleration (a second
    backward difference of quantised angles) is not modelled and is refused.

    Raises
    ------
    InvalidInputError
        Unknown law, bad Ts, or ``sensors.acceleration == "encoder"``.
    """
    if law not in LAWS:
        raise InvalidInputError(f"unknown control law {law!r}; choose from {list(LAWS)}")
    Ts = as_positive(Ts, "Ts")
    sensors = SensorSpec.ideal() if sensors is None else sensors
    if sensors.acceleration == "encoder":
        raise InvalidInputError(
            "sensors.acceleration = 'encoder' has no linear model here (its double difference adds lag); "
            "use 'true' or 'accelerometer' (noise is ignored by the linear model)"
        )
    IN = check_gain_vector(gains.IN, 4, "IN", ACTUATOR_NAMES, positive=True)
    IN_P, IN_I = gains.IN_P, gains.IN_I
    cutoff = sensors.filter_cutoff_hz
    alpha = 1.0 if cutoff is None else 1.0 - float(np.exp(-2.0 * np.pi * cutoff * Ts))
    D = sensors.extra_delay_samples
    discrete = control.sample_system(control.ss(plant.A, plant.B, np.eye(9), np.zeros((9, 4))), Ts, method="zoh")
    Phi, Gam = np.asarray(discrete.A), np.asarray(discrete.B)
    F_s, M_inv, K_ref, K_ct = plant.F_s, plant.M_r_inv, plant.K_ref, plant.K_ct

    # State X = [s (9), u_prev (4), f_tau (4), f_a (4), delay line tau (4 D), delay line a (4 D), sigma (4)].
    names = [*STATE_NAMES, *(f"u_prev_{a}" for a in ACTUATOR_NAMES)]
    names += [f"f_tau_{a}" for a in ACTUATOR_NAMES] + [f"f_a_{a}" for a in ACTUATOR_NAMES]
    names += [f"delay{j}_tau_{a}" for j in range(D) for a in ACTUATOR_NAMES]
    names += [f"delay{j}_a_{a}" for j in range(D) for a in ACTUATOR_NAMES]
    names += [f"sigma_{a}" for a in ACTUATOR_NAMES]
    n = len(names)
    i_s, i_up, i_ft, i_fa = slice(0, 9), slice(9, 13), slice(13, 17), slice(17, 21)
    i_dt, i_da = slice(21, 21 + 4 * D), slice(21 + 4 * D, 21 + 8 * D)
    i_sig = slice(21 + 8 * D, n)

    def step(X: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        s, up = X[i_s], X[i_up]
        f_tau = X[i_ft] + alpha * (up - X[i_ft])
        f_a = X[i_fa] + alpha * (F_s @ s + M_inv @ up - X[i_fa])
        line_t, line_a = X[i_dt].reshape(D, 4), X[i_da].reshape(D, 4)
        tau_m, a_m = (line_t[0], line_a[0]) if D else (f_tau, f_a)
        new_line_t = np.vstack([line_t[1:], f_tau]) if D else line_t
        new_line_a = np.vstack([line_a[1:], f_a]) if D else line_a
        ref = K_ref @ s
        e = ref - a_m
        sigma = X[i_sig] + Ts * e
        if law == "rac":
            cmd = IN * ref
        elif law == "rac-afc":
            cmd = IN * ref + tau_m - IN * a_m
        elif law == "rac-piafc":
            cmd = tau_m + IN_P * e + IN_I * sigma
        else:
            cmd = K_ct @ s
        X_next = np.concatenate([Phi @ s + Gam @ u, u, f_tau, f_a, new_line_t.ravel(), new_line_a.ravel(), sigma])
        return X_next, cmd

    # The update is linear: read off its matrices column by column (exact).
    A = np.zeros((n, n))
    C = np.zeros((4, n))
    for j in range(n):
        X = np.zeros(n)
        X[j] = 1.0
        A[:, j], C[:, j] = step(X, np.zeros(4))
    B = np.zeros((n, 4))
    for j in range(4):
        u = np.zeros(4)
        u[j] = 1.0
        B[:, j], cmd = step(np.zeros(n), u)
        if np.any(cmd != 0.0):  # pragma: no cover - structural: the command uses u_(k-1) only
            raise MMPinError("the control law has a direct feedthrough of the current torque")
    # Drop states that nothing depends on: the integral outside PIAFC, the filter memory
    # without a filter (alpha = 1 overwrites it). Removing them changes no pole but zeros.
    unused = list(range(i_sig.start, i_sig.stop)) if law != "rac-piafc" else []
    if alpha == 1.0:
        unused += list(range(i_ft.start, i_fa.stop))
    if unused:
        if np.abs(A[np.ix_([i for i in range(n) if i not in unused], unused)]).max(initial=0.0) > 0:
            raise MMPinError("internal error: a dropped state is used")  # pragma: no cover
        keep = [i for i in range(n) if i not in unused]
        A, B, C = A[np.ix_(keep, keep)], B[keep], C[:, keep]
        names = [names[i] for i in keep]
    open_loop = control.ss(
        A,
        B,
        -C,
        np.zeros((4, 4)),
        dt=Ts,
        states=names,
        inputs=[f"u_{a}" for a in ACTUATOR_NAMES],
        outputs=[f"-tau_cmd_{a}" for a in ACTUATOR_NAMES],
        name=f"L_{law}",
    )
    return ClosedLoopModel(law, Ts, A + B @ C, open_loop, tuple(names), plant)


def stability_boundary(
    plant: LinearPlant,
    law: str,
    gains_at: Callable[[float], GainSet],
    lo: float,
    hi: float,
    Ts: float = 1e-3,
    sensors: SensorSpec | None = None,
    tol: float = 1e-6,
) -> float:
    """The scale c in (lo, hi) where the closed loop with ``gains_at(c)`` loses stability.

    Bisection on :meth:`ClosedLoopModel.is_stable`; ``lo`` must be stable and ``hi`` unstable.

    Raises
    ------
    InvalidInputError
        ``lo`` is unstable or ``hi`` stable.
    """

    def stable(c: float) -> bool:
        return closed_loop(plant, law, gains_at(c), Ts, sensors).is_stable()

    if not stable(lo) or stable(hi):
        raise InvalidInputError(f"the boundary is not bracketed by [{lo}, {hi}] (need stable at lo, unstable at hi)")
    while hi - lo > tol * max(1.0, abs(lo)):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return 0.5 * (lo + hi)


def continuous_afc_loop(M: FloatArray, IN: FloatArray, bandwidth: float, delay: float = 0.0, pade_order: int = 8):
    """Continuous AFC estimator loop with a first-order filter and a delay, broken at the torque.

    On the inertia ``M`` (n x n), with ``tau = IN r + Q_hat`` and
    ``Q_hat = g/(s+g) e^(-sT) (tau_m - IN a)``, ``M a = tau``, the loop gain in the
    negative-feedback convention is

        L(s) = g/(s+g) e^(-sT) (IN M^-1 - I),

    which for one inertia is ``(rho - 1) g/(s+g) e^(-sT)``, rho = IN/J. The delay is a
    Pade approximation of ``pade_order``; ``delay = 0`` omits it.

    Returns
    -------
    control.StateSpace
        L(s), n inputs and n outputs.
    """
    M = np.atleast_2d(np.asarray(M, dtype=float))
    n = M.shape[0]
    IN = np.diag(np.atleast_1d(np.asarray(IN, dtype=float)))
    g = as_positive(bandwidth, "bandwidth")
    T = as_positive(delay, "delay", allow_zero=True)
    gain = IN @ np.linalg.inv(M) - np.eye(n)
    filt = control.ss(-g * np.eye(n), g * np.eye(n), np.eye(n), np.zeros((n, n)))
    if T > 0:
        num, den = control.pade(T, pade_order)
        pade = control.ss(control.tf(num, den))
        filt = filt * control.append(*([pade] * n)) if n > 1 else filt * pade
    return control.ss(filt * control.ss([], [], [], gain))


def filter_delay_limit(rho: float, bandwidth: float) -> float:
    """Largest delay T in [s] keeping ``(rho - 1) g/(s+g) e^(-sT)`` stable in negative feedback.

    ``inf`` for 0 < rho <= 2 (stable for every delay); for rho > 2,
    ``arccos(-1/(rho - 1)) / (g sqrt(rho (rho - 2)))``; 0 for rho <= 0 (never stable).
    """
    g = as_positive(bandwidth, "bandwidth")
    if rho <= 0:
        return 0.0
    if rho <= 2:
        return float("inf")
    return float(np.arccos(-1.0 / (rho - 1.0)) / (g * np.sqrt(rho * (rho - 2.0))))
