"""The robot in Drake: a MultibodyPlant on compliant point contacts (a test helper: the skid's second engine).

**What is modelled.** The URDF's bodies, inertias and joints as they are (its ``<collision>``
and ``<visual>`` elements stripped: Drake must not see the 5 cm wheel cylinders, which touch
at both rims and scrub, nor the chassis box). The platform is a free body; the wheels and
the arm joints are the URDF's revolute joints, driven by generalised forces only (the arm
gets none: it is free, as in the slip plant's skid). Contact geometry is registered here,
mirroring ``tests/mujoco_model.py``: each wheel a sphere of the wheel radius on the wheel's
body (one contact point under the axle: the thinnest wheel there is), each caster a
frictionless sphere of 4 cm on its link, a ground half-space at ``z = 0``.

**Contact law** (Drake's TAMSI, the discrete approximation of [Castro et al., 2019]):
a normal force ``f_n = k x (1 + d x_dot)`` on the penetration ``x`` (Hunt & Crossley), and
regularised Coulomb friction ``f_t = -mu(|v_t|) f_n v_t / |v_t|`` with
``mu(|v|) = mu s (2 - s)`` for ``s = |v| / v_s < 1`` and ``mu`` beyond (``v_s`` the stiction
tolerance). Both are solved implicitly by Newton iterations, with no convex relaxation:
a sliding contact's normal force is what the springs give, nothing lifts the wheel.

**Why it tests the slip plant's loads.** Four contacts of equal stiffness under a body that
is rigid are the slip plant's distribution model (:mod:`mm_pin.plants.loads`: a rigid platform on
vertical springs of equal stiffness): the deflections form a plane. The slip plant takes the
quasi-static limit (the loads follow the 3-D Newton-Euler wrench instantly); Drake keeps the
springs' dynamics: heave, pitch and roll of the chassis on its contacts, at about
30-50 Hz for ``k = 1e6`` N/m (192, 223 and 306 rad/s). The dissipation ``d`` is set so that the slowest of those modes
is critically damped at rest (:meth:`DrakeContact.dissipation`): the loads then settle onto
the quasi-static ones without ringing, within a few ms, and the model tends to the slip
plant's as ``k`` grows at a fixed damping ratio.

Drake combines two geometries' parameters as springs in series (``k = k1 k2 / (k1 + k2)``,
``d = (k2 d1 + k1 d2) / (k1 + k2)``) and friction as ``2 mu1 mu2 / (mu1 + mu2)``: every
geometry here gets stiffness ``2 k`` and dissipation ``d``, so every contact has ``k`` and
``d``; wheel (mu) on ground (mu) has ``mu``, caster (0) on ground has 0.

The plant starts in static equilibrium on its springs: at the heave and pitch that carry the
weight with the slip plant's own static loads (equal springs give a plane of deflections
``N_i / k``), at rest. No settling run is needed (the residual velocity is below 1e-10).
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

import mm_pin as mp
from mm_pin.plants.loads import SupportLoads

FloatArray = NDArray[np.float64]

#: Caster ball radius in [m] (the URDF's caster spheres, and tests/mujoco_model.py).
CASTER_RADIUS = 0.04
#: Contact names in the slip plant's order (:attr:`mm_pin.plants.loads.SupportLoads.contacts`).
CONTACTS = ("wheel_left", "wheel_right", "caster_front", "caster_rear")


def strip_geometry(urdf_text: str) -> str:
    """The URDF text without its ``<collision>`` and ``<visual>`` elements (bodies, inertias, joints kept)."""
    return re.sub(r"<(collision|visual)\b.*?</\1\s*>", "", urdf_text, flags=re.S)


def matched_stiction_tolerance(robot: mp.MobileManipulator, slip_stiffness: float, mu: float = 0.6) -> float:
    """Drake's stiction tolerance ``v_s`` [m/s] whose small-slip slope matches the slip plant's law.

    The slip plant's force is ``mu N s / sqrt(s^2 + (mu N / k)^2)``: slope ``k`` [N s/m] at small
    slip. TAMSI's is ``mu N s (2 - s / v_s) / v_s``: slope ``2 mu N / v_s``. Equal at the static
    wheel load ``N`` for ``v_s = 2 mu N / k`` (1.26 mm/s for k = 1e5 N s/m). Beyond a few
    ``v_s`` both are ``mu N`` along the slip: in a skid the choice does not matter.
    """
    N = SupportLoads(robot).normal_forces(np.zeros(7), np.zeros(4), np.zeros(4))[0]
    return float(2.0 * mu * N / slip_stiffness)


def tamsi_unavailable() -> str:
    """Why this Drake cannot build a TAMSI plant (empty when it can): TAMSI is deprecated after Drake 1.5x."""
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.framework import DiagramBuilder

    logging.getLogger("drake").setLevel(logging.ERROR)  # TAMSI's deprecation notice
    try:
        config = MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="tamsi")
        AddMultibodyPlant(config, DiagramBuilder())
    except Exception as exc:  # whatever this Drake raises for an unknown approximation
        return f"this drake has no TAMSI contact solver ({type(exc).__name__}: {exc})"
    return ""


@dataclass(frozen=True)
class DrakeContact:
    """The contact parameters of the Drake model (module docstring).

    Attributes
    ----------
    stiffness : float
        ``k``, each contact's normal stiffness in [N/m] (equal for all four: the slip plant's
        distribution model).
    damping_ratio : float
        Damping ratio of the slowest chassis mode on the springs at rest (sets ``d``).
    stiction_tolerance : float
        TAMSI's ``v_s`` in [m/s] (:func:`matched_stiction_tolerance`).
    mu : float
        Wheel-ground friction coefficient.
    """

    stiffness: float = 1e6
    damping_ratio: float = 1.0
    stiction_tolerance: float = 1.26e-3
    mu: float = 0.6


@dataclass(frozen=True)
class DrakeRun:
    """A Drake run sampled every ``every`` plant steps.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time in [s] from the start of the torques.
    pose : ndarray, shape (n, 3)
        Platform ``(x, y, yaw)`` relative to the start, [m], [m], [rad] (yaw unwrapped).
    wheel : ndarray, shape (n, 2)
        Wheel joint rates (left, right) in [rad/s], relative to the platform.
    arm : ndarray, shape (n, 2)
        Arm joint angles in [rad].
    z : ndarray, shape (n,)
        Height of the platform frame (axle height) in [m].
    pitch : ndarray, shape (n,)
        Chassis pitch in [rad] (positive: nose down).
    N : ndarray, shape (n, 4)
        Normal forces in [N] in :data:`CONTACTS` order (0 where out of contact).
    """

    t: FloatArray
    pose: FloatArray
    wheel: FloatArray
    arm: FloatArray
    z: FloatArray
    pitch: FloatArray
    N: FloatArray


class DrakeRobot:
    """The robot of ``urdf_text`` in a discrete Drake MultibodyPlant (TAMSI, point contact) at step ``dt`` [s]."""

    def __init__(self, robot: mp.MobileManipulator, dt: float, contact: DrakeContact | None = None) -> None:
        from pydrake.geometry import AddContactMaterial, HalfSpace, ProximityProperties, Sphere
        from pydrake.math import RigidTransform
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig
        from pydrake.systems.framework import DiagramBuilder

        logging.getLogger("drake").setLevel(logging.ERROR)  # TAMSI's deprecation notice, once per plant
        self.robot = robot
        self.dt = float(dt)
        self.contact = DrakeContact() if contact is None else contact
        c = self.contact
        self.static_loads = SupportLoads(robot).normal_forces(np.zeros(7), np.zeros(4), np.zeros(4))
        config = MultibodyPlantConfig(
            time_step=self.dt,
            discrete_contact_approximation="tamsi",
            contact_model="point",
            stiction_tolerance=c.stiction_tolerance,
        )
        builder = DiagramBuilder()
        plant, _ = AddMultibodyPlant(config, builder)
        Parser(plant).AddModelsFromString(strip_geometry(robot.urdf_xml), "urdf")
        # The dissipation needs the mass matrix: a throw-away plant of the same bodies gives it first.
        d = self.dissipation(robot, c)
        self.hunt_crossley = d

        def material(mu: float) -> ProximityProperties:
            props = ProximityProperties()
            AddContactMaterial(d, 2.0 * c.stiffness, CoulombFriction(mu, mu), props)  # two in series: k, d
            return props

        r = robot.geometry.r
        for name in CONTACTS[:2]:
            plant.RegisterCollisionGeometry(
                plant.GetBodyByName(name), RigidTransform(), Sphere(r), name, material(c.mu)
            )
        for name in CONTACTS[2:]:
            plant.RegisterCollisionGeometry(
                plant.GetBodyByName(name), RigidTransform(), Sphere(CASTER_RADIUS), name, material(0.0)
            )
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(), HalfSpace(), "ground", material(c.mu))
        plant.Finalize()
        self.plant = plant
        self.diagram = builder.Build()
        self._bodies = {plant.GetBodyByName(name).index(): i for i, name in enumerate(CONTACTS)}
        self._wheel_v = [plant.GetJointByName(f"wheel_{s}_joint").velocity_start() for s in ("left", "right")]
        self._arm_q = [plant.GetJointByName(f"arm_joint_{i}").position_start() for i in (1, 2)]

    @staticmethod
    def chassis_modes(robot: mp.MobileManipulator, contact: DrakeContact, d: float) -> tuple[FloatArray, FloatArray]:
        """Natural frequencies [rad/s] and damping ratios of the chassis modes on its springs at rest.

        Linearised about the static equilibrium on ``(omega_x, omega_y, v_z)``: stiffness
        ``K = k sum a_i a_i^T`` and damping ``C = d sum N_i a_i a_i^T`` (Hunt & Crossley at the
        static loads ``N_i``: a contact's damping is ``d N_i``), with ``a_i = (y_i, -x_i, 1)``
        each contact's vertical velocity. The inertia is the 3-D mass matrix with the free
        coordinates (wheels, arm, and the horizontal motion, which sliding friction does not
        hold) eliminated (Schur complement). The damping ratio of mode ``phi`` is the modal one,
        ``phi^T C phi / (2 omega phi^T M phi)``. Sorted by frequency: roll-heave-pitch mixtures,
        the slowest mostly pitch.
        """
        M = _rest_mass_matrix(robot)
        s = [0, 1, 5]
        f = [i for i in range(M.shape[0]) if i not in s]
        M_eff = M[np.ix_(s, s)] - M[np.ix_(s, f)] @ np.linalg.solve(M[np.ix_(f, f)], M[np.ix_(f, s)])
        loads = SupportLoads(robot)
        N = loads.normal_forces(np.zeros(7), np.zeros(4), np.zeros(4))
        a = np.column_stack([loads.positions[:, 1], -loads.positions[:, 0], np.ones(len(N))])
        K = contact.stiffness * a.T @ a
        C = d * a.T @ (N[:, None] * a)
        lam, phi = np.linalg.eig(np.linalg.solve(M_eff, K))
        order = np.argsort(lam.real)
        omega = np.sqrt(lam.real[order])
        phi = phi.real[:, order]
        zeta = np.array([(p @ C @ p) / (2.0 * w * (p @ M_eff @ p)) for p, w in zip(phi.T, omega, strict=True)])
        return omega, zeta

    @staticmethod
    def dissipation(robot: mp.MobileManipulator, contact: DrakeContact) -> float:
        """Hunt & Crossley ``d`` [s/m] that gives the slowest chassis mode ``contact.damping_ratio``.

        The modal damping ratio is linear in ``d`` (:meth:`chassis_modes`). About 100 s/m at
        ``k = 1e6`` N/m and ``zeta = 1``: with the static deflection ``delta = N / k`` (0.1 mm)
        that is ``zeta ~ d delta omega / 2`` at ``omega ~ 190`` rad/s. A contact that separates
        faster than ``1 / d`` (1 cm/s) carries no force: Hunt & Crossley never pulls.
        """
        _, zeta = DrakeRobot.chassis_modes(robot, contact, 1.0)
        return contact.damping_ratio / float(zeta[0])

    def run(self, tau_wheels: tuple[float, float], duration: float, every: int = 1) -> DrakeRun:
        """Constant torques ``tau_wheels`` [N m] on the wheels (none on the arm) for ``duration`` s, from rest.

        Sampled every ``every`` steps (and at the end); the run starts in static equilibrium.
        """
        from pydrake.math import RigidTransform, RollPitchYaw
        from pydrake.systems.analysis import Simulator

        plant = self.plant
        simulator = Simulator(self.diagram)
        context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
        # Static equilibrium: deflections delta_i = N_i / k on a plane c0 + c1 x + c2 y.
        loads = SupportLoads(self.robot)
        basis = np.column_stack([np.ones(4), loads.positions])
        c0, c1, c2 = np.linalg.lstsq(basis, self.static_loads / self.contact.stiffness, rcond=None)[0]
        r = self.robot.geometry.r
        base = plant.GetBodyByName("base_link")
        plant.SetFreeBodyPose(context, base, RigidTransform(RollPitchYaw(-c2, c1, 0.0), [0.0, 0.0, r - c0]))
        tau = np.zeros(plant.num_velocities())
        tau[self._wheel_v] = tau_wheels
        plant.get_applied_generalized_force_input_port().FixValue(context, tau)
        simulator.Initialize()
        steps = round(duration / self.dt)
        marks = [*range(0, steps, every), steps]
        n = len(marks)
        out = {
            "pose": np.zeros((n, 3)),
            "wheel": np.zeros((n, 2)),
            "arm": np.zeros((n, 2)),
            "z": np.zeros(n),
            "pitch": np.zeros(n),
            "N": np.zeros((n, 4)),
        }
        contacts = plant.get_contact_results_output_port()
        x0 = y0 = yaw0 = 0.0
        yaw_prev = 0.0
        for row, k in enumerate(marks):
            simulator.AdvanceTo(k * self.dt)
            q, v = plant.GetPositions(context), plant.GetVelocities(context)
            w, qx, qy, qz = q[0:4]
            yaw = float(np.arctan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz)))
            yaw = yaw_prev + (yaw - yaw_prev + np.pi) % (2 * np.pi) - np.pi
            yaw_prev = yaw
            if row == 0:
                x0, y0, yaw0 = q[4], q[5], yaw
            out["pose"][row] = (q[4] - x0, q[5] - y0, yaw - yaw0)
            out["wheel"][row] = v[self._wheel_v]
            out["arm"][row] = q[self._arm_q]
            out["z"][row] = q[6]
            out["pitch"][row] = float(np.arcsin(np.clip(2 * (w * qy - qz * qx), -1, 1)))
            results = contacts.Eval(context)
            for i in range(results.num_point_pair_contacts()):
                info = results.point_pair_contact_info(i)
                j = self._bodies.get(info.bodyA_index(), self._bodies.get(info.bodyB_index()))
                if j is not None:
                    out["N"][row, j] = abs(float(info.contact_force()[2]))
        return DrakeRun(t=np.array(marks) * self.dt, **out)


def _rest_mass_matrix(robot: mp.MobileManipulator) -> FloatArray:
    """Drake's mass matrix (10, 10) of the robot at rest, level (free body's ``(omega, v)`` first)."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(strip_geometry(robot.urdf_xml), "urdf")
    plant.Finalize()
    context = plant.CreateDefaultContext()
    return np.asarray(plant.CalcMassMatrix(context))


def damping_impulse(robot: mp.MobileManipulator, d: float, k: float, N0: FloatArray, N1: FloatArray) -> FloatArray:
    """The normal impulse [N s] (4,) each contact misses against quasi-static loads that step from ``N0`` to ``N1``.

    Hunt & Crossley's damping force ``k d x x_dot = (k d / 2) d(x^2)/dt`` carries, over a
    transition between two rests, the net impulse ``(d / 2k)(N1^2 - N0^2)`` at each contact:
    not zero when the loads shift (quadratic in N: the caster that gains load gains more
    than the other loses). The chassis' vertical and angular momenta return to zero, so the
    springs' forces make up for it with a deficit on a plane (the rigid platform), fixed by
    the resultant of the damping impulses. Returned: damping plus spring parts, per contact
    in :data:`CONTACTS` order; negative at a wheel means less friction impulse ``mu J``
    than the slip plant's quasi-static loads give. It vanishes like ``d / k``.
    """
    positions = SupportLoads(robot).positions
    damping = d / (2.0 * k) * (np.asarray(N1) ** 2 - np.asarray(N0) ** 2)
    basis = np.column_stack([np.ones(len(damping)), positions])
    c = np.linalg.solve(basis.T @ basis, -basis.T @ damping)  # equal springs: deficits on a plane
    return damping + basis @ c
