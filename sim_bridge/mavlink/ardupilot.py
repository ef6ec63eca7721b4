"""The ArduPilot Copter personality: custom mode = Copter mode number, GUIDED rules.

Modes simulated: STABILIZE 0 and ALT_HOLD 2 and LOITER 5 (pilot sticks), GUIDED 4 (external
setpoints; takeoff happens in GUIDED), LAND 9, BRAKE 17. Refusals are FAILED, and a SET_MODE
message is acknowledged with COMMAND_ACK command=11. What ArduCopter SITL (4.7-dev) does, and
this copies (tests/conformance checks both):

- Boot: HEARTBEAT with system_status BOOT for a few seconds, then STANDBY; the pre-arm checks
  pass ~24 s after start (``prearm_time_s``: SYS_STATUS marks the pre-arm bit present and
  reports it healthy), the EKF has an absolute position ~42 s after (``boot_time_s``;
  EKF_STATUS_REPORT), LOCAL_POSITION_NED flows once the EKF has an origin (with the pre-arm
  checks here), HOME_POSITION once home is set (a request before is ACCEPTED, unanswered).
- Disarmed, every mode is accepted (GUIDED before the EKF is ready too); arming in a
  position mode (GUIDED, LOITER, BRAKE) needs the position ("Arm: Need Position Estimate").
- GUIDED keeps the last velocity for GUID_TIMEOUT (``guided_timeout_s``) and then brakes,
  still in GUIDED; frames 1, 7, 8, 9 (anything else means "stop"); yaw and yaw rate ignored
  -> nose into the direction of travel. base_mode always has manual input and stabilize.
- Streams nothing but HEARTBEAT until asked (SET_MESSAGE_INTERVAL or REQUEST_DATA_STREAM);
  refuses ODOMETRY (DENIED).
- The mission protocol as GCS_MAVLink/MissionItemProtocol*.cpp (sim_bridge.mavlink.mission,
  ARDUPILOT_MISSION): item 0 is home, MISSION_CURRENT only when asked, without mission_id.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink.autopilot import (
    MSG_ODOMETRY,
    Autopilot,
    AutopilotParams,
    Setpoint,
)
from sim_bridge.mavlink.mission import ARDUPILOT_MISSION

STABILIZE, ALT_HOLD, GUIDED, LOITER, LAND, BRAKE = 0, 2, 4, 5, 9, 17
_NAMES = {STABILIZE: "STABILIZE", ALT_HOLD: "ALT_HOLD", GUIDED: "GUIDED", LOITER: "LOITER",
          LAND: "LAND", BRAKE: "BRAKE"}
_KINDS = {STABILIZE: "pilot", ALT_HOLD: "pilot", GUIDED: "external", LOITER: "pilot",
          LAND: "land", BRAKE: "hold"}
_POSITION_MODES = frozenset({GUIDED, LOITER, BRAKE})

ARDUPILOT_HOME = {"home_lat_deg": -35.363261, "home_lon_deg": 149.165230,
                  "home_alt_amsl_m": 584.0}
ARDUPILOT_BOOT_TIME_S = 40.0
ARDUPILOT_PREARM_TIME_S = 22.0
ARDUPILOT_INIT_TIME_S = 5.0  # system_status BOOT until then

# REQUEST_DATA_STREAM groups (MAV_DATA_STREAM_*) -> message ids, as Copter's stream groups
_STREAM_GROUPS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (mavlink.MAVLINK_MSG_ID_SYS_STATUS,
                                              mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE),
    mavlink.MAV_DATA_STREAM_POSITION: (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                       mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT),
    mavlink.MAV_DATA_STREAM_EXTRA1: (mavlink.MAVLINK_MSG_ID_ATTITUDE,),
    mavlink.MAV_DATA_STREAM_EXTRA3: (mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT,),
}

_EKF_BOOTING = mavlink.EKF_ATTITUDE | mavlink.EKF_CONST_POS_MODE
_EKF_READY = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_VELOCITY_VERT
              | mavlink.EKF_POS_HORIZ_REL | mavlink.EKF_POS_HORIZ_ABS | mavlink.EKF_POS_VERT_ABS
              | mavlink.EKF_PRED_POS_HORIZ_REL | mavlink.EKF_PRED_POS_HORIZ_ABS)


def ardupilot_params(boot_time_s: float = ARDUPILOT_BOOT_TIME_S) -> AutopilotParams:
    """ArduCopter SITL defaults: CMAC home, pre-arm checks passing at 55 % of the ~40 s until
    the EKF has an absolute position."""
    prearm_s = boot_time_s * ARDUPILOT_PREARM_TIME_S / ARDUPILOT_BOOT_TIME_S
    return AutopilotParams(boot_time_s=boot_time_s, prearm_time_s=prearm_s, **ARDUPILOT_HOME)


class ArduPilot(Autopilot):
    """ArduCopter 4.x as seen on a companion link."""

    name = "ardupilot"
    autopilot_type = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    gps_fix_type = 6  # what ArduCopter SITL's simulated GPS reports (GPS_RAW_INT, measured)
    projection = "equirect"  # Location::offset
    truth_msg_id: ClassVar[int] = mavlink.MAVLINK_MSG_ID_SIM_STATE
    flight_sw_version = (4 << 24) | (5 << 16) | (7 << 8) | 255  # 4.5.7 official
    setpoint_frames = frozenset({
        mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
        mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED,
    })
    default_intervals_s: ClassVar[dict[int, float]] = {mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0}
    refused_streams = frozenset({MSG_ODOMETRY})
    acks_set_mode = True
    mission_dialect = ARDUPILOT_MISSION

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._timed_out = False

    def initial_mode(self) -> int:
        return STABILIZE

    def behaviour(self, mode: int) -> str:
        return _KINDS[mode]

    def mode_name(self, mode: int) -> str:
        return _NAMES[mode]

    def custom_mode(self) -> int:
        return self.mode

    def decode_mode(self, base_mode: int, custom_main: float, custom_sub: float):
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or not math.isfinite(
                custom_main):
            return None
        mode = int(custom_main)
        return mode if mode in _KINDS else None

    def decode_set_mode(self, base_mode: int, custom_mode: int):
        return self.decode_mode(base_mode, float(custom_mode), 0.0)

    def mode_after_takeoff(self) -> int:
        return GUIDED

    def parameters(self) -> dict[str, float]:
        return {"GUID_TIMEOUT": self.params.guided_timeout_s}

    def land_mode(self) -> int:
        return LAND

    def result_refused(self) -> int:
        return mavlink.MAV_RESULT_FAILED

    def base_mode(self) -> int:
        """As Copter's base_mode(): stabilize and manual input always, guided while the
        position controller runs (position modes), never auto."""
        b = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
             | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
        if self.mode in _POSITION_MODES:
            b |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            b |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return b

    def system_status(self) -> int:
        if self.sim.time_s < min(ARDUPILOT_INIT_TIME_S, self.params.boot_time_s):
            return mavlink.MAV_STATE_BOOT
        landed = self.sim.vehicle.on_ground
        return mavlink.MAV_STATE_STANDBY if landed else mavlink.MAV_STATE_ACTIVE

    def boot_text(self) -> str:
        return "EKF3 IMU0 is using GPS"

    def can_enter(self, mode, now_s: float) -> str | None:
        if self.armed and mode in _POSITION_MODES and not self.booted:
            return "requires position"
        return super().can_enter(mode, now_s)

    def arming_refusal(self, now_s: float) -> str | None:
        if not self.prearm_ok:
            return "PreArm: EKF3 waiting for GPS config data"
        if self.mode in _POSITION_MODES and not self.booted:
            return "Arm: Need Position Estimate"
        return super().arming_refusal(now_s)

    def position_known(self) -> bool:
        return self.prearm_ok  # LOCAL_POSITION_NED once the EKF has an origin

    def request_unavailable_result(self, msg_id: int) -> int:
        if msg_id == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            return mavlink.MAV_RESULT_ACCEPTED
        return super().request_unavailable_result(msg_id)

    def takeoff_alt(self, param7: float) -> float | None:
        if self.mode != GUIDED or not (math.isfinite(param7) and param7 > 0.0):
            return None
        return float(param7)

    def enter_takeoff(self, now_s: float) -> None:
        self.setpoint = None

    def on_enter_external(self, now_s: float) -> None:
        self.setpoint = None

    def on_setpoint(self, sp: Setpoint) -> None:
        if self.mode == GUIDED:
            self.setpoint = sp
            self._timed_out = False

    def on_bad_frame(self, now_s: float) -> None:
        if self.mode == GUIDED:
            self.setpoint = Setpoint(now_s, vel_ned_m_s=np.zeros(3))

    def external_command(self, now_s: float):
        sp = self.setpoint
        if (sp is not None and sp.pos_ned_m is None
                and now_s - sp.time_s > self.params.guided_timeout_s):
            if not self._timed_out:
                self._timed_out = True
                self.sim.record.add_event(now_s, "guided_timeout", "velocity setpoint expired")
            return None, 0.0
        return super().external_command(now_s)

    def handle_request_data_stream(self, msg) -> None:
        if not self.for_me(msg.target_system, msg.target_component):
            self.ignore("foreign_target_request_data_stream", f"target={msg.target_system}")
            return
        sid = msg.req_stream_id
        groups = _STREAM_GROUPS.values() if sid == mavlink.MAV_DATA_STREAM_ALL else (
            [_STREAM_GROUPS[sid]] if sid in _STREAM_GROUPS else [])
        for group in groups:
            for mid in group:
                if msg.start_stop == 0 or msg.req_message_rate == 0:
                    self.intervals_s.pop(mid, None)
                else:
                    self.intervals_s[mid] = 1.0 / msg.req_message_rate

    def extra_telemetry(self, msg_id: int, now_s: float):
        if msg_id == mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
            flags = _EKF_READY if self.booted else _EKF_BOOTING
            return self.mav.ekf_status_report_encode(flags, 0.01, 0.01, 0.01, 0.01, 0.0)
        return None
