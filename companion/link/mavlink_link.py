"""The MAVLink link to the autopilot (pymavlink): our heartbeat, the trusted-sender filter,
message-rate requests, reconnects, and decoding into typed events (companion.link.events).

One object, driven by one loop: ``poll(timeout_s)`` reads whatever arrived, sends our
HEARTBEAT when due, detects a lost link and reopens a failed port with backoff; it never
raises for bad input, it counts it (``counters``) and logs a throttled summary.
"""

from __future__ import annotations

import logging
import math
import os
import struct
import time
from collections import Counter
from collections.abc import Callable, Sequence

import numpy as np

from companion.errors import LinkError
from companion.link import events as ev
from companion.link.modes import is_offboard_mode, mode_name
from companion.link.params import LinkParams, parse_peer, parse_serial_url
from companion.link.signing import SigningSession, SigningSetupError
from companion.link.timesync import BootClock

os.environ.setdefault("MAVLINK20", "1")  # pymavlink picks the wire protocol from this
from pymavlink import mavutil

mavutil.set_dialect("ardupilotmega")
mavlink = mavutil.mavlink

log = logging.getLogger(__name__)

TYPE_MASK_VELOCITY = 0x0DC7            # ignore position, acceleration, yaw, yaw rate
TYPE_MASK_VELOCITY_YAW_RATE = 0x05C7   # ... but use the yaw rate
ODOMETRY_PREFERRED_S = 1.0             # auto source: ODOMETRY wins if seen this recently
STRANGER_LOG_INTERVAL_S = 5.0
HOME_REQUEST_INTERVAL_S = 1.0
MAX_MESSAGES_PER_POLL = 2000
SENSOR_MESSAGES = frozenset({"OBSTACLE_DISTANCE", "DISTANCE_SENSOR"})
_AUTOPILOT_KIND = {
    mavlink.MAV_AUTOPILOT_PX4: "px4",
    mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot",
}
_LANDED = {
    mavlink.MAV_LANDED_STATE_UNDEFINED: "undefined",
    mavlink.MAV_LANDED_STATE_ON_GROUND: "on_ground",
    mavlink.MAV_LANDED_STATE_IN_AIR: "in_air",
    mavlink.MAV_LANDED_STATE_TAKEOFF: "takeoff",
    mavlink.MAV_LANDED_STATE_LANDING: "landing",
}


def enum_name(enum: str, value: int) -> str:
    """Name of a MAVLink enum value ("MAV_CMD_DO_SET_MODE") or the number as text."""
    entry = mavlink.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else str(value)


def _source(msg: object) -> tuple[int, int]:
    """(sysid, compid) of a message; pymavlink leaves both 0 on a message whose id is not in
    the dialect, so those are read from the frame itself (MAVLink 2: bytes 5-6, 1: 3-4)."""
    if not msg.get_type().startswith("UNKNOWN_"):
        return msg.get_srcSystem(), msg.get_srcComponent()
    buf = msg.get_msgbuf()
    if len(buf) >= 7 and buf[0] == mavlink.PROTOCOL_MARKER_V2:
        return buf[5], buf[6]
    if len(buf) >= 5 and buf[0] == mavlink.PROTOCOL_MARKER_V1:
        return buf[3], buf[4]
    return 0, 0


def _yaw_from_quaternion(w: float, x: float, y: float, z: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _rotate_body_to_ned(q_wxyz: Sequence[float], v_body: np.ndarray) -> np.ndarray:
    """v_body: (3,) FRD -> (3,) NED with the attitude quaternion (w, x, y, z)."""
    w, x, y, z = q_wxyz
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    return R @ v_body


class MavlinkLink:
    """pymavlink connection with the companion's identity and the trusted-autopilot filter.

    Interface shared with ``FakeLink``: ``open()``, ``close()``, ``poll(timeout_s)``,
    ``send_command_long``, ``send_velocity_ned``, ``send_statustext``,
    ``send_named_value_float``, ``send_mission`` (the mission protocol's client messages),
    ``connected``, ``autopilot_kind``, ``system_status`` (our
    HEARTBEAT's MAV_STATE), ``counters``.
    """

    def __init__(self, params: LinkParams, clock: Callable[[], float] = time.monotonic) -> None:
        self.params = params
        self._clock = clock
        self._conn: mavutil.mavfile | None = None
        self._boot: dict[tuple[int, int, str], BootClock] = {}  # per sender and message type
        self._t0_s = clock()
        self.counters: Counter[str] = Counter()
        self.autopilot_sysid: int | None = params.autopilot_sysid
        self.autopilot_compid: int | None = params.autopilot_compid
        self.autopilot_kind: str | None = None
        # our HEARTBEAT's MAV_STATE: the daemon sets it from the supervisor's state
        self.system_status: int = mavlink.MAV_STATE_STANDBY
        self._identified = False
        self._connected = False
        self._last_heartbeat_s = -math.inf
        self._next_heartbeat_s = -math.inf
        self._reopen_at_s: float | None = None
        self._backoff_s = params.reconnect_min_s
        self._attitude: tuple[float, float] | None = None   # (arrival_s, yaw_rad)
        self._last_odometry_msg_s = -math.inf
        self._landed: str | None = None
        self._home_seen = False
        self._next_home_request_s = -math.inf
        self._next_heartbeat_poll_s = -math.inf
        self._own_requests = 0  # REQUEST_MESSAGEs of the link's own, their ACKs not passed on
        self._next_stranger_log_s = -math.inf
        # udpin: the autopilot's address once identified (we send there only and drop other
        # senders before parsing), the explicit extra peers, and the sender of the datagram
        # being parsed
        self._autopilot_addr: tuple[str, int] | None = None
        self._allowed: frozenset[tuple[str, int]] = frozenset(
            parse_peer(p) for p in params.allow_peers)
        self._datagram_addr: tuple[str, int] | None = None
        self._next_address_log_s = -math.inf
        self._reader: Callable[[mavutil.mavfile], list | None] = self._read_stream
        self._scan_codec: tuple[Callable, Callable, type[Exception]] | None = None
        self._signing: SigningSession | None = None

    # ----------------------------------------------------------------- connection
    @property
    def connected(self) -> bool:
        """True while the trusted autopilot's HEARTBEAT keeps arriving."""
        return self._connected

    @property
    def our_sysid(self) -> int:
        if self.params.our_sysid is not None:
            return self.params.our_sysid
        return self.autopilot_sysid if self._identified and self.autopilot_sysid else 1

    def open(self) -> None:
        """Open the port; LinkError with the reason when it cannot be opened (or the signing
        key cannot be used)."""
        self._start_signing()
        try:
            self._conn = self._make_connection()
        except ImportError as exc:
            raise LinkError(
                f"cannot open {self.params.url}: serial links need pyserial "
                f"(pip install pyserial): {exc}"
            ) from exc
        except OSError as exc:
            raise LinkError(f"cannot open {self.params.url}: {exc}") from exc
        log.info("link open url=%s our_compid=%d", self.params.url, self.params.our_compid)
        self._next_heartbeat_s = -math.inf

    def _start_signing(self) -> None:
        """Load the key and the persisted timestamp once (connection.signing)."""
        if self._signing is not None or not self.params.signing.enabled:
            return
        try:
            self._signing = SigningSession(self.params.signing, self.counters,
                                           clock=self._clock)
        except SigningSetupError as exc:
            raise LinkError(f"connection.signing: {exc}") from None

    @property
    def signing(self) -> SigningSession | None:
        """The signing state (key, timestamp, verifier), None without a key."""
        return self._signing

    def _make_connection(self) -> mavutil.mavfile:
        serial = parse_serial_url(self.params.url)
        kwargs = dict(
            source_system=self.our_sysid,
            source_component=self.params.our_compid,
            dialect="ardupilotmega",
            autoreconnect=False,
            use_native=False,
        )
        if serial is not None:
            device, baud = serial
            conn = mavutil.mavserial(
                device, baud=baud, source_system=self.our_sysid,
                source_component=self.params.our_compid, use_native=False,
            )
        elif self.params.url.startswith("tcp:"):
            conn = mavutil.mavtcp(
                self.params.url[4:], source_system=self.our_sysid,
                source_component=self.params.our_compid, retries=0, use_native=False,
            )
        else:
            conn = mavutil.mavlink_connection(self.params.url, **kwargs)
        conn.WIRE_PROTOCOL_VERSION = "2.0"
        conn.mav.robust_parsing = True
        if self._signing is not None:
            self._signing.attach(conn)
        if isinstance(conn, mavutil.mavudp):
            self._reader = self._read_datagram
        elif isinstance(conn, mavutil.mavtcp):
            self._reader = self._read_tcp
        else:
            self._reader = self._read_stream
        return conn

    def close(self) -> None:
        if self._signing is not None:
            self._signing.close()
        if self._conn is not None:
            try:
                self._conn.close()
            except OSError as exc:
                log.debug("close failed: %s", exc)
            self._conn = None

    def _port_failed(self, exc: BaseException, out: list) -> None:
        """Close a failed port, report the link lost and schedule a reopen with backoff."""
        self.counters["port_errors"] += 1
        now = self._clock()
        log.warning("link port error url=%s error=%s retry_in_s=%.1f",
                    self.params.url, exc, self._backoff_s)
        self.close()
        self._reopen_at_s = now + self._backoff_s
        self._backoff_s = min(self._backoff_s * 2.0, self.params.reconnect_max_s)
        self._set_connected(False, f"port error: {exc}", out)

    def _try_reopen(self, now: float) -> None:
        if self._reopen_at_s is None or now < self._reopen_at_s:
            return
        try:
            self._conn = self._make_connection()
        except (OSError, ImportError) as exc:
            self.counters["reopen_failures"] += 1
            self._reopen_at_s = now + self._backoff_s
            log.info("reopen failed url=%s error=%s retry_in_s=%.1f",
                     self.params.url, exc, self._backoff_s)
            self._backoff_s = min(self._backoff_s * 2.0, self.params.reconnect_max_s)
            return
        self._reopen_at_s = None
        self.counters["reopens"] += 1
        self._next_heartbeat_s = -math.inf
        log.warning("link port reopened url=%s", self.params.url)

    def _set_connected(self, connected: bool, reason: str, out: list) -> None:
        if connected == self._connected:
            return
        self._connected = connected
        out.append(ev.LinkStatus(time_s=self._clock(), connected=connected, reason=reason))
        log.warning("link %s reason=%s", "back" if connected else "lost", reason)
        if connected:
            self._backoff_s = self.params.reconnect_min_s
            self._request_streams()

    # ----------------------------------------------------------------- polling
    def poll(self, timeout_s: float) -> list:
        """Events that arrived within timeout_s (returns early once something arrived)."""
        out: list = []
        deadline = self._clock() + max(0.0, timeout_s)
        while True:
            now = self._clock()
            self._housekeeping(now, out)
            if self._conn is not None:
                self._drain(out)
            if out or now >= deadline:
                return out
            wait_s = min(deadline - now, max(0.0, self._next_heartbeat_s - now), 0.05)
            if self._conn is None:
                time.sleep(wait_s)
                continue
            try:
                self._conn.select(wait_s)
            except (OSError, ValueError) as exc:
                self._port_failed(exc, out)

    def _housekeeping(self, now: float, out: list) -> None:
        if self._conn is None:
            self._try_reopen(now)
        if self._connected and now - self._last_heartbeat_s > self.params.link_timeout_s:
            self._set_connected(
                False, f"no heartbeat for {self.params.link_timeout_s:g} s", out
            )
        if self._signing is not None:
            self._signing.tick()
        self._request_home(now)
        self._poll_heartbeat(now)
        if self._conn is not None and now >= self._next_heartbeat_s:
            self._next_heartbeat_s = now + 1.0 / self.params.heartbeat_hz
            self._send(
                "heartbeat_send",
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                mavlink.MAV_AUTOPILOT_INVALID,
                0,
                0,
                self.system_status,
            )

    def _poll_heartbeat(self, now: float) -> None:
        """PX4 keeps HEARTBEAT at 1 Hz (it answers SET_MESSAGE_INTERVAL for it FAILED) but
        sends one at once on MAV_CMD_REQUEST_MESSAGE (both measured on PX4 SITL): ask at
        heartbeat_request_hz, so a pilot's mode change is seen within one period."""
        hz = self.params.heartbeat_request_hz
        if (not self._connected or self.autopilot_kind != "px4" or hz <= 0.0
                or now < self._next_heartbeat_poll_s):
            return
        self._next_heartbeat_poll_s = now + 1.0 / hz
        if self.send_command_long(mavlink.MAV_CMD_REQUEST_MESSAGE,
                                  (mavlink.MAVLINK_MSG_ID_HEARTBEAT,)):
            self._own_requests += 1

    def _request_home(self, now: float) -> None:
        """HOME_POSITION once per connection, asked again every HOME_REQUEST_INTERVAL_S
        until it arrives (an autopilot still booting refuses)."""
        if self._connected and not self._home_seen and now >= self._next_home_request_s:
            self._next_home_request_s = now + HOME_REQUEST_INTERVAL_S
            if self.send_command_long(
                mavlink.MAV_CMD_REQUEST_MESSAGE, (mavlink.MAVLINK_MSG_ID_HOME_POSITION,)
            ):
                self._own_requests += 1

    def _drain(self, out: list) -> None:
        for _ in range(MAX_MESSAGES_PER_POLL):
            conn = self._conn
            if conn is None:
                return
            try:
                msgs = self._reader(conn)
            except OSError as exc:
                self._port_failed(exc, out)
                return
            except (mavlink.MAVError, ValueError, IndexError, TypeError, struct.error) as exc:
                self.counters["bad_data"] += 1
                log.debug("undecodable data: %s", exc)
                continue
            if msgs is None:
                return
            now = self._clock()
            for msg in msgs:
                self._handle(msg, now, out)

    def _read_tcp(self, conn: mavutil.mavfile) -> list | None:
        """TCP: parsed messages of what arrived; the peer closing is a port failure (pymavlink
        would only print and then spin on the dead socket)."""
        try:
            data = conn.port.recv(4096)
        except BlockingIOError:
            return None
        if not data:
            raise ConnectionResetError("TCP peer closed the connection")
        msgs = conn.mav.parse_buffer(data) or []
        for msg in msgs:
            conn.post_message(msg)
        return msgs

    def _read_stream(self, conn: mavutil.mavfile) -> list | None:
        """Serial / TCP: one parsed message, [] for a partial one, None once nothing waits."""
        msg = conn.recv_msg()
        if msg is not None:
            return [msg]
        return [] if conn.select(0.0) else None

    def _read_datagram(self, conn: mavutil.mavfile) -> list | None:
        """UDP: every message of one datagram, None once nothing waits. A MAVLink packet
        never spans datagrams, so bytes left over from a truncated one are dropped instead of
        swallowing the next good packets. On udpin the datagram's sender decides first
        (``_sender_allowed``): pymavlink's own recv() would make every sender a client that
        receives all we send."""
        if conn.udp_server:
            data = self._receive_from(conn)
            if data is None:
                return None
            if not data:
                return []
        else:
            data = conn.recv()
            if not data:
                return None
        if conn.first_byte:
            conn.auto_mavlink_version(data)
        parser = conn.mav
        if parser.buf_len() > 0:
            self.counters["bad_data"] += 1
            parser.buf = bytearray()
            parser.buf_index = 0
            parser.expected_length = mavlink.HEADER_LEN_V1 + 2
        msgs = parser.parse_buffer(data) or []
        for msg in msgs:
            conn.post_message(msg)
        return msgs

    def _receive_from(self, conn: mavutil.mavfile) -> bytes | None:
        """One datagram from a udpin socket: its bytes, b"" when its sender is not allowed
        (dropped unparsed, counted), None once nothing waits."""
        try:
            data, addr = conn.port.recvfrom(65535)
        except (BlockingIOError, InterruptedError):
            return None
        except ConnectionRefusedError:
            return None
        if not self._sender_allowed(addr):
            self.counters["rejected_address"] += 1
            now = self._clock()
            if now >= self._next_address_log_s:
                self._next_address_log_s = now + STRANGER_LOG_INTERVAL_S
                log.warning("dropping datagrams from %s:%d (the autopilot is at %s:%d) "
                            "rejected_total=%d", *addr, *self._autopilot_addr,
                            self.counters["rejected_address"])
            return b""
        self._datagram_addr = addr
        if self._autopilot_addr is None:  # until it is found, answer whoever speaks MAVLink
            conn.clients.add(addr)
        return data

    def _sender_allowed(self, addr: tuple[str, int]) -> bool:
        """Before the autopilot is found, and while its link is lost (it may come back from a
        reboot on a new port), anyone may be heard; otherwise the autopilot and allow_peers."""
        if self._autopilot_addr is None or not self._connected:
            return True
        return addr == self._autopilot_addr or addr in self._allowed

    def _pin_address(self) -> None:
        """Talk to the autopilot's address (and allow_peers) only, from now on."""
        conn, addr = self._conn, self._datagram_addr
        if conn is None or not getattr(conn, "udp_server", False) or addr is None:
            return
        if addr != self._autopilot_addr:
            log.warning("autopilot address %s:%d; sending there%s only", *addr,
                        " and to allow_peers" if self._allowed else "")
        self._autopilot_addr = addr
        conn.clients.clear()
        conn.clients.update({addr, *self._allowed})

    # ----------------------------------------------------------------- filtering
    def _handle(self, msg: object, now: float, out: list) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.counters["bad_data"] += 1
            return
        if self._signing is not None and not self._signing.accept(msg):
            return  # unsigned (require_signed), wrongly signed or replayed: counted
        self.counters["messages"] += 1
        sysid, compid = _source(msg)
        if sysid == self.our_sysid and compid == self.params.our_compid:
            return
        if not self._identified:
            if mtype == "HEARTBEAT" and self._is_autopilot_heartbeat(msg, sysid, compid):
                self._identify(msg, sysid, compid)
            else:
                self.counters["before_autopilot"] += 1
                return
        if sysid != self.autopilot_sysid or (
            compid != self.autopilot_compid and mtype not in SENSOR_MESSAGES
        ):
            self._reject_stranger(mtype, sysid, compid, now)
            return
        if mtype.startswith("UNKNOWN_"):
            # a message id outside our dialect (PX4 sends 8, 380, 411, 436): not for us
            self.counters["unknown_message_id"] += 1
            return
        handler = getattr(self, f"_on_{mtype.lower()}", None)
        if handler is None:
            return
        try:
            event = handler(msg, now)
        except (ValueError, TypeError, OverflowError) as exc:
            self.counters[f"rejected_{mtype.lower()}"] += 1
            log.debug("rejected %s from %d/%d: %s", mtype, sysid, compid, exc)
            return
        if event is not None:
            out.append(event)
        if mtype == "HEARTBEAT":
            self._last_heartbeat_s = now
            addr = self._datagram_addr
            if self._autopilot_addr is None or (addr != self._autopilot_addr
                                                and addr not in self._allowed):
                self._pin_address()
            self._set_connected(True, "heartbeat", out)

    def _is_autopilot_heartbeat(self, msg: object, sysid: int, compid: int) -> bool:
        if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            return False
        if self.params.autopilot_sysid is not None and sysid != self.params.autopilot_sysid:
            return False
        return self.params.autopilot_compid is None or compid == self.params.autopilot_compid

    def _identify(self, msg: object, sysid: int, compid: int) -> None:
        self.autopilot_sysid, self.autopilot_compid = sysid, compid
        self.autopilot_kind = _AUTOPILOT_KIND.get(msg.autopilot, "other")
        self._identified = True
        if self._conn is not None:
            self._conn.mav.srcSystem = self.our_sysid
            self._conn.source_system = self.our_sysid
        log.warning("autopilot found sysid=%d compid=%d kind=%s our_sysid=%d",
                    sysid, compid, self.autopilot_kind, self.our_sysid)

    def _reject_stranger(self, mtype: str, sysid: int, compid: int, now: float) -> None:
        self.counters["rejected_stranger"] += 1
        if now >= self._next_stranger_log_s:
            self._next_stranger_log_s = now + STRANGER_LOG_INTERVAL_S
            log.warning(
                "ignoring messages from untrusted sender sysid=%d compid=%d type=%s "
                "trusted=%s/%s rejected_total=%d",
                sysid, compid, mtype, self.autopilot_sysid, self.autopilot_compid,
                self.counters["rejected_stranger"],
            )

    # ----------------------------------------------------------------- decoding
    def _boot_clock(self, msg: object) -> BootClock:
        """The boot clock of the message's sender: a LiDAR on its own component (or
        ``scp-sim proxy``) counts time from its own start, not from the autopilot's boot, and
        one shared estimate would make its scans look old (or the autopilot look rebooted).
        And one per message type: an estimator that hangs repeats its odometry timestamps
        while the same component's scans go on, and a shared clock took the repeated stamp
        falling 1 s behind the scans' for a reboot and called the frozen odometry fresh."""
        return self._boot.setdefault((*_source(msg), msg.get_type()), BootClock())

    def _on_heartbeat(self, msg: object, now: float) -> ev.VehicleStatus:
        kind = _AUTOPILOT_KIND.get(msg.autopilot, "other")
        return ev.VehicleStatus(
            time_s=now,
            sysid=msg.get_srcSystem(),
            compid=msg.get_srcComponent(),
            autopilot=kind,
            vehicle_type=msg.type,
            armed=bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
            base_mode=msg.base_mode,
            custom_mode=msg.custom_mode,
            mode_name=mode_name(kind, msg.custom_mode),
            in_offboard_mode=is_offboard_mode(kind, msg.custom_mode),
            system_status=msg.system_status,
        )

    def _on_attitude(self, msg: object, now: float) -> None:
        if not math.isfinite(msg.yaw):
            raise ValueError(f"ATTITUDE yaw not finite: {msg.yaw}")
        self._attitude = (now, msg.yaw)

    def _on_local_position_ned(self, msg: object, now: float) -> ev.Odometry | None:
        source = self.params.odometry_source
        if source == "odometry" or (
            source == "auto" and now - self._last_odometry_msg_s < ODOMETRY_PREFERRED_S
        ):
            return None
        if self._attitude is None or now - self._attitude[0] > self.params.attitude_max_age_s:
            self.counters["odometry_without_attitude"] += 1
            return None
        return ev.Odometry(
            time_s=self._boot_clock(msg).from_ms(msg.time_boot_ms, now),
            pos_ned_m=(msg.x, msg.y, msg.z),
            vel_ned_m_s=(msg.vx, msg.vy, msg.vz),
            yaw_rad=self._attitude[1],
            source="local_position_ned",
        )

    def _on_odometry(self, msg: object, now: float) -> ev.Odometry | None:
        if self.params.odometry_source == "local_position_ned":
            return None
        if msg.frame_id != mavlink.MAV_FRAME_LOCAL_NED:
            raise ValueError(f"ODOMETRY frame_id {msg.frame_id} is not LOCAL_NED")
        q = tuple(msg.q)
        if not all(math.isfinite(c) for c in q) or abs(sum(c * c for c in q) - 1.0) > 0.1:
            raise ValueError(f"ODOMETRY quaternion invalid: {q}")
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=np.float64)
        if msg.child_frame_id in (mavlink.MAV_FRAME_BODY_FRD, mavlink.MAV_FRAME_BODY_NED):
            vel = _rotate_body_to_ned(q, vel)
        elif msg.child_frame_id != mavlink.MAV_FRAME_LOCAL_NED:
            raise ValueError(f"ODOMETRY child_frame_id {msg.child_frame_id} unsupported")
        self._last_odometry_msg_s = now
        return ev.Odometry(
            time_s=self._boot_clock(msg).from_us(msg.time_usec, now),
            pos_ned_m=(msg.x, msg.y, msg.z),
            vel_ned_m_s=vel,
            yaw_rad=_yaw_from_quaternion(*q),
            source="odometry",
        )

    def _on_extended_sys_state(self, msg: object, now: float) -> ev.LandedStateChanged | None:
        landed = _LANDED.get(msg.landed_state)
        if landed is None:
            raise ValueError(f"landed_state {msg.landed_state} unknown")
        if landed == self._landed:
            return None
        self._landed = landed
        return ev.LandedStateChanged(time_s=now, landed_state=landed)

    def _on_sys_status(self, msg: object, now: float) -> ev.Health:
        """Pre-arm state from MAV_SYS_STATUS_PREARM_CHECK. ArduPilot marks the bit present and
        reports it in health; PX4 never marks it present and sets it in health exactly when
        the current mode can arm (src/modules/mavlink/streams/SYS_STATUS.hpp), so for PX4 the
        health bit alone is the answer. Another autopilot without the present bit: unknown."""
        prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK
        healthy = bool(msg.onboard_control_sensors_health & prearm)
        if msg.onboard_control_sensors_present & prearm or self.autopilot_kind == "px4":
            armable: bool | None = healthy
        else:
            armable = None
        gps = mavlink.MAV_SYS_STATUS_SENSOR_GPS
        return ev.Health(
            time_s=now,
            armable=armable,
            battery_voltage_v=None if msg.voltage_battery == 0xFFFF else msg.voltage_battery / 1e3,
            battery_remaining_pct=None if msg.battery_remaining < 0 else msg.battery_remaining,
            gps_ok=(bool(msg.onboard_control_sensors_health & gps)
                    if msg.onboard_control_sensors_present & gps else None),
        )

    def _on_ekf_status_report(self, msg: object, now: float) -> ev.EkfStatus:
        return ev.EkfStatus(
            time_s=now,
            pos_horiz_abs=bool(msg.flags & mavlink.EKF_POS_HORIZ_ABS),
            flags=msg.flags,
        )

    def _on_gps_raw_int(self, msg: object, now: float) -> ev.GpsFix:
        return ev.GpsFix(time_s=now, fix_type=int(msg.fix_type))

    def _on_home_position(self, msg: object, now: float) -> ev.HomePosition:
        self._home_seen = True
        return ev.HomePosition(
            time_s=now, alt_amsl_m=msg.altitude / 1e3, pos_ned_m=(msg.x, msg.y, msg.z),
            lat_deg=msg.latitude / 1e7, lon_deg=msg.longitude / 1e7,
        )

    def _on_command_ack(self, msg: object, now: float) -> ev.CommandAck | None:
        target_sys = getattr(msg, "target_system", 0)
        target_comp = getattr(msg, "target_component", 0)
        if target_sys not in (0, self.our_sysid) or target_comp not in (0, self.params.our_compid):
            return None
        if msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE and self._own_requests > 0:
            self._own_requests -= 1  # our HEARTBEAT / HOME_POSITION polls: nobody waits
            return None
        return ev.CommandAck(
            time_s=now,
            command=msg.command,
            command_name=enum_name("MAV_CMD", msg.command),
            result=msg.result,
            result_name=enum_name("MAV_RESULT", msg.result),
            progress=getattr(msg, "progress", 0),
        )

    def _for_us(self, msg: object) -> bool:
        """A targeted message addressed to us (system and component, 0 = any)."""
        return (getattr(msg, "target_system", 0) in (0, self.our_sysid)
                and getattr(msg, "target_component", 0) in (0, self.params.our_compid))

    def _on_mission_current(self, msg: object, now: float) -> ev.MissionCurrent:
        """pymavlink 2.4.50's dialect stops at mission_mode; PX4 appends mission_id (uint32,
        payload bytes 6-9, zeros truncated by MAVLink 2), which is read from the frame."""
        buf = bytes(msg.get_msgbuf())
        payload = buf[10:10 + buf[1]] if buf[:1] == b"\xfd" else b""
        mission_id = (struct.unpack_from("<I", payload.ljust(10, b"\0"), 6)[0]
                      if len(payload) > 6 else None)
        return ev.MissionCurrent(time_s=now, seq=msg.seq, total=msg.total,
                                 mission_id=mission_id)

    def _on_mission_count(self, msg: object, now: float) -> ev.MissionCount | None:
        if not self._for_us(msg):
            return None
        return ev.MissionCount(time_s=now, count=msg.count, mission_type=msg.mission_type)

    def _on_mission_item_int(self, msg: object, now: float) -> ev.MissionItem | None:
        if not self._for_us(msg):
            return None
        return ev.MissionItem(time_s=now, seq=msg.seq, frame=msg.frame, command=msg.command,
                              params=(msg.param1, msg.param2, msg.param3, msg.param4),
                              x=msg.x, y=msg.y, z=msg.z, mission_type=msg.mission_type)

    def _on_mission_ack(self, msg: object, now: float) -> ev.MissionAck | None:
        if not self._for_us(msg):
            return None
        return ev.MissionAck(time_s=now, result=msg.type,
                             result_name=enum_name("MAV_MISSION_RESULT", msg.type),
                             mission_type=msg.mission_type)

    def _on_param_value(self, msg: object, now: float) -> ev.ParamValue:
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(
            "ascii", "replace")
        return ev.ParamValue(time_s=now, name=name.rstrip("\x00"), value=float(msg.param_value),
                             param_type=int(msg.param_type))

    def _on_statustext(self, msg: object, now: float) -> ev.StatusText:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode("utf-8", "replace")
        return ev.StatusText(time_s=now, severity=msg.severity, text=text.rstrip("\x00"))

    def _perception(self) -> tuple[Callable, Callable, type[Exception]]:
        if self._scan_codec is None:
            from companion.perception import (
                ScanRejected,
                scan_from_distance_sensor,
                scan_from_obstacle_distance,
            )

            self._scan_codec = (scan_from_obstacle_distance, scan_from_distance_sensor,
                                ScanRejected)
        return self._scan_codec

    def _on_obstacle_distance(self, msg: object, now: float) -> object:
        from_obstacle_distance, _, rejected = self._perception()
        try:
            return from_obstacle_distance(
                self._boot_clock(msg).from_us(msg.time_usec, now),
                list(msg.distances),
                msg.increment,
                msg.increment_f,
                msg.angle_offset,
                msg.min_distance,
                msg.max_distance,
                msg.frame,
            )
        except rejected as exc:
            self.counters["rejected_obstacle_distance"] += 1
            log.debug("OBSTACLE_DISTANCE rejected: %s", exc)
            return None

    def _on_distance_sensor(self, msg: object, now: float) -> object:
        _, from_distance_sensor, rejected = self._perception()
        try:
            return from_distance_sensor(
                self._boot_clock(msg).from_ms(msg.time_boot_ms, now),
                msg.current_distance,
                msg.min_distance,
                msg.max_distance,
                msg.orientation,
                getattr(msg, "signal_quality", 0),
            )
        except rejected as exc:
            self.counters["rejected_distance_sensor"] += 1
            log.debug("DISTANCE_SENSOR rejected: %s", exc)
            return None

    # ----------------------------------------------------------------- sending
    def _send(self, method: str, *args: object) -> bool:
        if self._conn is None:
            self.counters["send_dropped"] += 1
            return False
        try:
            getattr(self._conn.mav, method)(*args)
        except OSError as exc:
            self._port_failed(exc, [])
            return False
        self.counters["sent"] += 1
        return True

    def _request_streams(self) -> None:
        """SET_MESSAGE_INTERVAL for what the planner and supervisor need; HOME_POSITION once.

        HEARTBEAT carries the mode; at its default 1 Hz a pilot takeover would be seen up to a
        second late, so it is asked for faster too: ArduPilot honours the interval, PX4 does
        not (it is polled instead, ``_poll_heartbeat``)."""
        p = self.params
        rates = {
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: p.local_position_hz,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: p.attitude_hz,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: p.extended_sys_state_hz,
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: p.sys_status_hz,
            mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: p.gps_raw_hz,
        }
        if self.autopilot_kind != "px4":
            rates[mavlink.MAVLINK_MSG_ID_HEARTBEAT] = p.heartbeat_request_hz
        if self.autopilot_kind == "ardupilot":
            rates[mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT] = p.ekf_status_hz
            # Copter streams nothing unasked; MISSION_CURRENT announces a new mission's size
            # (PX4 sends it at ~1 Hz on every link by itself, measured)
            rates[mavlink.MAVLINK_MSG_ID_MISSION_CURRENT] = p.mission_current_hz
        for msg_id, rate_hz in rates.items():
            if rate_hz > 0.0:
                self.send_command_long(
                    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, 1e6 / rate_hz)
                )
        self._home_seen = False
        self._next_home_request_s = -math.inf

    def send_command_long(
        self, command: int, params: Sequence[float] = (), confirmation: int = 0
    ) -> bool:
        """COMMAND_LONG to the trusted autopilot; params padded with zeros to 7.
        False when it could not be sent (no port, autopilot not yet known)."""
        if len(params) > 7:
            raise ValueError(f"COMMAND_LONG takes at most 7 params, got {len(params)}")
        if self.autopilot_sysid is None:
            self.counters["send_dropped"] += 1
            return False
        padded = [float(v) for v in params] + [0.0] * (7 - len(params))
        return self._send(
            "command_long_send",
            self.autopilot_sysid,
            self.autopilot_compid or 0,
            command,
            confirmation,
            *padded,
        )

    def send_param_request_read(self, name: str) -> bool:
        """PARAM_REQUEST_READ of one parameter by name; the answer is a PARAM_VALUE event.
        False when it could not be sent."""
        if not 0 < len(name) <= 16 or not name.isascii():
            raise ValueError(f"param name must be 1-16 ASCII characters, got {name!r}")
        if self.autopilot_sysid is None:
            self.counters["send_dropped"] += 1
            return False
        return self._send("param_request_read_send", self.autopilot_sysid,
                          self.autopilot_compid or 0, name.encode("ascii"), -1)

    def send_velocity_ned(
        self, vel_ned_m_s: Sequence[float], yaw_rate_rad_s: float | None = None
    ) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED, frame LOCAL_NED, velocity only (type_mask 0x0DC7) or
        velocity + yaw rate (0x05C7). ValueError for non-finite input: nothing is sent."""
        vel = np.asarray(vel_ned_m_s, dtype=np.float64).reshape(-1)
        if vel.shape != (3,) or not np.all(np.isfinite(vel)):
            raise ValueError(f"vel_ned_m_s must be 3 finite numbers, got {vel_ned_m_s!r}")
        if yaw_rate_rad_s is not None and not math.isfinite(yaw_rate_rad_s):
            raise ValueError(f"yaw_rate_rad_s must be finite, got {yaw_rate_rad_s}")
        if self.autopilot_sysid is None:
            self.counters["send_dropped"] += 1
            return False
        mask = TYPE_MASK_VELOCITY if yaw_rate_rad_s is None else TYPE_MASK_VELOCITY_YAW_RATE
        time_boot_ms = int((self._clock() - self._t0_s) * 1e3) & 0xFFFFFFFF
        return self._send(
            "set_position_target_local_ned_send",
            time_boot_ms,
            self.autopilot_sysid,
            self.autopilot_compid or 0,
            mavlink.MAV_FRAME_LOCAL_NED,
            mask,
            0.0, 0.0, 0.0,
            float(vel[0]), float(vel[1]), float(vel[2]),
            0.0, 0.0, 0.0,
            0.0,
            0.0 if yaw_rate_rad_s is None else float(yaw_rate_rad_s),
        )

    def send_mission(self, kind: str, seq: int = 0, result: int = 0) -> bool:
        """One mission-protocol message to the trusted autopilot (mission type 0):
        kind "request_list", "request_int" (item seq) or "ack" (MAV_MISSION_RESULT result).
        False when it could not be sent."""
        if self.autopilot_sysid is None:
            self.counters["send_dropped"] += 1
            return False
        target = (self.autopilot_sysid, self.autopilot_compid or 0)
        if kind == "request_list":
            return self._send("mission_request_list_send", *target, 0)
        if kind == "request_int":
            return self._send("mission_request_int_send", *target, seq, 0)
        if kind == "ack":
            return self._send("mission_ack_send", *target, result, 0)
        raise ValueError(f"unknown mission message kind {kind!r}")

    def send_named_value_float(self, name: str, value: float) -> bool:
        """NAMED_VALUE_FLOAT (broadcast, the ground station plots it); name at most 10 chars."""
        data = name.encode("ascii", "replace")
        if len(data) > 10:
            raise ValueError(f"NAMED_VALUE_FLOAT names hold 10 characters, got {name!r}")
        time_boot_ms = int((self._clock() - self._t0_s) * 1e3) & 0xFFFFFFFF
        return self._send("named_value_float_send", time_boot_ms, data, float(value))

    def send_statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> bool:
        """STATUSTEXT to the ground station (truncated to the 50 bytes MAVLink carries)."""
        data = text.encode("ascii", "replace")[:50]
        return self._send("statustext_send", severity, data)
