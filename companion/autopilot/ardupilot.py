"""ArduPilot Copter adapter: GUIDED (4); leaving = zero velocity, BRAKE, then LOITER.

Copter keeps flying the last velocity setpoint for GUID_TIMEOUT (3 s) when setpoints stop,
so release() sends zero velocity itself before changing mode. It is armable once SYS_STATUS
reports the pre-arm check healthy and (by default) the EKF has an absolute position.
"""

from __future__ import annotations

import math

from companion.autopilot.base import Autopilot
from companion.autopilot.commands import PendingCommand
from companion.link.mavlink_link import mavlink
from companion.link.modes import ARDUCOPTER_GUIDED, ARDUCOPTER_MODE_NUMBERS


class ArduPilotAutopilot(Autopilot):
    """ArduPilot Copter in GUIDED, velocity via SET_POSITION_TARGET_LOCAL_NED."""

    kind = "ardupilot"
    setpoint_max_gap_s = 1.0
    arm_in_offboard_mode = True
    link_loss_param = "GUID_TIMEOUT"

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._hold_after_s: float | None = None   # when to go from BRAKE to the hold mode

    @property
    def default_link_loss_timeout_s(self) -> float:
        """GUIDED flies the last velocity for GUID_TIMEOUT: as configured until Copter says."""
        return self.params.ardupilot_guid_timeout_s

    def _mode(self, name: str) -> PendingCommand:
        number = ARDUCOPTER_MODE_NUMBERS[name]
        return self._set_mode(self._base_mode(), float(number), 0.0, name.lower())

    def request_offboard(self) -> PendingCommand:
        self._hold_after_s = None
        return self._set_mode(self._base_mode(), float(ARDUCOPTER_GUIDED), 0.0, "guided")

    def request_hold(self) -> PendingCommand:
        """Zero velocity, then BRAKE; tick() switches to the hold mode ardupilot_brake_s
        later (straight to the hold mode when that is 0 or the hold mode is BRAKE)."""
        self.link.send_velocity_ned((0.0, 0.0, 0.0))
        hold = self.params.ardupilot_hold_mode
        if self.params.ardupilot_brake_s <= 0.0 or hold == "BRAKE":
            self._hold_after_s = None
            return self._mode(hold)
        self._hold_after_s = self._clock() + self.params.ardupilot_brake_s
        return self._mode("BRAKE")

    def cancel_mode_request(self) -> None:
        """Also forget the pending BRAKE -> hold mode switch."""
        self._hold_after_s = None
        super().cancel_mode_request()

    def request_land(self) -> PendingCommand:
        self._hold_after_s = None
        self.link.send_velocity_ned((0.0, 0.0, 0.0))
        return super().request_land()

    def request_takeoff(self, alt_m: float) -> PendingCommand:
        """MAV_CMD_NAV_TAKEOFF in GUIDED after arming; param7 is relative altitude."""
        if not math.isfinite(alt_m) or alt_m <= 0.0:
            raise ValueError(f"alt_m must be a positive number, got {alt_m}")
        return self.commands.submit(
            mavlink.MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, 0.0, math.nan, 0.0, 0.0, alt_m),
            label="takeoff",
        )

    def tick(self, now_s: float | None = None) -> None:
        now_s = self._clock() if now_s is None else now_s
        if self._hold_after_s is not None and now_s >= self._hold_after_s:
            self._hold_after_s = None
            if self.status is not None and self.status.mode_name == "BRAKE":
                self._mode(self.params.ardupilot_hold_mode)
        super().tick(now_s)

    def is_armable(self) -> bool:
        if not super().is_armable():
            return False
        return not self.params.ardupilot_require_ekf or (
            self.ekf is not None and self.ekf.pos_horiz_abs
        )

    def armable_reason(self) -> str:
        reason = super().armable_reason()
        if reason == "ok" and self.params.ardupilot_require_ekf:
            if self.ekf is None:
                return "no EKF_STATUS_REPORT received"
            if not self.ekf.pos_horiz_abs:
                return "EKF has no absolute horizontal position yet"
        return reason
