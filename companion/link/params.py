"""Parameters of the MAVLink link (the `connection:` section of a mission YAML)."""

from __future__ import annotations

import dataclasses
import re
import socket
from dataclasses import dataclass
from typing import Literal

from companion.config.fields import bounded, check_fields, documented
from companion.link.signing import SigningParams

_URL_PREFIXES = ("udpin:", "udpout:", "tcp:", "tcpin:")
_SERIAL_RE = re.compile(r"^(?P<device>(/dev/|COM)[^,]+)(,(?P<baud>\d+))?$")


def parse_serial_url(url: str) -> tuple[str, int] | None:
    """("/dev/ttyAMA0", 921600) for "/dev/ttyAMA0,921600" (baud 57600 when omitted), None
    when url is not a serial device."""
    match = _SERIAL_RE.match(url)
    if match is None:
        return None
    return match["device"], int(match["baud"] or 57600)


def parse_peer(text: str) -> tuple[str, int]:
    """("IP", port) of an ``allow_peers`` entry; ValueError unless it is IPv4:PORT."""
    host, _, port = str(text).rpartition(":")
    try:
        socket.inet_aton(host)
        if host.count(".") != 3 or not port.isdigit() or not 0 < int(port) < 65536:
            raise OSError
    except OSError:
        raise ValueError(f"allow_peers: {text!r} is not IPv4:PORT, e.g. 127.0.0.1:14550") from None
    return host, int(port)


def check_url(url: str) -> None:
    """ValueError unless url is a connection string the link can open."""
    if parse_serial_url(url) is not None:
        return
    for prefix in _URL_PREFIXES:
        if url.startswith(prefix):
            host, _, port = url[len(prefix):].rpartition(":")
            if host and port.isdigit() and 0 < int(port) < 65536:
                return
    raise ValueError(
        f"url must be udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or "
        f"a serial device like /dev/ttyAMA0,921600; got {url!r}"
    )


@dataclass(frozen=True)
class LinkParams:
    """How to reach the autopilot and how we identify ourselves on the link."""

    url: str = documented(
        "udpin:127.0.0.1:14540",
        "MAVLink connection: udpin:/udpout:/tcp:HOST:PORT or /dev/ttyXXX,BAUD",
    )
    autopilot_sysid: int | None = bounded(
        None, lo=1, hi=255, doc="trusted autopilot system id; null = first autopilot seen"
    )
    autopilot_compid: int | None = bounded(
        None, lo=1, hi=255, doc="trusted autopilot component id; null = first autopilot seen"
    )
    our_sysid: int | None = bounded(
        None, lo=1, hi=255, doc="our system id; null = the vehicle's once seen (1 before)"
    )
    our_compid: int = bounded(196, lo=1, hi=255, doc="our component id (196 = obstacle avoidance)")
    allow_peers: tuple[str, ...] = documented(
        (), "udpin only: IP:PORT peers besides the autopilot's own address that may send to us "
        "and receive what we send (a mavlink-router endpoint); empty = the autopilot only",
    )
    signing: SigningParams = dataclasses.field(default_factory=SigningParams)
    heartbeat_hz: float = bounded(1.0, lo=0.2, hi=10.0, doc="rate of our HEARTBEAT")
    link_timeout_s: float = bounded(
        3.0, lo=0.5, hi=60.0, doc="no autopilot HEARTBEAT for this long = link lost"
    )
    reconnect_min_s: float = bounded(
        0.5, lo=0.05, hi=10.0, doc="first delay before reopening a failed port"
    )
    reconnect_max_s: float = bounded(
        5.0, lo=0.05, hi=60.0, doc="longest delay between reopen attempts (backoff doubles)"
    )
    odometry_source: Literal["auto", "local_position_ned", "odometry"] = documented(
        "auto", "auto = ODOMETRY when the autopilot sends it, else LOCAL_POSITION_NED+ATTITUDE"
    )
    attitude_max_age_s: float = bounded(
        0.5, lo=0.01, hi=5.0, doc="ATTITUDE older than this is not paired with a position"
    )
    heartbeat_request_hz: float = bounded(
        10.0, lo=0.0, hi=50.0,
        doc="requested autopilot HEARTBEAT rate: a mode change (pilot takeover) is seen within "
            "one period (0 = do not ask, autopilot default 1 Hz)",
    )
    local_position_hz: float = bounded(
        30.0, lo=0.0, hi=200.0, doc="requested LOCAL_POSITION_NED rate (0 = do not ask)"
    )
    attitude_hz: float = bounded(30.0, lo=0.0, hi=200.0, doc="requested ATTITUDE rate")
    extended_sys_state_hz: float = bounded(
        2.0, lo=0.0, hi=50.0, doc="requested EXTENDED_SYS_STATE rate"
    )
    sys_status_hz: float = bounded(2.0, lo=0.0, hi=50.0, doc="requested SYS_STATUS rate")
    gps_raw_hz: float = bounded(
        2.0, lo=0.0, hi=50.0, doc="requested GPS_RAW_INT rate (its fix type shows a GPS loss "
        "first)"
    )
    ekf_status_hz: float = bounded(
        2.0, lo=0.0, hi=50.0, doc="requested EKF_STATUS_REPORT rate (ArduPilot only)"
    )
    mission_current_hz: float = bounded(
        1.0, lo=0.0, hi=10.0, doc="requested MISSION_CURRENT rate (ArduPilot only)"
    )

    def __post_init__(self) -> None:
        check_fields(self)
        check_url(self.url)
        for peer in self.allow_peers:
            parse_peer(peer)
        if self.reconnect_max_s < self.reconnect_min_s:
            raise ValueError(
                f"reconnect_max_s must be >= reconnect_min_s ({self.reconnect_min_s:g}), "
                f"got {self.reconnect_max_s:g}"
            )
