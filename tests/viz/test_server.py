"""The in-process meshcat server (no browser needed): loopback only, machtool's page, stops
completely, refuses a port in use with a clear error."""

from __future__ import annotations

import socket
import urllib.request

import pytest

from machtool.viz.server import LoopbackServer, ViewerServerError


def _port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex(("127.0.0.1", port)) == 0


def _local_addresses() -> set[str]:
    """IPv4 addresses of this host other than loopback (to try the server from outside)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("10.255.255.255", 1))  # no packet is sent: picks the outgoing interface
        except OSError:  # no route at all: only loopback exists
            return set()
        return {s.getsockname()[0]} - {"127.0.0.1", "0.0.0.0"}


def test_loopback_server_lifecycle() -> None:
    with LoopbackServer() as server:
        assert server.web_url == f"http://127.0.0.1:{server.port}/static/"
        assert server.zmq_url.startswith("tcp://127.0.0.1:")
        page = urllib.request.urlopen(server.web_url, timeout=10).read().decode("utf-8")
        assert "viewer.connect();" in page and 'src="main.min.js"' in page
        script = urllib.request.urlopen(server.web_url + "main.min.js", timeout=10).read()
        assert len(script) > 500_000
        zmq_port = int(server.zmq_url.rsplit(":", 1)[1])
        for address in _local_addresses():  # not reachable from another interface
            for port in (server.port, zmq_port):
                with socket.socket() as s:
                    s.settimeout(1.0)
                    assert s.connect_ex((address, port)) != 0, (address, port)
        assert server.running and server.clients == 0
    assert not server.running
    assert not _port_open(server.port) and not _port_open(zmq_port)
    server.close()  # idempotent


def test_port_in_use_is_a_clear_error() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ViewerServerError, match="did not start"):
            LoopbackServer(port=port)
