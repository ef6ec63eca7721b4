"""The one small interface the daemon uses to fly any autopilot.

An adapter watches the link's events (``observe``), knows its dialect's modes and commands,
and sends velocity setpoints. Mode and arming requests are non-blocking: they return a
``PendingCommand`` that ``tick()`` re-sends until acknowledged, so the control loop keeps
streaming setpoints meanwhile; ``wait()`` is the blocking form for start-up code.
"""

from __future__ import annotations

import logging
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import ClassVar, Protocol

import numpy as np

from companion.autopilot.commands import CommandTracker, PendingCommand
from companion.autopilot.params import AutopilotParams
from companion.errors import AutopilotRejected
from companion.link import events as ev
from companion.link.mavlink_link import mavlink

log = logging.getLogger(__name__)

VELOCITY_LAG_S = 0.3  # how long the vehicle takes to follow a velocity change
PARAM_READ_RETRY_S = 1.0  # re-ask for an unanswered parameter after this
PARAM_READ_ATTEMPTS = 5


class AutopilotLink(Protocol):
    """What an adapter needs from MavlinkLink / FakeLink."""

    connected: bool

    def poll(self, timeout_s: float) -> list: ...

    def send_command_long(
        self, command: int, params: Sequence[float] = (), confirmation: int = 0
    ) -> bool: ...

    def send_velocity_ned(
        self, vel_ned_m_s: Sequence[float], yaw_rate_rad_s: float | None = None
    ) -> bool: ...

    def send_param_request_read(self, name: str) -> bool: ...


class Autopilot(ABC):
    """Dialect adapter. Class attributes tell the daemon what the autopilot needs:

    kind: "px4" | "ardupilot";
    setpoint_max_gap_s: setpoints must follow each other at least this often;
    arm_in_offboard_mode: switch to the offboard mode before arming and taking off
    (ArduPilot takes off in GUIDED; PX4 takes off in AUTO.TAKEOFF and switches after);
    link_loss_param: the autopilot's parameter for how long it flies the last setpoint when
    ours stop (PX4 COM_OF_LOSS_T, ArduPilot GUID_TIMEOUT), read from it once connected;
    link_loss_coast_s (property): that long plus the velocity lag, before its own failsafe
    brakes (the firmware default until the autopilot answers);
    needs_prestream_s (property): stream setpoints this long before request_offboard().
    """

    kind: ClassVar[str]
    setpoint_max_gap_s: ClassVar[float]
    arm_in_offboard_mode: ClassVar[bool]
    link_loss_param: ClassVar[str]

    def __init__(
        self,
        link: AutopilotLink,
        params: AutopilotParams | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.link = link
        self.params = params or AutopilotParams()
        self._clock = clock
        self.commands = CommandTracker(link, self.params, clock)
        self.status: ev.VehicleStatus | None = None
        self.health: ev.Health | None = None
        self.ekf: ev.EkfStatus | None = None
        self.home: ev.HomePosition | None = None
        self.position_ned_m: np.ndarray | None = None  # (3,) the latest odometry's, NED m
        self.landed_state: str = "undefined"
        self.link_loss_timeout_s: float | None = None  # link_loss_param, as the autopilot says
        self._param_reads = 0
        self._next_param_read_s = -math.inf

    # ------------------------------------------------------------------ state
    def observe(self, event: object) -> None:
        """Feed every event from link.poll() here."""
        if isinstance(event, ev.VehicleStatus):
            self.status = event
        elif isinstance(event, ev.CommandAck):
            self.commands.on_ack(event)
        elif isinstance(event, ev.Health):
            self.health = event
        elif isinstance(event, ev.EkfStatus):
            self.ekf = event
        elif isinstance(event, ev.HomePosition):
            self.home = event
        elif isinstance(event, ev.Odometry):
            self.position_ned_m = event.pos_ned_m
        elif isinstance(event, ev.LandedStateChanged):
            self.landed_state = event.landed_state
        elif isinstance(event, ev.ParamValue) and event.name == self.link_loss_param:
            self._on_link_loss_param(event)

    def _on_link_loss_param(self, event: ev.ParamValue) -> None:
        if event.param_type != mavlink.MAV_PARAM_TYPE_REAL32 or not 0.0 < event.value <= 60.0:
            log.warning("autopilot param %s=%r type=%d rejected (want seconds in (0, 60]); "
                        "assuming %.1f s", event.name, event.value, event.param_type,
                        self.default_link_loss_timeout_s)
            return
        if event.value != self.link_loss_timeout_s:
            log.warning("autopilot param %s=%.2f s: a link loss coasts %.2f s", event.name,
                        event.value, event.value + VELOCITY_LAG_S)
        self.link_loss_timeout_s = event.value

    @property
    @abstractmethod
    def default_link_loss_timeout_s(self) -> float:
        """link_loss_param's value until the autopilot answers (its firmware default)."""

    @property
    def link_loss_coast_s(self) -> float:
        timeout = self.link_loss_timeout_s
        return (self.default_link_loss_timeout_s if timeout is None else timeout) + VELOCITY_LAG_S

    def tick(self, now_s: float | None = None) -> None:
        """Call from the loop: re-sends unacknowledged commands, reads link_loss_param."""
        now_s = self._clock() if now_s is None else now_s
        self.commands.tick(now_s)
        if (self.link_loss_timeout_s is None and self.link.connected
                and self._param_reads < PARAM_READ_ATTEMPTS and now_s >= self._next_param_read_s):
            self._param_reads += 1
            self._next_param_read_s = now_s + PARAM_READ_RETRY_S
            self.link.send_param_request_read(self.link_loss_param)
            if self._param_reads == PARAM_READ_ATTEMPTS:
                log.warning("autopilot param %s: read %d times, no answer yet; assuming "
                            "%.1f s", self.link_loss_param, PARAM_READ_ATTEMPTS,
                            self.default_link_loss_timeout_s)

    @property
    def needs_prestream_s(self) -> float:
        return 0.0

    def is_offboard(self, status: ev.VehicleStatus | None = None) -> bool:
        """True when the (given or latest) status shows the mode we may command in."""
        status = status or self.status
        return status is not None and status.in_offboard_mode

    def is_armed(self) -> bool:
        return self.status is not None and self.status.armed

    def in_air(self) -> bool:
        return self.landed_state in ("in_air", "takeoff")

    def is_armable(self) -> bool:
        """SYS_STATUS pre-arm bit healthy (when reported)."""
        return self.health is not None and self.health.armable is True

    # ------------------------------------------------------------------ commands
    def _set_mode(self, base_mode: int, custom: float, sub: float, label: str) -> PendingCommand:
        return self.commands.submit(
            mavlink.MAV_CMD_DO_SET_MODE, (float(base_mode), custom, sub), label=label
        )

    def _base_mode(self) -> int:
        """MAV_CMD_DO_SET_MODE param1: custom mode enabled, armed flag kept as it is."""
        armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.is_armed() else 0
        return mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | armed

    def request_arm(self) -> PendingCommand:
        return self.commands.submit(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), label="arm")

    def request_disarm(self) -> PendingCommand:
        return self.commands.submit(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0.0,), label="disarm")

    def request_land(self) -> PendingCommand:
        """MAV_CMD_NAV_LAND at the current position (NaN = keep yaw / here)."""
        return self.commands.submit(
            mavlink.MAV_CMD_NAV_LAND,
            (0.0, 0.0, 0.0, math.nan, math.nan, math.nan, math.nan),
            label="land",
        )

    @abstractmethod
    def request_offboard(self) -> PendingCommand:
        """Ask for the mode in which we command velocity (PX4 OFFBOARD, ArduPilot GUIDED)."""

    @abstractmethod
    def request_hold(self) -> PendingCommand:
        """Ask the autopilot to hold position itself (also what to do when we leave)."""

    @abstractmethod
    def request_takeoff(self, alt_m: float) -> PendingCommand:
        """Take off to alt_m above home (armed, on the ground)."""

    def cancel_mode_request(self) -> None:
        """The pilot took over: never re-send an unanswered mode request or takeoff of ours
        (NAV_TAKEOFF puts PX4 in AUTO.TAKEOFF)."""
        self.commands.cancel(mavlink.MAV_CMD_DO_SET_MODE)
        self.commands.cancel(mavlink.MAV_CMD_NAV_TAKEOFF)

    def release(self) -> PendingCommand:
        """Leaving offboard control for any reason: stop, then let the autopilot hold."""
        return self.request_hold()

    def send_velocity(
        self, vel_ned_m_s: Sequence[float], yaw_rate_rad_s: float | None = None
    ) -> bool:
        """One velocity setpoint in local NED (m/s); yaw_rate_rad_s None = yaw ignored."""
        return self.link.send_velocity_ned(vel_ned_m_s, yaw_rate_rad_s)

    # ------------------------------------------------------------------ blocking forms
    def wait(
        self,
        pending: PendingCommand,
        on_event: Callable[[object], None] | None = None,
        poll_s: float = 0.02,
    ) -> None:
        """Block until pending is done (polling the link); AutopilotRejected unless accepted.
        Every event polled meanwhile goes to observe() and then to on_event."""
        while not pending.done:
            self._pump(poll_s, on_event)
        pending.raise_for_result()

    def wait_armable(
        self,
        timeout_s: float,
        on_event: Callable[[object], None] | None = None,
        poll_s: float = 0.05,
    ) -> None:
        """Block until is_armable(); AutopilotRejected after timeout_s."""
        deadline = self._clock() + timeout_s
        while not self.is_armable():
            if self._clock() >= deadline:
                raise AutopilotRejected(
                    f"vehicle not armable after {timeout_s:g} s ({self.armable_reason()})"
                )
            self._pump(poll_s, on_event)

    def armable_reason(self) -> str:
        """Why is_armable() is False, for messages."""
        if self.health is None:
            return "no SYS_STATUS received"
        if self.health.armable is None:
            return "SYS_STATUS does not report the pre-arm check"
        if not self.health.armable:
            return "pre-arm checks failing"
        return "ok"

    def _pump(self, poll_s: float, on_event: Callable[[object], None] | None) -> None:
        for event in self.link.poll(poll_s):
            self.observe(event)
            if on_event is not None:
                on_event(event)
        self.tick()
