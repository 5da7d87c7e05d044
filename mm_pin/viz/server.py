"""meshcat's server with its web page on one chosen address, loopback by default.

meshcat-python's launcher (``python -m meshcat.servers.zmqserver``) calls
``app.listen(port)`` with no address, so tornado serves the page on every interface
(``0.0.0.0`` and ``[::]``) although it prints ``http://127.0.0.1:7000/static/``. This
module runs meshcat's own :class:`~meshcat.servers.zmqserver.ZMQWebSocketBridge`
(same scene tree, same request handler, same web page) with two changes only:

* the web server (page and websocket) listens on ``--web-host`` only, 127.0.0.1 unless
  another address is given explicitly, and the printed ``web_url`` names that address;
* the zmq command socket always listens on 127.0.0.1: it accepts drawing commands from
  anyone who can reach it, so it is never put on the opt-in address.

Run it as ``python -m mm_pin.viz.server [--web-host HOST]``; like meshcat's launcher it
prints ``zmq_url=tcp://127.0.0.1:PORT`` and ``web_url=http://HOST:PORT/static/`` on two
lines, then serves until interrupted. :func:`mm_pin.viz.viewer.create_viewer` starts it
as a subprocess and reads those two lines.
"""

from __future__ import annotations

import argparse
import contextlib
import ipaddress
import os
import sys
import warnings
from collections.abc import Sequence
from typing import Any

from mm_pin.errors import InvalidInputError

with warnings.catch_warnings():
    # meshcat's server module imports the deprecated zmq.eventloop.ioloop.
    warnings.filterwarnings("ignore", message="zmq.eventloop.ioloop is deprecated", category=DeprecationWarning)
    import tornado.ioloop
    import tornado.netutil
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

__all__ = ["ZMQ_HOST", "LoopbackBridge", "check_host", "main", "url_host"]

#: Address of the zmq command socket, whatever the web host.
ZMQ_HOST = "127.0.0.1"
#: How often, in [ms], a server started with ``--parent-pid`` checks that its parent lives.
PARENT_CHECK_MS = 1000


def check_host(host: Any) -> str:
    """Validate a web host: an IPv4 or IPv6 address, or ``"localhost"``.

    Parameters
    ----------
    host : str
        ``"127.0.0.1"`` (loopback, the default everywhere), ``"::1"``, ``"localhost"``,
        or an address of this machine, ``"0.0.0.0"`` / ``"::"`` for every interface.

    Returns
    -------
    str
        ``host`` unchanged.

    Raises
    ------
    InvalidInputError
        ``host`` is not a string, or neither an IP address nor ``"localhost"``.
    """
    if isinstance(host, str):
        if host == "localhost":
            return host
        try:
            ipaddress.ip_address(host)
        except ValueError:
            pass
        else:
            return host
    raise InvalidInputError(
        f"host = {host!r}, expected an IP address such as '127.0.0.1' (loopback, the default), '::1', "
        "'0.0.0.0' (every interface) or 'localhost'"
    )


def url_host(host: str) -> str:
    """``host`` as written in a URL: IPv6 addresses in brackets (``[::1]``)."""
    return f"[{host}]" if ":" in host else host


class _ListenOn:
    """A tornado application whose :meth:`listen` binds one address.

    meshcat's bridge only calls ``app.listen(port, **ssl_options)``; every other
    attribute is the wrapped :class:`tornado.web.Application`'s.
    """

    def __init__(self, app: Any, address: str) -> None:
        self._app = app
        self._address = address

    def listen(self, port: int, **kwargs: Any) -> Any:
        return self._app.listen(port, address=self._address, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._app, name)


class LoopbackBridge(ZMQWebSocketBridge):
    """meshcat's zmq-to-websocket bridge with its web server on ``web_host`` only.

    Parameters
    ----------
    web_host : str, optional
        Address the page and its websocket listen on (see :func:`check_host`). The zmq
        command socket is on :data:`ZMQ_HOST` (127.0.0.1) regardless.

    Attributes
    ----------
    zmq_url : str
        ``tcp://127.0.0.1:PORT``, the command socket (first free port from 6000).
    web_url : str
        ``http://WEB_HOST:PORT/static/``, the page (first free port from 7000).
    """

    def __init__(self, web_host: str = ZMQ_HOST) -> None:
        self.web_host = check_host(web_host)
        super().__init__(zmq_url=None, host=ZMQ_HOST)
        self.web_url = f"http://{url_host(self.web_host)}:{self.fileserver_port}/static/"

    def make_app(self) -> _ListenOn:
        """meshcat's application (``ZMQWebSocketBridge.make_app``), listening on ``web_host``."""
        return _ListenOn(super().make_app(), self.web_host)


def _host_arg(text: str) -> str:
    try:
        return check_host(text)
    except InvalidInputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def _check_bindable(host: str) -> None:
    """Raise OSError now if ``host`` is no address of this machine.

    meshcat's port search takes any OSError for a busy port and tries the next 1000.
    """
    for sock in tornado.netutil.bind_sockets(0, address=host):
        sock.close()


def _stop_when_orphaned(bridge: LoopbackBridge, parent_pid: int) -> None:
    """Stop serving once the process ``parent_pid`` is no longer this one's parent."""

    def check() -> None:
        if os.getppid() != parent_pid:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(check, PARENT_CHECK_MS).start()


def main(argv: Sequence[str] | None = None) -> int:
    """Start the server, print its two URL lines, serve until interrupted; return the exit code."""
    parser = argparse.ArgumentParser(
        prog="python -m mm_pin.viz.server",
        description="meshcat's server with its web page on one address (127.0.0.1 unless told otherwise) and its "
        "zmq command socket on 127.0.0.1.",
    )
    parser.add_argument(
        "--web-host",
        type=_host_arg,
        default=ZMQ_HOST,
        help="address the web page listens on (default 127.0.0.1); another address is an explicit opt-in to serve "
        "the page to other machines",
    )
    parser.add_argument(
        "--parent-pid", type=int, default=None, help="exit once this process is no longer the parent (orphaned)"
    )
    args = parser.parse_args(argv)
    try:
        _check_bindable(args.web_host)
        bridge = LoopbackBridge(args.web_host)
    except Exception as exc:  # meshcat raises bare Exception when no port is free
        print(f"cannot start the meshcat server on {args.web_host}: {exc}", file=sys.stderr, flush=True)
        return 1
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}", flush=True)
    # The two lines above are the handshake; later output (meshcat prints a few notices)
    # goes to stderr, so that the launcher can close its end of the stdout pipe.
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    if args.parent_pid is not None:
        _stop_when_orphaned(bridge, args.parent_pid)
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
