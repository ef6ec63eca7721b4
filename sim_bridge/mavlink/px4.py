"""The PX4 personality: custom mode ``main << 16 | sub << 24``, OFFBOARD rules, default streams.

Modes simulated (main, sub): POSCTL (3, 0) and ALTCTL (2, 0) fly on pilot sticks, OFFBOARD
(6, 0) follows external setpoints, AUTO.LOITER / Hold (4, 3), AUTO.TAKEOFF (4, 2), AUTO.LAND
(4, 6). Refusals are TEMPORARILY_REJECTED, as PX4's commander does for a mode or arming
transition it cannot make now. What PX4 SITL (main, 2025-02, SIH) does, and this copies
(tests/conformance checks both):

- Disarmed, every mode is accepted, OFFBOARD too with no setpoint ever sent. Armed, OFFBOARD
  needs the newest setpoint younger than COM_OF_LOSS_T (``offboard_loss_s``, 1 s;
  commander's offboardCheck.cpp): one setpoint just before the mode command is enough
  (MAVSDK's flow). In OFFBOARD, COM_OF_LOSS_T without a setpoint fails over to POSCTL.
  POSCTL / ALTCTL are refused in the air without manual control.
- NAV_TAKEOFF (param7 AMSL, NaN = MIS_TAKEOFF_ALT ``takeoff_alt_m``) is accepted disarmed:
  it selects AUTO.TAKEOFF, and arming in it climbs after ``takeoff_spool_s`` (4.4 s measured).
  AUTO.TAKEOFF hands over to AUTO.LOITER within NAV_MC_ALT_RAD (0.8 m; half a shorter climb)
  of the target (navigator's mission_block.cpp) and the climb goes on in it; any other mode
  change ends it where it is.
  An unknown main mode is acknowledged ACCEPTED and changes nothing.
- Frames 1 and 8 only (BODY_FRD 12 is ignored, so offboard falls back); yaw not given ->
  heading held. SYS_STATUS reports the pre-arm bit in health only, never present.
- Streams by default on the onboard link: LOCAL_POSITION_NED and ODOMETRY 30 Hz, ATTITUDE
  ~100 Hz, GLOBAL_POSITION_INT 30 Hz, SYS_STATUS and EXTENDED_SYS_STATE 5 Hz, HOME 0.5 Hz,
  HEARTBEAT 1 Hz. SET_MESSAGE_INTERVAL is FAILED for HEARTBEAT (it stays 1 Hz) and for
  EKF_STATUS_REPORT, which PX4 does not have. REQUEST_DATA_STREAM is ignored.
- The mission protocol as PX4's mavlink_mission.cpp (sim_bridge.mavlink.mission, PX4_MISSION):
  item 0 is the first item, MISSION_CURRENT carries the mission's CRC32 mission_id.
"""

from __future__ import annotations

import math
from typing import ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink.autopilot import MSG_ODOMETRY, Autopilot, AutopilotParams

POSCTL = (3, 0)
ALTCTL = (2, 0)
OFFBOARD = (6, 0)
HOLD = (4, 3)
TAKEOFF = (4, 2)
LAND = (4, 6)
_NAMES = {POSCTL: "POSCTL", ALTCTL: "ALTCTL", OFFBOARD: "OFFBOARD", HOLD: "AUTO.LOITER",
          TAKEOFF: "AUTO.TAKEOFF", LAND: "AUTO.LAND"}
_KINDS = {POSCTL: "pilot", ALTCTL: "pilot", OFFBOARD: "external", HOLD: "hold",
          TAKEOFF: "takeoff", LAND: "land"}

PX4_HOME = {"home_lat_deg": 47.397742, "home_lon_deg": 8.545594, "home_alt_amsl_m": 488.0}
PX4_BOOT_TIME_S = 5.0
PX4_TAKEOFF_SPOOL_S = 4.4
PX4_NAV_MC_ALT_RAD_M = 0.8  # AUTO.TAKEOFF ends this far below its target (navigator)


def px4_params(boot_time_s: float = PX4_BOOT_TIME_S) -> AutopilotParams:
    """PX4 SITL defaults: Zurich home, ~5 s until EKF/GPS are ready."""
    return AutopilotParams(boot_time_s=boot_time_s, takeoff_spool_s=PX4_TAKEOFF_SPOOL_S,
                           takeoff_accept_m=PX4_NAV_MC_ALT_RAD_M, **PX4_HOME)


class Px4(Autopilot):
    """PX4 multicopter as seen on the onboard link (UDP 14540)."""

    name = "px4"
    prearm_present = False
    autopilot_type = mavlink.MAV_AUTOPILOT_PX4
    flight_sw_version = (1 << 24) | (15 << 16) | (0 << 8) | 255  # v1.15.0 release
    setpoint_frames = frozenset({mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_NED})
    default_intervals_s: ClassVar[dict[int, float]] = {
        mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        mavlink.MAVLINK_MSG_ID_SYS_STATUS: 0.2,
        mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 0.2,
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0 / 30.0,
        mavlink.MAVLINK_MSG_ID_ATTITUDE: 1.0 / 100.0,
        MSG_ODOMETRY: 1.0 / 30.0,
        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1.0 / 30.0,
        mavlink.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
        mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,  # ~1 Hz on every link (measured)
    }

    def initial_mode(self) -> tuple[int, int]:
        return HOLD

    def behaviour(self, mode: tuple[int, int]) -> str:
        return _KINDS[mode]

    def mode_name(self, mode: tuple[int, int]) -> str:
        return _NAMES[mode]

    def custom_mode(self) -> int:
        main, sub = self.mode
        return (main << 16) | (sub << 24)

    def _mode_of(self, main: int, sub: int) -> tuple[int, int] | None:
        mode = (main, sub if main == 4 else 0)
        return mode if mode in _KINDS else None

    def decode_mode(self, base_mode: int, custom_main: float, custom_sub: float):
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or not math.isfinite(
                custom_main):
            return None
        sub = int(custom_sub) if math.isfinite(custom_sub) else 0
        return self._mode_of(int(custom_main), sub)

    def decode_set_mode(self, base_mode: int, custom_mode: int):
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        return self._mode_of((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)

    def mode_after_takeoff(self) -> tuple[int, int]:
        return HOLD

    def parameters(self) -> dict[str, float]:
        return {"COM_OF_LOSS_T": self.params.offboard_loss_s}

    def land_mode(self) -> tuple[int, int]:
        return LAND

    def result_refused(self) -> int:
        return mavlink.MAV_RESULT_TEMPORARILY_REJECTED

    def unknown_mode_result(self) -> int:
        return mavlink.MAV_RESULT_ACCEPTED

    def interval_refused_result(self) -> int:
        return mavlink.MAV_RESULT_FAILED

    def streamable(self) -> frozenset[int]:
        return super().streamable() - {mavlink.MAVLINK_MSG_ID_HEARTBEAT,
                                       mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT}

    def can_enter(self, mode, now_s: float) -> str | None:
        why = super().can_enter(mode, now_s)
        if why is not None or not self.armed:
            return why
        if mode == OFFBOARD and now_s - self.last_setpoint_s > self.params.offboard_loss_s:
            return "no offboard setpoint"
        if (self.behaviour(mode) == "pilot" and not self.sim.vehicle.on_ground
                and now_s - self.sticks.time_s > self.params.stick_timeout_s):
            return "no manual control"
        return None

    def takeoff_alt(self, param7: float) -> float | None:
        if not math.isfinite(param7):
            return self.params.takeoff_alt_m
        rel_m = param7 - self.params.home_alt_amsl_m
        return rel_m if rel_m >= 0.5 else None

    def takeoff_command(self, param7: float, now_s: float) -> int:
        """Disarmed: select AUTO.TAKEOFF (arming climbs); armed on the ground: climb; in the
        air: acknowledged, nothing to do."""
        alt = self.takeoff_alt(param7)
        v = self.sim.vehicle
        if alt is None:
            return self.result_refused()
        if not v.on_ground:
            return mavlink.MAV_RESULT_ACCEPTED
        self.pending_takeoff_alt_m = alt
        if not self.armed:
            self.set_mode(TAKEOFF, "takeoff command", now_s)
            return mavlink.MAV_RESULT_ACCEPTED
        return super().takeoff_command(param7, now_s)

    def enter_takeoff(self, now_s: float) -> None:
        self.set_mode(TAKEOFF, "takeoff command", now_s)

    def base_mode(self) -> int:
        """OFFBOARD: custom | stabilize (145 armed, measured); AUTO.*: + auto | guided."""
        b = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.behaviour(self.mode) not in ("pilot", "external"):
            b |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            b |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return b

    def system_status(self) -> int:
        """UNINIT (0) until the estimator is ready, as PX4 SITL sends."""
        return mavlink.MAV_STATE_UNINIT if not self.prearm_ok else super().system_status()

    def check_failsafes(self, now_s: float) -> None:
        if self.mode == OFFBOARD and now_s - self.last_setpoint_s > self.params.offboard_loss_s:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe: offboard signal lost")
            self.set_mode(POSCTL, "offboard signal lost", now_s)

    def on_sticks(self, now_s: float) -> None:
        if (self.behaviour(self.mode) in ("hold", "takeoff", "land")
                and self.sticks.deflection() > self.params.stick_takeover):
            self.set_mode(POSCTL, "pilot moved the sticks", now_s)
