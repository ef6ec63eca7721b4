"""Velocity step responses of a multicopter autopilot, recorded over MAVLink.

The vehicle is taken off and put in the mode where it follows external velocity setpoints
(PX4 OFFBOARD, ArduCopter GUIDED); then a program of constant-velocity segments is streamed
at 20 Hz while LOCAL_POSITION_NED is recorded. The default program has the four manoeuvres
the vehicle model is fitted to: a step from hover to 1.5 m/s, a reversal to -1.5 m/s, a
90-degree turn at 1.5 m/s and a stop. Works the same against real firmware and scp-sim.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.sitl.client import AutopilotClient, ClientError

TAKEOFF_ALT_M = 2.5
STEP_SPEED_M_S = 1.5


@dataclass(frozen=True)
class Segment:
    """Hold one velocity setpoint (NED m/s) for duration_s; ``name`` labels the manoeuvre
    that starts with it."""

    name: str
    duration_s: float
    vel_ned_m_s: tuple[float, float, float]


def default_program(speed_m_s: float = STEP_SPEED_M_S) -> tuple[Segment, ...]:
    """Hover, step to +speed north, reverse to -speed, stop, step north again, turn east, stop."""
    v = speed_m_s
    return (
        Segment("hover", 3.0, (0.0, 0.0, 0.0)),
        Segment("step", 7.0, (v, 0.0, 0.0)),
        Segment("reversal", 8.0, (-v, 0.0, 0.0)),
        Segment("stop", 6.0, (0.0, 0.0, 0.0)),
        Segment("step2", 6.0, (v, 0.0, 0.0)),
        Segment("turn", 7.0, (0.0, v, 0.0)),
        Segment("stop2", 6.0, (0.0, 0.0, 0.0)),
    )


def repeated(program: tuple[Segment, ...], times: int) -> tuple[Segment, ...]:
    """The program flown ``times`` times in a row (later copies named "step#2", ...)."""
    return tuple(Segment(seg.name if k == 0 else f"{seg.name}#{k + 1}", seg.duration_s,
                         seg.vel_ned_m_s) for k in range(times) for seg in program)


@dataclass
class StepRecord:
    """A recorded program: per LOCAL_POSITION_NED sample, time since the program started (s),
    the setpoint in force (NED m/s), the measured velocity (NED m/s) and position (NED m)."""

    source: str
    t_s: np.ndarray  # (N,)
    vel_sp_ned_m_s: np.ndarray  # (N, 3)
    vel_ned_m_s: np.ndarray  # (N, 3)
    pos_ned_m: np.ndarray  # (N, 3)
    segments: tuple[Segment, ...]

    def segment_start_s(self, name: str) -> float:
        t = 0.0
        for seg in self.segments:
            if seg.name == name:
                return t
            t += seg.duration_s
        raise KeyError(name)

    def to_csv(self, path: Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w", newline="") as f:
            f.write(f"# source: {self.source}\n")
            f.write("# program: " + "; ".join(
                f"{s.name} {s.duration_s:g} {s.vel_ned_m_s[0]:g} {s.vel_ned_m_s[1]:g} "
                f"{s.vel_ned_m_s[2]:g}" for s in self.segments) + "\n")
            w = csv.writer(f)
            w.writerow(["t_s", "sp_n", "sp_e", "sp_d", "vn", "ve", "vd", "n", "e", "d"])
            for i in range(len(self.t_s)):
                w.writerow([f"{self.t_s[i]:.3f}", *(f"{x:.4f}" for x in self.vel_sp_ned_m_s[i]),
                            *(f"{x:.4f}" for x in self.vel_ned_m_s[i]),
                            *(f"{x:.4f}" for x in self.pos_ned_m[i])])
        return path

    @classmethod
    def from_csv(cls, path: Path) -> StepRecord:
        lines = Path(path).read_text().splitlines()
        source = lines[0].removeprefix("# source: ")
        segments = []
        for item in lines[1].removeprefix("# program: ").split("; "):
            name, dur, n, e, d = item.split()
            segments.append(Segment(name, float(dur), (float(n), float(e), float(d))))
        data = np.loadtxt(lines[3:], delimiter=",", ndmin=2)
        return cls(source, data[:, 0], data[:, 1:4], data[:, 4:7], data[:, 7:10],
                   tuple(segments))


def take_off(c: AutopilotClient, alt_m: float = TAKEOFF_ALT_M, boot_timeout_s: float = 120.0
             ) -> None:
    """Arm, take off to alt_m and end in the external-setpoint mode, hovering."""
    c.wait_heartbeat(boot_timeout_s)
    for msg_id, hz in ((mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50.0),
                       (mavlink.MAVLINK_MSG_ID_ATTITUDE, 20.0),
                       (mavlink.MAVLINK_MSG_ID_SYS_STATUS, 2.0),
                       (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 2.0)):
        c.set_interval(msg_id, hz)
    if c.kind == "px4":
        _take_off_px4(c, alt_m, boot_timeout_s)
    else:
        _take_off_ardupilot(c, alt_m, boot_timeout_s)


def retry(c: AutopilotClient, send, timeout_s: float, what: str, period_s: float = 2.0):
    deadline = c.clock() + timeout_s
    while True:
        ack = send()
        if ack.result == mavlink.MAV_RESULT_ACCEPTED:
            return ack
        if c.clock() > deadline:
            raise ClientError(f"{what} refused (result {ack.result}) for {timeout_s:g} s: "
                              f"{c.recent_texts()}")
        c.pump(period_s)


def _home_alt_amsl_m(c: AutopilotClient, timeout_s: float) -> float:
    def have_home() -> bool:
        return "HOME_POSITION" in c.tel.latest
    deadline = c.clock() + timeout_s
    while not have_home():
        c.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
        if c.clock() > deadline:
            raise ClientError(f"no HOME_POSITION within {timeout_s:g} s")
        c.pump(1.0)
    return c.tel.latest["HOME_POSITION"].altitude / 1000.0


def _altitude_m(c: AutopilotClient) -> float:
    pos = c.position()
    return -math.inf if pos is None else -pos[2]


def _take_off_px4(c: AutopilotClient, alt_m: float, timeout_s: float) -> None:
    prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK
    c.wait(lambda: (s := c.tel.latest.get("SYS_STATUS")) is not None
           and bool(s.onboard_control_sensors_health & prearm), timeout_s, "PX4 armable")
    home_amsl = _home_alt_amsl_m(c, timeout_s)
    retry(c, c.arm, 20.0, "arm")
    ack = c.command(mavlink.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan, math.nan,
                    home_amsl + alt_m)
    if ack.result != mavlink.MAV_RESULT_ACCEPTED:
        raise ClientError(f"takeoff refused (result {ack.result})")
    c.wait(lambda: _altitude_m(c) > alt_m - 0.15 and c.mode == "AUTO.LOITER", 30.0,
           "PX4 take-off to AUTO.LOITER")
    ack = c.set_mode("OFFBOARD", stream=(0.0, 0.0, 0.0))
    if ack.result != mavlink.MAV_RESULT_ACCEPTED:
        raise ClientError(f"OFFBOARD refused (result {ack.result})")
    c.wait(lambda: c.mode == "OFFBOARD", 5.0, "OFFBOARD", stream=(0.0, 0.0, 0.0))


def _take_off_ardupilot(c: AutopilotClient, alt_m: float, timeout_s: float) -> None:
    """Copter switches modes freely while disarmed (its arming checks catch what is not
    ready) and falls back to its initial mode once its boot completes, so GUIDED is asked
    again until the HEARTBEAT shows it and arming succeeds in it."""
    deadline = c.clock() + timeout_s
    while True:
        if c.mode != "GUIDED":
            c.set_mode("GUIDED")
            c.pump(0.5)
            continue
        if c.arm().result == mavlink.MAV_RESULT_ACCEPTED:
            break
        if c.clock() > deadline:
            raise ClientError(f"ArduCopter not armable within {timeout_s:g} s: "
                              f"{c.recent_texts()}")
        c.pump(2.0)
    # Copter refuses NAV_TAKEOFF until the HEARTBEAT it sends shows it armed
    c.wait(lambda: c.armed, 5.0, "armed in HEARTBEAT")
    retry(c, lambda: c.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, alt_m),
          5.0, "takeoff", period_s=0.5)
    c.wait(lambda: _altitude_m(c) > alt_m - 0.15, 30.0, "ArduCopter take-off")


def fly_program(c: AutopilotClient, segments: Sequence[Segment], source: str) -> StepRecord:
    """Stream the program (the vehicle must already follow setpoints) and record it."""
    t, sp, vel, pos = [], [], [], []
    seen = c.tel.counts["LOCAL_POSITION_NED"]
    start = c.clock()
    for seg in segments:
        end = start + sum(s.duration_s for s in segments[:segments.index(seg) + 1])
        c.send_velocity(seg.vel_ned_m_s)
        while c.clock() < end:
            c.stream_velocity(seg.vel_ned_m_s)
            c.pump(0.005)
            if c.tel.counts["LOCAL_POSITION_NED"] != seen:
                seen = c.tel.counts["LOCAL_POSITION_NED"]
                m = c.tel.latest["LOCAL_POSITION_NED"]
                t.append(c.tel.arrival_s["LOCAL_POSITION_NED"] - start)
                sp.append(seg.vel_ned_m_s)
                vel.append((m.vx, m.vy, m.vz))
                pos.append((m.x, m.y, m.z))
            if c.mode not in ("OFFBOARD", "GUIDED"):
                raise ClientError(f"left the setpoint mode during the program: {c.mode}")
    return StepRecord(source, np.array(t), np.array(sp, dtype=float), np.array(vel),
                      np.array(pos), tuple(segments))
