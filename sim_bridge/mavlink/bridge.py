"""The bridge: MAVLink sockets, message pump and telemetry scheduler around one Simulation.

One loop owns everything: it reads every link without blocking, hands each message to the
autopilot personality, advances the simulation in fixed physics steps so that sim time runs
``speed`` times wall time, sends the telemetry that is due (the personality's
``intervals_s``), the LiDAR as OBSTACLE_DISTANCE at ``lidar_rate_hz``, and the faults'
delayed packets. Telemetry and STATUSTEXT go to every link; COMMAND_ACKs and requested
messages go back on the link the request came from. Bad input never stops the loop: it is
counted and logged.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import logging
import math
import os
import struct
import time
from dataclasses import dataclass
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink import inbound, telemetry
from sim_bridge.mavlink.autopilot import Autopilot, Reply
from sim_bridge.mavlink.obstacle_distance import encode_obstacle_distance
from sim_bridge.mavlink.signing import AutopilotSigning
from sim_bridge.physics.faults import Faults
from sim_bridge.physics.sim import Simulation

log = logging.getLogger(__name__)

INPUT_ERRORS = (mavlink.MAVError, OSError, ValueError, TypeError, OverflowError, IndexError,
                KeyError, AttributeError, struct.error)


@dataclass(frozen=True)
class BridgeParams:
    """Loop timing and LiDAR output (sim seconds unless named otherwise)."""

    speed: float = 1.0
    physics_dt_s: float = 0.01
    lidar_rate_hz: float = 10.0
    lidar_sectors: int = 72
    lidar_fine: bool = False
    max_lag_s: float = 0.5
    idle_sleep_wall_s: float = 0.001

    def __post_init__(self) -> None:
        for name in ("speed", "physics_dt_s", "lidar_rate_hz", "max_lag_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if not 1 <= self.lidar_sectors <= 72:
            raise ValueError(f"lidar_sectors must be in [1, 72], got {self.lidar_sectors}")


def open_link(url: str, sysid: int = 1, compid: int = 1) -> Any:
    """A pymavlink connection (udpin:, udpout:, tcp:, tcpin:, serial) speaking MAVLink 2."""
    try:
        conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid,
                                          dialect="ardupilotmega", autoreconnect=True)
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot open MAVLink connection {url!r}: {exc}") from exc
    conn.mav.robust_parsing = True
    return conn


class Link:
    """One MAVLink endpoint (companion or ground station) with its own sequence numbers."""

    def __init__(self, name: str, conn: Any) -> None:
        self.name = name
        self.conn = conn
        self.bad_data = 0

    def recv(self) -> list[Any]:
        """Every message waiting on the socket (never blocks, never raises on bad bytes)."""
        out = []
        for _ in range(1000):
            try:
                msg = self.conn.recv_msg()
            except INPUT_ERRORS as exc:
                self.bad_data += 1
                log.warning("link=%s unreadable input (%s) count=%d", self.name, exc,
                            self.bad_data)
                continue
            if msg is None:
                break
            out.append(msg)
        return out

    def pack(self, msg: Any) -> bytes:
        mav = self.conn.mav
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        return buf

    def write(self, buf: bytes) -> None:
        try:
            self.conn.write(buf)
        except OSError as exc:  # peer gone (ECONNREFUSED on UDP, reset TCP): keep running
            log.debug("link=%s write failed: %s", self.name, exc)


class Bridge:
    """Runs a Simulation behind an autopilot personality on one or more MAVLink links."""

    def __init__(self, sim: Simulation, autopilot: Autopilot, links: list[Link],
                 params: BridgeParams, faults: Faults,
                 signing: AutopilotSigning | None = None) -> None:
        if not links:
            raise ValueError("the bridge needs at least one link")
        self.signing: AutopilotSigning | None = None
        self.sim = sim
        self.autopilot = autopilot
        self.links = links
        self.params = params
        self.faults = faults
        if signing is not None:
            self._sign_with(signing)
        self._next_due: dict[int, float] = {}
        self._next_scan_s = 0.0
        self._queue: list[tuple[float, int, Link, bytes]] = []
        self._tie = itertools.count()
        self._stop = False
        self.received = 0
        self.sent = 0
        self.forwarded = 0

    def stop(self) -> None:
        self._stop = True

    # ----- signing -----------------------------------------------------------------------
    def _sign_with(self, signing: AutopilotSigning | None) -> None:
        """Sign on every link (link id = its index, as ArduPilot uses its channel number)
        and check what arrives; None turns signing off."""
        self.signing = signing
        for i, link in enumerate(self.links):
            if signing is not None:
                signing.attach(link.conn.mav, link_id=i)
            else:
                link.conn.mav.signing.secret_key = None
                link.conn.mav.signing.sign_outgoing = False

    def _setup_signing(self, msg: Any) -> None:
        """SETUP_SIGNING as ArduPilot handles it (GCS_Signing.cpp): refused while armed,
        otherwise the key and initial timestamp take effect on every link at once; an
        all-zero key with timestamp 0 turns signing off. PX4 SITL here has no signing: the
        PX4 personality ignores it."""
        ap = self.autopilot
        if ap.name != "ardupilot":
            ap.ignore("setup_signing_unsupported", "PX4 SITL build has no MAVLink signing")
            return
        if ap.armed:
            ap.statustext(mavlink.MAV_SEVERITY_ERROR, "ERROR: Won't setup signing when armed")
            return
        key = bytes(msg.secret_key)
        if not any(key) and msg.initial_timestamp == 0:
            self._sign_with(None)
            log.warning("signing turned off by SETUP_SIGNING")
            return
        signing = AutopilotSigning(key, ap.name)
        signing.timestamp = max(signing.timestamp, msg.initial_timestamp)
        self._sign_with(signing)
        log.warning("signing key installed by SETUP_SIGNING from %d/%d",
                    msg.get_srcSystem(), msg.get_srcComponent())

    # ----- sending -----------------------------------------------------------------------
    def _send(self, msg: Any, links: list[Link], now_s: float, now_wall: float) -> None:
        for link in links:
            delay_s = self.faults.outgoing_delay_s(now_s)
            if delay_s is None:
                continue
            buf = link.pack(msg)
            if delay_s > 0.0:
                due = now_wall + delay_s / self.params.speed
                heapq.heappush(self._queue, (due, next(self._tie), link, buf))
            else:
                link.write(buf)
                self.sent += 1

    def _flush_queue(self, now_wall: float) -> None:
        while self._queue and self._queue[0][0] <= now_wall:
            _, _, link, buf = heapq.heappop(self._queue)
            link.write(buf)
            self.sent += 1

    def _send_replies(self, replies: list[Reply], sender: Link | None, now_s: float,
                      now_wall: float) -> None:
        for r in replies:
            targets = [sender] if r.to_sender and sender is not None else self.links
            self._send(r.msg, targets, now_s, now_wall)

    # ----- receiving ---------------------------------------------------------------------
    def _pump(self, now_s: float, now_wall: float) -> None:
        ap = self.autopilot
        for link in self.links:
            for msg in link.recv():
                self.received += 1
                kind = msg.get_type()
                if kind == "BAD_DATA" or kind.startswith("UNKNOWN"):
                    link.bad_data += 1
                    ap.ignore("bad_or_unknown_message", f"link={link.name} type={kind}")
                    continue
                if self.signing is not None and not self.signing.accept(msg, link.name):
                    continue
                if kind == "SETUP_SIGNING":
                    self._setup_signing(msg)
                    self._send_replies(ap.take_pending(), link, now_s, now_wall)
                    continue
                if self.faults.drop_incoming(now_s):
                    continue
                if msg.get_srcSystem() == ap.sysid and msg.get_srcComponent() == ap.compid:
                    ap.ignore("message_from_own_id", f"link={link.name} type={kind}")
                    continue
                if link.name == "companion":
                    self._route(msg, link)
                try:
                    replies = inbound.handle(ap, msg, now_s)
                except INPUT_ERRORS as exc:
                    ap.ignore("rejected_message", f"link={link.name} type={kind} error={exc}")
                    continue
                self._send_replies(replies, link, now_s, now_wall)

    def _route(self, msg: Any, source: Link) -> None:
        """Forward a broadcast message (no target, or target system 0) from the companion to
        the other links byte for byte, as the firmware's MAVLink routing does (PX4 with
        forwarding on, as its SITL starts every link; ArduPilot always): the ground station
        sees the companion's HEARTBEAT, STATUSTEXT and NAMED_VALUE_FLOAT. The other direction
        (ground station to companion) is not forwarded yet."""
        if getattr(msg, "target_system", 0) != 0:
            return
        buf = msg.get_msgbuf()
        for link in self.links:
            if link is not source:
                link.write(bytes(buf))
                self.forwarded += 1

    # ----- periodic output ---------------------------------------------------------------
    def _telemetry(self, now_s: float, now_wall: float) -> None:
        ap = self.autopilot
        for msg_id, interval_s in list(ap.intervals_s.items()):
            due = self._next_due.get(msg_id, 0.0)
            if now_s < due:
                continue
            nxt = due + interval_s
            self._next_due[msg_id] = nxt if nxt > now_s else now_s + interval_s
            msg = telemetry.build(ap, msg_id, now_s)
            if msg is not None:
                msg = self.faults.gps(
                    msg, now_s, ap.autopilot_type == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
            if msg is None:
                continue
            self._send(self.faults.odometry(msg, now_s), self.links, now_s, now_wall)
        if now_s >= self._next_scan_s:
            self._next_scan_s = now_s + 1.0 / self.params.lidar_rate_hz
            self._send_scan(now_s, now_wall)

    def _send_scan(self, now_s: float, now_wall: float) -> None:
        if self.faults.drop_scan():
            return
        scan = self.sim.scan()
        mav = self.autopilot.mav
        for f in encode_obstacle_distance(scan, self.params.lidar_sectors, self.params.lidar_fine):
            msg = mav.obstacle_distance_encode(
                int(now_s * 1e6), f["sensor_type"], f["distances"], f["increment"],
                f["min_distance"], f["max_distance"], f["increment_f"], f["angle_offset"],
                f["frame"])
            self._send(msg, self.links, now_s, now_wall)

    # ----- loop --------------------------------------------------------------------------
    def step_once(self, now_wall: float, wall0: float) -> float:
        """Pump input, advance physics to the wall clock, send what is due; returns wall0."""
        p = self.params
        ap = self.autopilot
        self._pump(self.sim.time_s, now_wall)
        target_s = (now_wall - wall0) * p.speed
        if target_s - self.sim.time_s > p.max_lag_s:
            behind_s = target_s - self.sim.time_s
            log.warning("falling behind real time by %.2f sim s: slowing down", behind_s)
            wall0 += behind_s / p.speed
            target_s = self.sim.time_s
        while self.sim.time_s + p.physics_dt_s <= target_s + 1e-9:
            now_s = self.sim.time_s
            ap.update(now_s)
            vel, yaw_rate = ap.control(now_s)
            self.sim.step(p.physics_dt_s, vel, yaw_rate)
            self._send_replies(ap.take_pending(), None, now_s, now_wall)
            self._telemetry(self.sim.time_s, now_wall)
        self._flush_queue(now_wall)
        return wall0

    def run(self, duration_s: float | None = None) -> None:
        """Run until stop() or until duration_s of sim time have passed."""
        wall0 = time.monotonic() - self.sim.time_s / self.params.speed
        log.info("bridge running autopilot=%s speed=%.2f links=%s", self.autopilot.name,
                 self.params.speed, ",".join(link.name for link in self.links))
        while not self._stop:
            if duration_s is not None and self.sim.time_s >= duration_s:
                break
            wall0 = self.step_once(time.monotonic(), wall0)
            time.sleep(self.params.idle_sleep_wall_s)
        log.info("bridge stopped sim_time_s=%.2f received=%d sent=%d counters=%s signing=%s",
                 self.sim.time_s, self.received, self.sent, self.autopilot.counters.by_name,
                 "off" if self.signing is None else dict(self.signing.rejected))

    def close(self) -> None:
        for link in self.links:
            with contextlib.suppress(OSError):
                link.conn.close()
