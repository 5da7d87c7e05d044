"""Replays of simulated runs as meshcat animations, and their self-contained HTML export.

Built on meshcat's animation API (:class:`meshcat.animation.Animation`,
``Visualizer.set_animation``, ``Visualizer.static_html``) and on
:class:`~mm_pin.viz.visual.RobotVisual` for each robot; nothing is rendered here.

* :func:`replay` turns one or several :class:`~mm_pin.sim.simulator.SimResult` into a meshcat
  animation (the first robot opaque, the others semi-transparent "ghosts"), with the
  traces of F and of the tip drawn as lines and optional reference paths; it returns a
  :class:`Replay`, drawn and paced as :class:`ReplayOptions` say.
* :func:`export_html` writes that replay to one self-contained HTML file that plays
  offline (meshcat's ``static_html``), from an offline viewer by default
  (:func:`~mm_pin.viz.viewer.create_viewer`).

The scene dressing a replay draws (trace lines, ground grid, background, camera framing:
:func:`polyline`, :func:`frame_scene`) is shared with :mod:`mm_pin.viz.live`.

Coordinates are Pinocchio's world frame: z up, the robot's base link at axle height, the
ground at ``z = -r`` (the wheel radius); lengths in [m], times in [s].
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mm_pin.errors import InvalidInputError
from mm_pin.files import output_path, refuse_existing, write_bytes
from mm_pin.model.robot import MobileManipulator
from mm_pin.sim.result import SimResult
from mm_pin.validation import FloatArray
from mm_pin.viz.viewer import check_viewer, create_viewer
from mm_pin.viz.visual import DEFAULT_ROOT, RobotVisual, check_prefix

with warnings.catch_warnings():
    # meshcat's visualizer module imports its server, which imports the deprecated
    # zmq.eventloop.ioloop: silence that one import-time warning.
    warnings.filterwarnings("ignore", message="zmq.eventloop.ioloop is deprecated", category=DeprecationWarning)
    import meshcat
    import meshcat.animation
    import meshcat.geometry as mg
    import meshcat.transformations as mtf

__all__ = ["Replay", "ReplayOptions", "export_html", "replay"]

IntArray = NDArray[np.int64]

#: Largest number of animation frames a replay may have (memory and HTML size).
MAX_FRAMES = 20000
#: Trace colours (F, tip) per replayed run, cycled.
TRACE_COLORS: tuple[tuple[int, int], ...] = (
    (0x1F77B4, 0xD62728),  # blue, red
    (0x2CA02C, 0x9467BD),  # green, purple
    (0x17BECF, 0xE377C2),  # cyan, pink
    (0x8C564B, 0xFF7F0E),  # brown, orange
)
_NAME_OK = re.compile(r"[^A-Za-z0-9_.-]+")


@dataclass(frozen=True)
class ReplayOptions:
    """How :func:`replay` draws and paces a replay.

    Attributes
    ----------
    speed : float
        Playback speed factor: simulated seconds per second of playback (2.0 plays twice
        as fast as real time). > 0.
    fps : float
        Playback frame rate in [frames/s]; the runs are subsampled to it (the sample
        nearest in time is shown at each frame). > 0.
    ghost_opacity : float
        Opacity in (0, 1] of every robot after the first.
    draw_traces : bool
        Draw the traces of F and of the tip of every run as lines.
    max_trace_points : int
        Traces and reference paths are decimated to at most this many points (>= 2).
    line_width : float
        Line width in pixels (WebGL draws 1-pixel lines on most platforms).
    ground : bool
        Move meshcat's grid to the ground plane ``z = -r`` under the runs.
    camera : bool
        Frame the runs: view them from above and behind, at a distance that fits them.
        meshcat's camera always turns about the viewer's origin, so the replay's root
        node (and meshcat's axes, which keep marking the world origin) is translated by
        minus the centre of the runs; the transforms of the nodes below it are unchanged.
    background : str or None
        Pinocchio background preset (``"gray"``, ``"white"``); None keeps meshcat's.
    play : bool
        Start playing as soon as the page (or the viewer) loads the animation.
    repetitions : int
        How many times the animation plays (>= 1).
    reference_colors : tuple of int
        Colours (0xRRGGBB) of the reference paths of F and of the tip.
    meshes : bool
        Draw the URDF's visual meshes (a mesh that is not found is drawn as the link's
        collision shape or a small sphere, with one warning); False draws those shapes on
        purpose.
    package_path : tuple of str
        Folders searched for ``package://`` meshes first (:class:`~mm_pin.viz.visual.RobotVisual`).
    mark_unphysical : bool
        Show a red ball over a run's robot from its first sample that is not physical on (a
        contact unloaded, a wheel beyond friction: :attr:`LoadHistory.valid
        <mm_pin.experiments.support.LoadHistory.valid>`): what follows is the rolling model's
        continuation of a trajectory no robot could make. Judged from the loads the run logged
        (else recomputed); a robot without casters is not judged.
    """

    speed: float = 1.0
    fps: float = 30.0
    ghost_opacity: float = 0.4
    draw_traces: bool = True
    max_trace_points: int = 2000
    line_width: float = 2.0
    ground: bool = True
    camera: bool = True
    background: str | None = "gray"
    play: bool = True
    repetitions: int = 1
    reference_colors: tuple[int, int] = (0x444444, 0x000000)
    meshes: bool = True
    package_path: tuple[str, ...] = ()
    mark_unphysical: bool = True

    def __post_init__(self) -> None:
        for name in ("speed", "fps", "line_width"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise InvalidInputError(f"ReplayOptions.{name} = {value!r}, expected a number > 0")
            if not np.isfinite(value) or value <= 0:
                raise InvalidInputError(f"ReplayOptions.{name} = {value!r}, expected a finite number > 0")
        g = self.ghost_opacity
        if isinstance(g, bool) or not isinstance(g, (int, float)) or not (0.0 < g <= 1.0):
            raise InvalidInputError(f"ReplayOptions.ghost_opacity = {g!r}, expected a number in (0, 1]")
        for name, low in (("max_trace_points", 2), ("repetitions", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise InvalidInputError(f"ReplayOptions.{name} = {value!r}, expected an integer >= {low}")
        if self.background is not None and self.background not in ("gray", "white"):
            raise InvalidInputError(f"ReplayOptions.background = {self.background!r}, expected 'gray', 'white' or None")
        if not isinstance(self.meshes, bool):
            raise InvalidInputError(f"ReplayOptions.meshes = {self.meshes!r}, expected True or False")
        folders = () if self.package_path is None else self.package_path
        if isinstance(folders, (str, os.PathLike)) or not all(isinstance(p, (str, os.PathLike)) for p in folders):
            raise InvalidInputError(
                f"ReplayOptions.package_path = {self.package_path!r}, expected a sequence of folders (str or Path)"
            )
        object.__setattr__(self, "package_path", tuple(str(p) for p in folders))
        if len(self.reference_colors) != 2:
            raise InvalidInputError(f"ReplayOptions.reference_colors = {self.reference_colors!r}, expected 2 colours")


@dataclass(frozen=True)
class Replay:
    """A replay loaded into a meshcat viewer (what :func:`replay` returns).

    Attributes
    ----------
    viewer : meshcat.Visualizer
        The viewer holding the scene and the animation.
    animation : meshcat.animation.Animation
        The animation sent with ``viewer.set_animation``; keyframe ``k`` is played at
        ``frame_times[k]``.
    scenes : tuple of RobotVisual
        One per run, in the order of the results.
    names : tuple of str
        Meshcat name of each run; run ``i`` is drawn under ``<root>/<names[i]>``.
    root : str
        Meshcat path holding the whole replay (delete it to clear the replay).
    frame_times : ndarray, shape (n_frames,)
        Playback time of each frame in [s] (``k / fps``).
    sim_times : ndarray, shape (n_frames,)
        Simulated time shown at each frame in [s] (``t0 + k speed / fps``).
    sample_indices : tuple of ndarray, shape (n_frames,)
        For each run, the index of the sample shown at each frame (the last sample once
        a shorter run has ended).
    options : ReplayOptions
        The options used.
    """

    viewer: meshcat.Visualizer
    animation: meshcat.animation.Animation
    scenes: tuple[RobotVisual, ...]
    names: tuple[str, ...]
    root: str
    frame_times: FloatArray
    sim_times: FloatArray
    sample_indices: tuple[IntArray, ...]
    options: ReplayOptions

    @property
    def n_frames(self) -> int:
        """Number of animation frames."""
        return int(self.frame_times.shape[0])

    def frame_transform(self, run: int, geometry_name: str, frame: int) -> FloatArray:
        """The transform (4, 4) recorded in the animation for one geometry at one frame.

        Read back from the animation's position and quaternion tracks.
        """
        path = self.viewer.path.append(self.scenes[run].node_path(geometry_name))
        clip = self.animation.clips[path]
        position = clip.tracks["position"].values[frame]
        x, y, z, w = clip.tracks["quaternion"].values[frame]
        T = np.asarray(mtf.quaternion_matrix([w, x, y, z]), dtype=float)
        T[:3, 3] = position
        return T

    def html(self) -> str:
        """The viewer's scene as meshcat's self-contained static HTML page."""
        return str(self.viewer.static_html())


def _as_results(results: SimResult | Sequence[SimResult]) -> list[SimResult]:
    runs = [results] if isinstance(results, SimResult) else results
    if isinstance(runs, (str, bytes)) or not isinstance(runs, Sequence):
        raise InvalidInputError(f"results must be a SimResult or a sequence of them, got {type(results).__name__}")
    runs = list(runs)
    if not runs:
        raise InvalidInputError("results is empty; expected at least one SimResult to replay")
    for i, run in enumerate(runs):
        if not isinstance(run, SimResult):
            raise InvalidInputError(f"results[{i}] is a {type(run).__name__}, expected a SimResult")
        if len(run) == 0:
            raise InvalidInputError(f"results[{i}] has no samples; expected at least one")
        if not np.all(np.isfinite(run.q)):
            raise InvalidInputError(f"results[{i}].q has non-finite entries; cannot draw it")
    return runs


def _as_robots(robot: MobileManipulator | Sequence[MobileManipulator] | None, n: int) -> list[MobileManipulator]:
    if robot is None:
        return [MobileManipulator.from_urdf()] * n
    if isinstance(robot, MobileManipulator):
        return [robot] * n
    robots = list(robot)
    if len(robots) != n or not all(isinstance(r, MobileManipulator) for r in robots):
        raise InvalidInputError(f"robot must be a MobileManipulator or a sequence of {n} of them (one per result)")
    return robots


def _as_names(names: Sequence[str] | None, runs: list[SimResult]) -> list[str]:
    if names is None:
        raw = [f"{i}_{run.metadata.get('controller', 'run')}" for i, run in enumerate(runs)]
    else:
        if isinstance(names, str) or len(names) != len(runs):
            raise InvalidInputError(f"names must be a sequence of {len(runs)} strings (one per result), got {names!r}")
        raw = [str(n) for n in names]
    clean = [_NAME_OK.sub("_", n).strip("_") or f"run{i}" for i, n in enumerate(raw)]
    if len(set(clean)) != len(clean):
        raise InvalidInputError(f"names {raw!r} are not distinct once made meshcat-safe ({clean!r})")
    if "reference" in clean:
        raise InvalidInputError("'reference' is reserved for the reference paths; choose another run name")
    return clean


def as_path(value: ArrayLike | None, name: str) -> FloatArray | None:
    """``value`` as a path (K, 2) of K >= 2 finite points (x, y) in [m], or None; refused in a sentence."""
    if value is None:
        return None
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a numeric array of shape (K, 2), got {value!r}") from exc
    if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] < 2:
        raise InvalidInputError(f"{name} has shape {array.shape}, expected (K, 2) with K >= 2 points (x, y) in m")
    if not np.all(np.isfinite(array)):
        raise InvalidInputError(f"{name} has non-finite entries; expected finite (x, y) in m")
    return array


def decimate(n: int, max_points: int) -> IntArray:
    """Indices of at most ``max_points`` samples out of ``n``, first and last included."""
    if n <= max_points:
        return np.arange(n, dtype=np.int64)
    return np.unique(np.round(np.linspace(0, n - 1, max_points)).astype(np.int64))


def _frame_samples(t: FloatArray, sim_times: FloatArray) -> IntArray:
    """For each time in ``sim_times``, the index of the nearest sample of ``t`` (clipped)."""
    right = np.clip(np.searchsorted(t, sim_times), 1, max(len(t) - 1, 1))
    left = right - 1
    if len(t) == 1:
        return np.zeros(len(sim_times), dtype=np.int64)
    pick_right = np.abs(t[right] - sim_times) < np.abs(sim_times - t[left])
    return np.where(pick_right, right, left).astype(np.int64)


def _apply_overrides(options: ReplayOptions | None, overrides: Mapping[str, Any]) -> ReplayOptions:
    base = ReplayOptions() if options is None else options
    if not isinstance(base, ReplayOptions):
        raise InvalidInputError(f"options must be a ReplayOptions, got {type(base).__name__}")
    fields = {f.name for f in dataclasses.fields(ReplayOptions)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise InvalidInputError(f"unknown replay option(s) {unknown}; options are {sorted(fields)}")
    return dataclasses.replace(base, **overrides) if overrides else base


def replay(
    results: SimResult | Sequence[SimResult],
    robot: MobileManipulator | Sequence[MobileManipulator] | None = None,
    *,
    viewer: meshcat.Visualizer | None = None,
    zmq_url: str | None = None,
    options: ReplayOptions | None = None,
    names: Sequence[str] | None = None,
    reference_F: ArrayLike | None = None,
    reference_tip: ArrayLike | None = None,
    root: str = DEFAULT_ROOT,
    **overrides: Any,
) -> Replay:
    """Replay simulated runs as a meshcat animation.

    Each run's robot is loaded under ``<root>/<name>`` (the first opaque, the others
    ghosts at ``options.ghost_opacity``) and animated on one common timeline: frame ``k``
    shows simulated time ``t0 + k speed / fps`` (``t0`` the earliest start) and is played
    at ``k / fps`` seconds; a run that ends early keeps its last pose.

    Parameters
    ----------
    results : SimResult or sequence of SimResult
        The runs, e.g. two controllers from the same initial state.
    robot : MobileManipulator or sequence of them, optional
        The robot of every run (or one per run). Default: the packaged robot.
    viewer : meshcat.Visualizer, optional
        Where to draw. Default: a new viewer on meshcat's server started on loopback (or
        at ``zmq_url``); pass ``create_viewer(offline=True)`` for no server at all.
    zmq_url : str, optional
        Server address used when ``viewer`` is not given.
    options : ReplayOptions, optional
        Drawing and pacing options; single fields can also be given as keywords
        (``speed=2.0``), which override ``options``.
    names : sequence of str, optional
        Meshcat name of each run (default ``"<i>_<controller>"``).
    reference_F, reference_tip : array_like, shape (K, 2), optional
        Reference paths (x, y) in [m] of F and of the tip, drawn in
        ``options.reference_colors``.
    root : str, optional
        Meshcat path holding the whole replay (``"mm_pin"``).

    Returns
    -------
    Replay
        The viewer, the animation and the frame-to-sample map.

    Raises
    ------
    InvalidInputError
        Empty or malformed ``results``, bad options (``speed <= 0``, ...), a reference
        path that is not (K, 2), or names that clash.
    """
    runs = _as_results(results)
    opts = _apply_overrides(options, overrides)
    robots = _as_robots(robot, len(runs))
    run_names = _as_names(names, runs)
    ref_F = as_path(reference_F, "reference_F")
    ref_E = as_path(reference_tip, "reference_tip")
    root = check_prefix(root)
    vis = create_viewer(zmq_url) if viewer is None else check_viewer(viewer)

    t0 = min(float(run.t[0]) for run in runs)
    t_end = max(float(run.t[-1]) for run in runs)
    n_frames = int(np.floor((t_end - t0) * opts.fps / opts.speed + 1e-9)) + 1
    if n_frames > MAX_FRAMES:
        raise InvalidInputError(
            f"{t_end - t0:g} s at speed {opts.speed:g} and {opts.fps:g} fps would need {n_frames} frames; "
            f"at most {MAX_FRAMES}: raise the speed or lower the frame rate"
        )
    frame_index = np.arange(n_frames, dtype=np.float64)
    frame_times = frame_index / opts.fps
    sim_times = t0 + frame_index * opts.speed / opts.fps
    samples = tuple(_frame_samples(run.t, sim_times) for run in runs)

    scenes = []
    xy_all = []
    for i, (run, bot, name) in enumerate(zip(runs, robots, run_names, strict=True)):
        opacity = 1.0 if i == 0 else opts.ghost_opacity
        scene = RobotVisual(
            bot, vis, f"{root}/{name}", opacity=opacity, meshes=opts.meshes, package_path=opts.package_path
        )
        scene.display(run.q[samples[i][0]])
        scenes.append(scene)
        keep = decimate(len(run), opts.max_trace_points)
        trace_F = np.array([bot.point_F(q) for q in run.q[keep]])
        trace_E = np.array([bot.tip(q) for q in run.q[keep]])
        xy_all += [trace_F, trace_E]
        if opts.draw_traces:
            zF, zE = scene.frame_heights()
            color_F, color_E = TRACE_COLORS[i % len(TRACE_COLORS)]
            for label, xy, z, color in (("F", trace_F, zF, color_F), ("tip", trace_E, zE, color_E)):
                points = np.column_stack([xy, np.full(len(xy), z)])
                if len(points) == 1:
                    points = np.vstack([points, points])
                vis[f"{root}/{name}/traces/{label}"].set_object(polyline(points, color, opts.line_width))

    if ref_F is not None or ref_E is not None:
        zF, zE = scenes[0].frame_heights()
        for label, ref, z, color in (
            ("F", ref_F, zF, opts.reference_colors[0]),
            ("tip", ref_E, zE, opts.reference_colors[1]),
        ):
            if ref is None:
                continue
            ref = ref[decimate(len(ref), opts.max_trace_points)]
            xy_all.append(ref)
            points = np.column_stack([ref, np.full(len(ref), z)])
            vis[f"{root}/reference/{label}"].set_object(polyline(points, color, opts.line_width))

    xy = np.vstack(xy_all)
    frame_scene(vis, root, xy, ground_z=-min(bot.geometry.root_height for bot in robots), opts=opts)

    marks: list[tuple[str, float, float] | None] = []  # (meshcat path, first unphysical time, height) per run
    for scene, run, bot, name in zip(scenes, runs, robots, run_names, strict=True):
        until = physical_until(run, bot) if opts.mark_unphysical else None
        if until is None:
            marks.append(None)
            continue
        path = f"{root}/{name}/not_physical"
        vis[path].set_object(mg.Sphere(0.06), mg.MeshLambertMaterial(color=0xD62728, opacity=0.9))
        marks.append((path, until, max(scene.frame_heights()) + 0.25))

    animation = meshcat.animation.Animation(default_framerate=opts.fps)
    for k in range(n_frames):
        frame = animation.at_frame(vis, k)
        for scene, run, idx, mark in zip(scenes, runs, samples, marks, strict=True):
            q = run.q[idx[k]]
            scene.write_frame(frame, q)
            if mark is not None:
                path, until, height = mark
                frame[path].set_transform(mtf.translation_matrix([float(q[0]), float(q[1]), height]))
                frame[path].set_property("visible", "boolean", bool(run.t[idx[k]] >= until))
    vis.set_animation(animation, play=opts.play, repetitions=opts.repetitions)
    return Replay(
        viewer=vis,
        animation=animation,
        scenes=tuple(scenes),
        names=tuple(run_names),
        root=root,
        frame_times=frame_times,
        sim_times=sim_times,
        sample_indices=samples,
        options=opts,
    )


def physical_until(run: SimResult, robot: MobileManipulator) -> float | None:
    """The time [s] of ``run``'s first sample that is not physical, or None (physical throughout, or not judged).

    From the loads the run logged, else recomputed at about 2000 of its samples; None for a
    robot whose support loads cannot be computed (no casters).
    """
    from mm_pin.errors import MMPinError
    from mm_pin.experiments.support import load_history, logged_loads
    from mm_pin.plants.loads import SupportLoads

    if len(run) == 0:
        return None
    try:
        loads = SupportLoads(robot)
    except MMPinError:
        return None
    history = load_history(loads, run, stride=1 if logged_loads(loads, run) else max(1, len(run) // 2000))
    return None if history.valid.all() else history.physical_until()


#: Most ground-grid lines along each axis of a replay.
MAX_GRID_LINES = 400


def frame_scene(vis: meshcat.Visualizer, root: str, xy: FloatArray, ground_z: float, opts: ReplayOptions) -> None:
    """Background, ground grid and camera framing the points ``xy`` (n, 2) in [m]."""
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    center = 0.5 * (lo + hi)
    extent = float(np.max(hi - lo)) + 1.5  # the robot is ~1 m across
    if opts.background is not None:
        top, bottom = ([0.98] * 3, [0.8] * 3) if opts.background == "gray" else ([1.0] * 3, [1.0] * 3)
        vis["/Background"].set_property("top_color", top)
        vis["/Background"].set_property("bottom_color", bottom)
    if opts.ground:
        # A grid of 0.5 m cells on the ground plane, covering the runs with a 1 m margin,
        # in place of meshcat's 20 m grid at z = 0 (software WebGL drops the lines of that
        # one which pass behind the camera).
        vis["/Grid"].set_property("visible", False)
        # 0.5 m cells, or coarser (a power of 2 of it) so that a run over any distance
        # draws at most about MAX_GRID_LINES lines per axis.
        extent = float(np.max(hi - lo)) + 2.0
        step = 0.5 * 2.0 ** max(0, math.ceil(math.log2(max(extent / (0.5 * MAX_GRID_LINES), 1.0))))
        g_lo = np.floor((lo - 1.0) / step) * step
        g_hi = np.ceil((hi + 1.0) / step) * step
        xs = np.arange(g_lo[0], g_hi[0] + 0.5 * step, step)
        ys = np.arange(g_lo[1], g_hi[1] + 0.5 * step, step)
        segments = [((x, g_lo[1]), (x, g_hi[1])) for x in xs] + [((g_lo[0], y), (g_hi[0], y)) for y in ys]
        points = np.array([[*a, ground_z] for pair in segments for a in pair], dtype=np.float32)
        geometry = mg.PointsGeometry(np.ascontiguousarray(points.T))
        vis[f"{root}/ground"].set_object(mg.LineSegments(geometry, mg.LineBasicMaterial(color=0x9A9A9A)))
    if opts.camera:
        # meshcat's orbit camera always looks at the origin of the viewer (its target
        # cannot be set in meshcat 0.3.2), so the replay is shifted instead: its root node
        # is translated by -centre, and meshcat's axes with it, so that they still mark
        # the world origin. Node transforms below the root are the world's.
        shift = _translation([-center[0], -center[1], 0.0])
        vis[root].set_transform(shift)
        vis["/Axes"].set_transform(shift)
        # Camera offset from the centre (behind-left, above), scaled to frame the runs;
        # the camera's parent is rotated so that its local (x, y, z) is the world's (x, z, -y).
        offset = np.array([-0.4, -0.65, 0.85]) * 0.85 * extent
        vis["/Cameras/default/rotated/<object>"].set_property("position", [offset[0], offset[2], -offset[1]])


def export_html(
    results: SimResult | Sequence[SimResult],
    path: str | Path,
    robot: MobileManipulator | Sequence[MobileManipulator] | None = None,
    *,
    overwrite: bool = False,
    viewer: meshcat.Visualizer | None = None,
    options: ReplayOptions | None = None,
    names: Sequence[str] | None = None,
    reference_F: ArrayLike | None = None,
    reference_tip: ArrayLike | None = None,
    **overrides: Any,
) -> Path:
    """Write a replay to one self-contained HTML file that plays offline.

    The file is meshcat's ``static_html()`` page: the viewer's JavaScript, the scene and
    the animation, with no external resource. Open it in any WebGL browser.

    Parameters
    ----------
    results : SimResult or sequence of SimResult
        The runs to replay (see :func:`replay`).
    path : str or Path
        Destination; ``.html`` is appended if the name has no ``.html``/``.htm`` suffix.
    robot : MobileManipulator or sequence of them, optional
        See :func:`replay`.
    overwrite : bool, optional
        Replace an existing file. Without it an existing file is never touched.
    viewer : meshcat.Visualizer, optional
        Build the replay in this viewer (its whole scene is exported). Default: a fresh
        offline viewer (no server).
    options, names, reference_F, reference_tip, **overrides
        As for :func:`replay`.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ResultExistsError
        The file exists and ``overwrite`` is False.
    InvalidInputError
        Bad results or options, or the destination's folder does not exist.
    """
    target = output_path(path, (".html", ".htm"), ignore_case=True)
    refuse_existing(target, overwrite)
    vis = create_viewer(offline=True) if viewer is None else check_viewer(viewer)
    rep = replay(
        results,
        robot,
        viewer=vis,
        options=options,
        names=names,
        reference_F=reference_F,
        reference_tip=reference_tip,
        **overrides,
    )
    return write_bytes(target, rep.html().encode("utf-8"), overwrite=overwrite)


def _translation(xyz: ArrayLike) -> FloatArray:
    return np.asarray(mtf.translation_matrix(np.asarray(xyz, dtype=float)), dtype=float)


def polyline(points: FloatArray, color: int, width: float) -> mg.Line:
    """A meshcat polyline through ``points`` (n, 3) in [m]."""
    geometry = mg.PointsGeometry(np.ascontiguousarray(points.T, dtype=np.float32))
    return mg.Line(geometry, mg.LineBasicMaterial(color=int(color), linewidth=float(width)))
