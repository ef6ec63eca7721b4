"""Autopilot dialect adapters (PX4 OFFBOARD, ArduPilot GUIDED) behind one small interface.

    autopilot = make_autopilot(link, link.autopilot_kind, params)
    for event in link.poll(0.02): autopilot.observe(event)
    pending = autopilot.request_offboard(); autopilot.tick()  # non-blocking
    autopilot.send_velocity((1.0, 0.0, 0.0), yaw_rate_rad_s=None)
"""

from collections.abc import Callable

from companion.autopilot.ardupilot import ArduPilotAutopilot
from companion.autopilot.base import Autopilot, AutopilotLink
from companion.autopilot.commands import CommandTracker, PendingCommand
from companion.autopilot.params import AutopilotParams
from companion.autopilot.px4 import Px4Autopilot
from companion.errors import AutopilotRejected

_ADAPTERS: dict[str, type[Autopilot]] = {"px4": Px4Autopilot, "ardupilot": ArduPilotAutopilot}


def make_autopilot(
    link: AutopilotLink,
    kind: str | None,
    params: AutopilotParams | None = None,
    clock: Callable[[], float] | None = None,
) -> Autopilot:
    """The adapter for the HEARTBEAT autopilot kind; AutopilotRejected for others."""
    adapter = _ADAPTERS.get(kind or "")
    if adapter is None:
        raise AutopilotRejected(
            f"unsupported autopilot {kind!r}: scp-companion flies PX4 and ArduPilot Copter"
        )
    if clock is None:
        return adapter(link, params)
    return adapter(link, params, clock)


__all__ = [
    "ArduPilotAutopilot",
    "Autopilot",
    "AutopilotLink",
    "AutopilotParams",
    "CommandTracker",
    "PendingCommand",
    "Px4Autopilot",
    "make_autopilot",
]
