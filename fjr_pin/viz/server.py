"""A meshcat server that listens on loopback only.

meshcat's own ``meshcat-server`` (what ``meshcat.Visualizer()`` starts) binds its ZMQ
socket to 127.0.0.1 but its HTTP/websocket server with tornado's ``app.listen(port)``,
which binds every interface (0.0.0.0 and ::): anyone who can reach the machine can open
the page and receive the scene.  :func:`start_server` runs meshcat's
``ZMQWebSocketBridge`` in a subprocess with ``listen(port, address=host)``:

* the web server (page and websocket) on ``host``, 127.0.0.1 unless the caller widens it
  (then a :class:`ExposedServerWarning` is issued);
* the ZMQ socket, through which the scene is sent, always on 127.0.0.1;
* the page at ``/static/`` is meshcat's with the legend of the exported page
  (:func:`fjr_pin.viz.page.live_page_html`).

:func:`start_server` returns once the page answers HTTP 200.  A server is stopped by
:func:`stop_servers` or when this process exits, unless it was started with
``detach=True`` (``fjr-pin view --no-block``): then it outlives this process and is
stopped with ``kill PID``.
"""

from __future__ import annotations

import atexit
import ipaddress
import os
import subprocess
import sys
import time
import urllib.error
import urllib.request
import warnings
from dataclasses import dataclass

from fjr_pin.exceptions import ParameterError

__all__ = ["ExposedServerWarning", "Server", "parse_host", "start_server", "stop_servers"]

LOOPBACK = "127.0.0.1"

_SERVER_CODE = r"""
import os, sys
import tornado.web
from meshcat.servers.zmqserver import ZMQWebSocketBridge
from tornado.routing import PathMatches, Rule

web_host, web_port, page = sys.argv[1], int(sys.argv[2]), sys.argv[3]


class Page(tornado.web.RequestHandler):
    def get(self, *args):
        self.set_header("Content-Type", "text/html; charset=utf-8")
        self.set_header("Cache-Control", "no-store")
        self.write(page)


class Bridge(ZMQWebSocketBridge):
    def make_app(self):
        app = super().make_app()
        # the page with the legend, before meshcat's static files
        app.wildcard_router.rules.insert(0, Rule(PathMatches(r"/static/(index\.html)?$"), Page))
        listen = app.listen
        app.listen = lambda port, **kw: listen(port, address=web_host, **kw)
        return app


bridge = Bridge(host="127.0.0.1", port=web_port or None)
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_port=%d" % bridge.fileserver_port, flush=True)
null = os.open(os.devnull, os.O_WRONLY)  # the parent may exit: never write to its pipes
os.dup2(null, 1)
os.dup2(null, 2)
bridge.run()
"""


class ExposedServerWarning(UserWarning):
    """The viewer was asked to listen on an address other machines can reach."""


@dataclass(frozen=True)
class Server:
    """A running loopback meshcat server: its process, ZMQ URL and page URL."""

    process: subprocess.Popen[bytes]
    zmq_url: str
    web_url: str
    host: str
    port: int
    detached: bool

    @property
    def pid(self) -> int:
        """Process id of the server."""
        return int(self.process.pid)


_RUNNING: list[Server] = []


def parse_host(host: str) -> str:
    """Return the IP address to listen on.

    The IP address to listen on: ``localhost`` is 127.0.0.1, otherwise an IPv4/IPv6
    literal (no name lookup); :class:`ParameterError` for anything else.
    """
    text = host.strip()
    if text in ("localhost", LOOPBACK):
        return LOOPBACK
    try:
        address = ipaddress.ip_address(text)
    except ValueError:
        raise ParameterError(
            f"`host` must be an IP address to listen on (127.0.0.1, the default, or e.g. "
            f"0.0.0.0 for every interface), got {host!r}"
        ) from None
    return str(address)


def _check_host(host: str) -> str:
    address = parse_host(host)
    if not ipaddress.ip_address(address).is_loopback:
        warnings.warn(
            f"the viewer listens on {address}: anyone who can reach this machine on that "
            "address can open the page and see the scene (the scene is sent over a ZMQ "
            "socket that stays on 127.0.0.1)", ExposedServerWarning, stacklevel=3,
        )
    return address


def _answers(url: str, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(url, timeout=2) as resp:  # noqa: S310 - loopback URL
                if resp.status == 200:
                    return True
        except (urllib.error.URLError, OSError):
            time.sleep(0.05)
    return False


def start_server(host: str = LOOPBACK, port: int | None = None, *, detach: bool = False,
                 timeout: float = 30.0) -> Server:
    """Start a meshcat server and wait until its page answers.

    Start a meshcat server (web on ``host``:``port``, ZMQ on 127.0.0.1) and wait until
    its page answers.

    ``port`` None picks the first free port from 7000.  ``detach`` lets the server outlive
    this process (it is not stopped at exit).  Raises :class:`ParameterError` for a bad
    host or port, or when the server cannot listen (a busy ``port``).
    """
    if port is not None and not 0 < int(port) < 65536:
        raise ParameterError(f"`port` must be in 1..65535, got {port}")
    from fjr_pin.viz.page import live_page_html

    address = _check_host(host)
    proc = subprocess.Popen(
        [sys.executable, "-c", _SERVER_CODE, address, str(port or 0), live_page_html()],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        start_new_session=True,
    )
    assert proc.stdout is not None and proc.stderr is not None
    first = proc.stdout.readline().decode().strip()
    second = proc.stdout.readline().decode().strip()
    if not (first.startswith("zmq_url=") and second.startswith("web_port=")):
        proc.kill()
        err = proc.communicate(timeout=10)[1].decode(errors="replace").strip().splitlines()
        where = f"port {port}" if port else "any port from 7000"
        raise ParameterError(
            f"cannot serve on {where} ({err[-1] if err else 'server exited'}); choose "
            "another `port` or omit it to pick a free one"
        )
    proc.stdout.close()
    proc.stderr.close()
    web_port = int(second.split("=", 1)[1])
    shown = LOOPBACK if address in (LOOPBACK, "0.0.0.0", "::") else address  # noqa: S104
    url = f"http://{shown}:{web_port}/static/"
    server = Server(proc, first.split("=", 1)[1], url, address, web_port, detach)
    _RUNNING.append(server)
    if not _answers(url, timeout):
        stop_servers([server])
        raise ParameterError(f"the viewer at {url} did not answer within {timeout:g} s")
    return server


def stop_servers(servers: list[Server] | None = None) -> None:
    """Stop ``servers`` (default: every server this process started, detached or not)."""
    for server in list(_RUNNING if servers is None else servers):
        if server in _RUNNING:
            _RUNNING.remove(server)
        if server.process.poll() is None:
            try:
                os.killpg(server.process.pid, 9)
            except OSError:  # pragma: no cover - already gone
                server.process.kill()
        server.process.wait(timeout=10)


def _stop_attached() -> None:
    stop_servers([s for s in _RUNNING if not s.detached])


atexit.register(_stop_attached)
