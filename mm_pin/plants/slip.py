"""A plant that can slip: the platform a free planar body, the wheel-ground forces from a friction law.

The rolling plant projects the rolling constraint out (``v = S nu``). Here it is not
projected: the state is Pinocchio's full planar model, q (7) and v (7) = (v_x, v_y,
omega) of the platform frame, the two wheel spins and the two arm joints, and

    M(q) v_dot + h(q, v) = B (tau + tau_d) + A^T lambda

with ``A`` the rolling constraint's rows (:func:`mm_pin.model.constraints.constraint_matrix`):
``A v`` are now the slip velocities, lateral at the contact line and longitudinal at each
wheel's contact. ``lambda`` are the ground's forces along those rows, from a regularised
Coulomb law per wheel on the slip vector ``s_i = (s_long_i, s_lat)``:

    F_i = -mu N_i s_i / sqrt(|s_i|^2 + (mu N_i / k)^2)

linear with slope ``k`` [N s/m] (the slip stiffness) for small slip, saturating at
``mu N_i``. ``N_i`` are the dynamic normal loads of :mod:`mm_pin.plants.loads` at the state and
the previous step's acceleration (a one-step lag; exact as dt -> 0). As ``k`` grows, the
slip velocities vanish wherever friction suffices and the motion tends to the rolling
plant's (``tests/test_slip.py``, ``analysis/slip_convergence.py``).

**Integration** (``dt <= MAX_DT = 0.1 ms``). The friction force is stiff: its time constant is the effective mass at
the contact over ``k`` (about 4 kg / k, 40 us at k = 1e5). The step is therefore
linearly implicit in the friction (semi-implicit Euler): the velocity update solves
``(M - dt A^T D A) dv = dt (B tau - h + A^T lambda)`` with ``D = d lambda / d s``, which
is stable for any stiffness, and the configuration moves with the new velocity on the
planar joint's group (``pin.integrate``). It is first order in dt, where the rolling
plant's RK4 is fourth: compare the two at a step small enough for the question asked.

**The loop** samples the law every ``Ts`` (a multiple of ``dt``) and holds its torque, as
:class:`mm_pin.sim.simulator.Simulator` does; the law sees what a robot's sensors see: the
configuration, the actuator speeds ``nu = (wheel L, wheel R, joint 1, joint 2)``, their
acceleration (over the last plant step) and the torque. Every law runs on it unchanged.

**Two loops, one plant.** The compiled closed loop of the rolling plant
(``csrc/closed_loop.cpp``, :mod:`mm_pin.sim.native`) runs the slip plant too: the same
sampling, sensors, law calls, drive limits and logs, with this module's step (``SlipPlant.step``,
the same formulas in C++) in place of RK4. It is the default wherever it applies
(``backend="auto"``: laws of the law protocol, ideal or actuator sensors): 4.0 us per step
against the Python loop's 116 (``python bench/bench_slip.py``, RAC-PIAFC). The Python loop below is its reference
(``tests/test_slip.py`` compares the two) and the fallback where the extension is not built.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError, SimulationDivergedError
from mm_pin.laws.protocol import Law, call_step, first_state, measurement_vector, split_signals
from mm_pin.model.actuators import ActuatorLimits
from mm_pin.model.robot import ACTUATOR_NAMES, MobileManipulator
from mm_pin.plants.loads import SupportLoads
from mm_pin.sensors import IdealSensors, Measurement, Sensors
from mm_pin.sim import native as _native_loop
from mm_pin.sim.simulator import (
    Bounds,
    SimResult,
    _check_state,
    _checked,
    check_memory,
    native_stop,
    run_bytes,
    run_metadata,
)
from mm_pin.validation import FloatArray, as_positive, as_vector

__all__ = ["MAX_DT", "SlipModel", "SlipPlant", "simulate_slip"]

#: The largest plant step of the slip plant in [s]. At 1 ms, RAC on the paper's start made the
#: wheel torque alternate +/-57.6 N m every sample; at 0.1 ms it is 0.22 N m, steady.
MAX_DT = 1e-4


@dataclass(frozen=True)
class SlipModel:
    """The wheel-ground friction law (module docstring).

    Attributes
    ----------
    stiffness : float
        ``k``, the force per slip velocity at small slip in [N s/m], > 0.
    mu : float
        Friction coefficient, > 0 (0.6: rubber on concrete, as the metrics).
    """

    stiffness: float = 1e5
    mu: float = 0.6

    def __post_init__(self) -> None:
        as_positive(self.stiffness, "stiffness")
        as_positive(self.mu, "mu")

    def wheel_force(self, s: FloatArray, N: float) -> tuple[FloatArray, FloatArray]:
        """The force (2,) [N] on a wheel at slip ``s`` (2,) [m/s] and load ``N`` [N], and its Jacobian (2, 2)."""
        if N <= 0.0:
            return np.zeros(2), np.zeros((2, 2))
        c = self.mu * N
        eps = c / self.stiffness
        rho = math.sqrt(float(s @ s) + eps * eps)
        force = -c * s / rho
        jac = -c * (np.eye(2) / rho - np.outer(s, s) / rho**3)
        return force, jac


class SlipPlant:
    """The slip plant of one robot: forces and one semi-implicit step (module docstring)."""

    def __init__(self, robot: MobileManipulator, model: SlipModel, stiffness: ArrayLike | None = None) -> None:
        self.robot = robot
        self.model = model
        self.loads = SupportLoads(robot, stiffness)
        self._data = robot.model.createData()
        self._perm = robot._v_perm  # physical index -> Pinocchio index
        self._A = robot._A_pin  # (3, 7): slip velocities (lateral, long L, long R) from v in Pinocchio's order
        self._B = robot._B_pin  # (7, 4)

    def physical(
        self, q_pin: FloatArray, v_pin: FloatArray, before: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Physical q (7,) and v (7,) of Pinocchio's ``q_pin``, ``v_pin``.

        With ``before`` (the previous physical q), the heading and the wheel angles continue
        from it instead of wrapping to (-pi, pi], as the rolling plant's logs do.
        """
        q = self.robot._q_from_pin(q_pin)
        if before is not None:
            for i in (2, 3, 4):
                q[i] = before[i] + (q[i] - before[i] + np.pi) % (2 * np.pi) - np.pi
        return q, v_pin[self._perm]

    def ground_forces(self, s: FloatArray, N: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``lambda`` (3,) along A's rows, ``D = d lambda / d s`` (3, 3), and each wheel's force (2, 2)."""
        F_L, J_L = self.model.wheel_force(np.array([s[1], s[0]]), float(N[0]))
        F_R, J_R = self.model.wheel_force(np.array([s[2], s[0]]), float(N[1]))
        lam = np.array([F_L[1] + F_R[1], F_L[0], F_R[0]])
        D = np.zeros((3, 3))
        # Wheel L: (long, lat) = (s1, s0); wheel R: (s2, s0).
        D[0, 0] = J_L[1, 1] + J_R[1, 1]
        D[0, 1], D[0, 2] = J_L[1, 0], J_R[1, 0]
        D[1, 0], D[1, 1] = J_L[0, 1], J_L[0, 0]
        D[2, 0], D[2, 2] = J_R[0, 1], J_R[0, 0]
        return lam, D, np.array([F_L, F_R])

    def normal_loads(self, q_pin: FloatArray, v_pin: FloatArray, a_pin: FloatArray) -> FloatArray:
        """The dynamic normal loads (n_contacts,) [N] at the state and acceleration (Pinocchio's order)."""
        q, v = self.physical(q_pin, v_pin)
        return self.loads.normal_forces_full(q, v, a_pin[self._perm])

    def step(
        self, q_pin: FloatArray, v_pin: FloatArray, tau_total: FloatArray, a_prev: FloatArray, dt: float
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """One semi-implicit step: ``q``, ``v`` after ``dt``, the acceleration, the slip (3,) and the loads."""
        model, data = self.robot.model, self._data
        M = pin.crba(model, data, q_pin)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(model, data, q_pin, v_pin)
        N = self.normal_loads(q_pin, v_pin, a_prev)
        s = self._A @ v_pin
        lam, D, _ = self.ground_forces(s, N[:2])
        A = self._A
        lhs = M - dt * (A.T @ D @ A)
        rhs = dt * (self._B @ tau_total - h + A.T @ lam)
        dv = np.linalg.solve(lhs, rhs)
        v_next = v_pin + dv
        q_next = pin.integrate(model, q_pin, v_next * dt)
        return q_next, v_next, dv / dt, s, N


def simulate_slip(
    robot: MobileManipulator,
    law: Law,
    q0: ArrayLike,
    nu0: ArrayLike,
    duration: float,
    *,
    model: SlipModel | None = None,
    dt: float = 1e-4,
    Ts: float = 1e-3,
    disturbance: Any = None,
    sensors: Sensors | None = None,
    actuators: ActuatorLimits | None = None,
    bounds: Bounds | None = None,
    metadata: Mapping[str, Any] | None = None,
    raise_on_divergence: bool = True,
    support_stiffness: ArrayLike | None = None,
    callback: Any = None,
    callback_every: int = 1,
    backend: str = "auto",
    log_every: int = 1,
) -> SimResult:
    """Simulate ``law`` on the slip plant from a rolling start ``(q0, nu0)`` (zero slip) for ``duration`` s.

    Returns a :class:`~mm_pin.sim.simulator.SimResult` like the rolling plant's (``nu`` the
    actuator speeds), with the signals ``v_platform`` (3: v_x, v_y, omega), ``slip``
    (3: lateral, longitudinal L and R, [m/s]) and ``N`` (the normal loads) besides the law's.
    ``metadata["plant"] == "slip"``. ``support_stiffness`` is the loads' distribution model
    (:class:`mm_pin.plants.loads.SupportLoads`; default equal). ``callback(t, q, nu)`` is called every
    ``callback_every`` plant steps, as by :meth:`mm_pin.sim.simulator.Simulator.run`.
    ``backend`` chooses the loop as there (module docstring): ``"auto"`` the compiled loop where it
    applies, ``"native"`` it or an error saying why not, ``"python"`` the reference loop;
    ``metadata["backend"]`` says which ran. ``log_every`` keeps every N-th step and the last,
    as :meth:`mm_pin.sim.simulator.Simulator.run` does (a long run at 0.1 ms logs 10^4 rows a second).
    """
    model = SlipModel() if model is None else model
    dt = as_positive(dt, "dt")
    if dt > MAX_DT:
        raise InvalidInputError(
            f"dt = {dt:g} s is too coarse for the slip plant: at 1 ms the wheel's own mode under the "
            f"sampled laws chatters at the torque limit (a step artefact); use dt <= {MAX_DT:g} s"
        )
    Ts = as_positive(Ts, "Ts")
    ratio = Ts / dt
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
        raise InvalidInputError(f"Ts = {Ts} s must be an integer multiple of dt = {dt} s")
    ratio = round(ratio)
    duration = as_positive(duration, "duration")
    if not isinstance(law, Law):
        raise InvalidInputError(f"the slip plant runs laws of the law protocol (mm_pin.Law), got {type(law).__name__}")
    if law.spec.Ts is not None and abs(law.spec.Ts - Ts) > 1e-12 * Ts:
        raise InvalidInputError(
            f"law {law.spec.name!r} is built for Ts = {law.spec.Ts:g} s but the slip plant samples at Ts = {Ts:g} s"
        )
    if isinstance(callback_every, bool) or not isinstance(callback_every, int) or callback_every < 1:
        raise InvalidInputError(f"callback_every = {callback_every!r}, expected an integer >= 1")
    if backend not in _native_loop.BACKENDS:
        raise InvalidInputError(f"backend = {backend!r}, expected one of {', '.join(_native_loop.BACKENDS)}")
    q = robot.check_q(q0)
    nu = as_vector(nu0, 4, "nu0", ACTUATOR_NAMES)
    sensors = IdealSensors() if sensors is None else sensors
    bounds = Bounds() if bounds is None else bounds
    plant = SlipPlant(robot, model, support_stiffness)
    plan = _native_loop.Plan("the Python loop was asked for")
    if backend != "python":
        plan = _native_loop.plan(law, sensors, robot)
    if backend == "native" and plan.models is None:
        raise InvalidInputError(f"backend 'native' cannot run this slip simulation: {plan.reason}")
    spec = law.spec
    law_model = law.model if law.model is not None else robot
    p = np.array(law.params(), dtype=np.float64).ravel()
    n = round(duration / dt) + 1
    try:
        every = operator.index(log_every) if not isinstance(log_every, bool) else 0
    except TypeError:
        every = 0
    if every < 1:
        raise InvalidInputError(f"log_every = {log_every!r}, expected an integer >= 1 (1 logs every step)")
    log_every = min(every, n)
    n_log = _native_loop.log_rows(n, log_every)
    native = plan.models is not None
    check_memory(
        run_bytes(
            n_log,
            spec.n_signals + 6 + len(plant.loads.contacts),
            native=native,
            chunk=_native_loop.input_chunk(n, ratio),
            ratio=ratio,
        ),
        f"a {duration:g} s slip run",
    )
    law.reset()
    sensors.reset()
    q_pin = robot._q_to_pin(q)
    v_pin = robot._S_pin @ nu  # a rolling start
    limits = robot.arm_joint_limits if bounds.joint_limits else None
    problem = _check_state(q, nu, bounds.nu_max, limits)
    if problem:
        raise InvalidInputError(f"initial state is not admissible: {problem}")
    x = first_state(
        law, spec, 0.0, measurement_vector(Measurement(0.0, q, nu, np.zeros(4), np.zeros(4))), model=law_model
    )
    status, reason, last = "completed", "", n - 1
    sig_log: dict[str, FloatArray]
    # Rows: every log_every-th step and the last (mm_pin.sim.native.log_rows), as the rolling plant's.
    t_log = np.zeros(n_log)
    logs = {
        key: np.zeros((n_log, size)) for key, size in (("q", 7), ("nu", 4), ("nu_dot", 4), ("tau", 4), ("tau_d", 4))
    }
    if plan.models is not None:
        tau_d0 = np.zeros(4) if disturbance is None else _checked(disturbance(0.0), 0.0)
        outcome = _native_loop.run(
            plan.models,
            law,
            sensors,
            disturbance,
            q_pin0=q_pin,
            q0=q,
            nu0=nu,
            x0=x,
            n=n,
            dt=dt,
            ratio=ratio,
            nu_max=bounds.nu_max,
            limits=limits,
            tau_d0=tau_d0,
            checked=_checked,
            actuators=actuators,
            logs=(t_log, logs["q"], logs["nu"], logs["nu_dot"], logs["tau"], logs["tau_d"]),
            log_every=log_every,
            callback=callback,
            callback_every=callback_every,
            slip=_native_loop.slip_model(plant),
        )
        status, reason, last = native_stop(outcome, law, dt, bounds.nu_max, limits)
        extra = dict(outcome.plant_signals)
        sig_log = dict(outcome.signals) if last >= 0 else {}
    else:
        extra = {
            "v_platform": np.zeros((n_log, 3)),
            "slip": np.zeros((n_log, 3)),
            "N": np.zeros((n_log, len(plant.loads.contacts))),
        }
        sig_log = {}
        tau = np.zeros(4)
        a_pin = np.zeros(7)
        signals: dict[str, Any] = {}
        q_phys = q.copy()
        for k in range(n):
            t = k * dt
            if k > 0:  # the first row is the initial state as given, as in the compiled loop
                q_phys, v_phys = plant.physical(q_pin, v_pin, q_phys)
            else:
                v_phys = v_pin[plant._perm]
            nu = v_phys[3:7]
            if not (np.all(np.isfinite(q_phys)) and np.all(np.isfinite(v_phys))):
                status, reason, last = "diverged", f"state became non-finite after t = {(k - 1) * dt:.6g} s", k - 1
                break
            problem = _check_state(q_phys, nu, bounds.nu_max, limits)
            if problem:
                status, reason, last = "diverged", problem, k - 1
                break
            if callback is not None and k % callback_every == 0:
                callback(t, q_phys.copy(), nu.copy())
            if k % ratio == 0:
                truth = Measurement(t, q_phys, nu.copy(), a_pin[plant._perm][3:7], tau.copy())
                y = measurement_vector(sensors.measure(truth))
                new_tau, x, sig = call_step(law, spec, t, y, x, p, model=law_model)
                new_tau = np.asarray(new_tau, dtype=np.float64)
                if not np.all(np.isfinite(new_tau)):
                    status, reason, last = "diverged", f"controller output tau = {new_tau} is not finite", k - 1
                    break
                tau = new_tau if actuators is None else actuators.apply(new_tau, nu)
                signals = split_signals(spec, sig)
                if k == 0:
                    sig_log = {key: np.zeros((n_log, np.size(val))) for key, val in signals.items()}
            tau_d = np.zeros(4) if disturbance is None else _checked(disturbance(t), t)
            q_next, v_next, a_pin, slip, N = plant.step(q_pin, v_pin, tau + tau_d, a_pin, dt)
            row = k // log_every if k % log_every == 0 else (n_log - 1 if k == n - 1 else -1)
            if row >= 0:
                t_log[row] = t
                for key, value in (
                    ("q", q_phys),
                    ("nu", nu),
                    ("nu_dot", a_pin[plant._perm][3:7]),
                    ("tau", tau),
                    ("tau_d", tau_d),
                ):
                    logs[key][row] = value
                extra["v_platform"][row], extra["slip"][row], extra["N"][row] = v_phys[0:3], slip, N
                for key, array in sig_log.items():
                    array[row] = np.ravel(signals.get(key, np.nan))
            q_pin, v_pin = q_next, v_next
        law._x = np.array(x)
        law._last_signals = {key: np.array(value) for key, value in signals.items()}
    keep = slice(0, _native_loop.rows_through(last, n, log_every))
    meta = run_metadata(law.name, robot, dt, Ts, duration, status, reason, disturbance, sensors, actuators)
    meta.update(
        {
            "plant": "slip",
            "log_every": log_every,
            "backend": "native" if native else "python",
            "law_mode": outcome.mode if native else "python",
            "slip_stiffness": model.stiffness,
            "mu": model.mu,
            "contacts": list(plant.loads.contacts),
            **dict(metadata or {}),
        }
    )
    result = SimResult(
        t=t_log[keep],
        q=logs["q"][keep],
        nu=logs["nu"][keep],
        nu_dot=logs["nu_dot"][keep],
        tau=logs["tau"][keep],
        tau_d=logs["tau_d"][keep],
        signals={**{k: a[keep] for k, a in sig_log.items()}, **{k: a[keep] for k, a in extra.items()}},
        metadata=meta,
        robot_urdf=robot.urdf_xml,
    )
    if status == "diverged" and raise_on_divergence:
        raise SimulationDivergedError(
            f"simulation with controller {law.name!r} on the slip plant diverged: {reason}",
            t=max(last, 0) * dt,
            reason=reason,
            result=result,
        )
    return result
