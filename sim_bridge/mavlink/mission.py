"""The autopilot's mission store and the MAVLink mission protocol (server side), as each
firmware does it (measured on the SITL builds; tests/conformance checks both):

- Item 0: PX4 the first item; ArduCopter home (frame GLOBAL, AMSL altitude, zeros until the
  EKF origin is set), and an uploaded item 0 is not kept. MISSION_COUNT: PX4 the items,
  ArduCopter the items + home.
- Upload: PX4 asks with MISSION_REQUEST_INT (MISSION_REQUEST until an _INT message came),
  again every 0.25 s, and goes silent after 5 s ("Operation timeout"); ArduCopter asks with
  MISSION_REQUEST, again every 1 s, and after 8 s sends ACK OPERATION_CANCELLED and "Mission
  upload timeout". The end: ACK ACCEPTED, PX4 then MISSION_CURRENT on every link at once,
  ArduCopter "Flight plan received" to the uploader only.
- MISSION_COUNT 60000: PX4 accepts it (asks for item 0); ArduCopter ACK NO_SPACE and "Only
  650 items are supported". A bad frame: ACK UNSUPPORTED_FRAME, PX4 with "IGN MISSION_ITEM:
  Invalid item" and the old mission kept, ArduCopter with the items so far replaced.
- Download beyond the count: PX4 ACK ERROR (only after a MISSION_REQUEST_LIST from the same
  sender; otherwise requests are ignored); ArduCopter MISSION_COUNT then ACK
  INVALID_SEQUENCE, no list needed.
- What ArduCopter gives back: the _INT frames as their float twins (6 -> 3), NAV_WAYPOINT
  param2 (acceptance radius) in whole metres, NaN params as 0, the MISSION frame as 0; PX4
  gives back what it got.
- MISSION_CURRENT: PX4 ~1 Hz on every link, total = items (65535 when empty), mission_id =
  a CRC32 of the mission, new on every upload; ArduCopter only when asked, total = items
  without home, no mission_id.

Retries and timeouts go to every link (targeted at the uploader, so the others ignore them).
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

r = mavlink
ACCEPTED, ERROR, UNSUPPORTED_FRAME = (r.MAV_MISSION_ACCEPTED, r.MAV_MISSION_ERROR,
                                      r.MAV_MISSION_UNSUPPORTED_FRAME)
NO_SPACE, INVALID_SEQUENCE, CANCELLED = (r.MAV_MISSION_NO_SPACE, r.MAV_MISSION_INVALID_SEQUENCE,
                                         r.MAV_MISSION_OPERATION_CANCELLED)
FRAMES = frozenset({0, 2, 3, 5, 6, 10, 11})  # global, mission, relative alt, terrain (+ _INT)
_FLOAT_TWIN = {5: 0, 6: 3, 11: 10}


@dataclass(frozen=True)
class MissionDialect:
    """What differs between the firmwares (the table above)."""

    home_is_item_0: bool
    max_items: int
    retry_s: float
    timeout_s: float
    ack_on_timeout: bool
    stateless_download: bool
    has_mission_id: bool


PX4_MISSION = MissionDialect(False, 65535, 0.25, 5.0, False, False, True)
ARDUPILOT_MISSION = MissionDialect(True, 650, 1.0, 8.0, True, True, False)


class _MissionCurrent(r.MAVLink_mission_current_message):
    """MISSION_CURRENT with PX4's mission_id extension, which pymavlink 2.4.50 lacks."""

    def __init__(self, seq: int, total: int, mission_id: int) -> None:
        super().__init__(seq, total, 0, 0)
        self.mission_id = mission_id

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        payload = struct.pack("<HHBBI", self.seq, self.total, 0, 0, self.mission_id)
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


Item = tuple  # (frame, command, p1, p2, p3, p4, x, y, z)


class MissionServer:
    """The mission an autopilot holds and its side of the protocol; ``ap`` is the
    Autopilot (its mav encoder, STATUSTEXT queue, home)."""

    def __init__(self, ap: Any, dialect: MissionDialect) -> None:
        self.ap = ap
        self.d = dialect
        self.items: list[Item] = []  # without ArduPilot's home
        self.mission_id = 0
        self._upload: dict[str, Any] | None = None
        self._download_partner: tuple[int, int] | None = None
        self._int_mode = False  # PX4 answers an upload in the mode it last saw

    # ----- what is stored -------------------------------------------------------------
    def _home_item(self) -> Item:
        if not self.ap.booted:
            return (0, r.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0)
        p = self.ap.params
        return (0, r.MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0, 0.0, round(p.home_lat_deg * 1e7),
                round(p.home_lon_deg * 1e7), float(p.home_alt_amsl_m))

    def _stored(self, item: Item) -> Item:
        if not self.d.home_is_item_0:
            return item
        frame, cmd, p1, p2, p3, p4, x, y, z = item
        frame = 0 if frame == 2 else _FLOAT_TWIN.get(frame, frame)
        if cmd == r.MAV_CMD_NAV_WAYPOINT:
            p2 = float(min(255, max(0, int(p2)))) if math.isfinite(p2) else 0.0
        p1, p2, p3, p4 = (v if math.isfinite(v) else 0.0 for v in (p1, p2, p3, p4))
        return (frame, cmd, p1, p2, p3, p4, x, y, z)

    def all_items(self) -> list[Item]:
        return ([self._home_item()] if self.d.home_is_item_0 else []) + self.items

    def current_message(self) -> Any:
        """MISSION_CURRENT now (PX4 with mission_id)."""
        if self.d.has_mission_id:
            total = len(self.items) if self.items else 65535
            return _MissionCurrent(0, total, self.mission_id)
        return r.MAVLink_mission_current_message(0, len(self.items), 0, 0)

    # ----- protocol -------------------------------------------------------------------
    def handle(self, msg: Any, now_s: float) -> list[tuple[Any, bool]]:
        """One MISSION_* message; (reply, to_sender) pairs."""
        kind = msg.get_type()
        if getattr(msg, "mission_type", 0) != r.MAV_MISSION_TYPE_MISSION:
            return []
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind in ("MISSION_ITEM_INT", "MISSION_REQUEST_INT"):
            self._int_mode = True
        elif kind in ("MISSION_ITEM", "MISSION_REQUEST"):
            self._int_mode = False
        if kind == "MISSION_REQUEST_LIST":
            self._download_partner = src
            return [(self._count(src, len(self.all_items())), True)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._send_item(src, msg.seq, kind == "MISSION_REQUEST_INT")
        if kind == "MISSION_COUNT":
            return self._start_upload(src, msg.count, now_s)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._receive(src, msg, kind == "MISSION_ITEM_INT", now_s)
        if kind == "MISSION_ACK" and src == self._download_partner:
            self._download_partner = None
        if kind == "MISSION_ACK" and self._upload is not None and src == self._upload["partner"]:
            self._upload = None  # the uploader gave up (OPERATION_CANCELLED)
        if kind == "MISSION_CLEAR_ALL":
            self._replace([])
            return [(self._ack(src, ACCEPTED), True)]
        return []

    def _count(self, to: tuple[int, int], n: int) -> Any:
        return self.ap.mav.mission_count_encode(to[0], to[1], n, 0)

    def _ack(self, to: tuple[int, int], result: int) -> Any:
        return self.ap.mav.mission_ack_encode(to[0], to[1], result, 0)

    def _send_item(self, src: tuple[int, int], seq: int, as_int: bool) -> list:
        items = self.all_items()
        if not self.d.stateless_download and src != self._download_partner:
            return []  # PX4: no transfer with this partner: silently ignored
        if seq >= len(items):
            if self.d.stateless_download:
                return [(self._count(src, len(items)), True),
                        (self._ack(src, INVALID_SEQUENCE), True)]
            self._download_partner = None
            return [(self._ack(src, ERROR), True)]
        frame, cmd, p1, p2, p3, p4, x, y, z = items[seq]
        current = int(seq == 0 and not self.d.home_is_item_0)  # Copter: always 0 (measured)
        out = []
        if as_int:
            out.append((self.ap.mav.mission_item_int_encode(
                src[0], src[1], seq, frame, cmd, current, 1, p1, p2, p3, p4, x, y, z, 0), True))
        else:
            fx, fy = (x / 1e7, y / 1e7) if frame in (0, 3, 5, 6, 10, 11) else (float(x), float(y))
            out.append((self.ap.mav.mission_item_encode(
                src[0], src[1], seq, _FLOAT_TWIN.get(frame, frame), cmd, current, 1,
                p1, p2, p3, p4, fx, fy, z, 0), True))
            if self.d.home_is_item_0:
                out.append((self.ap.mav.statustext_encode(
                    r.MAV_SEVERITY_WARNING, b"got MISSION_REQUEST; use MISSION_REQUEST_INT!"),
                    False))
        return out

    def _request(self, seq: int) -> Any:
        to = self._upload["partner"]
        if self._int_mode and not self.d.home_is_item_0:
            return self.ap.mav.mission_request_int_encode(to[0], to[1], seq, 0)
        return self.ap.mav.mission_request_encode(to[0], to[1], seq, 0)

    def _start_upload(self, src: tuple[int, int], count: int, now_s: float) -> list:
        if self._upload is not None and self._upload["partner"] != src:
            return [(self._ack(src, r.MAV_MISSION_DENIED if self.d.home_is_item_0 else ERROR),
                     True)]
        if count > self.d.max_items:
            self._upload = None
            text = f"Only {self.d.max_items} items are supported".encode()
            return [(self._ack(src, NO_SPACE), True),
                    (self.ap.mav.statustext_encode(r.MAV_SEVERITY_WARNING, text), False)]
        if count == 0:
            self._replace([])
            return [(self._ack(src, ACCEPTED), True)]
        self._upload = {"partner": src, "count": count, "got": [], "last_rx_s": now_s,
                        "last_tx_s": now_s}
        if self.d.home_is_item_0:  # Copter truncates at once and replaces item by item
            self.items = self.items[:max(0, count - 1)]
        return [(self._request(0), True)]

    def _receive(self, src: tuple[int, int], msg: Any, as_int: bool, now_s: float) -> list:
        up = self._upload
        if up is None or src != up["partner"]:
            return []
        got = up["got"]
        if msg.seq != len(got):
            return [(self._ack(src, INVALID_SEQUENCE), True)] if self.d.home_is_item_0 else []
        if msg.frame not in FRAMES:
            self._upload = None
            out = [(self._ack(src, UNSUPPORTED_FRAME), True)]
            if not self.d.home_is_item_0:
                out.append((self.ap.mav.statustext_encode(
                    r.MAV_SEVERITY_CRITICAL, b"IGN MISSION_ITEM: Invalid item\t"), False))
            return out
        x, y = (msg.x, msg.y) if as_int else (round(msg.x * 1e7), round(msg.y * 1e7))
        item = (msg.frame, msg.command, msg.param1, msg.param2, msg.param3, msg.param4, x, y,
                msg.z)
        got.append(item)
        up["last_rx_s"] = up["last_tx_s"] = now_s
        if self.d.home_is_item_0 and msg.seq > 0:
            stored = self._stored(item)
            if msg.seq - 1 < len(self.items):
                self.items[msg.seq - 1] = stored
            else:
                self.items.append(stored)
        if len(got) < up["count"]:
            return [(self._request(len(got)), True)]
        self._upload = None
        if self.d.home_is_item_0:
            self._replace(self.items)
            return [(self._ack(src, ACCEPTED), True),
                    (self.ap.mav.statustext_encode(r.MAV_SEVERITY_INFO,
                                                   b"Flight plan received"), True)]
        self._replace(got)
        return [(self._ack(src, ACCEPTED), True), (self.current_message(), False)]

    def _replace(self, items: list[Item]) -> None:
        self.items = [self._stored(i) for i in items]
        blob = repr([tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in i)
                     for i in self.items]).encode()
        self.mission_id = zlib.crc32(blob) if self.items else 0

    def tick(self, now_s: float) -> list[Any]:
        """Upload retries and timeout: messages for every link."""
        up = self._upload
        if up is None:
            return []
        if now_s - up["last_rx_s"] > self.d.timeout_s:
            self._upload = None
            if not self.d.ack_on_timeout:
                return [self.ap.mav.statustext_encode(r.MAV_SEVERITY_CRITICAL,
                                                      b"Operation timeout\t")]
            return [self._ack(up["partner"], CANCELLED),
                    self.ap.mav.statustext_encode(r.MAV_SEVERITY_WARNING,
                                                  b"Mission upload timeout")]
        if now_s - up["last_tx_s"] >= self.d.retry_s:
            up["last_tx_s"] = now_s
            return [self._request(len(up["got"]))]
        return []
