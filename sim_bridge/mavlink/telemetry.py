"""Telemetry an autopilot sends: ``build(ap, msg_id, now_s)`` encodes one message from the
:class:`Autopilot`'s state and its simulation (HEARTBEAT, SYS_STATUS, positions, attitude,
HOME_POSITION, AUTOPILOT_VERSION, ...), or returns None when it has nothing to say."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink.autopilot import MSG_ODOMETRY, Autopilot
from sim_bridge.mavlink.geodesy import ned_to_lat_lon_deg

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
_HEALTH_AFTER_BOOT = mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_AHRS
_PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK


def global_position(ap: Autopilot, pos_ned_m: np.ndarray) -> tuple[int, int, int, int]:
    """(lat e7, lon e7, alt AMSL mm, relative alt mm) of a local NED position, projected
    about home with the personality's firmware projection (sim_bridge.mavlink.geodesy)."""
    p = ap.params
    dn, de = pos_ned_m[0] - ap.home_ned_m[0], pos_ned_m[1] - ap.home_ned_m[1]
    lat, lon = ned_to_lat_lon_deg(float(dn), float(de), p.home_lat_deg, p.home_lon_deg,
                                  ap.projection)
    rel_m = -float(pos_ned_m[2])
    return (round(lat * 1e7), round(lon * 1e7), round((p.home_alt_amsl_m + rel_m) * 1000),
            round(rel_m * 1000))


def build(ap: Autopilot, msg_id: int, now_s: float) -> Any | None:
    """Encode telemetry message msg_id from the current state, None if not available."""
    r = mavlink
    v = ap.sim.vehicle
    t_ms = int(now_s * 1000) & 0xFFFFFFFF
    pos, vel, yaw = v.pos_ned_m, v.vel_ned_m_s, v.yaw_rad
    if msg_id == r.MAVLINK_MSG_ID_HEARTBEAT:
        return ap.mav.heartbeat_encode(r.MAV_TYPE_QUADROTOR, ap.autopilot_type,
                                       ap.base_mode(), ap.custom_mode(),
                                       ap.system_status())
    if msg_id == r.MAVLINK_MSG_ID_SYS_STATUS:
        # the pre-arm bit: ArduPilot marks it present, PX4 reports it in health only
        present = _HEALTH_ALWAYS | _HEALTH_AFTER_BOOT | (_PREARM if ap.prearm_present else 0)
        health = (_HEALTH_ALWAYS | (_HEALTH_AFTER_BOOT if ap.booted else 0)
                  | (_PREARM if ap.prearm_ok else 0))
        return ap.mav.sys_status_encode(present, present, health, 250, 16000, 500, 90,
                                        0, 0, 0, 0, 0, 0)
    if msg_id in (r.MAVLINK_MSG_ID_LOCAL_POSITION_NED, r.MAVLINK_MSG_ID_GLOBAL_POSITION_INT) and (
            not ap.position_known()):
        return None
    if msg_id == r.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
        return ap.mav.local_position_ned_encode(t_ms, *pos.tolist(), *vel.tolist())
    if msg_id == r.MAVLINK_MSG_ID_ATTITUDE:
        return ap.mav.attitude_encode(t_ms, 0.0, 0.0, yaw, 0.0, 0.0, v.yaw_rate_rad_s)
    if msg_id == MSG_ODOMETRY and MSG_ODOMETRY not in ap.refused_streams:
        c, s = math.cos(yaw), math.sin(yaw)
        vel_frd = [c * vel[0] + s * vel[1], -s * vel[0] + c * vel[1], float(vel[2])]
        nan21 = [math.nan] * 21
        return ap.mav.odometry_encode(
            int(now_s * 1e6), r.MAV_FRAME_LOCAL_NED, r.MAV_FRAME_BODY_FRD, *pos.tolist(),
            [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], *vel_frd, 0.0, 0.0,
            v.yaw_rate_rad_s, nan21, nan21, 0, r.MAV_ESTIMATOR_TYPE_GPS_INS, 100)
    if msg_id == r.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
        return ap.mav.extended_sys_state_encode(r.MAV_VTOL_STATE_UNDEFINED,
                                                ap.landed_state())
    if msg_id == r.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
        lat, lon, alt, rel = global_position(ap, pos)
        hdg = round(math.degrees(yaw) % 360.0 * 100) % 36000
        return ap.mav.global_position_int_encode(
            t_ms, lat, lon, alt, rel, *[round(x * 100) for x in vel.tolist()], hdg)
    if msg_id == r.MAVLINK_MSG_ID_GPS_RAW_INT:
        lat, lon, alt, _ = global_position(ap, pos)
        fix, sats = (ap.gps_fix_type, 10) if ap.booted else (r.GPS_FIX_TYPE_NO_FIX, 3)
        return ap.mav.gps_raw_int_encode(int(now_s * 1e6), fix, lat, lon, alt, 80, 120,
                                         round(float(np.hypot(*vel[:2])) * 100), 0, sats)
    if msg_id == r.MAVLINK_MSG_ID_HOME_POSITION:
        if not ap.booted:
            return None
        lat, lon, alt, _ = global_position(ap, ap.home_ned_m)
        return ap.mav.home_position_encode(lat, lon, alt, *ap.home_ned_m.tolist(),
                                           [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                           int(now_s * 1e6))
    if msg_id == r.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
        if not ap.booted:
            return None
        lat, lon, alt, _ = global_position(ap, np.zeros(3))
        return ap.mav.gps_global_origin_encode(lat, lon, alt, int(now_s * 1e6))
    if msg_id == ap.truth_msg_id:
        return _truth(ap, now_s)
    if msg_id == r.MAVLINK_MSG_ID_MISSION_CURRENT:
        return ap.mission.current_message()
    if msg_id == r.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        caps = (r.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | r.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | r.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | r.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
        return ap.mav.autopilot_version_encode(
            caps, ap.flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
            0x5C9_5111 + ap.sysid)
    return ap.extra_telemetry(msg_id, now_s)


def _truth(ap: Autopilot, now_s: float) -> Any:
    """The simulated state, as the personality's SITL tells it (sim_bridge.mavlink.truth):
    PX4's HIL_STATE_QUATERNION, ArduPilot's SIM_STATE (lat / lon also as float degE7, as
    ArduCopter SITL fills them)."""
    v = ap.sim.vehicle
    pos, vel, yaw = v.pos_ned_m, v.vel_ned_m_s, v.yaw_rad
    lat, lon, alt, _ = global_position(ap, pos)
    if ap.truth_msg_id == mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
        q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        cm_s = [max(-32767, min(32767, round(x * 100))) for x in vel.tolist()]
        return ap.mav.hil_state_quaternion_encode(
            int(now_s * 1e6), q, 0.0, 0.0, v.yaw_rate_rad_s, lat, lon, alt, *cm_s, 0, 0,
            0, 0, -1000)
    return ap.mav.sim_state_encode(
        math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2), 0.0, 0.0, yaw, 0.0, 0.0, -9.80665,
        0.0, 0.0, v.yaw_rate_rad_s, float(lat), float(lon), alt / 1000.0, 0.0, 0.0,
        *vel.tolist(), lat, lon)
