"""The ground station's side of the MAVLink mission protocol, blocking, for tests and
scripts: upload a mission as QGroundControl does, download one, and record what the
autopilot said meanwhile (request kinds, ACK, STATUSTEXT), on any pymavlink connection.

Not for flying (the daemon downloads with companion.mission.download).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink.geodesy import ned_to_lat_lon_deg

Item = tuple  # (frame, command, p1, p2, p3, p4, x (deg e7), y (deg e7), z (m))
REQUESTS = ("MISSION_REQUEST", "MISSION_REQUEST_INT")


@dataclass
class Transfer:
    """What one upload or download saw."""

    result: int | None = None  # the MISSION_ACK type (upload), None: no ACK
    requests: list[str] = field(default_factory=list)  # upload: the request kinds in order
    texts: list[str] = field(default_factory=list)  # every STATUSTEXT meanwhile
    count: int | None = None  # download: MISSION_COUNT
    items: list[Any] = field(default_factory=list)  # download: MISSION_ITEM_INT messages
    other: list[Any] = field(default_factory=list)  # other mission messages (MISSION_CURRENT)
    duration_s: float = math.nan


def waypoint_items(points_ned_m: list[tuple[float, float, float]], home_lat_deg: float,
                   home_lon_deg: float, projection: str, radius_m: float = 0.8,
                   home_item: bool = False) -> list[Item]:
    """NAV_WAYPOINT items (GLOBAL_RELATIVE_ALT_INT) for (north_m, east_m, alt_m) points about
    home, placed with the firmware's projection; ArduPilot wants home as item 0."""
    items: list[Item] = []
    if home_item:
        items.append((mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0,
                      0.0, round(home_lat_deg * 1e7), round(home_lon_deg * 1e7), 0.0))
    for north_m, east_m, alt_m in points_ned_m:
        lat, lon = ned_to_lat_lon_deg(north_m, east_m, home_lat_deg, home_lon_deg, projection)
        items.append((mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT,
                      0.0, radius_m, 0.0, math.nan, round(lat * 1e7), round(lon * 1e7), alt_m))
    return items


def drain(conn: Any) -> int:
    """Read (and drop) what waits on the socket: a script that did not read its link for a
    while has a full receive buffer, which drops the answer to its next request (seen: a
    MISSION_COUNT lost after 2 s of telemetry piled up)."""
    n = 0
    while conn.recv_match(blocking=False) is not None:
        n += 1
    return n


def _next(conn: Any, deadline: float, out: Transfer) -> Any | None:
    while time.monotonic() < deadline:
        msg = conn.recv_match(blocking=True, timeout=0.05)
        if msg is None:
            continue
        kind = msg.get_type()
        if kind == "STATUSTEXT":
            out.texts.append(msg.text)
        elif kind.startswith("MISSION_"):
            return msg
    return None


def _texts_after(conn: Any, out: Transfer, wait_s: float = 0.3) -> None:
    """The STATUSTEXTs that follow an ACK (both firmwares send the ACK first)."""
    end = time.monotonic() + wait_s
    while (left := end - time.monotonic()) > 0:
        msg = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=left)
        if msg is not None:
            out.texts.append(msg.text)


def upload(conn: Any, sysid: int, compid: int, items: list[Item], timeout_s: float = 10.0,
           answer: int | None = None) -> Transfer:
    """MISSION_COUNT, then each requested item as MISSION_ITEM_INT, until the MISSION_ACK
    (answer: stop answering after that many items, to see the autopilot time out)."""
    out = Transfer()
    drain(conn)
    t0 = time.monotonic()
    conn.mav.mission_count_send(sysid, compid, len(items), 0)
    deadline = t0 + timeout_s
    sent = 0
    while (msg := _next(conn, deadline, out)) is not None:
        kind = msg.get_type()
        if kind == "MISSION_ACK":
            out.result = msg.type
            _texts_after(conn, out)
            break
        if kind not in REQUESTS:
            out.other.append(msg)
            continue
        out.requests.append(kind)
        if (answer is not None and sent >= answer) or msg.seq >= len(items):
            continue
        frame, cmd, p1, p2, p3, p4, x, y, z = items[msg.seq]
        conn.mav.mission_item_int_send(sysid, compid, msg.seq, frame, cmd, 0, 1, p1, p2, p3,
                                       p4, x, y, z, 0)
        sent += 1
    out.duration_s = time.monotonic() - t0
    return out


def download(conn: Any, sysid: int, compid: int, timeout_s: float = 5.0,
             retry_s: float = 1.0) -> Transfer:
    """MISSION_REQUEST_LIST, every item with MISSION_REQUEST_INT, MISSION_ACK ACCEPTED; a
    request without an answer within retry_s is sent again."""
    out = Transfer()
    drain(conn)
    t0 = time.monotonic()
    deadline = t0 + timeout_s

    def ask() -> None:
        if out.count is None:
            conn.mav.mission_request_list_send(sysid, compid, 0)
        else:
            conn.mav.mission_request_int_send(sysid, compid, len(out.items), 0)

    ask()
    asked = time.monotonic()
    while time.monotonic() < deadline:
        msg = _next(conn, min(deadline, asked + retry_s), out)
        if msg is None:
            ask()
            asked = time.monotonic()
            continue
        kind = msg.get_type()
        if kind == "MISSION_COUNT" and out.count is None:
            out.count = msg.count
        elif kind == "MISSION_ITEM_INT" and msg.seq == len(out.items):
            out.items.append(msg)
        elif kind == "MISSION_ACK":
            out.result = msg.type
            break
        else:
            out.other.append(msg)
            continue
        if out.count is not None and len(out.items) < out.count:
            ask()
            asked = time.monotonic()
        elif out.count is not None:
            conn.mav.mission_ack_send(sysid, compid, mavlink.MAV_MISSION_ACCEPTED, 0)
            break
    out.duration_s = time.monotonic() - t0
    return out


def mission_current(conn: Any, timeout_s: float = 3.0) -> Any | None:
    """The next MISSION_CURRENT, None if none came."""
    return conn.recv_match(type="MISSION_CURRENT", blocking=True, timeout=timeout_s)


def mission_id(msg: Any) -> int | None:
    """PX4's mission_id extension of MISSION_CURRENT (pymavlink 2.4.50 does not decode it)."""
    buf = bytes(msg.get_msgbuf())
    if buf[:1] != b"\xfd" or buf[1] <= 6:
        return None
    payload = buf[10:10 + buf[1]].ljust(10, b"\0")
    return int.from_bytes(payload[6:10], "little")
