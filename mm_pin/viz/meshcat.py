"""Meshcat replays, self-contained HTML exports and a live view of the mobile manipulator.

Everything here is built on Pinocchio's own
:class:`pinocchio.visualize.MeshcatVisualizer` (which turns the URDF's visual geometry into
meshcat objects and places them with :func:`pinocchio.updateGeometryPlacements`) and on
meshcat's animation API (:class:`meshcat.animation.Animation`,
``Visualizer.set_animation``, ``Visualizer.static_html``); nothing is rendered here.

* :class:`RobotVisual` loads one robot's visual geometry under a meshcat path prefix and
  computes the world transform of each geometry object for a configuration.
* :func:`replay` turns one or several :class:`~mm_pin.sim.simulator.SimResult` into a meshcat
  animation (the first robot opaque, the others semi-transparent "ghosts"), with the
  traces of F and of the tip E drawn as lines and optional reference paths.
* :func:`export_html` writes that replay to one self-contained HTML file that plays
  offline (meshcat's ``static_html``).
* :class:`LiveViewer` streams poses to an open viewer during a simulation, throttled.

Viewers
-------
A viewer is a :class:`meshcat.Visualizer`. :func:`create_viewer` makes one of two kinds:

* ``offline=True``: an in-process viewer with no server and no socket
  (:class:`OfflineWindow`). It keeps meshcat's own scene tree and writes meshcat's own
  static HTML; it is what :func:`export_html` uses by default, and what tests use.
* otherwise a viewer on meshcat's zmq server, already running at ``zmq_url`` or started
  as a subprocess (``zmq_url=None``: meshcat's own server run by
  :mod:`mm_pin.viz.server`, its web page on 127.0.0.1 unless ``host`` says otherwise,
  its command socket on 127.0.0.1 always); open its :meth:`~meshcat.Visualizer.url` in a
  browser yourself.

Nothing in this module opens a browser.

Coordinates are Pinocchio's world frame: z up, the robot's base link at axle height, the
ground at ``z = -r`` (the wheel radius); lengths in [m], times in [s].
"""

from __future__ import annotations

import atexit
import contextlib
import dataclasses
import math
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, cast

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from mm_pin.errors import InvalidInputError, MMPinError, URDFError, ViewerServerError, one_line
from mm_pin.files import output_path, refuse_existing, write_bytes
from mm_pin.model.robot import MobileManipulator
from mm_pin.sim.simulator import SimResult
from mm_pin.validation import FloatArray
from mm_pin.viz.server import check_host

with warnings.catch_warnings():
    # meshcat's visualizer module imports its server, which imports the deprecated
    # zmq.eventloop.ioloop: silence that one import-time warning.
    warnings.filterwarnings("ignore", message="zmq.eventloop.ioloop is deprecated", category=DeprecationWarning)
    import meshcat
    import meshcat.animation
    import meshcat.geometry as mg
    import meshcat.transformations as mtf
    import umsgpack  # meshcat's wire format (a meshcat dependency)
    from meshcat.servers.tree import SceneTree
    from meshcat.servers.zmqserver import ZMQWebSocketBridge
    from pinocchio.visualize import MeshcatVisualizer
    from pinocchio.visualize.meshcat_visualizer import applyScalingOnHomegeneousTransform

__all__ = [
    "LiveOptions",
    "LiveViewer",
    "OfflineWindow",
    "Replay",
    "ReplayOptions",
    "RobotVisual",
    "ViewerServerError",
    "create_viewer",
    "export_html",
    "is_offline",
    "replay",
    "shutdown_viewer",
]

IntArray = NDArray[np.int64]

#: Meshcat path (below the viewer's root ``/meshcat``) under which replays are drawn.
DEFAULT_ROOT = "mm_pin"
#: Frames whose traces are drawn: F (the arm's base joint) and E (the tip).
_FRAME_F = "arm_joint_1"
_FRAME_E = "tip"
#: Trace colours (F, tip) per replayed run, cycled.
_TRACE_COLORS: tuple[tuple[int, int], ...] = (
    (0x1F77B4, 0xD62728),  # blue, red
    (0x2CA02C, 0x9467BD),  # green, purple
    (0x17BECF, 0xE377C2),  # cyan, pink
    (0x8C564B, 0xFF7F0E),  # brown, orange
)
_NAME_OK = re.compile(r"[^A-Za-z0-9_.-]+")


# ---------------------------------------------------------------------------- viewers
class _ReplySocket:
    """Stands in for the server's zmq reply socket: keeps the last reply."""

    def __init__(self) -> None:
        self.reply: bytes = b""

    def send(self, data: bytes) -> None:
        self.reply = data


class OfflineWindow:
    """A meshcat window with no server: meshcat's scene tree and HTML writer, in process.

    It is passed as ``window`` to :class:`meshcat.Visualizer`. Each command is handed, in
    the server's wire format, to the request handler of meshcat's own server
    (``meshcat.servers.zmqserver.ZMQWebSocketBridge.handle_zmq``) running on an instance
    that has no socket, so the recorded scene and :meth:`get_scene` (hence
    ``Visualizer.static_html``) are exactly what a running ``meshcat-server`` would give.
    Nothing is listened on or connected to.

    Attributes
    ----------
    command_counts : dict of str to int
        How many commands of each type (``"set_object"``, ``"set_transform"``, ...) were sent.
    """

    web_url: str | None = None
    zmq_url: str | None = None
    server_proc: Any = None

    def __init__(self) -> None:
        # An instance without __init__: no port is bound, no io loop is used. The
        # handler only touches ``tree``, ``websocket_pool`` and ``zmq_socket``.
        bridge = object.__new__(ZMQWebSocketBridge)
        bridge.tree = SceneTree()
        bridge.websocket_pool = set()
        bridge.zmq_socket = _ReplySocket()
        self._bridge = bridge
        self.command_counts: dict[str, int] = {}

    def _request(self, frames: list[bytes]) -> bytes:
        self._bridge.handle_zmq(frames)
        reply = self._bridge.zmq_socket.reply
        if reply.startswith(b"error"):
            raise MMPinError(f"meshcat rejected the command: {reply.decode('utf-8', 'replace')}")
        return reply

    def send(self, command: Any) -> None:
        """Record one meshcat command (same encoding as ``meshcat.visualizer.ViewerWindow.send``)."""
        data = command.lower()
        kind = data["type"]
        self._request([kind.encode("utf-8"), data["path"].encode("utf-8"), umsgpack.packb(data)])
        self.command_counts[kind] = self.command_counts.get(kind, 0) + 1

    def get_scene(self) -> str:
        """The whole scene as meshcat's self-contained static HTML page."""
        return self._request([b"get_scene"]).decode("utf-8")

    def scene(self) -> dict[str, dict[str, Any]]:
        """The recorded scene tree, decoded: meshcat path to that node's last commands.

        Returns
        -------
        dict of str to dict
            ``"/meshcat/mm_pin/..."`` to ``{"object": ..., "transform": ..., "properties":
            [...], "animation": ...}``, each the decoded command (a dict) or None / [].
            The root node (path ``""``) holds the animation.
        """

        def decode(data: bytes | None) -> Any:
            return None if data is None else umsgpack.unpackb(data)

        out: dict[str, dict[str, Any]] = {}

        def visit(node: Any, path: str) -> None:
            out[path] = {
                "object": decode(node.object),
                "transform": decode(node.transform),
                "properties": [decode(p) for p in node.properties],
                "animation": decode(node.animation),
            }
            for name, child in node.items():
                visit(child, f"{path}/{name}")

        visit(self._bridge.tree, "")
        return out

    def get_image(self) -> Any:
        raise MMPinError("an offline meshcat viewer renders nothing; export_html() and open the file in a browser")

    def open(self) -> OfflineWindow:
        raise MMPinError("an offline meshcat viewer has no web page to open; use export_html() instead")

    def wait(self) -> str:
        raise MMPinError("an offline meshcat viewer never gets a browser connection")

    def close(self) -> None:
        """Nothing to release."""


#: Largest number of animation frames a replay may have (memory and HTML size).
MAX_FRAMES = 20000


#: Longest wait in [s] for a new meshcat server to print its URLs (it imports mm_pin first).
SERVER_START_TIMEOUT = 60.0
#: Servers started by :func:`create_viewer` and not yet stopped; killed at interpreter exit.
_SERVERS: set[subprocess.Popen[bytes]] = set()


def _stop_server(proc: subprocess.Popen[bytes]) -> None:
    """Kill a server process started by :func:`_start_server` and release its pipes."""
    _SERVERS.discard(proc)
    if proc.poll() is None:
        proc.kill()
        proc.wait(timeout=10)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()


@atexit.register
def _stop_servers_at_exit() -> None:
    for proc in list(_SERVERS):
        with contextlib.suppress(OSError, subprocess.TimeoutExpired):
            _stop_server(proc)


def _start_server(host: str) -> tuple[subprocess.Popen[bytes], str, str]:
    """Start ``python -m mm_pin.viz.server --web-host host``; return (process, zmq_url, web_url).

    The same handshake as meshcat's ``start_zmq_server_as_subprocess``: the server prints
    ``zmq_url=...`` and ``web_url=...``. It runs in its own session (a Ctrl-C in the
    terminal reaches this process only, which stops it) and exits by itself if this
    process dies without stopping it.

    Raises
    ------
    ViewerServerError
        The server exited, or printed no URLs within ``SERVER_START_TIMEOUT``.
    """
    package_root = Path(__file__).resolve().parents[2]  # the folder holding mm_pin/
    args = [sys.executable, "-u", "-m", "mm_pin.viz.server", "--web-host", host, "--parent-pid", str(os.getpid())]
    with tempfile.TemporaryFile() as stderr:  # a file, not a pipe: nothing to drain while serving
        # cwd: ``-m`` puts the working folder first on sys.path; this one imports the same mm_pin.
        proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=stderr, cwd=package_root, start_new_session=True)
        _SERVERS.add(proc)
        stdout = cast(IO[bytes], proc.stdout)  # a pipe: Popen(stdout=PIPE)
        lines: dict[str, str] = {}

        def read_handshake() -> None:
            for raw in iter(stdout.readline, b""):
                key, _, value = raw.decode("utf-8", "replace").strip().partition("=")
                if key in ("zmq_url", "web_url"):
                    lines[key] = value
                if len(lines) == 2:
                    return

        reader = threading.Thread(target=read_handshake, name="meshcat-server-handshake", daemon=True)
        reader.start()
        reader.join(SERVER_START_TIMEOUT)
        if len(lines) == 2:
            stdout.close()  # the server sends later output to its stderr
            return proc, lines["zmq_url"], lines["web_url"]
        timed_out = reader.is_alive()  # else the server closed its stdout: it exited
        if timed_out:
            proc.kill()
        proc.wait(timeout=10)
        reader.join(5.0)  # at end of file now
        _stop_server(proc)
        stderr.seek(0)
        # The server's last error line: its own one-line message, or a traceback's last line.
        errors = [line.strip() for line in stderr.read().decode("utf-8", "replace").splitlines() if line.strip()]
    what = (
        f"printed no URLs within {SERVER_START_TIMEOUT:g} s"
        if timed_out
        else f"exited with code {proc.returncode} before printing its URLs"
    )
    reason = errors[-1] if errors else "no error output"
    raise ViewerServerError(f"the meshcat server (python -m mm_pin.viz.server --web-host {host}) {what}: {reason}")


def create_viewer(zmq_url: str | None = None, *, offline: bool = False, host: str = "127.0.0.1") -> meshcat.Visualizer:
    """Make a meshcat viewer; never opens a browser.

    Parameters
    ----------
    zmq_url : str, optional
        Address of a running ``meshcat-server`` (``"tcp://127.0.0.1:6000"``). Without it
        (and without ``offline``) a meshcat server is started as a subprocess
        (``python -m mm_pin.viz.server``, meshcat's own server bound to one address):
        its web page listens on ``host`` only and its zmq command socket on 127.0.0.1
        only. Stop it with :func:`shutdown_viewer`; it is also stopped when this
        interpreter exits.
    offline : bool, optional
        Make an in-process viewer with no server (:class:`OfflineWindow`): for exports
        and tests. Cannot be combined with ``zmq_url``.
    host : str, optional
        Address the started server's web page listens on: an IP address or
        ``"localhost"``. The default 127.0.0.1 serves this machine only; any other
        address (``"0.0.0.0"`` for every interface) is an explicit opt-in to serve the
        page to other machines, and the viewer's :meth:`~meshcat.Visualizer.url` names
        it. Ignored for ``zmq_url`` and ``offline`` viewers.

    Raises
    ------
    InvalidInputError
        ``zmq_url`` with ``offline``, ``zmq_url`` not a string, or ``host`` neither an IP
        address nor ``"localhost"``.
    ViewerServerError
        The server subprocess could not start (its error output is in the message).
    """
    host = check_host(host)
    if offline:
        if zmq_url is not None:
            raise InvalidInputError(f"zmq_url = {zmq_url!r} given with offline=True; an offline viewer has no server")
        return meshcat.Visualizer(window=OfflineWindow())
    if zmq_url is not None:
        if not isinstance(zmq_url, str):
            raise InvalidInputError(f"zmq_url must be a string such as 'tcp://127.0.0.1:6000', got {zmq_url!r}")
        return meshcat.Visualizer(zmq_url=zmq_url)
    proc, server_zmq_url, _ = _start_server(host)
    try:
        # meshcat's ViewerWindow connecting to a running server (it asks it for web_url).
        viewer = meshcat.Visualizer(zmq_url=server_zmq_url)
    except BaseException:
        _stop_server(proc)
        raise
    viewer.window.server_proc = proc  # meshcat's own attribute: what shutdown_viewer() stops
    return viewer


def is_offline(viewer: meshcat.Visualizer) -> bool:
    """True for a viewer made with ``create_viewer(offline=True)`` (no server, no browser)."""
    return isinstance(getattr(viewer, "window", None), OfflineWindow)


def shutdown_viewer(viewer: meshcat.Visualizer) -> None:
    """Stop the meshcat server that :func:`create_viewer` started for ``viewer``, if any.

    A viewer connected to an external server (``zmq_url``) only closes its socket; an
    offline viewer has nothing to release.
    """
    window = getattr(viewer, "window", None)
    if window is None or isinstance(window, OfflineWindow):
        return
    socket = getattr(window, "zmq_socket", None)
    if socket is not None:
        socket.close(linger=0)
    proc = getattr(window, "server_proc", None)
    if proc is not None:
        _stop_server(proc)


def _check_viewer(viewer: Any) -> meshcat.Visualizer:
    if not isinstance(viewer, meshcat.Visualizer):
        raise InvalidInputError(
            f"viewer must be a meshcat.Visualizer (see create_viewer()), got {type(viewer).__name__}"
        )
    return viewer


def _translation(xyz: ArrayLike) -> FloatArray:
    return np.asarray(mtf.translation_matrix(np.asarray(xyz, dtype=float)), dtype=float)


# ---------------------------------------------------------------------------- one robot
class RobotVisual:
    """One robot's visual geometry in a meshcat viewer, through Pinocchio's MeshcatVisualizer.

    The visual geometry is read from the robot's URDF text
    (``pin.buildGeomFromUrdfString(robot.model, urdf_xml, VISUAL)``, i.e. against the
    model built with the planar root joint) and loaded by
    :meth:`MeshcatVisualizer.loadViewerModel` under ``prefix``: geometry object ``name``
    is the meshcat node ``<prefix>/visuals/<name>``.

    Mesh visuals are resolved against the folder of the robot's URDF file
    (``Path(robot.source).parent``, for a robot made by
    :meth:`MobileManipulator.from_urdf`), and checked to exist, before Pinocchio reads
    them (see :func:`_resolve_mesh`):

    * a relative ``filename="meshes/arm.stl"`` (or ``file://meshes/arm.stl``) is
      ``<URDF folder>/meshes/arm.stl``; an absolute one is used as written;
    * ``package://NAME/REST`` is ``<URDF folder>/NAME/REST``, else ``<P>/NAME/REST`` for
      the nearest folder ``<P>/NAME`` holding the URDF (the ROS layout
      ``NAME/urdf/robot.urdf`` next to ``NAME/meshes/``), else ``<D>/NAME/REST`` for each
      folder D of ``ROS_PACKAGE_PATH`` (Pinocchio's own rule).

    Parameters
    ----------
    robot : MobileManipulator
        The robot to draw.
    viewer : meshcat.Visualizer
        Where to draw it (see :func:`create_viewer`).
    prefix : str, optional
        Meshcat path of this robot below the viewer's root (``"mm_pin/robot"``).
    opacity : float, optional
        In (0, 1]; below 1 every geometry object is drawn semi-transparent (a "ghost").
    color : sequence of float, optional
        RGB (or RGBA) in [0, 1] replacing every URDF material colour.

    Raises
    ------
    URDFError
        A visual mesh does not exist where it was looked for, is relative while the robot
        has no URDF file (built from text, e.g. replayed from a run file), or Pinocchio,
        coal or meshcat cannot load a visual; one sentence naming the link, the filename
        as written and the remedy.

    Attributes
    ----------
    visualizer : pinocchio.visualize.MeshcatVisualizer
        The Pinocchio visualizer (its ``model``, ``data``, ``visual_model``, ``visual_data``).
    geometry_names : tuple of str
        Names of the visual geometry objects (``"tip_0"`` is the tip's sphere).
    """

    def __init__(
        self,
        robot: MobileManipulator,
        viewer: meshcat.Visualizer,
        prefix: str = f"{DEFAULT_ROOT}/robot",
        *,
        opacity: float = 1.0,
        color: Sequence[float] | None = None,
    ) -> None:
        if not isinstance(robot, MobileManipulator):
            raise InvalidInputError(f"robot must be a MobileManipulator, got {type(robot).__name__}")
        self.robot = robot
        self.viewer = _check_viewer(viewer)
        self.prefix = _check_prefix(prefix)
        opacity = float(opacity)
        if not (0.0 < opacity <= 1.0):
            raise InvalidInputError(f"opacity = {opacity!r}, expected a number in (0, 1]")
        rgb = None
        if color is not None:
            rgb = np.asarray(color, dtype=float)
            if rgb.shape not in ((3,), (4,)) or not np.all((rgb >= 0) & (rgb <= 1)):
                raise InvalidInputError(f"color = {color!r}, expected 3 or 4 numbers in [0, 1]")
        urdf_xml = _visual_urdf(robot)  # mesh filenames resolved and checked
        try:
            visual_model = pin.buildGeomFromUrdfString(robot.model, urdf_xml, pin.GeometryType.VISUAL)
        except (ValueError, RuntimeError) as exc:  # Pinocchio's and coal's (hpp-fcl's) errors
            reason = one_line(exc).split(" message: ", 1)[-1]  # coal's: "From file: ... message: <reason>"
            raise URDFError(f"{robot.source}: Pinocchio cannot load the visual geometry: {reason}") from exc
        for obj in visual_model.geometryObjects:
            rgba = np.array(obj.meshColor, dtype=float)
            if rgb is not None:
                rgba[: rgb.size] = rgb
            rgba[3] *= opacity
            obj.meshColor = rgba
        self.visual_model = visual_model
        self.visualizer = MeshcatVisualizer(robot.model, None, visual_model)
        self.visualizer.initViewer(viewer=self.viewer, open=False, loadModel=False)
        _load_viewer_model(self.visualizer, self.prefix, robot.source)
        self.geometry_names: tuple[str, ...] = tuple(o.name for o in visual_model.geometryObjects)
        model = robot.model
        self._fid_F = model.getFrameId(_FRAME_F)
        self._fid_E = model.getFrameId(_FRAME_E)

    def node_path(self, geometry_name: str) -> str:
        """Meshcat path (below the viewer's root) of a visual geometry object."""
        if geometry_name not in self.geometry_names:
            raise InvalidInputError(
                f"no visual geometry named {geometry_name!r}; names are {list(self.geometry_names)}"
            )
        return f"{self.prefix}/visuals/{geometry_name}"

    def _kinematics(self, q: ArrayLike) -> None:
        viz = self.visualizer
        pin.forwardKinematics(viz.model, viz.data, self.robot.q_to_pinocchio(q))
        pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)

    def placements(self, q: ArrayLike) -> dict[str, FloatArray]:
        """World transforms of the visual geometry objects at configuration ``q``.

        Parameters
        ----------
        q : array_like, shape (7,)
            Physical configuration (x, y, phi, theta_L, theta_R, theta_1, theta_2) in [m]
            and [rad].

        Returns
        -------
        dict of str to ndarray, shape (4, 4)
            Geometry name to the homogeneous transform MeshcatVisualizer sets on its node
            (``oMg`` from ``pin.updateGeometryPlacements`` times the mesh scale), in [m].
        """
        self._kinematics(q)
        gmodel, gdata = self.visualizer.visual_model, self.visualizer.visual_data
        return {
            obj.name: applyScalingOnHomegeneousTransform(gdata.oMg[i].homogeneous, obj.meshScale)
            for i, obj in enumerate(gmodel.geometryObjects)
        }

    def display(self, q: ArrayLike) -> None:
        """Place the robot at configuration ``q`` (7,) now (``MeshcatVisualizer.display``)."""
        self.visualizer.display(self.robot.q_to_pinocchio(q))

    def write_frame(self, frame: meshcat.animation.AnimationFrameVisualizer, q: ArrayLike) -> None:
        """Record the pose at configuration ``q`` (7,) into one frame of a meshcat Animation.

        ``frame`` is ``animation.at_frame(viewer, k)``; each geometry node gets the same
        transform :meth:`MeshcatVisualizer.display` would set.
        """
        for name, T in self.placements(q).items():
            node = frame[self.node_path(name)]
            scale = np.linalg.norm(T[:3, :3], axis=0)
            if np.allclose(scale, 1.0):
                node.set_transform(T)
            else:  # a scaled mesh: a rigid transform plus a scale track
                R = T.copy()
                R[:3, :3] /= scale
                node.set_transform(R)
                node.set_property("scale", "vector3", scale.tolist())

    def frame_heights(self) -> tuple[float, float]:
        """Heights z in [m] of F and of the tip E above base_link's origin (constant: planar base)."""
        viz = self.visualizer
        pin.forwardKinematics(viz.model, viz.data, pin.neutral(viz.model))
        zF = pin.updateFramePlacement(viz.model, viz.data, self._fid_F).translation[2]
        zE = pin.updateFramePlacement(viz.model, viz.data, self._fid_E).translation[2]
        return float(zF), float(zE)

    def set_visible(self, visible: bool) -> None:
        """Show or hide this robot."""
        self.visualizer.displayVisuals(bool(visible))


#: What to do when a relative mesh has no URDF folder to be resolved against.
_NO_FOLDER_REMEDY = "pass --urdf PATH of the URDF next to its meshes (MobileManipulator.from_urdf(path) in Python)"


def _urdf_folder(robot: MobileManipulator) -> Path | None:
    """The folder of the robot's URDF file, or None for a robot built from text."""
    source = Path(robot.source)
    return source.resolve().parent if source.is_file() else None


def _resolve_mesh(filename: str, folder: Path | None) -> tuple[Path | None, list[Path]]:
    """Where a URDF mesh ``filename`` is: (the existing file or None, the places looked at).

    Relative names (and ``file://`` ones) are taken in ``folder``; ``package://NAME/REST``
    in ``folder``, then in the parent of the nearest folder named NAME holding ``folder``,
    then in each folder of ``ROS_PACKAGE_PATH`` (see :class:`RobotVisual`).

    Raises
    ------
    URDFError
        ``filename`` has a scheme other than ``package://``, ``model://`` or ``file://``.
    """
    scheme, sep, rest = filename.partition("://")
    candidates: list[Path] = []
    if not sep:
        rest = filename
    elif scheme == "file":
        pass
    elif scheme in ("package", "model"):
        package = rest.split("/", 1)[0]
        if folder is not None:
            candidates.append(folder / rest)
            candidates += [p.parent / rest for p in (folder, *folder.parents) if p.name == package]
        ros_paths = os.environ.get("ROS_PACKAGE_PATH", "")
        candidates += [Path(d) / rest for d in ros_paths.split(os.pathsep) if d]
        rest = ""
    else:
        raise URDFError(
            f"mesh filename {filename!r} has the scheme {scheme!r}, expected a path, package://, model:// or file://"
        )
    if rest:
        path = Path(rest)
        if path.is_absolute():
            candidates.append(path)
        elif folder is not None:
            candidates.append(folder / path)
    looked = list(dict.fromkeys(c.resolve() for c in candidates))
    return next((c for c in looked if c.is_file()), None), looked


def _visual_urdf(robot: MobileManipulator) -> str:
    """The robot's URDF text with every visual mesh filename replaced by its absolute path.

    Pinocchio is given absolute paths only, so that what it loads is the file checked
    here; the text is returned unchanged when it has no mesh to resolve.

    Raises
    ------
    URDFError
        A visual mesh is missing (naming the link, the filename as written, the places
        looked at and the remedy).
    """
    source = robot.source
    try:
        root = ET.fromstring(robot.urdf_xml)
    except ET.ParseError as exc:
        raise URDFError(f"{source}: the URDF text does not parse as XML ({exc})") from exc
    folder = _urdf_folder(robot)
    changed = False
    for link in root.iter("link"):
        name = link.get("name", "?")
        for mesh in link.findall("visual/geometry/mesh"):
            written = mesh.get("filename", "")
            if not written.strip():
                raise URDFError(
                    f"{source}: link {name!r} has a visual <mesh> without a filename; give the mesh file's path"
                )
            if folder is None:
                # Text with no file behind it (a replayed run's stored robot, a string): it names no file
                # to read, or a crafted result file could have the viewer read any local path into its page.
                raise URDFError(
                    f"{source}: link {name!r}: visual mesh {written!r} is not read for a robot built from URDF "
                    f"text, which has no file folder (a run's stored robot may come from anyone); "
                    f"{_NO_FOLDER_REMEDY}"
                )
            try:
                found, looked = _resolve_mesh(written, folder)
            except URDFError as exc:
                raise URDFError(f"{source}: link {name!r}: {exc}") from exc
            if found is not None:
                mesh.set("filename", str(found))
                changed = changed or str(found) != written
                continue
            where = f"looked for {', '.join(map(str, looked))}" if looked else "nowhere to look for it"
            raise URDFError(
                f"{source}: link {name!r}: visual mesh {written!r} not found ({where}); put the mesh file there or "
                "correct its filename in the URDF"
            )
    return ET.tostring(root, encoding="unicode") if changed else robot.urdf_xml


def _load_viewer_model(visualizer: MeshcatVisualizer, prefix: str, source: str) -> None:
    """``visualizer.loadViewerModel(rootNodeName=prefix)``, its load failures raised as URDFError.

    Pinocchio's MeshcatVisualizer reports a geometry object it fails to load (an
    unreadable mesh file) as a UserWarning and draws nothing for it; that warning is
    turned into an error here, every other warning is passed on.

    Raises
    ------
    URDFError
        A visual geometry object could not be loaded into the viewer.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            visualizer.loadViewerModel(rootNodeName=prefix)
        except (ValueError, RuntimeError, OSError) as exc:
            raise URDFError(f"{source}: the visual geometry cannot be loaded into meshcat: {one_line(exc)}") from exc
    for warning in caught:
        message = str(warning.message)
        if message.startswith("Error while loading geometry object"):
            raise URDFError(f"{source}: the visual geometry cannot be loaded into meshcat: {' '.join(message.split())}")
    for warning in caught:
        warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)


def _check_prefix(prefix: Any) -> str:
    if not isinstance(prefix, str) or not prefix.strip("/"):
        raise InvalidInputError(f"prefix must be a non-empty meshcat path such as 'mm_pin/robot', got {prefix!r}")
    return prefix.strip("/")


def _line(points: FloatArray, color: int, width: float) -> mg.Line:
    """A meshcat polyline through ``points`` (n, 3) in [m]."""
    geometry = mg.PointsGeometry(np.ascontiguousarray(points.T, dtype=np.float32))
    return mg.Line(geometry, mg.LineBasicMaterial(color=int(color), linewidth=float(width)))


# ---------------------------------------------------------------------------- replay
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


def _as_path(value: ArrayLike | None, name: str) -> FloatArray | None:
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


def _decimate(n: int, max_points: int) -> IntArray:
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
    ref_F = _as_path(reference_F, "reference_F")
    ref_E = _as_path(reference_tip, "reference_tip")
    root = _check_prefix(root)
    vis = create_viewer(zmq_url) if viewer is None else _check_viewer(viewer)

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
        scene = RobotVisual(bot, vis, f"{root}/{name}", opacity=opacity)
        scene.display(run.q[samples[i][0]])
        scenes.append(scene)
        keep = _decimate(len(run), opts.max_trace_points)
        trace_F = np.array([bot.point_F(q) for q in run.q[keep]])
        trace_E = np.array([bot.tip(q) for q in run.q[keep]])
        xy_all += [trace_F, trace_E]
        if opts.draw_traces:
            zF, zE = scene.frame_heights()
            color_F, color_E = _TRACE_COLORS[i % len(_TRACE_COLORS)]
            for label, xy, z, color in (("F", trace_F, zF, color_F), ("tip", trace_E, zE, color_E)):
                points = np.column_stack([xy, np.full(len(xy), z)])
                if len(points) == 1:
                    points = np.vstack([points, points])
                vis[f"{root}/{name}/traces/{label}"].set_object(_line(points, color, opts.line_width))

    if ref_F is not None or ref_E is not None:
        zF, zE = scenes[0].frame_heights()
        for label, ref, z, color in (
            ("F", ref_F, zF, opts.reference_colors[0]),
            ("tip", ref_E, zE, opts.reference_colors[1]),
        ):
            if ref is None:
                continue
            ref = ref[_decimate(len(ref), opts.max_trace_points)]
            xy_all.append(ref)
            points = np.column_stack([ref, np.full(len(ref), z)])
            vis[f"{root}/reference/{label}"].set_object(_line(points, color, opts.line_width))

    xy = np.vstack(xy_all)
    _frame_scene(vis, root, xy, ground_z=-min(bot.geometry.r for bot in robots), opts=opts)

    animation = meshcat.animation.Animation(default_framerate=opts.fps)
    for k in range(n_frames):
        frame = animation.at_frame(vis, k)
        for scene, run, idx in zip(scenes, runs, samples, strict=True):
            scene.write_frame(frame, run.q[idx[k]])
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


#: Most ground-grid lines along each axis of a replay.
MAX_GRID_LINES = 400


def _frame_scene(vis: meshcat.Visualizer, root: str, xy: FloatArray, ground_z: float, opts: ReplayOptions) -> None:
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
    vis = create_viewer(offline=True) if viewer is None else _check_viewer(viewer)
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


# ---------------------------------------------------------------------------- live view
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
        self.viewer = create_viewer(zmq_url) if viewer is None else _check_viewer(viewer)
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
            ("F", self._trace_F, self._heights[0], _TRACE_COLORS[0][0]),
            ("tip", self._trace_E, self._heights[1], _TRACE_COLORS[0][1]),
        ):
            xy = np.asarray(trace)
            points = np.column_stack([xy, np.full(len(xy), z)])
            self.viewer[f"{self.scene.prefix}/traces/{label}"].set_object(_line(points, color, 2.0))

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
        ref_F = _as_path(reference_F, "reference_F")
        ref_E = _as_path(reference_tip, "reference_tip")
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
                ref = ref[_decimate(len(ref), opts.max_trace_points)]
                points = np.column_stack([ref, np.full(len(ref), z)])
                self.viewer[f"{root}/reference/{label}"].set_object(_line(points, color, opts.line_width))
        _frame_scene(self.viewer, root, np.vstack(paths), ground_z=-self.robot.geometry.r, opts=opts)
