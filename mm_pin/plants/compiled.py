"""The plants' compiled twins: the robot and each plant rebuilt in the extension ``mm_pin._closed_loop``.

The extension (``csrc/closed_loop.cpp``) rebuilds a robot's Pinocchio model joint by joint
from the Python model's own numbers (:func:`joint_tuples`), with its task frames, its
constraint basis, the map of its coordinates and its task plan (:func:`robot_model`), all
sized by the robot's layout; each plant builds its twin on it (``Plant.native``). It is
optional: :func:`available` says whether it was built.
"""

from __future__ import annotations

import importlib
import threading
import weakref
from typing import Any

import numpy as np
import pinocchio as pin

from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import FloatArray

#: The compiled extension (a module with no type information), or None where it is not built.
extension: Any
try:
    extension = importlib.import_module("mm_pin._closed_loop")
    IMPORT_ERROR = ""
except ImportError as exc:  # pragma: no cover - depends on the build
    extension = None
    IMPORT_ERROR = f"the extension mm_pin._closed_loop is not built ({exc})"


def available() -> bool:
    """True when the compiled loop is built and importable."""
    return extension is not None


def joint_tuples(model: pin.Model) -> list[tuple[Any, ...]]:
    """Every joint of ``model`` as the extension rebuilds it: (kind, parent, placement, mass, lever, inertia, axis)."""
    neutral = pin.neutral(model)
    joints = []
    for i in range(1, model.njoints):
        joint = model.joints[i]
        kind = joint.shortname()
        axis = np.zeros(3)
        if "Unaligned" in kind:  # the axis is the motion subspace's angular (or, prismatic, linear) part
            jdata = joint.createData()
            joint.calc(jdata, neutral[joint.idx_q : joint.idx_q + joint.nq])
            S = np.asarray(jdata.S).reshape(6, -1)[:, 0]
            axis = np.array(S[0:3] if "Prismatic" in kind else S[3:6], dtype=np.float64)
        Y = model.inertias[i]
        joints.append(
            (
                kind,
                int(model.parents[i]),
                np.asarray(model.jointPlacements[i].homogeneous),
                float(Y.mass),
                np.asarray(Y.lever),
                np.asarray(Y.inertia),
                axis,
            )
        )
    return joints


#: Each robot's constructor arguments of its extension copy, read once per robot (a robot's model is fixed
#: once built, as its S, coordinates and task plan are): about 0.08 ms of a run's fixed cost, twice per run.
_ARGUMENTS: weakref.WeakKeyDictionary[MobileManipulator, tuple[Any, ...]] = weakref.WeakKeyDictionary()
_ARGUMENTS_LOCK = threading.Lock()


def _arguments(robot: MobileManipulator) -> tuple[Any, ...]:
    with _ARGUMENTS_LOCK:
        known = _ARGUMENTS.get(robot)
    if known is not None:
        return known
    model = robot.model
    fid_F, fid_E = robot.task_frames
    frames = [
        (int(model.frames[f].parentJoint), np.asarray(model.frames[f].placement.homogeneous)) for f in (fid_F, fid_E)
    ]
    plan = robot.task_plan
    which = {fid_F: 0, fid_E: 1}
    coordinates = robot.coordinates
    arguments = (
        joint_tuples(model),
        np.asarray(model.armature, dtype=np.float64),
        np.asarray(model.gravity.vector, dtype=np.float64),
        frames,
        np.ascontiguousarray(robot.S_pin),
        [tuple(int(i) for i in s) for s in coordinates.linear],
        [tuple(int(i) for i in s) for s in coordinates.angles],
        [int(i) for i in coordinates.v_perm],
        int(plan.n_task),
        [(which[fid], int(row), int(comp), int(count)) for fid, row, comp, count in plan.frames],
        -1 if plan.heading is None else int(plan.heading),
        [tuple(int(i) for i in p) for p in plan.posture],
        np.array(robot.heading_row, dtype=np.float64),
    )
    with _ARGUMENTS_LOCK:
        _ARGUMENTS[robot] = arguments
    return arguments


def robot_model(robot: MobileManipulator, fixed_sizes: bool = True) -> Any:
    """The extension's copy of ``robot``: the same joints, placements, inertias, task frames and coordinates.

    A new copy each call (it holds its own Pinocchio data), built from arguments read once
    per robot. ``fixed_sizes`` lets a robot of the packaged robot's sizes (nv = 7, four
    actuators) run its arithmetic on fixed-size Eigen types (faster, the same formulas);
    False keeps the dynamic-size instantiation every other robot runs on (for the tests
    that compare both).

    Raises
    ------
    ValueError
        The extension is not built, or a joint type it does not rebuild.
    """
    if extension is None:
        raise ValueError(IMPORT_ERROR)
    return extension.RobotModel(*_arguments(robot), bool(fixed_sizes))


def task_positions(robot: MobileManipulator, q: FloatArray) -> FloatArray:
    """:meth:`MobileManipulator.task_positions` of the rows of ``q`` (N, nq) by the extension: (N, n_task).

    The compiled loop's own task position (forward kinematics and the task frames' placements,
    the heading and posture rows), one C++ call for a whole run (about 0.5 us a row against
    3 us from Python). ``q`` must be finite (validated by the caller).

    Raises
    ------
    ValueError
        The extension is not built.
    """
    model = robot_model(robot)  # raises when the extension is not built
    return np.asarray(extension.task_positions(model, np.ascontiguousarray(q, dtype=np.float64)))


def loads_arguments(robot: MobileManipulator, loads: Any) -> tuple[Any, ...]:
    """The arguments after the model of a compiled plant that computes ``loads`` (a SupportLoads of ``robot``).

    ``(ff_joints, ff_armature, ff_gravity, A_pin, B_pin, distribute, ff_iq, ff_iv, ff_angle, r)``: the
    free-flyer rebuild, the constraint's A and the actuators' B, the load distribution, where each
    actuated joint sits in the free-flyer's q and v, and the platform frame's height.
    """
    ff = loads.free_flyer
    return (
        joint_tuples(ff),
        np.asarray(ff.armature, dtype=np.float64),
        np.asarray(ff.gravity.vector, dtype=np.float64),
        np.ascontiguousarray(robot.A_pin),
        np.ascontiguousarray(robot.B_pin),
        np.ascontiguousarray(loads.distribution),
        list(loads.ff_q),
        list(loads.ff_v),
        list(loads.ff_angle),
        float(robot.geometry.root_height),
    )


def floor_step_seconds(robot: MobileManipulator, q: FloatArray, nu: FloatArray, calls: int) -> float:
    """The Pinocchio floor of one closed-loop step, timed in C++: mean wall time in [s] over ``calls``.

    Four ``crba`` + ``nonLinearEffects`` pairs (the RK4 stages) and the task kinematics
    (forward kinematics, joint Jacobians, frame placements, and each task frame's Jacobian
    and classical acceleration) at the physical configuration ``q`` (nq,) and reduced
    velocity ``nu`` (n,): Pinocchio's own work per step, without any call overhead (what
    ``bench/`` compares a loop's step with).

    Raises
    ------
    ValueError
        The extension is not built.
    """
    model = robot_model(robot)
    q_pin = robot.coordinates.to_pin(np.asarray(q, dtype=np.float64))
    v = robot.S_pin @ np.asarray(nu, dtype=np.float64)
    return float(extension.floor_step_seconds(model, q_pin, v, int(calls)))
