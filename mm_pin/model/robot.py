"""The mobile manipulator: URDF loading, coordinates, kinematics of F and E, dynamics.

:class:`MobileManipulator` wraps a Pinocchio model built with a planar root joint
(``pin.buildModelFromUrdf(path, pin.JointModelPlanar())``): a differentially driven
platform (two wheels on one axle, casters that only carry load) and a serial arm of any
number of revolute or prismatic joints. What is what comes from its :class:`Layout`
(:mod:`mm_pin.model.layout`), read from the model once: the wheel pair, the arm joints
from the base to the end effector, the task rows. It hides Pinocchio's representation of
the configuration (:mod:`mm_pin.model.coordinates`):

* physical configuration ``q = (x, y, phi, theta_L, theta_R, arm coordinates)``: (x, y)
  of G (axle midpoint) in the world in [m], heading phi in [rad], wheel angles in [rad],
  one coordinate per arm joint (``theta_i`` [rad] or ``d_i`` [m]);
* generalized velocity ``v = (v_x, v_y, omega, dtheta_L, dtheta_R, arm rates)``:
  Pinocchio's convention for the planar joint, i.e. the platform's twist in its *own*
  frame (v_x forward, v_y to the left, in [m/s]; omega in [rad/s]), then the joint rates;
* reduced velocity ``nu = (dtheta_L, dtheta_R, arm rates)``, the paper's eq. 8 order and
  the package's single actuator order, with ``v = S nu``.

The packaged robot is one layout among others: two vertical-axis arm joints, the paper's
task ``(x_F, y_F, phi, x_E, y_E)``, ``nu`` of 4. The dynamics are those of the rolling
platform: the constraint basis S and the reduced dynamics
``M_r(q) nu_dot + h_r(q, nu) = tau + tau_d`` live in :mod:`mm_pin.model.constraints` and
:mod:`mm_pin.model.dynamics`; this class offers them as methods.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import replace
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError, URDFError, URDFNotFoundError, URDFWarning
from mm_pin.files import not_a_file
from mm_pin.model import constraints, dynamics, urdf_checks
from mm_pin.model.coordinates import Coordinates
from mm_pin.model.description import (
    DEFAULT_END_EFFECTOR,
    RobotGeometry,
    RobotOptions,
    arm_by_name,
    arm_to,
    axle_midpoint,
    centre_on_axle,
    check_joints,
    default_task,
    detect_layout,
    detect_wheels,
    joint_kind,
    lock_others,
    read_geometry,
    recentred_offset,
)
from mm_pin.model.layout import ArmJoint, Layout, TaskSpec
from mm_pin.validation import FloatArray, IntArray, as_vector, check_overflow

_ROOT_JOINT = "root_joint"
#: A root link whose origin is within this distance [m] of the axle midpoint is taken as on it (G).
_AXLE_CENTRED = 1e-12
#: The frame Pinocchio's model gets for F when the robot is given a ``platform_point``.
PLATFORM_POINT = "platform_point"
#: Longest dimension (r, b, ``|d|``, link lengths) accepted from a URDF, in [m].
MAX_LENGTH = 1000.0


def packaged_urdf_path() -> Path:
    """Return the path of the URDF that ships with the package."""
    return Path(str(resources.files("mm_pin") / "urdf" / "mobile_manipulator.urdf"))


class MobileManipulator:
    """A nonholonomic mobile manipulator modelled exactly with Pinocchio.

    Build it with :meth:`from_urdf` (a file, or the packaged robot) or
    :meth:`from_urdf_string`; ``__init__`` takes an already built model.

    Parameters
    ----------
    model : pinocchio.Model
        Model with a planar root joint named ``root_joint``, the wheel joints and arm joints
        of ``layout`` and a frame named ``end_effector``.
    geometry : RobotGeometry
        Dimensions read from the same description.
    urdf_xml : str
        The URDF text the model was built from (kept so that variants, such as a
        payload change, can be derived from it).
    source : str
        Where the description came from (a path or ``"<string>"``), for messages.
    layout : Layout, optional
        The wheels, arm joints and task (default: the packaged robot's names,
        :func:`detect_layout`).
    end_effector : str, optional
        The frame of E (default ``"tip"``).
    locked : tuple of (str, float), optional
        The joints of the URDF locked out of ``model`` and their values (what :meth:`from_urdf` did).
    inertia_repairs : tuple of InertiaRepair, optional
        The links whose inertia :meth:`from_urdf` repaired.
    """

    def __init__(
        self,
        model: pin.Model,
        geometry: RobotGeometry,
        urdf_xml: str,
        source: str,
        layout: Layout | None = None,
        end_effector: str = DEFAULT_END_EFFECTOR,
        options: RobotOptions | None = None,
        *,
        locked: tuple[tuple[str, float], ...] = (),
        inertia_repairs: tuple[urdf_checks.InertiaRepair, ...] = (),
    ) -> None:
        point = None if options is None else options.platform_point
        if point is not None and not model.existFrame(PLATFORM_POINT) and model.existJointName(_ROOT_JOINT):
            model = pin.Model(model)  # the caller's model stays as it was
            placement = pin.SE3(np.eye(3), np.array([point[0], point[1], 0.0]))
            model.addFrame(pin.Frame(PLATFORM_POINT, model.getJointId(_ROOT_JOINT), placement, pin.FrameType.OP_FRAME))
        self._model = model
        self._data = model.createData()
        self._locked = tuple(locked)
        self._repairs = tuple(inertia_repairs)
        given = None if options is None else options.casters
        self._casters = given if given is not None else _caster_links(urdf_xml, model)
        self._geometry = geometry
        self._urdf_xml = urdf_xml
        self._source = source
        self._options = options or RobotOptions(end_effector=end_effector)
        if layout is None:
            layout = detect_layout(model, source, planar=geometry.planar)
        self._layout = layout
        joints = layout.actuated_joints
        missing = [n for n in (_ROOT_JOINT, *joints) if not model.existJointName(n)]
        if missing:
            raise URDFError(f"{source}: joint(s) {missing} not found; joints are {list(model.names)[1:]}")
        if not model.existFrame(end_effector):
            raise URDFError(f"{source}: no frame named {end_effector!r} (the end effector E, a link of the arm)")
        root = model.getJointId(_ROOT_JOINT)
        if model.joints[root].shortname() != "JointModelPlanar":
            raise URDFError(f"{source}: the root joint must be planar, got {model.joints[root].shortname()}")
        ids = [model.getJointId(n) for n in joints]
        self._joint_ids = tuple(ids)
        for name, jid, side in zip(layout.wheels, ids[:2], (1.0, -1.0), strict=True):
            if model.nqs[jid] != 2 or model.nvs[jid] != 1:
                raise URDFError(f"{source}: wheel joint {name!r} must be continuous (nq=2), got nq={model.nqs[jid]}")
            # The constraint puts each wheel at (0, +/-b) of the platform frame G: say so if the model does not.
            where = model.jointPlacements[jid].translation
            if model.parents[jid] != root or abs(where[0]) > 1e-9 or abs(where[1] - side * geometry.b) > 1e-9:
                raise URDFError(
                    f"{source}: wheel joint {name!r} is at ({where[0]:g}, {where[1]:g}) m of joint "
                    f"{model.names[model.parents[jid]]!r}, but the geometry (b = {geometry.b:g} m) puts it at "
                    f"(0, {side * geometry.b:g}) m of the platform frame G, the axle midpoint; build the robot with "
                    "MobileManipulator.from_urdf, which reads the geometry and recentres G on the axle"
                )
        for joint, jid in zip(layout.arm, ids[2:], strict=True):
            if model.nvs[jid] != 1 or model.nqs[jid] not in (1, 2):
                raise URDFError(
                    f"{source}: arm joint {joint.name!r} must be revolute or prismatic (one degree of freedom), "
                    f"got {model.joints[jid].shortname()}"
                )
            kind = joint_kind(model, jid)
            if kind != joint.kind:
                raise URDFError(f"{source}: arm joint {joint.name!r} is {kind}, but the layout says {joint.kind}")
        check_joints(model, source, layout.wheels, tuple(j.name for j in layout.arm))
        # The arm: one chain from the platform to E (fixed and locked joints are folded into the placements).
        for parent, joint, jid in zip((root, *ids[2:-1]), layout.arm, ids[2:], strict=True):
            if model.parents[jid] != parent:
                raise URDFError(
                    f"{source}: arm joint {joint.name!r} hangs from joint {model.names[model.parents[jid]]!r}, "
                    f"expected {model.names[parent]!r}: the arm is one chain from the platform to the end effector"
                )
        on = model.frames[model.getFrameId(end_effector)].parentJoint
        if on != ids[-1]:
            raise URDFError(
                f"{source}: the end effector {end_effector!r} moves with joint {model.names[on]!r}, expected the "
                f"arm's last joint {layout.arm[-1].name!r}"
            )
        if model.nv != layout.nv:
            raise URDFError(f"{source}: expected nv = {layout.nv} for the layout, got {model.nv}")
        self._coordinates = _coordinates(model, root, ids)
        self._v_perm = np.array(self._coordinates.v_perm, dtype=np.intp)
        n, nv = layout.n, layout.nv
        self._S = constraints.constraint_basis(geometry, layout)
        self._A = constraints.constraint_matrix(geometry, layout)
        self._S_pin = np.zeros((nv, n))
        self._S_pin[self._v_perm] = self._S
        self._A_pin = np.zeros((3, nv))
        self._A_pin[:, self._v_perm] = self._A
        self._B_pin = np.zeros((nv, n))
        self._B_pin[self._v_perm[3:], np.arange(n)] = 1.0
        for array in (self._S, self._A, self._S_pin, self._A_pin, self._B_pin):
            array.setflags(write=False)
        self._fid_F = model.getFrameId(PLATFORM_POINT if point is not None else layout.arm[0].name)
        self._fid_E = model.getFrameId(end_effector)
        self._check_platform_point(geometry, ids[2])
        self._end_effector = end_effector
        self._task_plan = _task_plan(layout, self._fid_F, self._fid_E)
        lower, upper = model.lowerPositionLimit, model.upperPositionLimit
        limits = []
        for joint, jid in zip(layout.arm, ids[2:], strict=True):
            if model.nqs[jid] == 2:  # unbounded
                limits.append((-np.inf, np.inf))
                continue
            lo, hi = float(lower[model.idx_qs[jid]]), float(upper[model.idx_qs[jid]])
            if not lo < hi:
                raise URDFError(f"{source}: joint {joint.name!r} has limits lower = {lo:g} >= upper = {hi:g}")
            limits.append((lo, hi))
        self._arm_limits = tuple(limits)
        for field_name, length in (("r", geometry.r), ("b", geometry.b), ("d", abs(geometry.d))):
            if not 0 < length < MAX_LENGTH:
                raise URDFError(
                    f"{source}: {field_name} = {length:g} m read from the URDF, "
                    f"expected a length in (0, {MAX_LENGTH:g}) m"
                )
        for i, length in enumerate(geometry.links):
            if not 0 < length < MAX_LENGTH:
                raise URDFError(
                    f"{source}: l{i + 1} = {length:g} m read from the URDF, expected a length in (0, {MAX_LENGTH:g}) m"
                )
        self._check_reduced_inertia()

    def _check_reduced_inertia(self) -> None:
        """Refuse a robot whose reduced mass matrix is singular: an actuator that moves no mass or inertia.

        A massless last link (and nothing carried after it, no armature) leaves its joint's row of
        M_r zero: the dynamics have no solution. Checked at the neutral configuration, where the
        diagonal entry of such a joint is zero whatever the pose.
        """
        model, data = self._model, self._data
        M = pin.crba(model, data, pin.neutral(model))
        M = np.triu(M) + np.triu(M, 1).T
        M_r = self._S_pin.T @ M @ self._S_pin
        scale = float(np.abs(np.diag(M_r)).max(initial=0.0))
        names = self._layout.actuator_names
        for j, name in enumerate(names):
            if not M_r[j, j] > 1e-12 * max(scale, 1e-300):
                raise URDFError(
                    f"{self._source}: actuator {name!r} moves no mass or inertia (its entry of the reduced mass "
                    f"matrix M_r is {M_r[j, j]:.3g} kg m^2): the links it drives, and what they carry, are massless, "
                    "so the dynamics have no solution; give them a mass and inertia in the URDF (or an armature)"
                )
        if np.linalg.eigvalsh(M_r).min() <= 1e-12 * scale:
            raise URDFError(
                f"{self._source}: the reduced mass matrix M_r is singular at the neutral configuration "
                f"(eigenvalues {np.linalg.eigvalsh(M_r).round(12).tolist()} kg m^2): some motion of the actuators "
                "moves no mass; check the URDF's inertials"
            )

    def _check_platform_point(self, geometry: RobotGeometry, arm_base: int) -> None:
        """Refuse a geometry whose F is not where the model has it; warn of an F on or behind the axle."""
        model, data = self._model, self._data
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        x, y = (float(v) for v in data.oMf[self._fid_F].translation[:2])
        self._arm_base: FloatArray = data.oMi[arm_base].translation[:2].copy()
        if abs(x - geometry.d) > 1e-9 or abs(y - geometry.d_y) > 1e-9:
            which = "the arm's first joint" if self._options.platform_point is None else "platform_point"
            raise URDFError(
                f"{self._source}: the geometry puts F at (d, d_y) = ({geometry.d:g}, {geometry.d_y:g}) m, but F "
                f"({which}) is at ({x:g}, {y:g}) m in the platform frame of the model; read the geometry from the "
                "model (mm_pin.model.description.read_geometry), or give the robot's platform_point"
            )
        if x < 0:
            warnings.warn(
                f"{self._source}: F, the platform point the task holds, is {-x:g} m behind the axle: tracked while "
                "driving forward, it leaves the heading unstable; platform_point=(x, y) with x > 0 (--platform-point) "
                "tracks a point ahead of it",
                URDFWarning,
                stacklevel=4,
            )

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(
        cls,
        path: str | Path | None = None,
        *,
        wheels: tuple[str, str] | None = None,
        arm: tuple[str, ...] | list[str] | None = None,
        end_effector: str | None = None,
        task: tuple[str, ...] | list[str] | None = None,
        casters: tuple[str, ...] | list[str] | None = None,
        locked: Mapping[str, float] | None = None,
        wheel_radius: float | tuple[float, float] | None = None,
        repair_inertia: bool = False,
        platform_point: tuple[float, float] | None = None,
    ) -> MobileManipulator:
        """Load a robot from a URDF file.

        Parameters
        ----------
        path : str or Path, optional
            The URDF file. ``None`` loads the robot packaged with mm_pin.
        wheels : (str, str), optional
            The left and right wheel joints (default ``wheel_left_joint``, ``wheel_right_joint``
            if the file has them, else the one pair of continuous joints on a horizontal axle).
        arm : sequence of str, optional
            The arm's joints, base to end effector (default: the joints ``arm_joint_1``,
            ``arm_joint_2``, ... that the file has, else the movable joints from the platform
            to ``end_effector``).
        end_effector : str, optional
            The frame (link) of E (default ``tip``).
        task : sequence of str, optional
            The task rows (default :func:`default_task`).
        casters : sequence of str, optional
            The links that carry load as casters (default: the links named ``caster*``).
        locked : mapping of str to float, optional
            Values [rad or m] of joints locked elsewhere than at 0. Every joint that is
            neither a wheel nor in the arm is locked (Pinocchio's ``buildReducedModel``):
            grippers, heads, suspensions, passive casters.
        wheel_radius : float or (float, float), optional
            The wheels' radius, or each one's (left, right), in [m] (default: each wheel
            link's collision cylinder or sphere).
        repair_inertia : bool
            Replace each physically impossible inertia tensor by the nearest physical one,
            with a warning per link (default False: such a file is refused, every bad link
            listed).
        platform_point : (float, float), optional
            F, the platform point the task holds (rows ``x_F``, ``y_F``), as (forward, left)
            in [m] in the platform frame, whose origin is G, the wheels' axle midpoint (the
            file's root link's origin unless that is off the axle, ``geometry.axle_offset``;
            default: the arm's first joint). Pick a point ahead
            of the axle for an arm mounted on or behind it: a point behind the axle, tracked
            while driving forward, leaves the heading unstable.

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
        return cls.from_urdf_string(
            xml,
            source=str(file),
            wheels=wheels,
            arm=arm,
            end_effector=end_effector,
            task=task,
            casters=casters,
            locked=locked,
            wheel_radius=wheel_radius,
            repair_inertia=repair_inertia,
            platform_point=platform_point,
        )

    @classmethod
    def from_urdf_string(
        cls,
        xml: str,
        source: str = "<string>",
        *,
        wheels: tuple[str, str] | None = None,
        arm: tuple[str, ...] | list[str] | None = None,
        end_effector: str | None = None,
        task: tuple[str, ...] | list[str] | None = None,
        casters: tuple[str, ...] | list[str] | None = None,
        locked: Mapping[str, float] | None = None,
        wheel_radius: float | tuple[float, float] | None = None,
        repair_inertia: bool = False,
        platform_point: tuple[float, float] | None = None,
    ) -> MobileManipulator:
        """Build a robot from URDF text (for example a variant edited with yourdfpy).

        Before Pinocchio builds the model, every link's ``<inertial>`` is checked in the
        text (finite numbers, mass >= 0, a positive semi-definite inertia whose principal
        moments satisfy the triangle inequality, no inertia on a zero mass); urdfdom's own
        stderr lines are captured and their message put into the error. The keyword
        options are those of :meth:`from_urdf`.

        Raises
        ------
        URDFError
            The text is not valid URDF (with urdfdom's reason), a link's inertial is
            physically impossible, the wheels are placed or oriented otherwise than on one
            axle, or it lacks a joint or frame the package needs.
        """
        options = RobotOptions(
            wheels=None if wheels is None else _pair_of_names(wheels, source),
            arm=None if arm is None else tuple(str(a) for a in arm),
            end_effector=DEFAULT_END_EFFECTOR if end_effector is None else str(end_effector),
            task=None if task is None else tuple(str(t) for t in task),
            casters=None if casters is None else tuple(str(c) for c in casters),
            locked=() if locked is None else _locked_values(locked, source),
            wheel_radius=None if wheel_radius is None else _radii(wheel_radius, source),
            repair_inertia=bool(repair_inertia),
            platform_point=None if platform_point is None else _platform_point(platform_point, source),
        )
        return cls._build(xml, source, options)

    @classmethod
    def _build(cls, xml: str, source: str, options: RobotOptions) -> MobileManipulator:
        root = urdf_checks.parse_xml(xml, source)
        repairs = urdf_checks.check_inertials(root, source, repair=options.repair_inertia)
        if repairs:
            xml = ET.tostring(root, encoding="unicode")
            for repair in repairs:
                warnings.warn(f"{source}: repaired inertia of {repair.describe()}", URDFWarning, stacklevel=3)
        full = urdf_checks.build_model(xml, source)
        wheels = options.wheels if options.wheels is not None else detect_wheels(full, source)
        if options.arm is not None:
            arm = options.arm
        elif full.existJointName("arm_joint_1") or not full.existFrame(options.end_effector):
            arm = arm_by_name(full, source)  # the packaged robot's names, or an error that says what to name
        else:
            arm = arm_to(full, options.end_effector, wheels, source)
        missing = [n for n in (*wheels, *arm) if not full.existJointName(n)]
        if missing:
            raise URDFError(f"{source}: joint(s) {missing} not found; joints are {list(full.names)[2:]}")
        model, locked = lock_others(full, (*wheels, *arm), options.locked, source)
        # G, the platform frame of the rolling constraint, is the wheels' axle midpoint: where the file's root
        # link is elsewhere, G becomes the root link, the file's fixed to it (the same robot, recentred).
        offset = axle_midpoint(model, wheels)
        if offset is not None and max(abs(offset[0]), abs(offset[1])) > _AXLE_CENTRED:
            centre_on_axle(root, offset, source)
            xml = ET.tostring(root, encoding="unicode")
            full = urdf_checks.build_model(xml, source)
            model, locked = lock_others(full, (*wheels, *arm), options.locked, source)
        # G in the file's own root link: as just recentred, or as recentred before (a variant's text), or 0.
        offset = recentred_offset(root) or (0.0, 0.0)
        geometry = read_geometry(xml, model, source, wheels, arm, options.end_effector, options.wheel_radius)
        geometry = replace(geometry, axle_offset=offset)
        if options.platform_point is not None:
            geometry = replace(geometry, d=options.platform_point[0], d_y=options.platform_point[1])
        kinds = [joint_kind(model, model.getJointId(a)) if model.existJointName(a) else "revolute" for a in arm]
        rows = options.task
        if rows is None:
            rows = default_task(len(arm), planar=geometry.planar, kinds=tuple(kinds))
        layout = Layout(tuple(ArmJoint(a, k) for a, k in zip(arm, kinds, strict=True)), TaskSpec(tuple(rows)), wheels)
        return cls(
            model,
            geometry,
            xml,
            source,
            layout,
            options.end_effector,
            options,
            locked=locked,
            inertia_repairs=tuple(repairs),
        )

    def variant(self, xml: str, source: str) -> MobileManipulator:
        """The robot built from edited URDF text with this robot's options (wheels, arm, E, task)."""
        return type(self)._build(xml, source, self._options)

    # ------------------------------------------------------------------ properties
    def free_flyer_model(self) -> pin.Model:
        """The robot's model on a free-flyer root instead of the planar one (its joints locked alike)."""
        ff = urdf_checks.build_model(self._urdf_xml, self._source, pin.JointModelFreeFlyer())
        keep = self._layout.actuated_joints
        model, _ = lock_others(ff, keep, self._locked, self._source)
        return model

    @property
    def locked(self) -> tuple[tuple[str, float], ...]:
        """The joints locked out of the model (neither a wheel nor the arm's) and their values [rad or m]."""
        return self._locked

    @property
    def inertia_repairs(self) -> tuple[urdf_checks.InertiaRepair, ...]:
        """The links whose inertia was replaced by the nearest physical one (``repair_inertia=True``)."""
        return self._repairs

    @property
    def casters(self) -> tuple[str, ...]:
        """The links that carry load as casters: as given, else the body frames named ``caster*``."""
        return self._casters

    @property
    def model(self) -> pin.Model:
        """The Pinocchio model (treat as read-only)."""
        return self._model

    @property
    def layout(self) -> Layout:
        """The wheels, arm joints and task: every size and name (:class:`mm_pin.model.layout.Layout`)."""
        return self._layout

    @property
    def geometry(self) -> RobotGeometry:
        """Dimensions read from the URDF."""
        return self._geometry

    @property
    def options(self) -> RobotOptions:
        """What the robot was loaded with: the names of the wheels, the arm, E and the task rows."""
        return self._options

    @property
    def coordinates(self) -> Coordinates:
        """Where each physical coordinate lives in Pinocchio's q and v."""
        return self._coordinates

    @property
    def urdf_xml(self) -> str:
        """The URDF text this robot was built from."""
        return self._urdf_xml

    @property
    def source(self) -> str:
        """Where the description was read from."""
        return self._source

    @property
    def end_effector(self) -> str:
        """The frame of the end effector E."""
        return self._end_effector

    @property
    def task_frames(self) -> tuple[int, int]:
        """Pinocchio frame ids of F (the first arm joint) and of E."""
        return self._fid_F, self._fid_E

    @property
    def task_plan(self) -> dynamics.TaskPlan:
        """How the task rows are read from Pinocchio (:class:`mm_pin.model.dynamics.TaskPlan`)."""
        return self._task_plan

    @property
    def S_pin(self) -> FloatArray:
        """The constraint basis (nv, n) in Pinocchio's velocity order, read-only: ``v_pin = S_pin nu``."""
        return self._S_pin

    @property
    def A_pin(self) -> FloatArray:
        """The constraint matrix (3, nv) in Pinocchio's velocity order, read-only."""
        return self._A_pin

    @property
    def B_pin(self) -> FloatArray:
        """Actuator torques (n,) to generalized forces (nv,) in Pinocchio's order, read-only."""
        return self._B_pin

    @property
    def v_perm(self) -> IntArray:
        """Pinocchio's velocity index of each physical velocity coordinate (nv,), read-only copy."""
        return self._v_perm.copy()

    @property
    def heading_row(self) -> FloatArray:
        """omega's row of S (n,): ``phi_dot = heading_row . nu``."""
        return self._S[2].copy()

    @property
    def actuated_joint_ids(self) -> tuple[int, ...]:
        """Pinocchio joint ids of the actuators, in actuator order."""
        return self._joint_ids

    @property
    def arm_joint_limits(self) -> tuple[tuple[float, float], ...]:
        """Position limits (lower, upper) of each arm joint, [rad] or [m], from the URDF (inf when unbounded)."""
        return self._arm_limits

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
        arm = ", ".join(j.name for j in self._layout.arm)
        return f"MobileManipulator(source={self._source!r}, r={g.r}, b={g.b}, d={g.d}, arm=({arm}))"

    # ------------------------------------------------------------------ coordinates
    def check_q(self, q: ArrayLike) -> FloatArray:
        """Validate a physical configuration, shape (nq,); return it as a float array."""
        return as_vector(q, self._layout.nq, "q", self._layout.q_names)

    def check_nu(self, nu: ArrayLike, name: str = "nu") -> FloatArray:
        """Validate a reduced velocity (or any actuator-order vector), shape (n,)."""
        return as_vector(nu, self._layout.n, name, self._layout.actuator_names)

    def q_to_pinocchio(self, q: ArrayLike) -> FloatArray:
        """Physical configuration (nq,) to Pinocchio's configuration vector."""
        return self._coordinates.to_pin(self.check_q(q))

    def q_from_pinocchio(self, q_pin: ArrayLike) -> FloatArray:
        """Pinocchio's configuration to the physical configuration (nq,).

        Angles stored as (cos, sin) come back in (-pi, pi]; unwrap a time series with
        :func:`numpy.unwrap` if turn counts matter.
        """
        qp = as_vector(q_pin, self._model.nq, "q_pin")
        return self._coordinates.from_pin(qp)

    def v_to_pinocchio(self, v: ArrayLike) -> FloatArray:
        """Generalized velocity (nv,), physical order, to Pinocchio's joint order."""
        out = np.empty(self._layout.nv)
        out[self._v_perm] = as_vector(v, self._layout.nv, "v", self._layout.v_names)
        return out

    def v_from_pinocchio(self, v_pin: ArrayLike) -> FloatArray:
        """Pinocchio-ordered generalized velocity (nv,) to the physical order."""
        return as_vector(v_pin, self._layout.nv, "v_pin")[self._v_perm]

    # ------------------------------------------------------------------ constraint
    def constraint_basis(self, q: ArrayLike | None = None) -> FloatArray:
        """The constraint basis S (nv, n) with v = S nu (physical velocity order).

        In Pinocchio's body-frame velocity convention S does not depend on q; ``q`` is
        accepted (and validated) for symmetry with the other methods. See
        :func:`mm_pin.model.constraints.constraint_basis`.
        """
        if q is not None:
            self.check_q(q)
        return self._S.copy()

    def constraint_matrix(self, q: ArrayLike | None = None) -> FloatArray:
        """The constraint matrix A (3, nv) with A v = 0; rows (lateral, rolling L, rolling R).

        Constant in the body-frame convention; see :func:`mm_pin.model.constraints.constraint_matrix`.
        """
        if q is not None:
            self.check_q(q)
        return self._A.copy()

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """The joint-space mass matrix M(q) (nv, nv) in physical velocity order [SI]."""
        qp = self._coordinates.to_pin(self.check_q(q))
        M = pin.crba(self._model, self._data, qp)
        return M[np.ix_(self._v_perm, self._v_perm)]

    def nonlinear_effects(self, q: ArrayLike, v: ArrayLike) -> FloatArray:
        """Coriolis, centrifugal and gravity terms h(q, v) (nv,), physical order, in [N] / [N m]."""
        qp = self._coordinates.to_pin(self.check_q(q))
        vp = np.empty(self._layout.nv)
        vp[self._v_perm] = as_vector(v, self._layout.nv, "v", self._layout.v_names)
        return pin.nonLinearEffects(self._model, self._data, qp, vp)[self._v_perm]

    def reduced_dynamics(self, q: ArrayLike, nu: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The reduced dynamics ``M_r(q) nu_dot + h_r(q, nu) = tau + tau_d``.

        Returns
        -------
        M_r : ndarray, shape (n, n)
            ``S^T M S``, symmetric positive definite, in [kg m^2].
        h_r : ndarray, shape (n,)
            ``S^T h(q, S nu)`` in [N m].
        """
        qp = self._coordinates.to_pin(self.check_q(q))
        nu = self.check_nu(nu)
        out = dynamics.reduced_dynamics(self._model, self._data, self._S_pin, qp, nu)
        check_overflow("reduced_dynamics", out, [("nu", nu, 2)])
        return out

    def forward_dynamics(
        self, q: ArrayLike, nu: ArrayLike, tau: ArrayLike, tau_d: ArrayLike | None = None
    ) -> FloatArray:
        """Reduced acceleration ``nu_dot = M_r^-1 (tau + tau_d - h_r)``, shape (n,), [rad/s^2] or [m/s^2].

        Parameters
        ----------
        q : array_like, shape (nq,)
            Physical configuration.
        nu : array_like, shape (n,)
            Reduced velocity.
        tau : array_like, shape (n,)
            Actuator torques (forces for prismatic joints) in [N m] / [N], actuator order.
        tau_d : array_like, shape (n,), optional
            Additive disturbance torques, actuator order.
        """
        qp = self._coordinates.to_pin(self.check_q(q))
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
        qp = self._coordinates.to_pin(self.check_q(q))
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

        Closed-form inverse kinematics of a planar two-link arm (the packaged robot's;
        lengths from the URDF), in the platform frame:
        ``E - F = R(phi) [l1 c1 + l2 c12, l1 s1 + l2 s12]``.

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
            The arm is not a planar two-link chain, the tip is out of its reach, or
            ``elbow`` is not +/-1.
        """
        g = self._geometry
        arm = self._layout.arm
        if len(g.links) != 2 or len(arm) != 2 or any(j.kind != "revolute" for j in arm):
            raise InvalidInputError(
                f"{self._source}: configuration_from_task is the closed-form inverse kinematics of a planar two-link "
                f"arm on unrotated mounts; this arm has {len(arm)} joint(s) ({self._layout.describe()}); "
                "mm_pin.model.inverse_kinematics.arm_for_tip places E for any arm"
            )
        F = as_vector(F, 2, "F")
        E = as_vector(E, 2, "E")
        phi = float(as_vector([phi], 1, "phi")[0])
        if elbow not in (1, -1):
            raise InvalidInputError(f"elbow = {elbow!r}, expected 1 or -1")
        l1, l2 = g.links
        c, s = np.cos(phi), np.sin(phi)
        G = self._ground_point(F, phi, (g.d, g.d_y))
        dx, dy = E - self._ground_point(G, phi, -self._arm_base)  # E relative to the arm's base
        x, y = c * dx + s * dy, -s * dx + c * dy
        reach = np.hypot(x, y)
        c2 = (x * x + y * y - l1**2 - l2**2) / (2 * l1 * l2)
        if not -1.0 <= c2 <= 1.0:
            raise InvalidInputError(
                f"tip {E.tolist()} is {reach:.4f} m from the arm's base; "
                f"the arm reaches [{abs(l1 - l2):.4f}, {l1 + l2:.4f}] m"
            )
        t2 = elbow * float(np.arccos(c2))
        t1 = float(np.arctan2(y, x) - np.arctan2(l2 * np.sin(t2), l1 + l2 * np.cos(t2)))
        t1 = (t1 + np.pi) % (2 * np.pi) - np.pi
        wl, wr = as_vector(wheels, 2, "wheels")
        return np.array([G[0], G[1], phi, wl, wr, t1, t2])

    def _ground_point(self, F: FloatArray, phi: float, offset: ArrayLike) -> FloatArray:
        """G (2,) placing the platform point ``offset`` (forward, left) at ``F`` with heading ``phi``."""
        c, s = np.cos(phi), np.sin(phi)
        dx, dy = np.asarray(offset, dtype=np.float64)
        return F - np.array([c * dx - s * dy, s * dx + c * dy])

    def home_posture(self) -> FloatArray:
        """A bent arm posture (n_arm,), away from the stretched-out singularity, within the joint limits.

        A revolute joint at 0.5 rad (or 90 % of its upper limit, if that is lower), a
        prismatic one at the middle of its travel (0 when unbounded).
        """
        out = []
        for joint, (lo, hi) in zip(self._layout.arm, self._arm_limits, strict=True):
            if joint.kind == "prismatic":
                out.append(0.5 * (lo + hi) if np.isfinite(lo + hi) else 0.0)
            else:
                out.append(float(np.clip(0.5, lo, 0.9 * hi if hi > 0 else hi)))
        return np.array(out)

    def home_configuration(self, F: ArrayLike, phi: float, wheels: ArrayLike = (0.0, 0.0)) -> FloatArray:
        """Physical q placing F at ``F`` (2,) with heading ``phi`` and the arm at :meth:`home_posture`."""
        F = as_vector(F, 2, "F")
        phi = float(as_vector([phi], 1, "phi")[0])
        G = self._ground_point(F, phi, (self._geometry.d, self._geometry.d_y))
        wl, wr = as_vector(wheels, 2, "wheels")
        return np.concatenate(([G[0], G[1], phi, wl, wr], self.home_posture()))

    def _frame_position(self, q: ArrayLike, fid: int) -> FloatArray:
        qp = self._coordinates.to_pin(self.check_q(q))
        pin.forwardKinematics(self._model, self._data, qp)
        return pin.updateFramePlacement(self._model, self._data, fid).translation.copy()

    def point_F(self, q: ArrayLike) -> FloatArray:
        """Position (x_F, y_F) in [m] of F, the arm's base joint, in the world plane."""
        return self._frame_position(q, self._fid_F)[:2]

    def tip(self, q: ArrayLike) -> FloatArray:
        """Position (x_E, y_E) in [m] of the end effector E in the world plane."""
        return self._frame_position(q, self._fid_E)[:2]

    def tip_3d(self, q: ArrayLike) -> FloatArray:
        """Position (x_E, y_E, z_E) in [m] of the end effector E in the world (z from the axle's height)."""
        return self._frame_position(q, self._fid_E)

    def task_position(self, q: ArrayLike) -> FloatArray:
        """The task vector (n_task,) at ``q``, rows :attr:`Layout.task_names`; [m], [rad]."""
        q = self.check_q(q)
        return dynamics.task_position(self._model, self._data, self._coordinates.to_pin(q), self._task_plan, q)

    def task_positions(self, q: ArrayLike) -> FloatArray:
        """:meth:`task_position` of every row of ``q`` (N, nq): shape (N, n_task).

        The input is validated once, not row by row (what makes it cheap on a logged run).
        """
        q = np.asarray(q, dtype=np.float64)
        nq = self._layout.nq
        if q.ndim != 2 or q.shape[1] != nq:
            raise InvalidInputError(f"q has shape {q.shape}, expected (N, {nq})")
        if not np.isfinite(q).all():
            row = int(np.flatnonzero(~np.isfinite(q).all(axis=1))[0])
            raise InvalidInputError(f"q[{row}] = {q[row]} is not finite")
        model, data, plan = self._model, self._data, self._task_plan
        out = np.empty((q.shape[0], plan.n_task))
        for k, qp in enumerate(self._coordinates.to_pin_rows(q)):
            out[k] = dynamics.task_position(model, data, qp, plan, q[k])
        return out

    def task_jacobian(self, q: ArrayLike, nu: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Task Jacobian with respect to nu, and J_dot nu.

        ``d/dt task = J nu`` and ``d2/dt2 task = J nu_dot + J_dot nu``.

        Returns
        -------
        J : ndarray, shape (n_task, n)
            In world axes; rows :attr:`Layout.task_names`, columns :attr:`Layout.actuator_names`.
        J_dot_nu : ndarray, shape (n_task,)
            The velocity-product acceleration in [m/s^2] and [rad/s^2].

        Notes
        -----
        For the packaged robot the rows for F and E equal the paper's eq. 8 after three
        changes: the paper's rows are ordered (x_E, y_E, x_F, y_F) and it has no heading
        row; and eq. 8 uses b as the *full* track, writing r/b where eqs. 3-4 (with the
        half track b) give r/(2b). With b the half track, as in eqs. 3-4 and in this
        package, the platform columns of eq. 8 read ``r/2 -/+ J11 r/(2b)`` and
        ``-/+ (d + J21) r/(2b)``.
        """
        _, J, J_dot_nu = self.task_kinematics(q, nu)
        return J, J_dot_nu

    def task_kinematics(self, q: ArrayLike, nu: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Task position (n_task,), task Jacobian (n_task, n) and J_dot nu (n_task,) in one kinematics pass.

        See :meth:`task_position` and :meth:`task_jacobian`.
        """
        q = self.check_q(q)
        nu = self.check_nu(nu)
        return dynamics.task_kinematics(
            self._model,
            self._data,
            self._S_pin,
            self._coordinates.to_pin(q),
            nu,
            self._task_plan,
            self._S[2],
            q,
        )


# ---------------------------------------------------------------------------- Pinocchio's indices
def _coordinates(model: pin.Model, root: int, ids: list[int]) -> Coordinates:
    """Where the physical coordinates (x, y, phi, wheels, arm) live in Pinocchio's q and v."""
    iq_root, iv_root = model.idx_qs[root], model.idx_vs[root]
    linear = [(0, iq_root), (1, iq_root + 1)]
    angles = [(2, iq_root + 2)]
    for i, jid in enumerate(ids):
        slot = (5 + i - 2 if i >= 2 else 3 + i, model.idx_qs[jid])
        (angles if model.nqs[jid] == 2 else linear).append(slot)
    v_perm = (iv_root, iv_root + 1, iv_root + 2, *(model.idx_vs[j] for j in ids))
    return Coordinates(model.nq, model.nv, tuple(linear), tuple(sorted(angles)), tuple(int(i) for i in v_perm))


def _task_plan(layout: Layout, fid_F: int, fid_E: int) -> dynamics.TaskPlan:
    """The :class:`~mm_pin.model.dynamics.TaskPlan` of the layout's task rows."""
    rows = layout.task.rows
    frames: list[tuple[int, int, int, int]] = []
    heading = None
    posture = []
    coordinates = layout.arm_coordinates
    axes = {"x": 0, "y": 1, "z": 2}
    for i, row in enumerate(rows):
        if row == "phi":
            heading = i
        elif row in coordinates:
            j = coordinates.index(row)
            posture.append((i, 2 + j, 5 + j))
        else:
            axis, frame = row.split("_")
            fid = fid_F if frame == "F" else fid_E
            comp = axes[axis]
            last = frames[-1] if frames else None
            if last is not None and last[0] == fid and last[1] + last[3] == i and last[2] + last[3] == comp:
                frames[-1] = (fid, last[1], last[2], last[3] + 1)
            else:
                frames.append((fid, i, comp, 1))
    return dynamics.TaskPlan(len(rows), tuple(frames), heading, tuple(posture))


def _pair_of_names(names: object, source: str) -> tuple[str, str]:
    if isinstance(names, str) or not isinstance(names, (tuple, list)) or len(names) != 2:
        raise InvalidInputError(f"{source}: wheels = {names!r}, expected two joint names (left, right)")
    return (str(names[0]), str(names[1]))


def _locked_values(locked: object, source: str) -> tuple[tuple[str, float], ...]:
    if not isinstance(locked, Mapping):
        raise InvalidInputError(f"{source}: locked = {locked!r}, expected a mapping of joint name to value (rad or m)")
    return tuple((str(k), _locked_value(k, v, source)) for k, v in locked.items())


def _locked_value(name: object, value: object, source: str) -> float:
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{source}: locked[{name!r}] = {value!r}, expected a number (rad or m)") from exc
    if not np.isfinite(out):
        raise InvalidInputError(f"{source}: locked[{name!r}] = {value!r}, expected a finite number (rad or m)")
    return out


def _radii(value: float | tuple[float, float], source: str) -> tuple[float, float]:
    pair: list[object] = [value, value] if np.isscalar(value) else list(value)  # type: ignore[arg-type]
    try:
        radii = [float(v) for v in pair]  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{source}: wheel_radius = {value!r}, expected a radius or (left, right) in m") from exc
    if len(radii) != 2 or not all(np.isfinite(r) and r > 0 for r in radii):
        raise InvalidInputError(f"{source}: wheel_radius = {value!r}, expected positive radii in m (one, or two)")
    return (radii[0], radii[1])


def _platform_point(value: tuple[float, float], source: str) -> tuple[float, float]:
    try:
        point = [float(v) for v in value]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{source}: platform_point = {value!r}, expected (forward, left) in m from G, the axle midpoint"
        ) from exc
    if len(point) != 2 or not all(np.isfinite(point)):
        raise InvalidInputError(
            f"{source}: platform_point = {value!r}, expected two finite numbers (forward, left) in m"
        )
    if not 0 < abs(point[0]) < MAX_LENGTH or abs(point[1]) >= MAX_LENGTH:
        raise InvalidInputError(
            f"{source}: platform_point = {value!r}: F must lie off the axle (forward != 0: on it, the platform's "
            f"rows of the task are singular) and within {MAX_LENGTH:g} m"
        )
    return (point[0], point[1])


def _caster_links(xml: str, model: pin.Model) -> tuple[str, ...]:
    """The links named ``*caster*`` (after any ``prefix/``) on the platform with no such link below them.

    A swivel caster (a fork link, then its wheel link) is one contact: its lowest link's.
    """
    root = ET.fromstring(xml)
    children: dict[str, list[str]] = {}
    for joint in root.findall("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is not None and child is not None:
            children.setdefault(str(parent.get("link")), []).append(str(child.get("link")))

    def is_caster(name: str) -> bool:
        return "caster" in name.rsplit("/", 1)[-1]

    def below(name: str) -> bool:
        return any(is_caster(c) or below(c) for c in children.get(name, []))

    platform = model.getJointId("root_joint")
    return tuple(
        f.name
        for f in model.frames
        if f.type == pin.FrameType.BODY and is_caster(f.name) and f.parentJoint == platform and not below(f.name)
    )
