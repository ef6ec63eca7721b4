"""MAVLink transport: connection, our heartbeat, the trusted-sender filter, typed events.

    from companion.link import MavlinkLink, LinkParams, FakeLink
    link = MavlinkLink(LinkParams(url="udpin:0.0.0.0:14540")); link.open()
    for event in link.poll(0.05): ...

``MavlinkLink`` and ``FakeLink`` share one interface: open(), close(), poll(timeout_s),
send_command_long(command, params), send_velocity_ned(vel_ned_m_s, yaw_rate_rad_s),
send_statustext(text), connected, autopilot_kind, counters.
"""

from companion.link.fake import FakeLink, SentMessage
from companion.link.mavlink_link import (
    TYPE_MASK_VELOCITY,
    TYPE_MASK_VELOCITY_YAW_RATE,
    MavlinkLink,
    enum_name,
)
from companion.link.params import LinkParams

__all__ = [
    "TYPE_MASK_VELOCITY",
    "TYPE_MASK_VELOCITY_YAW_RATE",
    "FakeLink",
    "LinkParams",
    "MavlinkLink",
    "SentMessage",
    "enum_name",
]
