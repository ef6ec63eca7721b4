"""Autopilot personalities: what a PX4 or an ArduPilot Copter says and does over MAVLink.

An ``Autopilot`` is a socket-free state machine. The bridge hands it every decoded message
(``handle``), asks it once per physics step for the vehicle command (``control``), and asks it
for telemetry (``build``) at the intervals it keeps in ``intervals_s`` (sim seconds per
message id). All times are simulation seconds since boot.

Behaviour shared by both personalities lives in ``Autopilot``; ``Px4`` and ``ArduPilot``
supply the mode tables, HEARTBEAT encoding, ACK codes and the offboard / guided rules that
DESIGN.md section 3 records from real SITL:

- PX4: OFFBOARD is refused (TEMPORARILY_REJECTED) unless setpoints have streamed for
  ``offboard_warmup_s`` (gaps < ``stream_gap_s``); in OFFBOARD, ``offboard_loss_s``
  (COM_OF_LOSS_T) without a setpoint fails over to Position mode; frames 1 and 8 only; streams
  LOCAL_POSITION_NED, ODOMETRY and ATTITUDE by default; yaw not given -> holds heading.
- ArduPilot: GUIDED keeps the last velocity for ``guided_timeout_s`` (GUID_TIMEOUT) then
  brakes and holds; frames 1, 7, 8, 9 (anything else means "stop"); streams only HEARTBEAT
  until asked; refuses ODOMETRY; yaw and yaw rate ignored -> nose into the direction of travel.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.physics.sim import Simulation
from sim_bridge.physics.vehicle import VehicleState

log = logging.getLogger(__name__)

EARTH_RADIUS_M = 6378137.0
FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2 that forces arm / disarm
MSG_ODOMETRY = mavlink.MAVLINK_MSG_ID_ODOMETRY
MSG_SET_MODE = mavlink.MAVLINK_MSG_ID_SET_MODE

# type_mask bits of SET_POSITION_TARGET_LOCAL_NED
_IGNORE_POS = 0b111
_IGNORE_VEL = 0b111000
_IGNORE_YAW = 1024
_IGNORE_YAW_RATE = 2048

_HEALTH_ALWAYS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
)
_HEALTH_AFTER_BOOT = (
    mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_PREARM_CHECK
)


@dataclass(frozen=True)
class AutopilotParams:
    """Timing and behaviour constants of a personality (sim seconds, metres)."""

    boot_time_s: float
    home_lat_deg: float
    home_lon_deg: float
    home_alt_amsl_m: float
    takeoff_alt_m: float = 2.5
    offboard_warmup_s: float = 1.0
    stream_gap_s: float = 0.5
    offboard_loss_s: float = 1.0
    guided_timeout_s: float = 3.0
    stick_timeout_s: float = 1.0
    stick_takeover: float = 0.3
    pilot_speed_m_s: float = 3.0
    manual_takeoff_alt_m: float = 1.0
    pilot_climb_m_s: float = 1.0
    pilot_yaw_rate_rad_s: float = 1.0
    pos_gain_1_s: float = 1.0
    yaw_gain_1_s: float = 2.0
    disarm_after_land_s: float = 1.0

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        if self.boot_time_s < 0.0:
            raise ValueError(f"boot_time_s must be >= 0, got {self.boot_time_s}")
        if self.takeoff_alt_m <= 0.0:
            raise ValueError(f"takeoff_alt_m must be > 0, got {self.takeoff_alt_m}")


@dataclass
class Setpoint:
    """The last accepted external setpoint (NED); None fields are not commanded."""

    time_s: float
    vel_ned_m_s: np.ndarray | None = None  # (3,)
    pos_ned_m: np.ndarray | None = None  # (3,)
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None


@dataclass
class Sticks:
    """Pilot sticks in [-1, 1]: forward, right, up, yaw (clockwise)."""

    time_s: float = -math.inf
    forward: float = 0.0
    right: float = 0.0
    up: float = 0.0
    yaw: float = 0.0

    def deflection(self) -> float:
        return max(abs(self.forward), abs(self.right), abs(self.up), abs(self.yaw))


@dataclass
class Counters:
    """Rejected / ignored input, for logs and tests."""

    nan_setpoints: int = 0
    bad_frame_setpoints: int = 0
    foreign_target: int = 0
    unsupported_commands: int = 0
    by_name: dict[str, int] = field(default_factory=dict)

    def bump(self, name: str) -> int:
        self.by_name[name] = self.by_name.get(name, 0) + 1
        return self.by_name[name]


class Reply:
    """A message to send: to the sender of the handled message only, or to every link."""

    __slots__ = ("msg", "to_sender")

    def __init__(self, msg: Any, to_sender: bool) -> None:
        self.msg = msg
        self.to_sender = to_sender


class Autopilot:
    """Shared autopilot behaviour; subclasses define the mode table and dialect details."""

    name = "autopilot"
    autopilot_type = mavlink.MAV_AUTOPILOT_GENERIC
    flight_sw_version = 0
    setpoint_frames: frozenset[int] = frozenset()
    default_intervals_s: ClassVar[dict[int, float]] = {}
    refused_streams: frozenset[int] = frozenset()
    # behaviour kinds a mode maps to: hold, pilot, external, takeoff, land
    needs_position = frozenset({"hold", "external", "takeoff", "land"})

    def __init__(self, params: AutopilotParams, sim: Simulation, sysid: int = 1,
                 compid: int = 1) -> None:
        self.params = params
        self.sim = sim
        self.sysid = sysid
        self.compid = compid
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.armed = False
        self.mode = self.initial_mode()
        self.setpoint: Setpoint | None = None
        self.stream_start_s: float | None = None
        self.last_setpoint_s = -math.inf
        self.sticks = Sticks()
        self.landed_since_s: float | None = None
        self.counters = Counters()
        self.intervals_s: dict[int, float] = dict(self.default_intervals_s)
        self.home_ned_m = np.array([*sim.vehicle.pos_ned_m[:2], 0.0])
        self.booted = False
        self.crash_reported = False
        self.pending: list[Reply] = []

    # ----- personality hooks -------------------------------------------------------------
    def initial_mode(self) -> Any:
        raise NotImplementedError

    def behaviour(self, mode: Any) -> str:
        raise NotImplementedError

    def mode_name(self, mode: Any) -> str:
        raise NotImplementedError

    def custom_mode(self) -> int:
        raise NotImplementedError

    def decode_mode(self, base_mode: int, custom_main: float, custom_sub: float) -> Any | None:
        """Mode from DO_SET_MODE params / SET_MODE fields, None if this autopilot has none."""
        raise NotImplementedError

    def mode_after_takeoff(self) -> Any:
        raise NotImplementedError

    def land_mode(self) -> Any:
        raise NotImplementedError

    def result_refused(self) -> int:
        """ACK result for a command refused in the current state (arming checks, mode)."""
        raise NotImplementedError

    def can_enter(self, mode: Any, now_s: float) -> str | None:
        """Why mode cannot be entered now, or None."""
        if self.behaviour(mode) in self.needs_position and not self.booted:
            return "no position estimate yet"
        return None

    def on_setpoint(self, sp: Setpoint) -> None:
        """Accept a validated setpoint (personality may refuse by not storing it)."""
        self.setpoint = sp

    def check_failsafes(self, now_s: float) -> None:
        """Personality failsafes, called every physics step."""

    def takeoff_alt(self, param7: float) -> float | None:
        """Relative takeoff altitude from MAV_CMD_NAV_TAKEOFF param7, None if refused."""
        raise NotImplementedError

    def extra_telemetry(self, msg_id: int, now_s: float) -> Any | None:
        return None

    # ----- state -------------------------------------------------------------------------
    def update(self, now_s: float) -> None:
        """Boot progress, landing detection and auto-disarm, failsafes."""
        if not self.booted and now_s >= self.params.boot_time_s:
            self.booted = True
            self.statustext(mavlink.MAV_SEVERITY_INFO, self.boot_text())
        v = self.sim.vehicle
        if v.state is VehicleState.CRASHED and not self.crash_reported:
            self.crash_reported = True
            self.statustext(mavlink.MAV_SEVERITY_EMERGENCY, "Crash detected: collision")
            self.set_armed(False, "crash")
        if v.state is VehicleState.LANDED and self.armed:
            if self.landed_since_s is None:
                self.landed_since_s = now_s
            elif (self.behaviour(self.mode) == "land"
                  and now_s - self.landed_since_s >= self.params.disarm_after_land_s):
                self.set_armed(False, "landed")
        else:
            self.landed_since_s = None
        if v.state is VehicleState.FLYING and self.behaviour(self.mode) == "takeoff":
            self.set_mode(self.mode_after_takeoff(), "takeoff complete", now_s)
        self.check_failsafes(now_s)

    def boot_text(self) -> str:
        return "EKF ready, GPS 3D fix"

    def set_armed(self, armed: bool, why: str) -> None:
        if armed == self.armed:
            return
        self.armed = armed
        log.warning("armed=%s reason=%s", armed, why)
        self.statustext(mavlink.MAV_SEVERITY_INFO, ("Armed" if armed else "Disarmed") + f" ({why})")
        self.sim.record.add_event(self.sim.time_s, "arm" if armed else "disarm", why)

    def set_mode(self, mode: Any, why: str, now_s: float) -> None:
        if mode == self.mode:
            return
        old = self.mode_name(self.mode)
        self.mode = mode
        kind = self.behaviour(mode)
        if kind == "land":
            self.sim.land()
        log.warning("mode %s -> %s reason=%s", old, self.mode_name(mode), why)
        self.statustext(mavlink.MAV_SEVERITY_INFO, f"Mode {self.mode_name(mode)} ({why})")
        self.sim.record.add_event(now_s, "mode", f"{old} -> {self.mode_name(mode)}: {why}")
        if kind == "external":
            self.on_enter_external(now_s)

    def on_enter_external(self, now_s: float) -> None:
        """Hook when OFFBOARD / GUIDED is entered."""

    def statustext(self, severity: int, text: str) -> None:
        self.pending.append(Reply(self.mav.statustext_encode(severity, text[:50].encode()), False))

    # ----- control -----------------------------------------------------------------------
    def control(self, now_s: float) -> tuple[np.ndarray | None, float | None]:
        """Velocity setpoint (3,) NED or None (brake), and yaw-rate setpoint or None."""
        v = self.sim.vehicle
        if not self.armed:
            return None, 0.0
        kind = self.behaviour(self.mode)
        if kind == "pilot":
            return self._pilot_command(now_s)
        if kind == "external":
            return self.external_command(now_s)
        return None, 0.0 if v.params.yaw_unset == "hold" else None

    def _pilot_command(self, now_s: float) -> tuple[np.ndarray | None, float]:
        s = self.sticks
        if now_s - s.time_s > self.params.stick_timeout_s:
            return None, 0.0
        p = self.params
        if self.sim.vehicle.on_ground:
            if s.up > p.stick_takeover:  # throttle up on the ground: manual take-off
                self.sim.takeoff(p.manual_takeoff_alt_m)
            return None, 0.0
        yaw = self.sim.vehicle.yaw_rad
        fwd, right = s.forward * p.pilot_speed_m_s, s.right * p.pilot_speed_m_s
        vel = np.array([
            fwd * math.cos(yaw) - right * math.sin(yaw),
            fwd * math.sin(yaw) + right * math.cos(yaw),
            -s.up * p.pilot_climb_m_s,
        ])
        return vel, s.yaw * p.pilot_yaw_rate_rad_s

    def external_command(self, now_s: float) -> tuple[np.ndarray | None, float | None]:
        sp = self.setpoint
        v = self.sim.vehicle
        if sp is None:
            return None, 0.0
        vel = np.zeros(3) if sp.vel_ned_m_s is None else sp.vel_ned_m_s.copy()
        if sp.pos_ned_m is not None:
            vel = vel + self.params.pos_gain_1_s * (sp.pos_ned_m - v.pos_ned_m)
        if sp.yaw_rad is not None:
            err = math.remainder(sp.yaw_rad - v.yaw_rad, 2.0 * math.pi)
            return vel, self.params.yaw_gain_1_s * err
        if sp.yaw_rate_rad_s is not None:
            return vel, sp.yaw_rate_rad_s
        return vel, 0.0 if v.params.yaw_unset == "hold" else None

    # ----- input -------------------------------------------------------------------------
    def for_me(self, target_system: int, target_component: int | None = None) -> bool:
        ok_sys = target_system in (0, self.sysid)
        ok_comp = target_component is None or target_component in (0, self.compid)
        return ok_sys and ok_comp

    def ignore(self, what: str, detail: str) -> None:
        n = self.counters.bump(what)
        if n == 1 or n % 50 == 0:
            log.warning("ignored %s count=%d %s", what, n, detail)

    def handle(self, msg: Any, now_s: float) -> list[Reply]:
        """Process one received message; returns the replies (ACKs, requested messages)."""
        kind = msg.get_type()
        replies: list[Reply] = []
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            replies = self._handle_command(msg, now_s)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._handle_setpoint(msg, now_s)
        elif kind == "SET_MODE":
            replies = self._handle_set_mode(msg, now_s)
        elif kind == "MANUAL_CONTROL":
            self._handle_manual_control(msg, now_s)
        elif kind == "RC_CHANNELS_OVERRIDE":
            self._handle_rc_override(msg, now_s)
        elif kind == "REQUEST_DATA_STREAM":
            self.handle_request_data_stream(msg)
        replies.extend(self.pending)
        self.pending.clear()
        return replies

    def take_pending(self) -> list[Reply]:
        out, self.pending = self.pending, []
        return out

    def _ack(self, msg: Any, command: int, result: int) -> Reply:
        ack = self.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(),
                                          msg.get_srcComponent())
        return Reply(ack, True)

    def _handle_command(self, msg: Any, now_s: float) -> list[Reply]:
        if not self.for_me(msg.target_system, msg.target_component):
            self.counters.foreign_target += 1
            self.ignore("foreign_target_command",
                        f"command={msg.command} target={msg.target_system}/{msg.target_component}")
            return []
        params = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_INT":
            params += [float(msg.x), float(msg.y), msg.z]
        else:
            params += [msg.param5, msg.param6, msg.param7]
        result, extra = self.command(msg.command, params, now_s)
        log.info("command %d params=%s -> result %d", msg.command,
                 [round(p, 3) if math.isfinite(p) else p for p in params], result)
        out = [self._ack(msg, msg.command, result)]
        out.extend(Reply(m, True) for m in extra)
        return out

    def command(self, cmd: int, p: list[float], now_s: float) -> tuple[int, list[Any]]:
        """Execute a command; returns (MAV_RESULT, messages to send after the ACK)."""
        r = mavlink
        if cmd == r.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_command(p, now_s), []
        if cmd == r.MAV_CMD_DO_SET_MODE:
            mode = self.decode_mode(int(p[0]) if math.isfinite(p[0]) else 0, p[1], p[2])
            return self._mode_command(mode, now_s), []
        if cmd == r.MAV_CMD_NAV_TAKEOFF:
            return self._takeoff_command(p[6], now_s), []
        if cmd == r.MAV_CMD_NAV_LAND:
            if not self.armed or self.sim.vehicle.on_ground:
                return self.result_refused(), []
            self.set_mode(self.land_mode(), "land command", now_s)
            return r.MAV_RESULT_ACCEPTED, []
        if cmd == r.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._interval_command(p[0], p[1]), []
        if cmd == r.MAV_CMD_REQUEST_MESSAGE:
            built = self.build(int(p[0]), now_s) if math.isfinite(p[0]) else None
            return (r.MAV_RESULT_ACCEPTED, [built]) if built is not None else (
                r.MAV_RESULT_DENIED, [])
        if cmd == r.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return r.MAV_RESULT_ACCEPTED, [self.build(r.MAVLINK_MSG_ID_AUTOPILOT_VERSION, now_s)]
        if cmd == r.MAV_CMD_GET_HOME_POSITION:
            if not self.booted:
                return r.MAV_RESULT_TEMPORARILY_REJECTED, []
            return r.MAV_RESULT_ACCEPTED, [self.build(r.MAVLINK_MSG_ID_HOME_POSITION, now_s)]
        self.counters.unsupported_commands += 1
        self.ignore("unsupported_command", f"command={cmd}")
        return r.MAV_RESULT_UNSUPPORTED, []

    def _arm_command(self, p: list[float], now_s: float) -> int:
        force = math.isfinite(p[1]) and int(p[1]) == FORCE_MAGIC
        v = self.sim.vehicle
        if p[0] == 1.0:
            if self.armed:
                return mavlink.MAV_RESULT_ACCEPTED
            why = None
            if not self.booted and not force:
                why = "Arming denied: EKF / GPS not ready"
            elif v.state is VehicleState.CRASHED:
                why = "Arming denied: vehicle crashed"
            elif self.behaviour(self.mode) == "land":
                why = "Arming denied: in land mode"
            if why is not None:
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, why)
                log.warning("%s", why)
                return self.result_refused()
            self.set_armed(True, "command")
            return mavlink.MAV_RESULT_ACCEPTED
        if p[0] == 0.0:
            if not v.on_ground and v.state is not VehicleState.CRASHED and not force:
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Disarming denied: in air")
                return self.result_refused()
            self.set_armed(False, "command")
            return mavlink.MAV_RESULT_ACCEPTED
        return mavlink.MAV_RESULT_DENIED

    def _mode_command(self, mode: Any | None, now_s: float) -> int:
        if mode is None:
            return mavlink.MAV_RESULT_UNSUPPORTED
        why = self.can_enter(mode, now_s)
        if why is not None:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                            f"{self.mode_name(mode)} denied: {why}")
            log.warning("mode %s refused: %s", self.mode_name(mode), why)
            return self.result_refused()
        self.set_mode(mode, "command", now_s)
        return mavlink.MAV_RESULT_ACCEPTED

    def _takeoff_command(self, param7: float, now_s: float) -> int:
        alt = self.takeoff_alt(param7)
        v = self.sim.vehicle
        if alt is None or not self.armed or not v.on_ground or not self.booted:
            log.warning("takeoff refused armed=%s state=%s alt=%s", self.armed, v.state.value, alt)
            return self.result_refused()
        self.sim.takeoff(alt)
        self.enter_takeoff(now_s)
        return mavlink.MAV_RESULT_ACCEPTED

    def enter_takeoff(self, now_s: float) -> None:
        raise NotImplementedError

    def _interval_command(self, msg_id: float, interval_us: float) -> int:
        if not (math.isfinite(msg_id) and math.isfinite(interval_us)):
            return mavlink.MAV_RESULT_DENIED
        mid = int(msg_id)
        if mid in self.refused_streams or mid not in self.streamable():
            log.warning("SET_MESSAGE_INTERVAL refused for message id %d", mid)
            return mavlink.MAV_RESULT_DENIED
        if interval_us < 0:
            self.intervals_s.pop(mid, None)
        elif interval_us == 0:
            default = self.default_intervals_s.get(mid)
            if default is None:
                self.intervals_s.pop(mid, None)
            else:
                self.intervals_s[mid] = default
        else:
            self.intervals_s[mid] = interval_us / 1e6
        return mavlink.MAV_RESULT_ACCEPTED

    def streamable(self) -> frozenset[int]:
        r = mavlink
        return frozenset({
            r.MAVLINK_MSG_ID_HEARTBEAT, r.MAVLINK_MSG_ID_SYS_STATUS, r.MAVLINK_MSG_ID_ATTITUDE,
            r.MAVLINK_MSG_ID_LOCAL_POSITION_NED, r.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
            r.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, r.MAVLINK_MSG_ID_HOME_POSITION, MSG_ODOMETRY,
            r.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
        }) - self.refused_streams

    def handle_request_data_stream(self, msg: Any) -> None:
        """Legacy REQUEST_DATA_STREAM; PX4 ignores it."""

    def _setpoint_from(self, msg: Any, now_s: float) -> Setpoint | None:
        """Validate a SET_POSITION_TARGET_LOCAL_NED; None (with a log line) if unusable."""
        mask = msg.type_mask
        use_pos = (mask & _IGNORE_POS) != _IGNORE_POS
        use_vel = (mask & _IGNORE_VEL) != _IGNORE_VEL
        use_yaw = not mask & _IGNORE_YAW
        use_rate = not mask & _IGNORE_YAW_RATE
        used = []
        if use_pos:
            used += [msg.x, msg.y, msg.z]
        if use_vel:
            used += [msg.vx, msg.vy, msg.vz]
        if use_yaw:
            used.append(msg.yaw)
        if use_rate:
            used.append(msg.yaw_rate)
        if not all(math.isfinite(x) for x in used):
            self.counters.nan_setpoints += 1
            self.ignore("nan_setpoint", f"type_mask=0x{mask:04X}")
            return None
        if not (use_pos or use_vel):
            self.ignore("setpoint_without_position_or_velocity", f"type_mask=0x{mask:04X}")
            return None
        v = self.sim.vehicle
        frame = msg.coordinate_frame
        vel = np.array([msg.vx, msg.vy, msg.vz]) if use_vel else None
        pos = np.array([msg.x, msg.y, msg.z]) if use_pos else None
        if frame in (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED):
            c, s = math.cos(v.yaw_rad), math.sin(v.yaw_rad)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            vel = None if vel is None else rot @ vel
            pos = None if pos is None else v.pos_ned_m + rot @ pos
        elif frame == mavlink.MAV_FRAME_LOCAL_OFFSET_NED and pos is not None:
            pos = v.pos_ned_m + pos
        return Setpoint(now_s, vel, pos, msg.yaw if use_yaw else None,
                        msg.yaw_rate if use_rate else None)

    def _handle_setpoint(self, msg: Any, now_s: float) -> None:
        if not self.for_me(msg.target_system, msg.target_component):
            self.counters.foreign_target += 1
            self.ignore("foreign_target_setpoint", f"target={msg.target_system}")
            return
        if msg.coordinate_frame not in self.setpoint_frames:
            self.counters.bad_frame_setpoints += 1
            self.ignore("unsupported_frame_setpoint", f"frame={msg.coordinate_frame}")
            self.on_bad_frame(now_s)
            return
        sp = self._setpoint_from(msg, now_s)
        if sp is None:
            return
        if now_s - self.last_setpoint_s > self.params.stream_gap_s or self.stream_start_s is None:
            self.stream_start_s = now_s
        self.last_setpoint_s = now_s
        self.on_setpoint(sp)

    def on_bad_frame(self, now_s: float) -> None:
        """What an unsupported setpoint frame does (PX4: nothing)."""

    def _handle_set_mode(self, msg: Any, now_s: float) -> list[Reply]:
        if not self.for_me(msg.target_system):
            self.counters.foreign_target += 1
            self.ignore("foreign_target_set_mode", f"target={msg.target_system}")
            return []
        mode = self.decode_set_mode(msg.base_mode, msg.custom_mode)
        result = self._mode_command(mode, now_s)
        return self.set_mode_ack(msg, result)

    def decode_set_mode(self, base_mode: int, custom_mode: int) -> Any | None:
        raise NotImplementedError

    def set_mode_ack(self, msg: Any, result: int) -> list[Reply]:
        return []

    def _handle_manual_control(self, msg: Any, now_s: float) -> None:
        if msg.target != self.sysid:
            self.ignore("foreign_target_manual_control", f"target={msg.target}")
            return
        vals = [msg.x / 1000.0, msg.y / 1000.0, (msg.z - 500) / 500.0, msg.r / 1000.0]
        self._set_sticks([min(max(x, -1.0), 1.0) for x in vals], now_s)

    def _handle_rc_override(self, msg: Any, now_s: float) -> None:
        if not self.for_me(msg.target_system, msg.target_component):
            self.ignore("foreign_target_rc_override", f"target={msg.target_system}")
            return
        raw = [msg.chan1_raw, msg.chan2_raw, msg.chan3_raw, msg.chan4_raw]
        if any(c in (0, 65535) for c in raw):
            self.sticks = Sticks()  # released: back to the (absent) radio
            return
        def norm(pwm: int) -> float:
            return min(max((pwm - 1500) / 500.0, -1.0), 1.0)
        # ch1 roll (right +), ch2 pitch (low = forward), ch3 throttle, ch4 yaw
        self._set_sticks([-norm(raw[1]), norm(raw[0]), norm(raw[2]), norm(raw[3])], now_s)

    def _set_sticks(self, vals: list[float], now_s: float) -> None:
        self.sticks = Sticks(now_s, *vals)
        self.on_sticks(now_s)

    def on_sticks(self, now_s: float) -> None:
        """Personality reaction to pilot input (PX4: take over from auto modes)."""

    # ----- telemetry ---------------------------------------------------------------------
    def base_mode(self) -> int:
        r = mavlink
        b = r.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | r.MAV_MODE_FLAG_STABILIZE_ENABLED
        kind = self.behaviour(self.mode)
        if kind == "external":
            b |= r.MAV_MODE_FLAG_GUIDED_ENABLED
        elif kind != "pilot":
            b |= r.MAV_MODE_FLAG_AUTO_ENABLED | r.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            b |= r.MAV_MODE_FLAG_SAFETY_ARMED
        return b

    def system_status(self) -> int:
        if not self.booted:
            return mavlink.MAV_STATE_BOOT
        return mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY

    def landed_state(self) -> int:
        s = self.sim.vehicle.state
        return {
            VehicleState.LANDED: mavlink.MAV_LANDED_STATE_ON_GROUND,
            VehicleState.CRASHED: mavlink.MAV_LANDED_STATE_ON_GROUND,
            VehicleState.TAKING_OFF: mavlink.MAV_LANDED_STATE_TAKEOFF,
            VehicleState.LANDING: mavlink.MAV_LANDED_STATE_LANDING,
        }.get(s, mavlink.MAV_LANDED_STATE_IN_AIR)

    def global_position(self, pos_ned_m: np.ndarray) -> tuple[int, int, int, int]:
        """(lat e7, lon e7, alt AMSL mm, relative alt mm) of a local NED position."""
        p = self.params
        lat0 = math.radians(p.home_lat_deg)
        dn, de = pos_ned_m[0] - self.home_ned_m[0], pos_ned_m[1] - self.home_ned_m[1]
        lat = p.home_lat_deg + math.degrees(dn / EARTH_RADIUS_M)
        lon = p.home_lon_deg + math.degrees(de / (EARTH_RADIUS_M * math.cos(lat0)))
        rel_m = -float(pos_ned_m[2])
        return (round(lat * 1e7), round(lon * 1e7), round((p.home_alt_amsl_m + rel_m) * 1000),
                round(rel_m * 1000))

    def build(self, msg_id: int, now_s: float) -> Any | None:
        """Encode telemetry message msg_id from the current state, None if not available."""
        r = mavlink
        v = self.sim.vehicle
        t_ms = int(now_s * 1000) & 0xFFFFFFFF
        pos, vel, yaw = v.pos_ned_m, v.vel_ned_m_s, v.yaw_rad
        if msg_id == r.MAVLINK_MSG_ID_HEARTBEAT:
            return self.mav.heartbeat_encode(r.MAV_TYPE_QUADROTOR, self.autopilot_type,
                                             self.base_mode(), self.custom_mode(),
                                             self.system_status())
        if msg_id == r.MAVLINK_MSG_ID_SYS_STATUS:
            present = _HEALTH_ALWAYS | _HEALTH_AFTER_BOOT
            health = _HEALTH_ALWAYS | (_HEALTH_AFTER_BOOT if self.booted else 0)
            return self.mav.sys_status_encode(present, present, health, 250, 16000, 500, 90,
                                              0, 0, 0, 0, 0, 0)
        if msg_id == r.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return self.mav.local_position_ned_encode(t_ms, *pos.tolist(), *vel.tolist())
        if msg_id == r.MAVLINK_MSG_ID_ATTITUDE:
            return self.mav.attitude_encode(t_ms, 0.0, 0.0, yaw, 0.0, 0.0, v.yaw_rate_rad_s)
        if msg_id == MSG_ODOMETRY and MSG_ODOMETRY not in self.refused_streams:
            c, s = math.cos(yaw), math.sin(yaw)
            vel_frd = [c * vel[0] + s * vel[1], -s * vel[0] + c * vel[1], float(vel[2])]
            nan21 = [math.nan] * 21
            return self.mav.odometry_encode(
                int(now_s * 1e6), r.MAV_FRAME_LOCAL_NED, r.MAV_FRAME_BODY_FRD, *pos.tolist(),
                [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], *vel_frd, 0.0, 0.0,
                v.yaw_rate_rad_s, nan21, nan21, 0, r.MAV_ESTIMATOR_TYPE_GPS_INS, 100)
        if msg_id == r.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return self.mav.extended_sys_state_encode(r.MAV_VTOL_STATE_UNDEFINED,
                                                      self.landed_state())
        if msg_id == r.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon, alt, rel = self.global_position(pos)
            hdg = round(math.degrees(yaw) % 360.0 * 100) % 36000
            return self.mav.global_position_int_encode(
                t_ms, lat, lon, alt, rel, *[round(x * 100) for x in vel.tolist()], hdg)
        if msg_id == r.MAVLINK_MSG_ID_HOME_POSITION:
            if not self.booted:
                return None
            lat, lon, alt, _ = self.global_position(self.home_ned_m)
            return self.mav.home_position_encode(lat, lon, alt, *self.home_ned_m.tolist(),
                                                 [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                                 int(now_s * 1e6))
        if msg_id == r.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (r.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | r.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | r.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                    | r.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
            return self.mav.autopilot_version_encode(
                caps, self.flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
                0x5C9_5111 + self.sysid)
        return self.extra_telemetry(msg_id, now_s)
