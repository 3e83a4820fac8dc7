"""The live viewer listens on loopback only, and `view --no-block` leaves a server whose
URL answers after the command has returned."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import urllib.request
import warnings
from pathlib import Path

import pytest

from fjr_pin.viz.server import ExposedServerWarning, start_server, stop_servers

ROOT = Path(__file__).resolve().parents[1]


def listening(port: int) -> list[str]:
    """Local addresses of the LISTEN sockets on ``port`` (from /proc/net/tcp and tcp6)."""
    out = []
    for name, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            addr, p = fields[1].split(":")
            if fields[3] == "0A" and int(p, 16) == port:  # 0A = LISTEN
                if width == 8:
                    out.append(socket.inet_ntop(socket.AF_INET, bytes.fromhex(addr)[::-1]))
                else:
                    raw = b"".join(bytes.fromhex(addr[i:i + 8])[::-1] for i in range(0, 32, 8))
                    out.append(socket.inet_ntop(socket.AF_INET6, raw))
    return out


def other_address() -> str | None:
    """A non-loopback IPv4 address of this machine, if it has one."""
    try:
        names = subprocess.run(["hostname", "-I"], capture_output=True, text=True,
                               timeout=5, check=False).stdout.split()
    except OSError:
        names = []
    for a in names:
        if re.fullmatch(r"\d+\.\d+\.\d+\.\d+", a) and not a.startswith("127."):
            return a
    return None


def refused(host: str, port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(2)
        return s.connect_ex((host, port)) != 0


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc/net/tcp")
def test_web_and_zmq_sockets_listen_on_loopback_only() -> None:
    """Every listening socket of the server (page/websocket and ZMQ) is on 127.0.0.1;
    from another address of the machine the port is closed."""
    server = start_server()
    try:
        zmq_port = int(server.zmq_url.rsplit(":", 1)[1])
        for port in (server.port, zmq_port):
            addrs = listening(port)
            assert addrs, f"nothing listens on {port}"
            assert set(addrs) == {"127.0.0.1"}, (port, addrs)
        with urllib.request.urlopen(server.web_url, timeout=10) as resp:
            assert resp.status == 200
        other = other_address()
        if other is not None:
            assert refused(other, server.port)
            assert refused(other, zmq_port)
    finally:
        stop_servers([server])


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc/net/tcp")
def test_an_explicit_host_widens_the_page_only_with_a_warning() -> None:
    with pytest.warns(ExposedServerWarning, match="anyone who can reach"):
        server = start_server("0.0.0.0")  # noqa: S104 - the point of the test
    try:
        assert listening(server.port) == ["0.0.0.0"]
        assert set(listening(int(server.zmq_url.rsplit(":", 1)[1]))) == {"127.0.0.1"}
    finally:
        stop_servers([server])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        stop_servers([start_server("localhost")])  # loopback by name: no warning


def test_no_block_returns_with_a_url_that_answers_after_exit(tmp_path: Path) -> None:
    """`fjr-pin view DIR --no-block` as its own process: it exits 0, printing the URL and
    the server's pid; the URL answers after the process is gone; `kill PID` stops it."""
    from fjr_pin.cli import main

    out = tmp_path / "res"
    assert main(["simulate", "spong_1dof", "--reference", "sin:0.3:2", "--t-final", "0.2",
                 "--out", str(out), "--quiet", "--no-animation"]) == 0
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run(
        [sys.executable, "-c", "import sys; from fjr_pin.cli import main; "
         "sys.exit(main(sys.argv[1:]))", "view", str(out), "--no-block"],
        capture_output=True, text=True, timeout=120, env=env, check=False,
    )
    assert proc.returncode == 0, proc.stderr
    url = re.search(r"viewer at (http://127\.0\.0\.1:\d+/static/)", proc.stdout)
    pid = re.search(r"pid (\d+)\); stop it with `kill \1`", proc.stdout)
    assert url and pid, proc.stdout
    try:
        with urllib.request.urlopen(url.group(1), timeout=10) as resp:
            assert resp.status == 200
    finally:
        os.killpg(int(pid.group(1)), 9)
