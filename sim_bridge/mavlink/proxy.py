"""A virtual forest for a real autopilot: ``scp-sim proxy``.

Sits between an autopilot (PX4 / ArduPilot SITL, or a vehicle in an empty field) and the
companion. Every MAVLink packet is forwarded both ways byte for byte (sequence numbers and
signatures untouched); undecodable bytes are dropped and counted. From the autopilot's own
LOCAL_POSITION_NED and ATTITUDE it casts LiDAR scans in the world and sends them to the
companion as OBSTACLE_DISTANCE, from the autopilot's system id and component
``scan_compid`` (default 158, MAV_COMP_ID_PERIPHERAL, so the autopilot's own sequence numbers
are not disturbed), and keeps the same ground-truth FlightRecord as the simulator.

With ``--signing-key`` (the key installed in the autopilot) the proxy is part of the signed
vehicle: the scans it adds are signed with that key (link id ``scan_link_id``), so a
companion that requires signed frames takes them as it takes the firmware's own, which pass
through with their signatures untouched; and frames from the companion's side that are not
validly signed are dropped (counted) before they reach the autopilot, as a keyed ArduPilot
drops them on a telemetry port (its SERIAL0, where SITL's proxies usually sit, is channel 0,
which ArduPilot trusts unsigned). The alternative, a companion that accepts the proxy's
component unsigned, would let anyone who can reach the companion inject obstacles.

On UDP the autopilot side talks to the firmware only (:class:`FirmwareLink`, the same rule
as the companion link's): pymavlink's ``udpin`` would send everything to every address it
ever heard a datagram from, so one stranger's datagram made it a receiver of the companion's
commands and a second source of "autopilot" messages.

The world is laid out in the autopilot's local NED frame (its EKF origin), so place the
world's start where the vehicle's local position is at take-off. The proxy runs in real time
(time_s = wall seconds since start).

Where the vehicle is: a SITL's own simulated state where the firmware gives one (PX4:
HIL_STATE_QUATERNION, ArduPilot: SIM_STATE, which the proxy asks for at ``truth_rate_hz``
together with GPS_GLOBAL_ORIGIN, see :mod:`sim_bridge.mavlink.truth`); until then, and with
``truth`` off or from a vehicle that gives none, the firmware's estimate (LOCAL_POSITION_NED
and ATTITUDE, which the companion requests from ArduPilot itself; PX4 streams them by
default). Scans are cast from that place and the record is kept of it; the record's summary
says which (``position_source``) and, on truth, how far the estimate was from it.

A LiDAR outage for tests on real firmware (``--scan-outage AT:DUR``): no scans for DUR
seconds from AT seconds after the companion's first SET_POSITION_TARGET_LOCAL_NED (its
pre-stream, a moment before it flies), so the outage falls in the flight whatever the
firmware's boot and takeoff took.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink.bridge import Link, open_link
from sim_bridge.mavlink.obstacle_distance import encode_obstacle_distance
from sim_bridge.mavlink.signing import AutopilotSigning, SigningKeyError, load_key
from sim_bridge.mavlink.truth import TRUTH_MESSAGE, Origin, Pose, truth_pose
from sim_bridge.physics.lidar import LidarParams, cast_scan
from sim_bridge.physics.record import FlightRecord
from sim_bridge.physics.world import World, WorldError, load_world
from sim_bridge.signals import install_stop

log = logging.getLogger(__name__)

MAV_COMP_ID_PERIPHERAL = 158
FIRMWARE_SILENT_S = 3.0  # udpin: a firmware silent this long may be found at a new address
STRANGER_LOG_INTERVAL_S = 5.0
UDP_MAX_DATAGRAM = 65535


class FirmwareLink(Link):
    """The proxy's autopilot side; on UDP it hears and answers the firmware only.

    udpin: the first datagram that holds an autopilot's HEARTBEAT (autopilot type not
    MAV_AUTOPILOT_INVALID) pins the firmware's address; until then nothing is parsed from or
    sent to anyone else. Datagrams from another address are dropped before parsing, counted
    in ``rejected_address`` and logged at most every 5 s, and everything is sent to the
    firmware's address only. After FIRMWARE_SILENT_S without a word from it (a SITL
    restarted on a new port) the next autopilot HEARTBEAT may pin a new address. ``pins``
    decides which HEARTBEAT may pin: with a signing key, one signed with it (a stranger who
    speaks first, or while the firmware is silent, is not taken for it); without, any.
    udpout: only the address it sends to is heard. TCP and serial have one peer anyway.
    """

    def __init__(self, name: str, conn: Any, clock: Callable[[], float] = time.monotonic,
                 pins: Callable[[Any], bool] | None = None) -> None:
        super().__init__(name, conn)
        self._clock = clock
        self._pins = pins
        self.udp = isinstance(conn, mavutil.mavudp)
        self.firmware_addr: tuple[str, int] | None = None
        if self.udp and not conn.udp_server:
            host, port = conn.destination_addr
            self.firmware_addr = (socket.gethostbyname(host), int(port))
        self.rejected_address = 0
        self._heard_s = -math.inf
        self._next_log_s = -math.inf

    def recv(self) -> list[Any]:
        if not self.udp:
            return super().recv()
        out: list[Any] = []
        for _ in range(1000):
            try:
                data, addr = self.conn.port.recvfrom(UDP_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                break
            now = self._clock()
            pinned = self.firmware_addr is not None and (
                not self.conn.udp_server or now - self._heard_s < FIRMWARE_SILENT_S)
            if pinned and addr != self.firmware_addr:
                self._reject(addr, now)
                continue
            msgs = self._parse(data)
            if addr != self.firmware_addr:
                if not any(m.get_type() == "HEARTBEAT"
                           and m.autopilot != mavlink.MAV_AUTOPILOT_INVALID
                           and (self._pins is None or self._pins(m)) for m in msgs):
                    self._reject(addr, now)
                    continue
                log.warning("link=%s firmware at %s:%d; talking to it only", self.name, *addr)
                self.firmware_addr = addr
            self._heard_s = now
            out.extend(msgs)
        return out

    def _parse(self, data: bytes) -> list[Any]:
        """Every message of one datagram (a MAVLink packet never spans datagrams: bytes left
        from a truncated one are dropped, counted as bad data)."""
        mav = self.conn.mav
        if mav.buf_len() > 0:
            self.bad_data += 1
            mav.buf, mav.buf_index = bytearray(), 0
            mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        try:
            return mav.parse_buffer(data) or []
        except mavlink.MAVError as exc:
            self.bad_data += 1
            log.debug("link=%s unreadable datagram (%s)", self.name, exc)
            return []

    def _reject(self, addr: tuple[str, int], now: float) -> None:
        self.rejected_address += 1
        if now >= self._next_log_s:
            self._next_log_s = now + STRANGER_LOG_INTERVAL_S
            at = "unknown" if self.firmware_addr is None else "{}:{}".format(*self.firmware_addr)
            log.warning("link=%s dropping datagrams from %s:%d (the firmware is at %s) "
                        "rejected_total=%d", self.name, *addr, at, self.rejected_address)

    def write(self, buf: bytes) -> None:
        if not self.udp:
            super().write(buf)
            return
        if self.firmware_addr is None:
            return  # nobody to talk to before the firmware has spoken
        try:
            self.conn.port.sendto(buf, self.firmware_addr)
        except OSError as exc:
            log.debug("link=%s write failed: %s", self.name, exc)


@dataclass(frozen=True)
class ProxyParams:
    """LiDAR output and record settings of the proxy."""

    lidar_rate_hz: float = 10.0
    lidar_sectors: int = 72
    lidar_fine: bool = False
    scan_compid: int = MAV_COMP_ID_PERIPHERAL
    scan_link_id: int = 200  # signature link id of the added scans (the firmware uses 0..n)
    vehicle_radius_m: float = 0.3
    goal_radius_m: float = 0.5
    idle_sleep_s: float = 0.001
    truth: bool = True  # the SITL's own state where it gives one, else the estimate
    truth_rate_hz: float = 50.0
    truth_request_s: float = 1.0  # ask again this often until the truth flows
    truth_stale_s: float = 0.5  # the estimate again when the truth is this old
    scan_outage_at_s: float = 0.0  # after the companion's first setpoint
    scan_outage_s: float = 0.0  # 0: no outage

    def __post_init__(self) -> None:
        for name in ("lidar_rate_hz", "truth_rate_hz", "truth_request_s", "truth_stale_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        for name in ("scan_outage_at_s", "scan_outage_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if not 1 <= self.scan_compid <= 255:
            raise ValueError(f"scan_compid must be in [1, 255], got {self.scan_compid}")


class Proxy:
    """Forwards between two links and adds scans cast from ``world``."""

    def __init__(self, world: World, autopilot: Link, companion: Link, params: ProxyParams,
                 lidar: LidarParams, rng: np.random.Generator,
                 signing: AutopilotSigning | None = None) -> None:
        self.world = world
        self.signing = signing
        self.autopilot = autopilot
        self.companion = companion
        self.params = params
        self.lidar = lidar
        self.rng = rng
        self.record = FlightRecord(world, params.vehicle_radius_m, params.goal_radius_m)
        self.ap_sysid: int | None = None
        self.ap_compid: int | None = None
        self.pos_ned_m: np.ndarray | None = None
        self.vel_ned_m_s = np.zeros(3)
        self.yaw_rad: float | None = None
        self.autopilot_type: int | None = None
        self.origin: Origin | None = None
        self.truth: Pose | None = None
        self._truth_s = -math.inf  # when the last truth came
        self._next_truth_request_s = 0.0
        self.estimate_error_m: list[float] = []  # horizontal, at each estimate while on truth
        self._mav: Any = None
        self._next_scan_s = 0.0
        self._stop = False
        self.forwarded = {"to_companion": 0, "to_autopilot": 0}
        self.dropped_bad = 0
        self.kept_back = 0  # from the autopilot, for the proxy only (see _ours)
        self.scans_sent = 0
        self._first_setpoint_s: float | None = None
        self._in_outage = False

    def stop(self) -> None:
        self._stop = True

    def _forward(self, msg: Any, dest: Link, key: str) -> bool:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.dropped_bad += 1
            return False
        dest.write(msg.get_msgbuf())
        self.forwarded[key] += 1
        return True

    def _ours(self, msg: Any) -> bool:
        """The truth stream and the answers to the proxy's own requests: not the companion's
        (a real vehicle gives it neither)."""
        if (getattr(msg, "target_system", None), getattr(msg, "target_component", None)) == \
                (self.ap_sysid, self.params.scan_compid):
            return True
        return msg.get_type() == self._truth_name()

    def _truth_name(self) -> str | None:
        """The name of the autopilot's truth message, None if the proxy does not use one."""
        if not self.params.truth or self.autopilot_type not in TRUTH_MESSAGE:
            return None
        return TRUTH_MESSAGE[self.autopilot_type][1]

    def _observe(self, msg: Any, now_s: float) -> None:
        r = mavlink
        kind = msg.get_type()
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if (kind == "HEARTBEAT" and self.ap_sysid is None
                and msg.autopilot != r.MAV_AUTOPILOT_INVALID):
            self.ap_sysid, self.ap_compid = sysid, compid
            self.autopilot_type = int(msg.autopilot)
            self._mav = r.MAVLink(None, srcSystem=sysid, srcComponent=self.params.scan_compid)
            if self.signing is not None:
                self.signing.attach(self._mav, self.params.scan_link_id)
            log.warning("autopilot found sysid=%d compid=%d autopilot=%d", sysid, compid,
                        msg.autopilot)
            self.record.add_event(now_s, "autopilot", f"sysid={sysid} compid={compid}")
            return
        if (sysid, compid) != (self.ap_sysid, self.ap_compid):
            return
        on_truth = now_s - self._truth_s <= self.params.truth_stale_s
        if kind == "ATTITUDE" and math.isfinite(msg.yaw):
            if not on_truth:
                self.yaw_rad = float(msg.yaw)
        elif kind == "LOCAL_POSITION_NED":
            pos = np.array([msg.x, msg.y, msg.z], dtype=float)
            vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
            if not (np.isfinite(pos).all() and np.isfinite(vel).all()):
                return
            if on_truth and self.truth is not None:
                self.estimate_error_m.append(float(np.hypot(*(pos - self.truth.pos_ned_m)[:2])))
            else:
                self._take(now_s, Pose(pos, vel, self.yaw_rad or 0.0), "estimate")
        elif kind == "GPS_GLOBAL_ORIGIN":  # an unset one (zeros) does not undo a set one
            self.origin = Origin.from_msg(msg) or self.origin
        elif self.origin is not None and kind == self._truth_name():
            pose = truth_pose(msg, self.origin, self.autopilot_type)
            if pose is not None:
                self.truth, self._truth_s = pose, now_s
                self._take(now_s, pose, kind)

    def _take(self, now_s: float, pose: Pose, source: str) -> None:
        """Place the vehicle at ``pose``, from ``source`` (an event when the source changes)."""
        if self.record.meta.get("position_source") != source:
            self.record.meta["position_source"] = source
            self.record.add_event(now_s, "position_source", source)
            log.warning("position from %s", source)
        self.pos_ned_m, self.vel_ned_m_s, self.yaw_rad = (pose.pos_ned_m, pose.vel_ned_m_s,
                                                           pose.yaw_rad)
        self.record.add_sample(now_s, pose.pos_ned_m, pose.vel_ned_m_s, pose.yaw_rad)

    def _request_truth(self, now_s: float) -> None:
        """Ask for the truth stream and the EKF origin until the truth flows."""
        p = self.params
        if (self._truth_name() is None or self._mav is None
                or now_s - self._truth_s <= p.truth_stale_s or now_s < self._next_truth_request_s):
            return
        self._next_truth_request_s = now_s + p.truth_request_s
        r = mavlink
        target = (self.ap_sysid, self.ap_compid)
        self._send(self._mav.command_long_encode(
            *target, r.MAV_CMD_SET_MESSAGE_INTERVAL, 0, TRUTH_MESSAGE[self.autopilot_type][0],
            1e6 / p.truth_rate_hz, 0, 0, 0, 0, 0), self.autopilot)
        if self.origin is None:
            self._send(self._mav.command_long_encode(
                *target, r.MAV_CMD_REQUEST_MESSAGE, 0, r.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
                0, 0, 0, 0, 0, 0), self.autopilot)

    def _send(self, msg: Any, dest: Link) -> None:
        dest.write(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256

    def finish(self) -> None:
        """Put how far the estimate was from the truth into the record's summary."""
        err = self.estimate_error_m
        if err:
            self.record.meta["estimate_error_m"] = {
                "samples": len(err), "median": round(float(np.median(err)), 3),
                "p95": round(float(np.percentile(err, 95)), 3),
                "max": round(float(np.max(err)), 3)}

    def _outage(self, now_s: float) -> bool:
        """Whether now_s is in the scan outage (its start and end go into the record)."""
        p, first = self.params, self._first_setpoint_s
        inside = (p.scan_outage_s > 0.0 and first is not None
                  and 0.0 <= now_s - first - p.scan_outage_at_s < p.scan_outage_s)
        if inside != self._in_outage:
            self._in_outage = inside
            self.record.add_event(now_s, "scan_outage", "start" if inside else "end")
            log.warning("scan outage %s", "start" if inside else "end")
        return inside

    def _send_scan(self, now_s: float) -> None:
        if (self._mav is None or self.pos_ned_m is None or self.yaw_rad is None
                or self._outage(now_s)):
            return
        scan = cast_scan(self.world.cylinders, self.pos_ned_m[:2], self.yaw_rad, self.lidar,
                         self.rng)
        p = self.params
        for f in encode_obstacle_distance(scan, p.lidar_sectors, p.lidar_fine):
            msg = self._mav.obstacle_distance_encode(
                int(now_s * 1e6), f["sensor_type"], f["distances"], f["increment"],
                f["min_distance"], f["max_distance"], f["increment_f"], f["angle_offset"],
                f["frame"])
            self._send(msg, self.companion)
        self.scans_sent += 1

    def step_once(self, now_s: float) -> None:
        for msg in self.autopilot.recv():
            if msg.get_type() == "BAD_DATA":
                self.dropped_bad += 1
                continue
            self._observe(msg, now_s)
            if self._ours(msg):
                self.kept_back += 1
            else:
                self._forward(msg, self.companion, "to_companion")
        for msg in self.companion.recv():
            if self.signing is not None and msg.get_type() != "BAD_DATA" and \
                    not self.signing.accept(msg, "companion"):
                continue
            if self._first_setpoint_s is None and \
                    msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                self._first_setpoint_s = now_s
            self._forward(msg, self.autopilot, "to_autopilot")
        self._request_truth(now_s)
        if now_s >= self._next_scan_s:
            self._next_scan_s = now_s + 1.0 / self.params.lidar_rate_hz
            self._send_scan(now_s)

    def run(self, duration_s: float | None = None) -> None:
        t0 = time.monotonic()
        while not self._stop:
            now_s = time.monotonic() - t0
            if duration_s is not None and now_s >= duration_s:
                break
            self.step_once(now_s)
            time.sleep(self.params.idle_sleep_s)
        self.finish()
        log.info("proxy stopped forwarded=%s kept_back=%d scans=%d bad=%d signing_rejected=%s "
                 "rejected_address=%s", self.forwarded, self.kept_back, self.scans_sent,
                 self.dropped_bad,
                 "off" if self.signing is None else dict(self.signing.rejected),
                 getattr(self.autopilot, "rejected_address", 0))


def run_proxy(args: argparse.Namespace) -> int:
    """Entry point of ``scp-sim proxy`` (arguments from sim_bridge.cli)."""
    try:
        world = load_world(args.world)
        signing = None
        if getattr(args, "signing_key", None):
            signing = AutopilotSigning(load_key(args.signing_key))
        ap = FirmwareLink("autopilot", open_link(args.autopilot_url), pins=None if signing
                          is None else lambda m: signing.signed_by_key(bytes(m.get_msgbuf())))
        comp = Link("companion", open_link(args.companion_url))
    except (WorldError, SigningKeyError, ValueError) as exc:
        print(f"scp-sim proxy: {exc}", file=sys.stderr)
        return 1
    params = ProxyParams(lidar_rate_hz=args.lidar_rate, lidar_sectors=args.lidar_sectors,
                         lidar_fine=args.lidar_fine, truth=args.position == "truth",
                         scan_outage_at_s=args.scan_outage[0],
                         scan_outage_s=args.scan_outage[1])
    proxy = Proxy(world, ap, comp, params, LidarParams(), np.random.default_rng(args.seed),
                  signing)
    install_stop(proxy.stop)
    log.info("proxy world=%s autopilot=%s companion=%s", world.name, args.autopilot_url,
             args.companion_url)
    try:
        proxy.run(args.duration)
    finally:
        for link in (ap, comp):
            with contextlib.suppress(OSError):
                link.conn.close()
        if args.record:
            path = proxy.record.to_json(Path(args.record))
            log.info("record written to %s summary=%s", path, proxy.record.summary())
    return 0
