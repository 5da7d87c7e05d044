"""The meshcat server started by create_viewer() listens on loopback only.

The listening TCP sockets of the server process are read from the kernel
(``/proc/net/tcp``, ``/proc/net/tcp6``, matched by inode to ``/proc/<pid>/fd``), not
from what the server prints, so these tests run on Linux only.
"""

from __future__ import annotations

import ipaddress
import os
import socket
import struct
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from mm_pin.errors import InvalidInputError
from mm_pin.viz import viewer as vz

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux") or not Path("/proc/net/tcp").exists(),
    reason="listening sockets are read from Linux's /proc/net/tcp and /proc/<pid>/fd",
)

_TCP_LISTEN = "0A"


def _address(hex_address: str) -> str:
    """An address of /proc/net/tcp{,6}: 32-bit words in host byte order, in hex."""
    words = [int(hex_address[i : i + 8], 16) for i in range(0, len(hex_address), 8)]
    raw = struct.pack(f"={len(words)}I", *words)
    return socket.inet_ntop(socket.AF_INET if len(raw) == 4 else socket.AF_INET6, raw)


def listening_sockets(pid: int) -> set[tuple[str, int]]:
    """(address, port) of every listening TCP socket that process ``pid`` holds."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:  # closed meanwhile
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:[") : -1])
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not Path(table).exists():
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state == _TCP_LISTEN and inode in inodes:
                hex_address, hex_port = local.split(":")
                found.add((_address(hex_address), int(hex_port, 16)))
    return found


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie waiting for its new parent does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


def port_of(url: str) -> int:
    return int(url.rsplit(":", 1)[1].split("/", 1)[0])


@pytest.fixture
def viewer() -> Iterator[vz.meshcat.Visualizer]:
    vis = vz.create_viewer()
    yield vis
    vz.shutdown_viewer(vis)


def test_server_listens_on_loopback_only(viewer: vz.meshcat.Visualizer) -> None:
    proc = viewer.window.server_proc
    sockets = listening_sockets(proc.pid)
    # Its two sockets, the ones it announced: the zmq command socket and the web page.
    assert {port for _, port in sockets} == {port_of(viewer.window.zmq_url), port_of(viewer.url())}, sockets
    for address, port in sockets:
        assert ipaddress.ip_address(address).is_loopback, f"the server listens on {address}:{port}"
    assert viewer.url().startswith("http://127.0.0.1:")
    with urllib.request.urlopen(viewer.url(), timeout=10) as page:  # served where announced
        assert page.status == 200 and b"MeshCat" in page.read()

    vz.shutdown_viewer(viewer)
    assert proc.poll() is not None
    assert not alive(proc.pid)


def test_web_host_is_honoured_and_zmq_stays_on_127_0_0_1() -> None:
    """``host`` moves the page only; ::1 is used so that nothing is exposed to the network."""
    try:
        with socket.socket(socket.AF_INET6) as probe:
            probe.bind(("::1", 0))
    except OSError as exc:
        pytest.skip(f"no IPv6 loopback here: {exc}")
    vis = vz.create_viewer(host="::1")
    try:
        assert vis.url().startswith("http://[::1]:")
        sockets = listening_sockets(vis.window.server_proc.pid)
        assert sockets == {("127.0.0.1", port_of(vis.window.zmq_url)), ("::1", port_of(vis.url()))}
    finally:
        vz.shutdown_viewer(vis)


@pytest.mark.parametrize(
    "host",
    ["not an address", "", "example.org", "127.0.0.1:7000", None, 127],
)
def test_bad_host_is_refused(host: object) -> None:
    with pytest.raises(InvalidInputError, match=r"host = .*, expected an IP address"):
        vz.create_viewer(host=host)  # type: ignore[arg-type]


def test_server_that_cannot_start_is_a_package_error() -> None:
    """192.0.2.1 (TEST-NET-1) is no address of this machine: the server exits at once."""
    with pytest.raises(
        vz.ViewerServerError, match=r"exited with code 1 before printing its URLs: .*192\.0\.2\.1"
    ) as info:
        vz.create_viewer(host="192.0.2.1")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("ending", ["sys.exit(0)", "os._exit(0)"], ids=["exit", "killed"])
def test_server_stops_with_the_interpreter(ending: str) -> None:
    """At a normal exit atexit stops it; when no exit handler runs, it stops itself."""
    script = (
        "import os, sys\n"
        "from mm_pin.viz.viewer import create_viewer\n"
        "viewer = create_viewer()\n"
        "print('pid', viewer.window.server_proc.pid, flush=True)\n"
        f"{ending}\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    pid = int(out.stdout.split("pid ", 1)[1].split()[0])
    deadline = time.monotonic() + 120.0  # waits for the event; the bound only keeps a bug from hanging the suite
    while alive(pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not alive(pid), f"the server (pid {pid}) outlived its interpreter"
