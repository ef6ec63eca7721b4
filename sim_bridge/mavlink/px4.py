"""The PX4 personality: custom mode ``main << 16 | sub << 24``, OFFBOARD rules, default streams.

Modes simulated (main, sub): POSCTL (3, 0) and ALTCTL (2, 0) fly on pilot sticks, OFFBOARD
(6, 0) follows external setpoints, AUTO.LOITER / Hold (4, 3), AUTO.TAKEOFF (4, 2), AUTO.LAND
(4, 6). Others are answered UNSUPPORTED. NAV_TAKEOFF param7 is an AMSL altitude (NaN = use
MIS_TAKEOFF_ALT, ``takeoff_alt_m``). Refusals are TEMPORARILY_REJECTED, as PX4's commander does
for a mode or arming transition it cannot make now.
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


def px4_params(boot_time_s: float = PX4_BOOT_TIME_S) -> AutopilotParams:
    """PX4 SITL defaults: Zurich home, ~5 s until EKF/GPS are ready."""
    return AutopilotParams(boot_time_s=boot_time_s, **PX4_HOME)


class Px4(Autopilot):
    """PX4 multicopter as seen on the onboard link (UDP 14540)."""

    name = "px4"
    autopilot_type = mavlink.MAV_AUTOPILOT_PX4
    flight_sw_version = (1 << 24) | (15 << 16) | (0 << 8) | 255  # v1.15.0 release
    setpoint_frames = frozenset({mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_NED})
    default_intervals_s: ClassVar[dict[int, float]] = {
        mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
        mavlink.MAVLINK_MSG_ID_SYS_STATUS: 0.2,
        mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 0.2,
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0 / 30.0,
        mavlink.MAVLINK_MSG_ID_ATTITUDE: 1.0 / 20.0,
        MSG_ODOMETRY: 1.0 / 30.0,
        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.2,
        mavlink.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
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

    def land_mode(self) -> tuple[int, int]:
        return LAND

    def result_refused(self) -> int:
        return mavlink.MAV_RESULT_TEMPORARILY_REJECTED

    def can_enter(self, mode, now_s: float) -> str | None:
        why = super().can_enter(mode, now_s)
        if why is None and mode == OFFBOARD:
            streaming = (self.stream_start_s is not None
                         and now_s - self.last_setpoint_s <= self.params.stream_gap_s)
            if not streaming or now_s - self.stream_start_s < self.params.offboard_warmup_s:
                why = "no offboard setpoint stream"
        if why is None and mode == TAKEOFF and not self.armed:
            why = "not armed"
        return why

    def takeoff_alt(self, param7: float) -> float | None:
        if not math.isfinite(param7):
            return self.params.takeoff_alt_m
        rel_m = param7 - self.params.home_alt_amsl_m
        return rel_m if rel_m >= 0.5 else None

    def enter_takeoff(self, now_s: float) -> None:
        self.set_mode(TAKEOFF, "takeoff command", now_s)

    def check_failsafes(self, now_s: float) -> None:
        if self.mode == OFFBOARD and now_s - self.last_setpoint_s > self.params.offboard_loss_s:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe: offboard signal lost")
            self.set_mode(POSCTL, "offboard signal lost", now_s)

    def on_sticks(self, now_s: float) -> None:
        if (self.behaviour(self.mode) in ("hold", "takeoff", "land")
                and self.sticks.deflection() > self.params.stick_takeover):
            self.set_mode(POSCTL, "pilot moved the sticks", now_s)
