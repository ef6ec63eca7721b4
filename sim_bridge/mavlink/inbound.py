"""Messages an autopilot receives: commands, velocity setpoints, SET_MODE, pilot sticks.

``handle(ap, msg, now_s)`` validates each message and acts on the :class:`Autopilot`
through its personality hooks (mode decoding, refusal codes, setpoint rules); it returns the
replies. Bad input is counted on ``ap.counters`` and logged at a rate limit, never raised.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink import telemetry
from sim_bridge.mavlink.autopilot import (
    FORCE_MAGIC,
    MSG_SET_MODE,
    Autopilot,
    Reply,
    Setpoint,
    Sticks,
)
from sim_bridge.physics.vehicle import VehicleState

log = logging.getLogger(__name__)

# type_mask bits of SET_POSITION_TARGET_LOCAL_NED
_IGNORE_POS = 0b111
_IGNORE_VEL = 0b111000
_IGNORE_YAW = 1024
_IGNORE_YAW_RATE = 2048


def handle(ap: Autopilot, msg: Any, now_s: float) -> list[Reply]:
    """Process one received message; returns the replies (ACKs, requested messages) and any
    STATUSTEXT the autopilot queued meanwhile."""
    kind = msg.get_type()
    replies: list[Reply] = []
    if kind in ("COMMAND_LONG", "COMMAND_INT"):
        replies = _handle_command(ap, msg, now_s)
    elif kind == "SET_POSITION_TARGET_LOCAL_NED":
        _handle_setpoint(ap, msg, now_s)
    elif kind == "SET_MODE":
        replies = _handle_set_mode(ap, msg, now_s)
    elif kind == "MANUAL_CONTROL":
        _handle_manual_control(ap, msg, now_s)
    elif kind == "RC_CHANNELS_OVERRIDE":
        _handle_rc_override(ap, msg, now_s)
    elif kind == "REQUEST_DATA_STREAM":
        ap.handle_request_data_stream(msg)
    elif kind.startswith("MISSION_"):
        replies = _handle_mission(ap, msg, now_s)
    elif kind == "PARAM_REQUEST_READ":
        replies = _handle_param_read(ap, msg)
    replies.extend(ap.take_pending())
    return replies


def _handle_mission(ap: Autopilot, msg: Any, now_s: float) -> list[Reply]:
    """The mission protocol (sim_bridge.mavlink.mission), for messages addressed to us."""
    target = getattr(msg, "target_system", None)
    if target is None:
        return []
    if not ap.for_me(msg.target_system, msg.target_component) and \
            msg.target_component != mavlink.MAV_COMP_ID_MISSIONPLANNER:
        ap.counters.foreign_target += 1
        return []
    return [Reply(m, to_sender) for m, to_sender in ap.mission.handle(msg, now_s)]


def _handle_param_read(ap: Autopilot, msg: Any) -> list[Reply]:
    """PARAM_VALUE for a parameter we model (by name when param_index is -1); nothing for
    any other, as both firmwares answer an unknown name (conformance)."""
    if not ap.for_me(msg.target_system, msg.target_component):
        ap.counters.foreign_target += 1
        return []
    params = ap.parameters()
    names = list(params)
    raw = msg.param_id
    name = (raw if isinstance(raw, str) else raw.decode("ascii", "replace")).rstrip("\x00")
    if msg.param_index >= 0:
        name = names[msg.param_index] if msg.param_index < len(names) else ""
    if name not in params:
        ap.ignore("unknown_param", f"param={name!r} index={msg.param_index}")
        return []
    value = ap.mav.param_value_encode(name.encode("ascii"), params[name],
                                      mavlink.MAV_PARAM_TYPE_REAL32, len(names),
                                      names.index(name))
    return [Reply(value, True)]


def _ack(ap: Autopilot, msg: Any, command: int, result: int) -> Reply:
    ack = ap.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(),
                                    msg.get_srcComponent())
    return Reply(ack, True)


def _handle_command(ap: Autopilot, msg: Any, now_s: float) -> list[Reply]:
    if not ap.for_me(msg.target_system, msg.target_component):
        ap.counters.foreign_target += 1
        ap.ignore("foreign_target_command",
                  f"command={msg.command} target={msg.target_system}/{msg.target_component}")
        return []
    params = [msg.param1, msg.param2, msg.param3, msg.param4]
    if msg.get_type() == "COMMAND_INT":
        params += [float(msg.x), float(msg.y), msg.z]
    else:
        params += [msg.param5, msg.param6, msg.param7]
    result, extra = command(ap, msg.command, params, now_s)
    log.info("command %d params=%s -> result %d", msg.command,
             [round(p, 3) if math.isfinite(p) else p for p in params], result)
    out = [_ack(ap, msg, msg.command, result)]
    out.extend(Reply(m, True) for m in extra)
    return out


def command(ap: Autopilot, cmd: int, p: list[float], now_s: float) -> tuple[int, list[Any]]:
    """Execute a command; returns (MAV_RESULT, messages to send after the ACK)."""
    r = mavlink
    if cmd == r.MAV_CMD_COMPONENT_ARM_DISARM:
        return _arm_command(ap, p, now_s), []
    if cmd == r.MAV_CMD_DO_SET_MODE:
        mode = ap.decode_mode(int(p[0]) if math.isfinite(p[0]) else 0, p[1], p[2])
        return _mode_command(ap, mode, now_s), []
    if cmd == r.MAV_CMD_NAV_TAKEOFF:
        return ap.takeoff_command(p[6], now_s), []
    if cmd == r.MAV_CMD_NAV_LAND:
        # armed on the ground too, as both firmwares (firmware-differences row 23)
        if not ap.armed:
            return ap.result_refused(), []
        ap.set_mode(ap.land_mode(), "land command", now_s)
        return r.MAV_RESULT_ACCEPTED, []
    if cmd == r.MAV_CMD_SET_MESSAGE_INTERVAL:
        return _interval_command(ap, p[0], p[1]), []
    if cmd == r.MAV_CMD_REQUEST_MESSAGE:
        if not math.isfinite(p[0]):
            return r.MAV_RESULT_DENIED, []
        built = telemetry.build(ap, int(p[0]), now_s)
        if built is None:  # Copter acknowledges a HOME_POSITION it has not got yet
            return ap.request_unavailable_result(int(p[0])), []
        return r.MAV_RESULT_ACCEPTED, [built]
    if cmd == r.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        return r.MAV_RESULT_ACCEPTED, [
            telemetry.build(ap, r.MAVLINK_MSG_ID_AUTOPILOT_VERSION, now_s)]
    if cmd == r.MAV_CMD_GET_HOME_POSITION:
        if not ap.booted:
            return r.MAV_RESULT_TEMPORARILY_REJECTED, []
        return r.MAV_RESULT_ACCEPTED, [telemetry.build(ap, r.MAVLINK_MSG_ID_HOME_POSITION, now_s)]
    ap.counters.unsupported_commands += 1
    ap.ignore("unsupported_command", f"command={cmd}")
    return r.MAV_RESULT_UNSUPPORTED, []


def _arm_command(ap: Autopilot, p: list[float], now_s: float) -> int:
    force = math.isfinite(p[1]) and int(p[1]) == FORCE_MAGIC
    v = ap.sim.vehicle
    if p[0] == 1.0:
        if ap.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        why = None if force else ap.arming_refusal(now_s)
        if v.state is VehicleState.CRASHED:
            why = "Arming denied: vehicle crashed"
        elif ap.behaviour(ap.mode) == "land":
            why = "Arming denied: in land mode"
        if why is not None:
            ap.statustext(mavlink.MAV_SEVERITY_CRITICAL, why)
            log.warning("%s", why)
            return ap.result_refused()
        ap.set_armed(True, "command")
        return mavlink.MAV_RESULT_ACCEPTED
    if p[0] == 0.0:
        if not v.on_ground and v.state is not VehicleState.CRASHED and not force:
            ap.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Disarming denied: in air")
            return ap.result_refused()
        ap.set_armed(False, "command")
        return mavlink.MAV_RESULT_ACCEPTED
    return mavlink.MAV_RESULT_DENIED


def _mode_command(ap: Autopilot, mode: Any | None, now_s: float) -> int:
    if mode is None:
        return ap.unknown_mode_result()
    why = ap.can_enter(mode, now_s)
    if why is not None:
        ap.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                      f"{ap.mode_name(mode)} denied: {why}")
        log.warning("mode %s refused: %s", ap.mode_name(mode), why)
        return ap.result_refused()
    ap.set_mode(mode, "command", now_s)
    return mavlink.MAV_RESULT_ACCEPTED


def _interval_command(ap: Autopilot, msg_id: float, interval_us: float) -> int:
    if not (math.isfinite(msg_id) and math.isfinite(interval_us)):
        return mavlink.MAV_RESULT_DENIED
    mid = int(msg_id)
    if mid in ap.refused_streams or mid not in ap.streamable():
        log.warning("SET_MESSAGE_INTERVAL refused for message id %d", mid)
        return ap.interval_refused_result()
    if interval_us < 0:
        ap.intervals_s.pop(mid, None)
    elif interval_us == 0:
        default = ap.default_intervals_s.get(mid)
        if default is None:
            ap.intervals_s.pop(mid, None)
        else:
            ap.intervals_s[mid] = default
    else:
        ap.intervals_s[mid] = interval_us / 1e6
    return mavlink.MAV_RESULT_ACCEPTED


def _setpoint_from(ap: Autopilot, msg: Any, now_s: float) -> Setpoint | None:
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
        ap.counters.nan_setpoints += 1
        ap.ignore("nan_setpoint", f"type_mask=0x{mask:04X}")
        return None
    if not (use_pos or use_vel):
        ap.ignore("setpoint_without_position_or_velocity", f"type_mask=0x{mask:04X}")
        return None
    v = ap.sim.vehicle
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


def _handle_setpoint(ap: Autopilot, msg: Any, now_s: float) -> None:
    if not ap.for_me(msg.target_system, msg.target_component):
        ap.counters.foreign_target += 1
        ap.ignore("foreign_target_setpoint", f"target={msg.target_system}")
        return
    if msg.coordinate_frame not in ap.setpoint_frames:
        ap.counters.bad_frame_setpoints += 1
        ap.ignore("unsupported_frame_setpoint", f"frame={msg.coordinate_frame}")
        ap.on_bad_frame(now_s)
        return
    sp = _setpoint_from(ap, msg, now_s)
    if sp is None:
        return
    ap.last_setpoint_s = now_s
    ap.on_setpoint(sp)


def _handle_set_mode(ap: Autopilot, msg: Any, now_s: float) -> list[Reply]:
    if not ap.for_me(msg.target_system):
        ap.counters.foreign_target += 1
        ap.ignore("foreign_target_set_mode", f"target={msg.target_system}")
        return []
    mode = ap.decode_set_mode(msg.base_mode, msg.custom_mode)
    result = _mode_command(ap, mode, now_s)
    return [_ack(ap, msg, MSG_SET_MODE, result)] if ap.acks_set_mode else []


def _handle_manual_control(ap: Autopilot, msg: Any, now_s: float) -> None:
    if msg.target != ap.sysid:
        ap.ignore("foreign_target_manual_control", f"target={msg.target}")
        return
    vals = [msg.x / 1000.0, msg.y / 1000.0, (msg.z - 500) / 500.0, msg.r / 1000.0]
    _set_sticks(ap, [min(max(x, -1.0), 1.0) for x in vals], now_s)


def _handle_rc_override(ap: Autopilot, msg: Any, now_s: float) -> None:
    if not ap.for_me(msg.target_system, msg.target_component):
        ap.ignore("foreign_target_rc_override", f"target={msg.target_system}")
        return
    raw = [msg.chan1_raw, msg.chan2_raw, msg.chan3_raw, msg.chan4_raw]
    if any(c in (0, 65535) for c in raw):
        ap.sticks = Sticks()  # released: back to the (absent) radio
        return
    def norm(pwm: int) -> float:
        return min(max((pwm - 1500) / 500.0, -1.0), 1.0)
    # ch1 roll (right +), ch2 pitch (low = forward), ch3 throttle, ch4 yaw
    _set_sticks(ap, [-norm(raw[1]), norm(raw[0]), norm(raw[2]), norm(raw[3])], now_s)


def _set_sticks(ap: Autopilot, vals: list[float], now_s: float) -> None:
    ap.sticks = Sticks(now_s, *vals)
    ap.on_sticks(now_s)

