"""FakeLink: the link interface without sockets, for tests of adapters and the daemon.

It records what would have been sent (``sent``: list of SentMessage) and returns events a
test injects (``inject``), optionally only once the fake clock reaches their time.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from companion.link import events as ev
from companion.link.mavlink_link import TYPE_MASK_VELOCITY, TYPE_MASK_VELOCITY_YAW_RATE


@dataclass(frozen=True)
class SentMessage:
    """One message the code under test sent: kind is "command_long", "velocity_ned",
    "statustext", "named_value_float" or "param_request_read"; fields hold the arguments
    (command, params, type_mask, vel_ned_m_s, name, ...); "mission" (kind, seq, result) too."""

    time_s: float
    kind: str
    fields: dict = field(default_factory=dict)


class FakeLink:
    """Same interface as MavlinkLink. ``connected`` and ``autopilot_kind`` are plain
    attributes a test sets; ``on_command`` (optional) is called for every COMMAND_LONG and
    may return events (e.g. a CommandAck) to deliver on the next poll."""

    def __init__(
        self,
        autopilot_kind: str = "px4",
        clock: Callable[[], float] = time.monotonic,
        connected: bool = True,
    ) -> None:
        self.autopilot_kind: str | None = autopilot_kind
        self.connected = connected
        self._clock = clock
        self.sent: list[SentMessage] = []
        self.counters: Counter[str] = Counter()
        self.on_command: Callable[[int, tuple[float, ...]], Sequence] | None = None
        self._queue: deque = deque()
        self.is_open = False
        self.system_status = 3  # MAV_STATE_STANDBY, as MavlinkLink starts

    def open(self) -> None:
        self.is_open = True

    def close(self) -> None:
        self.is_open = False

    def inject(self, *events: object) -> None:
        """Queue events for the next poll."""
        self._queue.extend(events)

    def poll(self, timeout_s: float) -> list:
        """All queued events, or [] (without sleeping: tests drive time themselves)."""
        out = list(self._queue)
        self._queue.clear()
        for event in out:
            if isinstance(event, ev.LinkStatus):
                self.connected = event.connected
        return out

    def send_command_long(
        self, command: int, params: Sequence[float] = (), confirmation: int = 0
    ) -> bool:
        if len(params) > 7:
            raise ValueError(f"COMMAND_LONG takes at most 7 params, got {len(params)}")
        padded = tuple(float(v) for v in params) + (0.0,) * (7 - len(params))
        self.sent.append(
            SentMessage(
                self._clock(),
                "command_long",
                {"command": command, "params": padded, "confirmation": confirmation},
            )
        )
        if self.on_command is not None:
            self.inject(*self.on_command(command, padded))
        return True

    def send_param_request_read(self, name: str) -> bool:
        self.sent.append(SentMessage(self._clock(), "param_request_read", {"name": name}))
        return True

    def send_velocity_ned(
        self, vel_ned_m_s: Sequence[float], yaw_rate_rad_s: float | None = None
    ) -> bool:
        vel = tuple(float(v) for v in vel_ned_m_s)
        if len(vel) != 3 or not all(math.isfinite(v) for v in vel):
            raise ValueError(f"vel_ned_m_s must be 3 finite numbers, got {vel_ned_m_s!r}")
        if yaw_rate_rad_s is not None and not math.isfinite(yaw_rate_rad_s):
            raise ValueError(f"yaw_rate_rad_s must be finite, got {yaw_rate_rad_s}")
        mask = TYPE_MASK_VELOCITY if yaw_rate_rad_s is None else TYPE_MASK_VELOCITY_YAW_RATE
        self.sent.append(
            SentMessage(
                self._clock(),
                "velocity_ned",
                {"vel_ned_m_s": vel, "yaw_rate_rad_s": yaw_rate_rad_s, "type_mask": mask,
                 "frame": 1},
            )
        )
        return True

    def send_statustext(self, text: str, severity: int = 6) -> bool:
        self.sent.append(SentMessage(self._clock(), "statustext",
                                     {"text": text[:50], "severity": severity}))
        return True

    def send_mission(self, kind: str, seq: int = 0, result: int = 0) -> bool:
        self.sent.append(SentMessage(self._clock(), "mission",
                                     {"kind": kind, "seq": seq, "result": result}))
        return True

    def missions(self) -> list[SentMessage]:
        """The mission-protocol messages sent so far."""
        return [m for m in self.sent if m.kind == "mission"]

    def send_named_value_float(self, name: str, value: float) -> bool:
        if len(name.encode("ascii", "replace")) > 10:
            raise ValueError(f"NAMED_VALUE_FLOAT names hold 10 characters, got {name!r}")
        self.sent.append(SentMessage(self._clock(), "named_value_float",
                                     {"name": name, "value": float(value)}))
        return True

    def commands(self) -> list[SentMessage]:
        """The COMMAND_LONGs sent so far."""
        return [m for m in self.sent if m.kind == "command_long"]

    def velocities(self) -> list[SentMessage]:
        """The velocity setpoints sent so far."""
        return [m for m in self.sent if m.kind == "velocity_ned"]
