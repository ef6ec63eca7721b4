"""What the ground station sees of the daemon: STATUSTEXT, NAMED_VALUE_FLOAT, our MAV_STATE.

The daemon talks only to the autopilot; both firmwares route broadcast messages from the
companion to their other links (PX4 with forwarding on, as its SITL links are started;
ArduPilot always), so QGroundControl or MAVProxy on the ground sees:

- STATUSTEXT (at most 50 characters, "scp: " first) on every supervisor state change
  ("scp: FLYING wp 2/5, 12.3 m to go"), every waypoint reached, every refused command and
  while the mission waits for something; severity by state (GUARD / BRAKING / DESCENDING warning,
  failures critical).
- NAMED_VALUE_FLOAT at ``rates.gcs_hz``: ``scp_hz`` planner steps per second, ``scp_clr_m``
  body clearance to the nearest raw LiDAR hit, ``scp_wp_m`` distance to the current
  waypoint, ``scp_wp`` its number (1-based).
- HEARTBEAT ``system_status`` following the supervisor: STANDBY while waiting or done,
  ACTIVE while taking off and flying, CRITICAL in GUARD, BRAKING, DESCENDING, HOLDING and failures.
"""

from __future__ import annotations

import math

from companion.supervisor import State, Transition

# MAV_STATE and MAV_SEVERITY values (common.xml); tests check them against pymavlink
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5
MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_NOTICE = 5
MAV_SEVERITY_INFO = 6
STATUSTEXT_MAX = 50
PREFIX = "scp: "

_ACTIVE = frozenset({State.ARMING, State.TAKEOFF, State.PRESTREAM, State.ENGAGING,
                     State.FLYING})
_CRITICAL = frozenset({State.GUARD, State.BRAKING, State.DESCENDING, State.HOLDING,
                       State.LINK_LOST, State.GEOFENCE, State.DISARMED, State.FAILED})
_SEVERITY = {State.GUARD: MAV_SEVERITY_WARNING, State.BRAKING: MAV_SEVERITY_WARNING,
             State.DESCENDING: MAV_SEVERITY_WARNING, State.HOLDING: MAV_SEVERITY_WARNING,
             State.PILOT: MAV_SEVERITY_NOTICE, State.LINK_LOST: MAV_SEVERITY_CRITICAL,
             State.GEOFENCE: MAV_SEVERITY_CRITICAL, State.NO_PROGRESS: MAV_SEVERITY_WARNING,
             State.DISARMED: MAV_SEVERITY_CRITICAL, State.FAILED: MAV_SEVERITY_CRITICAL,
             State.ARRIVED: MAV_SEVERITY_NOTICE}


def system_status(state: State) -> int:
    """Our HEARTBEAT's MAV_STATE for a supervisor state."""
    if state in _CRITICAL:
        return MAV_STATE_CRITICAL
    if state in _ACTIVE:
        return MAV_STATE_ACTIVE
    return MAV_STATE_STANDBY


def fit(text: str) -> str:
    """"scp: " + text, cut to the 50 characters STATUSTEXT carries."""
    return (PREFIX + text)[:STATUSTEXT_MAX]


def state_text(state: State, wp: tuple[int, int] | None, dist_m: float, reason: str) -> str:
    """"scp: FLYING wp 2/5, 12.3 m to go (engaged)": the reason only where it fits."""
    head = state.value
    if wp is not None:
        head += f" wp {wp[0]}/{wp[1]}"
        if math.isfinite(dist_m):
            head += f", {dist_m:.1f} m to go"
    with_reason = f"{head} ({reason})" if reason else head
    return fit(with_reason if len(PREFIX + with_reason) <= STATUSTEXT_MAX else head)


def reason_word(transition: Transition) -> str:
    """The bare reason of a transition ("reason=clearance clearance_m=0.6" -> "clearance")."""
    first = transition.reason.split()[0] if transition.reason else ""
    return first.removeprefix("reason=")


class GcsReporter:
    """Sends the ground-station messages through a link (MavlinkLink or FakeLink)."""

    def __init__(self, link: object, gcs_hz: float) -> None:
        self.link = link
        self.gcs_hz = gcs_hz
        self._next_values_s = -math.inf
        self._waiting_text: str | None = None
        self._next_waiting_s = -math.inf

    def text(self, text: str, severity: int = MAV_SEVERITY_INFO) -> None:
        self.link.send_statustext(fit(text), severity)

    def transition(self, t: Transition, wp: tuple[int, int] | None, dist_m: float) -> None:
        severity = _SEVERITY.get(t.to_state, MAV_SEVERITY_INFO)
        self.link.send_statustext(state_text(t.to_state, wp, dist_m, reason_word(t)), severity)

    def waypoint_reached(self, reached: int, total: int, dist_next_m: float,
                         return_leg: bool) -> None:
        nxt = "home" if return_leg else f"wp {reached + 1}"
        self.text(f"wp {reached}/{total} reached, {nxt}: {dist_next_m:.1f} m")

    def refused(self, what: str, result: str) -> None:
        """A command the autopilot refused ("NAV_TAKEOFF", "TEMPORARILY_REJECTED")."""
        self.text(f"{what.removeprefix('MAV_CMD_')} refused: "
                  f"{result.removeprefix('MAV_RESULT_')}", MAV_SEVERITY_WARNING)

    def waiting(self, now_s: float, text: str | None, every_s: float = 10.0) -> None:
        """Why the mission cannot start yet, when it changes and every every_s."""
        if text is None:
            self._waiting_text = None
            return
        if text != self._waiting_text or now_s >= self._next_waiting_s:
            self._waiting_text = text
            self._next_waiting_s = now_s + every_s
            self.text(text, MAV_SEVERITY_NOTICE)

    def tick(self, now_s: float, state: State, values: dict[str, float]) -> None:
        """Set our HEARTBEAT's MAV_STATE; NAMED_VALUE_FLOAT of the finite values when due."""
        self.link.system_status = system_status(state)
        if self.gcs_hz <= 0.0 or now_s < self._next_values_s:
            return
        nxt = self._next_values_s + 1.0 / self.gcs_hz
        self._next_values_s = nxt if nxt > now_s else now_s + 1.0 / self.gcs_hz
        for name, value in values.items():
            if math.isfinite(value):
                self.link.send_named_value_float(name, value)
