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

The world is laid out in the autopilot's local NED frame (its EKF origin), so place the
world's start where the vehicle's local position is at take-off. The proxy runs in real time
(time_s = wall seconds since start); it needs LOCAL_POSITION_NED and ATTITUDE to flow, which
the companion requests from ArduPilot itself (PX4 streams them by default).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink.bridge import Link, open_link
from sim_bridge.mavlink.obstacle_distance import encode_obstacle_distance
from sim_bridge.mavlink.signing import AutopilotSigning, SigningKeyError, load_key
from sim_bridge.physics.lidar import LidarParams, cast_scan
from sim_bridge.physics.record import FlightRecord
from sim_bridge.physics.world import World, WorldError, load_world
from sim_bridge.signals import install_stop

log = logging.getLogger(__name__)

MAV_COMP_ID_PERIPHERAL = 158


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

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lidar_rate_hz) and self.lidar_rate_hz > 0):
            raise ValueError(f"lidar_rate_hz must be finite and > 0, got {self.lidar_rate_hz}")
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
        self._mav: Any = None
        self._next_scan_s = 0.0
        self._stop = False
        self.forwarded = {"to_companion": 0, "to_autopilot": 0}
        self.dropped_bad = 0
        self.scans_sent = 0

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

    def _observe(self, msg: Any, now_s: float) -> None:
        r = mavlink
        kind = msg.get_type()
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if (kind == "HEARTBEAT" and self.ap_sysid is None
                and msg.autopilot != r.MAV_AUTOPILOT_INVALID):
            self.ap_sysid, self.ap_compid = sysid, compid
            self._mav = r.MAVLink(None, srcSystem=sysid, srcComponent=self.params.scan_compid)
            if self.signing is not None:
                self.signing.attach(self._mav, self.params.scan_link_id)
            log.warning("autopilot found sysid=%d compid=%d autopilot=%d", sysid, compid,
                        msg.autopilot)
            self.record.add_event(now_s, "autopilot", f"sysid={sysid} compid={compid}")
            return
        if (sysid, compid) != (self.ap_sysid, self.ap_compid):
            return
        if kind == "ATTITUDE" and math.isfinite(msg.yaw):
            self.yaw_rad = float(msg.yaw)
        elif kind == "LOCAL_POSITION_NED":
            pos = np.array([msg.x, msg.y, msg.z], dtype=float)
            vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
            if np.isfinite(pos).all() and np.isfinite(vel).all():
                self.pos_ned_m, self.vel_ned_m_s = pos, vel
                self.record.add_sample(now_s, pos, vel, self.yaw_rad or 0.0)

    def _send_scan(self, now_s: float) -> None:
        if self._mav is None or self.pos_ned_m is None or self.yaw_rad is None:
            return
        scan = cast_scan(self.world.cylinders, self.pos_ned_m[:2], self.yaw_rad, self.lidar,
                         self.rng)
        p = self.params
        for f in encode_obstacle_distance(scan, p.lidar_sectors, p.lidar_fine):
            msg = self._mav.obstacle_distance_encode(
                int(now_s * 1e6), f["sensor_type"], f["distances"], f["increment"],
                f["min_distance"], f["max_distance"], f["increment_f"], f["angle_offset"],
                f["frame"])
            buf = msg.pack(self._mav)
            self._mav.seq = (self._mav.seq + 1) % 256
            self.companion.write(buf)
        self.scans_sent += 1

    def step_once(self, now_s: float) -> None:
        for msg in self.autopilot.recv():
            if self._forward(msg, self.companion, "to_companion"):
                self._observe(msg, now_s)
        for msg in self.companion.recv():
            if self.signing is not None and msg.get_type() != "BAD_DATA" and \
                    not self.signing.accept(msg, "companion"):
                continue
            self._forward(msg, self.autopilot, "to_autopilot")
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
        log.info("proxy stopped forwarded=%s scans=%d bad=%d signing_rejected=%s",
                 self.forwarded, self.scans_sent, self.dropped_bad,
                 "off" if self.signing is None else dict(self.signing.rejected))


def run_proxy(args: argparse.Namespace) -> int:
    """Entry point of ``scp-sim proxy`` (arguments from sim_bridge.cli)."""
    try:
        world = load_world(args.world)
        signing = None
        if getattr(args, "signing_key", None):
            signing = AutopilotSigning(load_key(args.signing_key))
        ap = Link("autopilot", open_link(args.autopilot_url))
        comp = Link("companion", open_link(args.companion_url))
    except (WorldError, SigningKeyError, ValueError) as exc:
        print(f"scp-sim proxy: {exc}", file=sys.stderr)
        return 1
    params = ProxyParams(lidar_rate_hz=args.lidar_rate, lidar_sectors=args.lidar_sectors,
                         lidar_fine=args.lidar_fine)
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
