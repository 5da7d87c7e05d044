"""A live view of the mobile manipulator in meshcat while a simulation runs.

:class:`LiveViewer` streams the robot's pose (a :class:`~mm_pin.viz.visual.RobotVisual`)
to an open viewer during a simulation, throttled to at most ``LiveOptions.max_rate`` poses
per wall-clock second and optionally paced to real time, with the traces of F and of the
tip through the poses sent and, on request, the reference paths framed as a replay frames
them (:mod:`mm_pin.viz.replays`). It is independent of the simulator: a callback
``live(t, q)``. Nothing here opens a browser.

Coordinates are Pinocchio's world frame: z up, the robot's base link at axle height, the
ground at ``z = -r`` (the wheel radius); lengths in [m], times in [s].
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from mm_pin.errors import InvalidInputError
from mm_pin.model.robot import MobileManipulator
from mm_pin.validation import FloatArray
from mm_pin.viz.replays import TRACE_COLORS, ReplayOptions, as_path, decimate, frame_scene, polyline
from mm_pin.viz.viewer import check_viewer, create_viewer, is_offline
from mm_pin.viz.visual import DEFAULT_ROOT, RobotVisual

if TYPE_CHECKING:  # pragma: no cover
    import meshcat

__all__ = ["LiveOptions", "LiveViewer"]


@dataclass(frozen=True)
class LiveOptions:
    """Pacing of a :class:`LiveViewer`.

    Attributes
    ----------
    max_rate : float
        Most poses sent per second of wall-clock time in [Hz]; offers in between are
        dropped (the latest one can be sent with :meth:`LiveViewer.flush`). > 0.
    realtime : bool
        Sleep so that simulated time does not run ahead of wall-clock time (for watching
        a fast simulation). Never sleeps with an offline (headless) viewer.
    trace : bool
        Draw the traces of F and of the tip through the poses sent.
    max_trace_points : int
        Keep at most this many points per trace (the oldest are dropped); >= 2.
    """

    max_rate: float = 30.0
    realtime: bool = False
    trace: bool = True
    max_trace_points: int = 2000

    def __post_init__(self) -> None:
        rate = self.max_rate
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not np.isfinite(rate) or rate <= 0:
            raise InvalidInputError(f"LiveOptions.max_rate = {rate!r}, expected a finite number > 0 (Hz)")
        n = self.max_trace_points
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise InvalidInputError(f"LiveOptions.max_trace_points = {n!r}, expected an integer >= 2")


class LiveViewer:
    """Streams the robot's pose to a meshcat viewer while a simulation runs.

    Independent of the simulator: call :meth:`show` (or the instance itself, as
    ``live(t, q)``) with each new configuration; at most ``options.max_rate`` poses per
    wall-clock second are sent, the rest are dropped without any work but a clock read.

    Parameters
    ----------
    robot : MobileManipulator
        The simulated robot.
    viewer : meshcat.Visualizer, optional
        An open viewer. Default: a new one on meshcat's loopback server (or at
        ``zmq_url``); its URL is ``live.viewer.url()``. Nothing opens a browser.
    zmq_url : str, optional
        Server address used when ``viewer`` is not given.
    prefix : str, optional
        Meshcat path of the live robot (``"mm_pin/live"``).
    options : LiveOptions, optional
        Pacing and trace options.
    clock, sleep : callable, optional
        Wall clock in [s] and sleep function (``time.monotonic``, ``time.sleep``);
        replaceable for tests.

    Examples
    --------
    >>> live = LiveViewer(robot, create_viewer(offline=True))
    >>> for t, q in zip(result.t, result.q):
    ...     live(t, q)
    >>> live.flush()   # make sure the final pose is shown
    """

    def __init__(
        self,
        robot: MobileManipulator,
        viewer: meshcat.Visualizer | None = None,
        *,
        zmq_url: str | None = None,
        prefix: str = f"{DEFAULT_ROOT}/live",
        options: LiveOptions | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.options = LiveOptions() if options is None else options
        if not isinstance(self.options, LiveOptions):
            raise InvalidInputError(f"options must be a LiveOptions, got {type(self.options).__name__}")
        self.viewer = create_viewer(zmq_url) if viewer is None else check_viewer(viewer)
        self.scene = RobotVisual(robot, self.viewer, prefix)
        self.robot = robot
        self._clock = clock
        self._sleep = sleep
        self._period = 1.0 / float(self.options.max_rate)
        self._last_sent: float | None = None
        self._pending: FloatArray | None = None
        self._sync: tuple[float, float] | None = None  # (sim time, wall time) at the first offer
        self._trace_F: list[FloatArray] = []
        self._trace_E: list[FloatArray] = []
        self._heights = self.scene.frame_heights()
        self.n_offered = 0
        self.n_sent = 0

    @property
    def headless(self) -> bool:
        """True when the viewer is offline: nothing is ever displayed, nothing sleeps."""
        return is_offline(self.viewer)

    def __call__(self, t: float, q: ArrayLike) -> bool:
        """Simulator callback form of :meth:`show`: ``live(t, q)``."""
        return self.show(q, t)

    def show(self, q: ArrayLike, t: float | None = None, *, force: bool = False) -> bool:
        """Offer a configuration; send it to the viewer unless the rate limit forbids.

        Parameters
        ----------
        q : array_like, shape (7,)
            Physical configuration in [m] and [rad].
        t : float, optional
            Simulated time in [s]; used only to pace a ``realtime`` viewer.
        force : bool, optional
            Send regardless of the rate limit.

        Returns
        -------
        bool
            Whether the pose was sent.
        """
        q = self.robot.check_q(q)
        self.n_offered += 1
        if self.options.realtime and t is not None and not self.headless:
            self._pace(float(t))
        now = self._clock()
        if not force and self._last_sent is not None and now - self._last_sent < self._period:
            self._pending = q
            return False
        self._send(q)
        self._last_sent = now
        return True

    def flush(self) -> bool:
        """Send the latest pose dropped by the rate limit, if any; return whether one was sent."""
        if self._pending is None:
            return False
        self._send(self._pending)
        self._last_sent = self._clock()
        return True

    def _pace(self, t: float) -> None:
        wall = self._clock()
        if self._sync is None:
            self._sync = (t, wall)
            return
        ahead = (t - self._sync[0]) - (wall - self._sync[1])
        if ahead > 0:
            self._sleep(ahead)

    def _send(self, q: FloatArray) -> None:
        self._pending = None
        self.scene.display(q)
        self.n_sent += 1
        if not self.options.trace:
            return
        self._trace_F.append(self.robot.point_F(q))
        self._trace_E.append(self.robot.tip(q))
        n = self.options.max_trace_points
        del self._trace_F[:-n], self._trace_E[:-n]
        if len(self._trace_F) < 2:
            return
        for label, trace, z, color in (
            ("F", self._trace_F, self._heights[0], TRACE_COLORS[0][0]),
            ("tip", self._trace_E, self._heights[1], TRACE_COLORS[0][1]),
        ):
            xy = np.asarray(trace)
            points = np.column_stack([xy, np.full(len(xy), z)])
            self.viewer[f"{self.scene.prefix}/traces/{label}"].set_object(polyline(points, color, 2.0))

    def clear_trace(self) -> None:
        """Forget and erase the traces drawn so far."""
        self._trace_F.clear()
        self._trace_E.clear()
        self.viewer[f"{self.scene.prefix}/traces"].delete()

    def show_references(
        self,
        reference_F: ArrayLike | None = None,
        reference_tip: ArrayLike | None = None,
        *,
        options: ReplayOptions | None = None,
    ) -> None:
        """Draw reference paths (K, 2) of F and of the tip, and frame the camera on them.

        As :func:`replay` does: lines in ``options.reference_colors`` at the frames' heights
        under ``<root>/reference``, ground grid, background, and the root node (the first
        component of ``prefix``) shifted so that meshcat's camera looks at the paths.
        """
        opts = ReplayOptions() if options is None else options
        ref_F = as_path(reference_F, "reference_F")
        ref_E = as_path(reference_tip, "reference_tip")
        paths = [p for p in (ref_F, ref_E) if p is not None]
        if not paths:
            raise InvalidInputError("show_references needs reference_F or reference_tip, got neither")
        root = self.scene.prefix.split("/")[0]
        zF, zE = self._heights
        for label, ref, z, color in (
            ("F", ref_F, zF, opts.reference_colors[0]),
            ("tip", ref_E, zE, opts.reference_colors[1]),
        ):
            if ref is not None:
                ref = ref[decimate(len(ref), opts.max_trace_points)]
                points = np.column_stack([ref, np.full(len(ref), z)])
                self.viewer[f"{root}/reference/{label}"].set_object(polyline(points, color, opts.line_width))
        frame_scene(self.viewer, root, np.vstack(paths), ground_z=-self.robot.geometry.root_height, opts=opts)
