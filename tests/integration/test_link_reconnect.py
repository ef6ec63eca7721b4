"""MavlinkLink survives its port failing: a TCP autopilot that drops the connection and
comes back is reopened with backoff, without restarting anything."""

from __future__ import annotations

import socket
import time

import pytest

from companion.errors import LinkError
from companion.link import LinkParams, MavlinkLink
from companion.link import events as ev
from companion.link.mavlink_link import mavlink


class TcpAutopilot:
    """A listening TCP socket that speaks just HEARTBEAT, like a SITL's TCP port."""

    def __init__(self) -> None:
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(("127.0.0.1", 0))
        self.server.listen(1)
        self.server.settimeout(0.0)
        self.port = self.server.getsockname()[1]
        self.client: socket.socket | None = None
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

    def accept(self) -> bool:
        if self.client is None:
            try:
                self.client, _ = self.server.accept()
            except BlockingIOError:
                return False
        return True

    def heartbeat(self) -> None:
        if self.accept():
            msg = self.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR,
                                            mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 1, 4, 4)
            try:
                self.client.sendall(msg.pack(self.mav))
            except OSError:
                self.drop()

    def drop(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None

    def close(self) -> None:
        self.drop()
        self.server.close()


def pump(link: MavlinkLink, seconds: float, ap: TcpAutopilot | None = None) -> list:
    out: list = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if ap is not None:
            ap.heartbeat()
        out.extend(link.poll(0.05))
    return out


def link_events(events: list) -> list[bool]:
    return [e.connected for e in events if isinstance(e, ev.LinkStatus)]


def test_open_refused_is_a_clear_link_error():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]       # bound, not listening: connection refused
        with pytest.raises(LinkError, match=f"cannot open tcp:127.0.0.1:{port}"):
            MavlinkLink(LinkParams(url=f"tcp:127.0.0.1:{port}")).open()


def test_tcp_drop_and_return_reconnects_with_backoff():
    ap = TcpAutopilot()
    link = MavlinkLink(LinkParams(url=f"tcp:127.0.0.1:{ap.port}", reconnect_min_s=0.1,
                                  reconnect_max_s=0.4))
    try:
        link.open()
        assert link_events(pump(link, 0.5, ap)) == [True]
        assert link.autopilot_kind == "ardupilot"
        ap.drop()                                  # autopilot side closes the connection
        ap.server.close()                          # ... and nobody listens for a while
        events = pump(link, 1.0)
        assert link_events(events) == [False] and not link.connected
        assert link.counters["port_errors"] == 1
        assert link.counters["reopen_failures"] >= 2     # retried, with backoff, not spinning
        assert link.counters["reopen_failures"] <= 10
        ap.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        ap.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        ap.server.bind(("127.0.0.1", ap.port))
        ap.server.listen(1)
        ap.server.settimeout(0.0)
        events = pump(link, 1.5, ap)
        assert link_events(events) == [True] and link.connected
        assert link.counters["reopens"] == 1
    finally:
        link.close()
        ap.close()
