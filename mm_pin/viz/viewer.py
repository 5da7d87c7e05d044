"""Meshcat viewers: an in-process offline window, or a viewer on meshcat's server.

A viewer is a :class:`meshcat.Visualizer`. :func:`create_viewer` makes one of two kinds:

* ``offline=True``: an in-process viewer with no server and no socket
  (:class:`OfflineWindow`). It keeps meshcat's own scene tree and writes meshcat's own
  static HTML; it is what :func:`mm_pin.viz.replays.export_html` uses by default, and
  what tests use.
* otherwise a viewer on meshcat's zmq server, already running at ``zmq_url`` or started
  as a subprocess (``zmq_url=None``: meshcat's own server run by
  :mod:`mm_pin.viz.server`, its web page on 127.0.0.1 unless ``host`` says otherwise,
  its command socket on 127.0.0.1 always); open its :meth:`~meshcat.Visualizer.url` in a
  browser yourself.

:func:`is_offline` tells the two apart and :func:`shutdown_viewer` stops a server that
:func:`create_viewer` started (every one left is stopped when the interpreter exits).

Nothing in this module opens a browser.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import subprocess
import sys
import tempfile
import threading
import warnings
from pathlib import Path
from typing import IO, Any, cast

from mm_pin.errors import InvalidInputError, MMPinError, ViewerServerError
from mm_pin.viz.server import check_host

with warnings.catch_warnings():
    # meshcat's visualizer module imports its server, which imports the deprecated
    # zmq.eventloop.ioloop: silence that one import-time warning.
    warnings.filterwarnings("ignore", message="zmq.eventloop.ioloop is deprecated", category=DeprecationWarning)
    import meshcat
    import umsgpack  # meshcat's wire format (a meshcat dependency)
    from meshcat.servers.tree import SceneTree
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

__all__ = [
    "OfflineWindow",
    "ViewerServerError",
    "create_viewer",
    "is_offline",
    "shutdown_viewer",
]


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


def check_viewer(viewer: Any) -> meshcat.Visualizer:
    """``viewer``, refused in a sentence unless it is a meshcat.Visualizer."""
    if not isinstance(viewer, meshcat.Visualizer):
        raise InvalidInputError(
            f"viewer must be a meshcat.Visualizer (see create_viewer()), got {type(viewer).__name__}"
        )
    return viewer
