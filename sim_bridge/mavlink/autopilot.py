"""The autopilot a personality is: flight state, modes, arming, what the vehicle is told to do.

An ``Autopilot`` is a socket-free state machine. The bridge hands it every decoded message
through :func:`sim_bridge.mavlink.inbound.handle` (commands, setpoints, sticks), asks it once
per physics step for the vehicle command (``control``), and encodes its telemetry with
:func:`sim_bridge.mavlink.telemetry.build` at the intervals it keeps in ``intervals_s`` (sim
seconds per message id). All times are simulation seconds since boot.

Behaviour shared by both personalities lives in ``Autopilot``; ``Px4`` and ``ArduPilot``
supply the mode tables, HEARTBEAT encoding, ACK codes and the offboard / guided rules, each
checked against the real SITL firmware by tests/conformance (the module docstrings of px4.py
and ardupilot.py list them). Shared by both firmwares: any mode may be selected while
disarmed (the arming checks catch what is not ready); arming waits for the pre-arm checks
(``prearm_time_s``) and, in a position mode, for the position estimate (``boot_time_s``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink.mission import PX4_MISSION, MissionServer
from sim_bridge.physics.sim import Simulation
from sim_bridge.physics.vehicle import VehicleState

log = logging.getLogger(__name__)

FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2 that forces arm / disarm
MSG_ODOMETRY = mavlink.MAVLINK_MSG_ID_ODOMETRY
MSG_SET_MODE = mavlink.MAVLINK_MSG_ID_SET_MODE

@dataclass(frozen=True)
class AutopilotParams:
    """Timing and behaviour constants of a personality (sim seconds, metres)."""

    boot_time_s: float
    home_lat_deg: float
    home_lon_deg: float
    home_alt_amsl_m: float
    prearm_time_s: float | None = None  # pre-arm checks pass (None: at boot_time_s)
    takeoff_alt_m: float = 2.5
    takeoff_spool_s: float = 0.0  # armed in the takeoff mode: climb this much later
    # the takeoff mode ends this far below its target (half the climb when that is shorter;
    # PX4's NAV_MC_ALT_RAD) and the climb goes on in the mode after it; 0: ends at the target
    takeoff_accept_m: float = 0.0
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
            if value is not None and not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        if self.boot_time_s < 0.0:
            raise ValueError(f"boot_time_s must be >= 0, got {self.boot_time_s}")
        if self.prearm_time_s is not None and not 0.0 <= self.prearm_time_s <= self.boot_time_s:
            raise ValueError(f"prearm_time_s must be in [0, boot_time_s], got "
                             f"{self.prearm_time_s}")
        if self.takeoff_alt_m <= 0.0:
            raise ValueError(f"takeoff_alt_m must be > 0, got {self.takeoff_alt_m}")
        if self.takeoff_accept_m < 0.0:
            raise ValueError(f"takeoff_accept_m must be >= 0, got {self.takeoff_accept_m}")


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
    gps_fix_type = 3  # GPS_RAW_INT.fix_type once the GPS is ready (3D)
    refused_streams: frozenset[int] = frozenset()
    acks_set_mode = False  # answer the SET_MODE message with COMMAND_ACK command=11
    prearm_present = True  # SYS_STATUS marks MAV_SYS_STATUS_PREARM_CHECK present
    projection = "aeqd"  # local NED -> lat/lon (sim_bridge.mavlink.geodesy)
    truth_msg_id: ClassVar[int] = mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION  # SITL's truth
    mission_dialect = PX4_MISSION  # the mission protocol's firmware (sim_bridge.mavlink.mission)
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
        self.last_setpoint_s = -math.inf
        self.sticks = Sticks()
        self.landed_since_s: float | None = None
        self.counters = Counters()
        self.intervals_s: dict[int, float] = dict(self.default_intervals_s)
        self.home_ned_m = np.array([*sim.vehicle.pos_ned_m[:2], 0.0])
        self.booted = False  # the position estimate is ready (EKF / GPS)
        self.prearm_ok = False  # the pre-arm checks pass
        self.takeoff_at_s: float | None = None  # a spooling-up takeoff climbs at this time
        self.crash_reported = False
        self.pending_takeoff_alt_m = params.takeoff_alt_m
        self.pending: list[Reply] = []
        self.mission = MissionServer(self, self.mission_dialect)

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

    def parameters(self) -> dict[str, float]:
        """The firmware parameters PARAM_REQUEST_READ answers (REAL32, by name or index)."""
        raise NotImplementedError

    def result_refused(self) -> int:
        """ACK result for a command refused in the current state (arming checks, mode)."""
        raise NotImplementedError

    def can_enter(self, mode: Any, now_s: float) -> str | None:
        """Why mode cannot be entered now, or None. Disarmed, every mode can."""
        if self.armed and self.behaviour(mode) in self.needs_position and not self.booted:
            return "no position estimate yet"
        return None

    def arming_refusal(self, now_s: float) -> str | None:
        """Why arming is refused now (the text the autopilot sends), or None."""
        if not self.prearm_ok:
            return "PreArm: EKF / GPS not ready"
        if self.behaviour(self.mode) in self.needs_position and not self.booted:
            return "Arm: Need Position Estimate"
        return None

    def unknown_mode_result(self) -> int:
        """ACK result for a mode number this autopilot does not have."""
        return mavlink.MAV_RESULT_UNSUPPORTED

    def request_unavailable_result(self, msg_id: int) -> int:
        """ACK result for MAV_CMD_REQUEST_MESSAGE of a message it cannot send now."""
        return mavlink.MAV_RESULT_DENIED

    def interval_refused_result(self) -> int:
        """ACK result for SET_MESSAGE_INTERVAL of a message it will not stream."""
        return mavlink.MAV_RESULT_DENIED

    def position_known(self) -> bool:
        """Whether the local position (LOCAL_POSITION_NED, GLOBAL_POSITION_INT) is sent."""
        return True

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
        prearm_s = self.params.prearm_time_s
        if not self.prearm_ok and now_s >= (self.params.boot_time_s if prearm_s is None
                                            else prearm_s):
            self.prearm_ok = True
        if not self.booted and now_s >= self.params.boot_time_s:
            self.booted = True
            self.statustext(mavlink.MAV_SEVERITY_INFO, self.boot_text())
        if self.takeoff_at_s is not None and now_s >= self.takeoff_at_s:
            self.takeoff_at_s = None
            if self.armed and self.behaviour(self.mode) == "takeoff":
                self.sim.takeoff(self.pending_takeoff_alt_m)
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
        if self.behaviour(self.mode) == "takeoff" and self._takeoff_reached():
            self.set_mode(self.mode_after_takeoff(), "takeoff complete", now_s, climb_on=True)
        if self.armed:
            self.check_failsafes(now_s)
        self.pending.extend(Reply(m, False) for m in self.mission.tick(now_s))

    def _takeoff_reached(self) -> bool:
        v = self.sim.vehicle
        if v.state is VehicleState.FLYING:
            return True
        accept_m = self.params.takeoff_accept_m
        if self.pending_takeoff_alt_m < accept_m:  # PX4: half a climb shorter than the radius
            accept_m = 0.5 * self.pending_takeoff_alt_m
        return (v.state is VehicleState.TAKING_OFF and accept_m > 0.0
                and v.alt_m >= self.pending_takeoff_alt_m - accept_m)

    def boot_text(self) -> str:
        return "EKF ready, GPS 3D fix"

    def set_armed(self, armed: bool, why: str) -> None:
        if armed == self.armed:
            return
        self.armed = armed
        if (armed and self.behaviour(self.mode) == "takeoff"
                and self.sim.vehicle.on_ground):  # armed in the takeoff mode: it climbs
            self.takeoff_at_s = self.sim.time_s + self.params.takeoff_spool_s
        log.warning("armed=%s reason=%s", armed, why)
        self.statustext(mavlink.MAV_SEVERITY_INFO, ("Armed" if armed else "Disarmed") + f" ({why})")
        self.sim.record.add_event(self.sim.time_s, "arm" if armed else "disarm", why)

    def set_mode(self, mode: Any, why: str, now_s: float, climb_on: bool = False) -> None:
        """Enter mode; a climb still going on stops where it is unless climb_on (the takeoff
        mode's own hand-over) or the mode lands or takes off."""
        if mode == self.mode:
            return
        old = self.mode_name(self.mode)
        self.mode = mode
        kind = self.behaviour(mode)
        if kind == "land":
            self.sim.land()
        elif kind != "takeoff" and not climb_on:
            self.sim.vehicle.level_off()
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

    def take_pending(self) -> list[Reply]:
        out, self.pending = self.pending, []
        return out

    def enter_takeoff(self, now_s: float) -> None:
        raise NotImplementedError

    def takeoff_command(self, param7: float, now_s: float) -> int:
        """MAV_CMD_NAV_TAKEOFF: armed on the ground, climb to the altitude param7 gives."""
        alt = self.takeoff_alt(param7)
        v = self.sim.vehicle
        if alt is None or not self.armed or not v.on_ground or not self.booted:
            log.warning("takeoff refused armed=%s state=%s alt=%s", self.armed, v.state.value,
                        alt)
            return self.result_refused()
        self.sim.takeoff(alt)
        self.enter_takeoff(now_s)
        return mavlink.MAV_RESULT_ACCEPTED

    def streamable(self) -> frozenset[int]:
        r = mavlink
        return frozenset({
            r.MAVLINK_MSG_ID_HEARTBEAT, r.MAVLINK_MSG_ID_SYS_STATUS, r.MAVLINK_MSG_ID_ATTITUDE,
            r.MAVLINK_MSG_ID_LOCAL_POSITION_NED, r.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
            r.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, r.MAVLINK_MSG_ID_HOME_POSITION, MSG_ODOMETRY,
            r.MAVLINK_MSG_ID_EKF_STATUS_REPORT, r.MAVLINK_MSG_ID_MISSION_CURRENT,
            r.MAVLINK_MSG_ID_GPS_RAW_INT, self.truth_msg_id,
        }) - self.refused_streams

    def handle_request_data_stream(self, msg: Any) -> None:
        """Legacy REQUEST_DATA_STREAM; PX4 ignores it."""

    def on_bad_frame(self, now_s: float) -> None:
        """What an unsupported setpoint frame does (PX4: nothing)."""

    def decode_set_mode(self, base_mode: int, custom_mode: int) -> Any | None:
        raise NotImplementedError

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
        if not self.prearm_ok:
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

