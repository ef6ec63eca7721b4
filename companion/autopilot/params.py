"""Parameters of the autopilot adapters (the `autopilot:` section of a mission YAML)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from companion.config.fields import bounded, check_fields, documented


@dataclass(frozen=True)
class AutopilotParams:
    """Command retries and the dialect choices that are the user's to make."""

    command_timeout_s: float = bounded(
        0.5, lo=0.05, hi=10.0, doc="wait this long for a COMMAND_ACK before re-sending"
    )
    command_attempts: int = bounded(
        4, lo=1, hi=20, doc="sends of one command before it times out (MAVSDK: 4 x 0.5 s)"
    )
    ardupilot_hold_mode: Literal["LOITER", "BRAKE", "POSHOLD"] = documented(
        "LOITER", "ArduPilot: mode to hold in after braking"
    )
    ardupilot_brake_s: float = bounded(
        1.0, lo=0.0, hi=10.0,
        doc="ArduPilot: time in BRAKE before the hold mode (0 = straight to the hold mode)",
    )
    ardupilot_guid_timeout_s: float = bounded(
        3.0, lo=0.1, hi=5.0,
        doc="ArduPilot: the vehicle's GUID_TIMEOUT, how long GUIDED flies the last velocity "
        "if our setpoints stop, until the vehicle answers the daemon's read of it (firmware "
        "default 3 s); the link-loss speed limit assumes GUID_TIMEOUT + 0.3 s lag, so a lower "
        "GUID_TIMEOUT on the vehicle allows faster flight near trunks",
    )
    ardupilot_require_ekf: bool = documented(
        True, "ArduPilot: armable only once EKF_STATUS_REPORT has an absolute position"
    )

    def __post_init__(self) -> None:
        check_fields(self)
