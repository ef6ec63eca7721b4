"""A small blocking MAVLink client that acts as a ground-station script toward one autopilot
(real firmware or scp-sim): identify it, request streams, send commands and wait for their
ACKs, change modes, arm, take off, stream velocity setpoints while waiting for a condition.

For experiments and conformance checks, not for flying missions (that is the daemon's job).
Mode names are the autopilots' own: PX4 ``OFFBOARD``, ``AUTO.LOITER``, ``POSCTL`` ...;
ArduCopter ``GUIDED``, ``LOITER``, ``BRAKE`` ...
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

VEL_ONLY = 0x0DC7
VEL_YAW_RATE = 0x05C7
SETPOINT_PERIOD_S = 0.05

PX4_MODES = {  # name -> (main, sub), px4_custom_mode.h
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "AUTO.READY": (4, 1),
    "AUTO.TAKEOFF": (4, 2), "AUTO.LOITER": (4, 3), "AUTO.MISSION": (4, 4), "AUTO.RTL": (4, 5),
    "AUTO.LAND": (4, 6), "ACRO": (5, 0), "OFFBOARD": (6, 0), "STABILIZED": (7, 0),
}
ARDUCOPTER_MODES = {  # name -> number, ArduCopter/mode.h
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
    "LAND": 9, "POSHOLD": 16, "BRAKE": 17,
}


class ClientError(AssertionError):
    """The autopilot did not do what the client waited for (an AssertionError, so a test that
    uses the client fails with the message)."""


def px4_mode_name(custom_mode: int) -> str:
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    for name, (m, s) in PX4_MODES.items():
        if m == main and (s == sub or main != 4):
            return name
    return f"PX4({main},{sub})"


def arducopter_mode_name(custom_mode: int) -> str:
    for name, number in ARDUCOPTER_MODES.items():
        if number == custom_mode:
            return name
    return f"COPTER({custom_mode})"


@dataclass
class Telemetry:
    """What the client last heard, by message type, and every STATUSTEXT and COMMAND_ACK."""

    latest: dict[str, Any] = field(default_factory=dict)
    arrival_s: dict[str, float] = field(default_factory=dict)
    counts: defaultdict[str, int] = field(default_factory=lambda: defaultdict(int))
    texts: list[tuple[float, str]] = field(default_factory=list)
    acks: list[Any] = field(default_factory=list)


class AutopilotClient:
    """Talks to the first autopilot whose HEARTBEAT arrives on ``conn`` (a pymavlink
    connection); every other sender is ignored."""

    def __init__(self, conn: Any, clock: Callable[[], float] = time.monotonic) -> None:
        self.conn = conn
        self.clock = clock
        self.sysid: int | None = None
        self.compid: int | None = None
        self.kind: str | None = None  # "px4" | "ardupilot"
        self.tel = Telemetry()
        self._t0 = clock()
        self._next_setpoint_s = -math.inf

    # ----- receiving ---------------------------------------------------------------------
    def pump(self, timeout_s: float = 0.0) -> list[Any]:
        """Messages from the autopilot that arrived within timeout_s (at least one read)."""
        out = []
        deadline = self.clock() + timeout_s
        while True:
            msg = self.conn.recv_match(blocking=timeout_s > 0, timeout=max(0.0, min(
                0.02, deadline - self.clock())))
            if msg is not None:
                self._take(msg, out)
                continue
            if self.clock() >= deadline:
                return out

    def _take(self, msg: Any, out: list[Any]) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.sysid is None:
            if kind != "HEARTBEAT" or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                return
            self.sysid, self.compid = src
            self.kind = "px4" if msg.autopilot == mavlink.MAV_AUTOPILOT_PX4 else "ardupilot"
            self.conn.target_system, self.conn.target_component = src
        if src != (self.sysid, self.compid):
            return
        now = self.clock()
        self.tel.latest[kind] = msg
        self.tel.arrival_s[kind] = now
        self.tel.counts[kind] += 1
        if kind == "STATUSTEXT":
            self.tel.texts.append((now, msg.text))
        elif kind == "COMMAND_ACK":
            self.tel.acks.append(msg)
        out.append(msg)

    def wait_heartbeat(self, timeout_s: float = 30.0) -> Any:
        self.wait(lambda: "HEARTBEAT" in self.tel.latest, timeout_s, "no autopilot HEARTBEAT")
        return self.tel.latest["HEARTBEAT"]

    def wait(self, pred: Callable[[], bool], timeout_s: float, what: str,
             stream: Sequence[float] | None = None, yaw_rate: float | None = None) -> float:
        """Pump until pred() holds; returns the seconds waited. While waiting, velocity
        ``stream`` (NED m/s) goes out at 20 Hz when given. ClientError after timeout_s."""
        start = self.clock()
        while True:
            if stream is not None:
                self.stream_velocity(stream, yaw_rate)
            if pred():
                return self.clock() - start
            if self.clock() - start > timeout_s:
                raise ClientError(f"{what} within {timeout_s:g} s")
            self.pump(0.01)

    def recent_texts(self, n: int = 5) -> str:
        """The last n STATUSTEXT lines, for error messages."""
        return " | ".join(text for _, text in self.tel.texts[-n:]) or "no STATUSTEXT"

    def fresh(self, kind: str, max_age_s: float = 2.0) -> Any | None:
        t = self.tel.arrival_s.get(kind)
        if t is None or self.clock() - t > max_age_s:
            return None
        return self.tel.latest[kind]

    # ----- state -------------------------------------------------------------------------
    @property
    def mode(self) -> str | None:
        hb = self.tel.latest.get("HEARTBEAT")
        if hb is None:
            return None
        if self.kind == "px4":
            return px4_mode_name(hb.custom_mode)
        return arducopter_mode_name(hb.custom_mode)

    @property
    def armed(self) -> bool:
        hb = self.tel.latest.get("HEARTBEAT")
        return hb is not None and bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def position(self) -> tuple[float, float, float] | None:
        m = self.tel.latest.get("LOCAL_POSITION_NED")
        return None if m is None else (m.x, m.y, m.z)

    def velocity(self) -> tuple[float, float, float] | None:
        m = self.tel.latest.get("LOCAL_POSITION_NED")
        return None if m is None else (m.vx, m.vy, m.vz)

    # ----- sending -----------------------------------------------------------------------
    def command(self, command: int, *params: float, timeout_s: float = 3.0,
                retries: int = 3, stream: Sequence[float] | None = None) -> Any:
        """COMMAND_LONG; returns its COMMAND_ACK (re-sent up to ``retries`` times, as a GCS
        does). ClientError when none arrives."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        for attempt in range(retries + 1):
            n = len(self.tel.acks)
            self.conn.mav.command_long_send(self.sysid, self.compid, command, attempt, *p)
            try:
                self.wait(lambda n=n: any(a.command == command for a in self.tel.acks[n:]),
                          timeout_s / (retries + 1), "ack", stream)
            except ClientError:
                continue
            return next(a for a in self.tel.acks[n:] if a.command == command)
        raise ClientError(f"no COMMAND_ACK for command {command} after {retries + 1} tries")

    def set_interval(self, msg_id: int, rate_hz: float) -> Any:
        interval_us = -1.0 if rate_hz < 0 else (0.0 if rate_hz == 0 else 1e6 / rate_hz)
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)

    def mode_params(self, name: str) -> tuple[float, float, float]:
        """MAV_CMD_DO_SET_MODE params 1-3 for a mode name of this autopilot."""
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        if self.kind == "px4":
            main, sub = PX4_MODES[name]
            return float(base), float(main), float(sub)
        return float(base), float(ARDUCOPTER_MODES[name]), 0.0

    def set_mode(self, name: str, stream: Sequence[float] | None = None) -> Any:
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, *self.mode_params(name), stream=stream)

    def arm(self, force: bool = False) -> Any:
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 21196.0 if force else 0.0)

    def send_velocity(self, vel_ned_m_s: Sequence[float], yaw_rate_rad_s: float | None = None,
                      frame: int = mavlink.MAV_FRAME_LOCAL_NED) -> None:
        mask = VEL_ONLY if yaw_rate_rad_s is None else VEL_YAW_RATE
        t_ms = int((self.clock() - self._t0) * 1000) & 0xFFFFFFFF
        self.conn.mav.set_position_target_local_ned_send(
            t_ms, self.sysid, self.compid, frame, mask, 0.0, 0.0, 0.0, *map(float, vel_ned_m_s),
            0.0, 0.0, 0.0, 0.0, 0.0 if yaw_rate_rad_s is None else float(yaw_rate_rad_s))
        self._next_setpoint_s = self.clock() + SETPOINT_PERIOD_S

    def stream_velocity(self, vel_ned_m_s: Sequence[float],
                        yaw_rate_rad_s: float | None = None) -> None:
        """send_velocity when the 20 Hz stream is due."""
        if self.clock() >= self._next_setpoint_s:
            self.send_velocity(vel_ned_m_s, yaw_rate_rad_s)
