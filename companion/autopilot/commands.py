"""COMMAND_LONG with COMMAND_ACK, retries and a timeout, without blocking the caller.

``CommandTracker.submit`` sends a command and returns a ``PendingCommand``; the owner feeds
it every ``CommandAck`` (``on_ack``) and calls ``tick(now_s)`` from its loop, which re-sends
after ``command_timeout_s`` (``command_attempts`` sends in all, MAVSDK-like) and then gives
up. ``PendingCommand.raise_for_result()`` raises AutopilotRejected naming command and result.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

from companion.autopilot.params import AutopilotParams
from companion.errors import AutopilotRejected
from companion.link.events import CommandAck
from companion.link.mavlink_link import enum_name, mavlink

log = logging.getLogger(__name__)

CommandState = Literal[
    "pending", "accepted", "rejected", "timeout", "superseded", "unsent", "cancelled"
]


class CommandLink(Protocol):
    def send_command_long(
        self, command: int, params: Sequence[float] = (), confirmation: int = 0
    ) -> bool: ...


@dataclass
class PendingCommand:
    """One command in flight. state moves from "pending" to exactly one final state."""

    command: int
    params: tuple[float, ...]
    label: str
    state: CommandState = "pending"
    result: int | None = None
    result_name: str = ""
    attempts: int = 0
    deadline_s: float = 0.0

    @property
    def name(self) -> str:
        return enum_name("MAV_CMD", self.command)

    @property
    def done(self) -> bool:
        return self.state != "pending"

    @property
    def accepted(self) -> bool:
        return self.state == "accepted"

    def describe(self) -> str:
        detail = {
            "pending": "still waiting for COMMAND_ACK",
            "accepted": "accepted",
            "rejected": f"rejected with {self.result_name}",
            "timeout": f"no COMMAND_ACK after {self.attempts} attempts",
            "superseded": "superseded by a newer command of the same kind",
            "unsent": "could not be sent (link down or autopilot not yet seen)",
            "cancelled": "cancelled before an answer (not re-sent)",
        }[self.state]
        return f"{self.label} ({self.name}): {detail}"

    def raise_for_result(self) -> None:
        """AutopilotRejected unless the autopilot accepted the command."""
        if self.state != "accepted":
            raise AutopilotRejected(self.describe())


class CommandTracker:
    """At most one pending command per command id; a newer one supersedes the older."""

    def __init__(
        self, link: CommandLink, params: AutopilotParams, clock: Callable[[], float]
    ) -> None:
        self._link = link
        self._params = params
        self._clock = clock
        self._pending: dict[int, PendingCommand] = {}

    def submit(self, command: int, params: Sequence[float] = (), label: str = "") -> PendingCommand:
        old = self._pending.pop(command, None)
        if old is not None and not old.done:
            old.state = "superseded"
        pending = PendingCommand(command, tuple(float(p) for p in params), label or "command")
        self._send(pending, self._clock())
        if pending.state == "pending":
            self._pending[command] = pending
        return pending

    def _send(self, pending: PendingCommand, now_s: float) -> None:
        sent = self._link.send_command_long(pending.command, pending.params, pending.attempts)
        pending.attempts += 1
        pending.deadline_s = now_s + self._params.command_timeout_s
        if not sent and pending.attempts >= self._params.command_attempts:
            pending.state = "unsent"

    def on_ack(self, ack: CommandAck) -> None:
        pending = self._pending.get(ack.command)
        if pending is None:
            return
        if ack.result == mavlink.MAV_RESULT_IN_PROGRESS:
            pending.deadline_s = self._clock() + self._params.command_timeout_s
            return
        pending.result, pending.result_name = ack.result, ack.result_name
        pending.state = "accepted" if ack.result == mavlink.MAV_RESULT_ACCEPTED else "rejected"
        del self._pending[ack.command]
        if pending.state == "rejected":
            log.warning("command rejected label=%s command=%s result=%s",
                        pending.label, pending.name, ack.result_name)

    def tick(self, now_s: float | None = None) -> None:
        """Re-send commands whose ACK is overdue; time out those out of attempts."""
        now_s = self._clock() if now_s is None else now_s
        for command, pending in list(self._pending.items()):
            if now_s < pending.deadline_s:
                continue
            if pending.attempts >= self._params.command_attempts:
                pending.state = "timeout"
                del self._pending[command]
                log.warning("command timed out label=%s command=%s attempts=%d",
                            pending.label, pending.name, pending.attempts)
            else:
                self._send(pending, now_s)
                if pending.done:
                    del self._pending[command]

    def cancel(self, command: int) -> PendingCommand | None:
        """Stop re-sending the pending command with this id (e.g. the pilot took over while
        our mode request was unanswered); returns it, or None if none was pending."""
        pending = self._pending.pop(command, None)
        if pending is not None:
            pending.state = "cancelled"
            log.warning("command cancelled label=%s command=%s attempts=%d",
                        pending.label, pending.name, pending.attempts)
        return pending

    @property
    def busy(self) -> bool:
        return bool(self._pending)
