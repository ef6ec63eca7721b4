"""PX4 adapter: OFFBOARD (main mode 6) after a setpoint pre-stream; Hold = AUTO.LOITER."""

from __future__ import annotations

import logging
import math

from companion.autopilot.base import Autopilot
from companion.autopilot.commands import PendingCommand
from companion.link.mavlink_link import mavlink
from companion.link.modes import PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD, PX4_SUB_LAND, PX4_SUB_LOITER

log = logging.getLogger(__name__)


class Px4Autopilot(Autopilot):
    """PX4 multicopter. OFFBOARD needs setpoints at > 2 Hz starting about a second before the
    switch and all the time in it (COM_OF_LOSS_T failsafe otherwise)."""

    kind = "px4"
    setpoint_max_gap_s = 0.2
    arm_in_offboard_mode = False
    link_loss_param = "COM_OF_LOSS_T"

    @property
    def default_link_loss_timeout_s(self) -> float:
        return 1.0  # PX4's COM_OF_LOSS_T default

    @property
    def needs_prestream_s(self) -> float:
        """PX4 refuses OFFBOARD unless setpoints have already arrived for about a second (PX4
        docs, MAVSDK); half a second more so the switch is not a race with its counter."""
        return 1.5

    def request_offboard(self) -> PendingCommand:
        return self._set_mode(self._base_mode(), PX4_MAIN_OFFBOARD, 0.0, "offboard")

    def request_hold(self) -> PendingCommand:
        return self._set_mode(self._base_mode(), PX4_MAIN_AUTO, PX4_SUB_LOITER, "hold")

    def request_land(self) -> PendingCommand:
        """AUTO.LAND by mode: PX4 lands where it is."""
        return self._set_mode(self._base_mode(), PX4_MAIN_AUTO, PX4_SUB_LAND, "land")

    def request_takeoff(self, alt_m: float) -> PendingCommand:
        """MAV_CMD_NAV_TAKEOFF; PX4 reads param7 as altitude AMSL: alt_m above the ground the
        vehicle stands on now, which is where PX4 puts home when it arms (NaN, i.e. PX4's
        MIS_TAKEOFF_ALT, while HOME_POSITION is unknown). Adding alt_m to the HOME_POSITION
        we hold instead took PX4 SITL 0.4 m short when its estimate had drifted between the
        first home and arming: 1.09 m of 1.5, and takeoff_timeout."""
        if not math.isfinite(alt_m) or alt_m <= 0.0:
            raise ValueError(f"alt_m must be a positive number, got {alt_m}")
        if self.home is None:
            log.warning("takeoff without HOME_POSITION: PX4 uses MIS_TAKEOFF_ALT, not %.1f m",
                        alt_m)
            alt_amsl_m = math.nan
        else:
            ground_m = 0.0 if self.position_ned_m is None else (
                self.home.pos_ned_m[2] - self.position_ned_m[2])  # height above that home
            alt_amsl_m = self.home.alt_amsl_m + ground_m + alt_m
        return self.commands.submit(
            mavlink.MAV_CMD_NAV_TAKEOFF,
            (math.nan, 0.0, 0.0, math.nan, math.nan, math.nan, alt_amsl_m),
            label="takeoff",
        )
