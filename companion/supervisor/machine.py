"""The supervisor: an explicit safety state machine, pure and driven by injected time.

The daemon builds an :class:`Observation` every control tick (what the link, the state
tracker, perception and the planner know right now) and calls :meth:`Supervisor.step`; the
returned :class:`Decision` says which setpoint, if any, goes out and which autopilot requests
to make. The supervisor never touches a socket and never reads a clock, so every transition
is testable with hand-made observations.

    WAIT_LINK -> WAIT_DATA -> WAIT_ARMABLE -> ARMING -> TAKEOFF -> PRESTREAM -> ENGAGING
                 (auto_arm_takeoff, vehicle on the ground: we take off, so we engage)
              -> [WAIT_AIRBORNE] -> WAIT_OFFBOARD -> FLYING -> ARRIVED
                 (the pilot arms and takes off, or the vehicle is already airborne: only the
                 pilot selects OFFBOARD / GUIDED; we never request it for a vehicle we did not
                 take off, whatever auto_arm_takeoff says)
    FLYING <-> GUARD (raw clearance, or the clearance left while braking from the actual
    velocity, below the guard), FLYING -> BRAKING -> HOLDING (stale data or planner fault,
    resume when healthy; GUARD too on stale data; the autopilot's position invalid, e.g. GPS
    lost: BRAKING, no hold asked, then DESCENDING straight down to land before the
    autopilot's own failsafe lands blind; back to FLYING when the position returns), any
    engaged state -> PILOT (mode taken away:
    position_lost when the position was invalid, the autopilot's failsafe), LINK_LOST or
    DISARMED (the vehicle disarmed or landed under us: crash, kill switch); TAKEOFF -> PILOT
    once armed in the autopilot's takeoff mode (a pilot mode, Land, or Hold after GUIDED;
    PX4's Hold after AUTO.TAKEOFF is its hand-over); FLYING ->
    GEOFENCE; FLYING / GUARD -> NO_PROGRESS (no_progress_s without getting no_progress_m
    closer to the current waypoint: a goal the planner cannot reach, hovered at).
    WAIT_DATA also waits until every waypoint is placed (lat/lon ones need HOME_POSITION)
    and fails (mission_rejected) if one cannot be flown. Terminal states carry an exit
    reason. Once engaged, the supervisor never arms again.
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from companion.config.fields import bounded, check_fields, documented
from companion.supervisor.limits import (
    LimitParams,
    altitude_m,
    backaway_velocity,
    clamp_velocity,
    limit_approach,
    limit_sweep,
    predicted_clearance_m,
)

log = logging.getLogger(__name__)


class State(enum.Enum):
    """Supervisor states; the value is the name shown in logs and STATUSTEXT."""

    WAIT_LINK = "WAIT_LINK"
    WAIT_DATA = "WAIT_DATA"
    WAIT_ARMABLE = "WAIT_ARMABLE"
    ARMING = "ARMING"
    TAKEOFF = "TAKEOFF"
    WAIT_AIRBORNE = "WAIT_AIRBORNE"
    WAIT_OFFBOARD = "WAIT_OFFBOARD"
    PRESTREAM = "PRESTREAM"
    ENGAGING = "ENGAGING"
    FLYING = "FLYING"
    GUARD = "GUARD"
    BRAKING = "BRAKING"
    DESCENDING = "DESCENDING"
    HOLDING = "HOLDING"
    ARRIVED = "ARRIVED"
    PILOT = "PILOT"
    LINK_LOST = "LINK_LOST"
    GEOFENCE = "GEOFENCE"
    NO_PROGRESS = "NO_PROGRESS"
    DISARMED = "DISARMED"
    FAILED = "FAILED"


class Mode(enum.Enum):
    """What the autopilot's current flight mode means to us (the adapter maps its modes)."""

    OFFBOARD = "offboard"  # PX4 OFFBOARD / ArduPilot GUIDED: we command
    HOLD = "hold"  # PX4 AUTO.LOITER / ArduPilot BRAKE or LOITER
    LAND = "land"
    TAKEOFF = "takeoff"  # PX4 AUTO.TAKEOFF
    OTHER = "other"  # any pilot mode (POSCTL, ALTHOLD, ...)
    UNKNOWN = "unknown"  # no HEARTBEAT yet


class Request(enum.Enum):
    """Requests to the autopilot adapter; the daemon rate-limits nothing, the supervisor does."""

    ARM = "arm"
    TAKEOFF = "takeoff"
    ENGAGE = "engage"  # PX4 OFFBOARD / ArduPilot GUIDED
    HOLD = "hold"
    LAND = "land"
    CANCEL_MODE = "cancel_mode"  # the pilot took over: never re-send a pending mode request


class Setpoint(enum.Enum):
    """Which velocity goes out this tick."""

    NONE = "none"  # send nothing (pilot has control, or no link)
    ZERO = "zero"  # zero velocity: brake / hold position / pre-stream
    PLAN = "plan"  # the current plan sampled at the current time (clamped)
    BACKAWAY = "backaway"  # away from the nearest raw scan hit, guard speed
    DESCEND = "descend"  # straight down at position_lost_descent_m_s, no altitude band


ENGAGED = frozenset(
    {State.PRESTREAM, State.ENGAGING, State.FLYING, State.GUARD, State.BRAKING, State.DESCENDING,
     State.HOLDING}
)
TERMINAL = frozenset(
    {State.ARRIVED, State.PILOT, State.LINK_LOST, State.GEOFENCE, State.NO_PROGRESS,
     State.DISARMED, State.FAILED}
)
# Modes that are ours while we PRESTREAM / ENGAGE: the offboard mode we ask for, the hold we
# asked for (or PX4's hold after AUTO.TAKEOFF), PX4's AUTO.TAKEOFF itself. Anything else is
# the pilot's choice.
_ENGAGE_MODES = frozenset({Mode.OFFBOARD, Mode.HOLD, Mode.TAKEOFF})
# The modes an autopilot takes off in: PX4 AUTO.TAKEOFF, ArduPilot GUIDED (Mode.OFFBOARD)
_CLIMB_MODES = frozenset({Mode.TAKEOFF, Mode.OFFBOARD})
# How far short of its target an autopilot may end its takeoff: PX4's NAV_MC_ALT_RAD (0.8 m,
# by its own estimate), and 0.3 m for where our altitude puts it against that
TAKEOFF_HANDOVER_M = 1.1
# After losing the link while engaged, zero velocity goes out this long anyway: harmless if
# the link is really down, and it stops the coast if the autopilot still hears us (ArduPilot
# GUIDED flies the last velocity for 3 s).
ZERO_AFTER_LINK_LOSS_S = 0.5


@dataclass(frozen=True)
class SupervisorParams:
    """Thresholds and policies of the safety state machine (seconds, metres)."""

    auto_arm_takeoff: bool = documented(
        False, "arm, take off and engage by ourselves when the vehicle is on the ground (false, "
        "or already airborne: the pilot takes off and selects OFFBOARD / GUIDED himself)"
    )
    takeoff_alt_m: float = bounded(
        2.0, lo=0.0, hi=100.0, lo_open=True, doc="takeoff altitude above home"
    )
    odometry_timeout_s: float = bounded(
        0.5, lo=0.0, hi=10.0, lo_open=True, doc="odometry older than this: brake at once"
    )
    scan_timeout_s: float = bounded(
        0.6, lo=0.0, hi=10.0, lo_open=True, doc="newest scan older than this: brake at once"
    )
    hold_after_stale_s: float = bounded(
        2.0, lo=0.0, hi=60.0, doc="data still stale this long after braking: ask for hold"
    )
    hold_settle_s: float = bounded(
        2.5, lo=0.0, hi=30.0,
        doc="data healthy again in HOLDING while the mode is still ours: keep zero velocity "
        "until this long after the hold request (it may still take effect: a mode command is "
        "re-sent for 2 s, ArduPilot reports its mode at 1 Hz), then fly on",
    )
    on_position_lost: Literal["brake", "descend"] = documented(
        "descend", "the autopilot's position invalid (GPS lost: dead reckoning) for "
        "position_lost_wait_s: descend straight down and land while the autopilot's velocity "
        "estimate still holds (descend), or brake until the autopilot's own failsafe takes "
        "the mode (brake: ArduCopter's EKF failsafe lands with no horizontal control, 8 s "
        "after the GPS on its SITL, and drifts)"
    )
    position_lost_wait_s: float = bounded(
        3.0, lo=0.0, hi=60.0,
        doc="position invalid this long (braking): start the descent; a shorter GPS glitch "
        "only brakes",
    )
    position_lost_descent_m_s: float = bounded(
        0.6, lo=0.0, hi=3.0, lo_open=True, doc="descent speed after the position is lost",
    )
    prestream_s: float = bounded(
        1.0, lo=0.0, hi=10.0,
        doc="setpoints streamed before the mode request (at least the autopilot's need x "
        "control.prestream_factor)",
    )
    request_retry_s: float = bounded(
        1.0, lo=0.0, hi=30.0, lo_open=True,
        doc="re-send an arm / takeoff / mode request still wanted after this",
    )
    armable_timeout_s: float = bounded(
        90.0, lo=0.0, hi=3600.0, lo_open=True,
        doc="auto_arm_takeoff: give up (not_armable) if not armable within this",
    )
    arm_timeout_s: float = bounded(
        15.0, lo=0.0, hi=600.0, lo_open=True, doc="give up (arm_refused) if not armed within this"
    )
    takeoff_timeout_s: float = bounded(
        30.0, lo=0.0, hi=600.0, lo_open=True, doc="give up if takeoff altitude not reached"
    )
    engage_timeout_s: float = bounded(
        10.0, lo=0.0, hi=600.0, lo_open=True,
        doc="give up (engage_refused) if OFFBOARD / GUIDED not entered within this",
    )
    arrive_radius_m: float = bounded(
        0.5, lo=0.0, hi=100.0, lo_open=True, doc="goal reached within this distance"
    )
    no_progress_s: float = bounded(
        90.0, lo=0.0, hi=3600.0,
        doc="give up (NO_PROGRESS: zero velocity, released into the autopilot's hold, exit "
        "12) after flying this long without getting no_progress_m closer to the current "
        "waypoint; the clock restarts after braking, holding or a new waypoint. 0: never "
        "(hover on until --timeout-s, the pilot or the battery failsafe)",
    )
    no_progress_m: float = bounded(
        0.5, lo=0.0, hi=100.0, lo_open=True,
        doc="what counts as progress for no_progress_s: this much closer to the waypoint",
    )
    on_arrival: Literal["hold", "land", "return"] = documented(
        "hold", "at the goal (the last waypoint): hold, land, or return: fly back with "
        "avoidance to above the start at the last waypoint's altitude, then land (as PX4's "
        "RTL with RTL_LAND_DELAY 0 and ArduCopter's with RTL_ALT_FINAL 0 do by default)"
    )
    reengage_after_pilot: bool = documented(
        False, "take control back after the pilot left OFFBOARD / GUIDED (never by default)"
    )
    reengage_after_link_loss: bool = documented(
        False, "engage again when the link returns after a link loss"
    )
    fly_if_offboard_at_start: bool = documented(
        False, "airborne and already in OFFBOARD / GUIDED when we start: fly at once (true), or "
        "wait for the pilot to select that mode again (false: a daemon restarted after a crash "
        "never takes over the GUIDED its killed run left on ArduPilot)"
    )
    limits: LimitParams = field(default_factory=LimitParams)

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class Observation:
    """Everything the supervisor may look at in one tick (monotonic seconds, local NED)."""

    now_s: float
    link_alive: bool
    odometry_age_s: float  # math.inf before the first odometry
    scan_age_s: float
    mode: Mode = Mode.UNKNOWN
    armed: bool = False
    armable: bool = False
    in_air: bool = False
    pos_ned_m: np.ndarray | None = None  # (3,)
    vel_ned_m_s: np.ndarray | None = None  # (3,) the vehicle's actual velocity (odometry)
    home_ned_m: np.ndarray | None = None  # (3,) where the mission started (geofence centre)
    autopilot_home_ned_m: np.ndarray | None = None  # (3,) HOME_POSITION: altitudes are above it
    goal_ned_m: np.ndarray | None = None  # (3,) the current waypoint
    goal_final: bool = True  # the current waypoint is the last: reaching it ends the flight
    arrive_radius_m: float | None = None  # its acceptance radius (None: arrive_radius_m)
    mission_ready: bool = True  # every waypoint is placed (lat/lon ones need HOME_POSITION)
    mission_error: str | None = None  # the mission cannot be flown (e.g. outside the fence)
    plan_vel_ned_m_s: np.ndarray | None = None  # (3,) the plan sampled now, None if none valid
    planner_fault: str | None = None  # "overrun" / "exception: ..." / "non-finite" / None
    clearance_m: float = math.inf  # raw scan: distance from the vehicle to the nearest hit
    nearest_hit_ne_m: np.ndarray | None = None  # (2,) that hit, local north/east
    hits_ne_m: np.ndarray | None = None  # (H, 2) recent raw hits for the approach limit
    # (3,) how the position moves besides the velocity (the estimate's drift, measured by the
    # daemon's loop observer; PX4 SIH ~0.25 m/s): the limits act on velocity + drift
    drift_ned_m_s: np.ndarray | None = None
    # why the autopilot's own position estimate is not to be flown on ("gps_lost",
    # "ekf_no_position"; companion.state.VehicleStateTracker.position_fault), None if fine
    position_fault: str | None = None


@dataclass(frozen=True)
class Transition:
    """One state change, as logged and sent as STATUSTEXT."""

    time_s: float
    from_state: State
    to_state: State
    reason: str

    def text(self) -> str:
        return f"{self.from_state.value}->{self.to_state.value} {self.reason}"


@dataclass(frozen=True)
class Decision:
    """What to do this tick."""

    state: State
    setpoint: Setpoint
    vel_ned_m_s: np.ndarray | None  # (3,) the velocity to send when setpoint is not NONE
    requests: tuple[Request, ...] = ()
    transition: Transition | None = None
    done: bool = False
    exit_reason: str | None = None


_ZERO = np.zeros(3)


class Supervisor:
    """Explicit state machine. ``step(obs)`` once per control tick, in time order."""

    def __init__(self, params: SupervisorParams) -> None:
        self.params = params
        self.state = State.WAIT_LINK
        self.exit_reason: str | None = None
        self._entered_s: float | None = None
        self._last_request_s: dict[Request, float] = {}
        self._unhealthy_since_s: float | None = None
        self._transition: Transition | None = None
        self._requests: list[Request] = []
        self._pilot_waiting = False
        self._stale_offboard = False  # OFFBOARD found at start: not ours until selected again
        self._has_engaged = False  # once we commanded, never arm or take off again
        # in TAKEOFF: the takeoff mode last seen armed (a Hold after AUTO.TAKEOFF is PX4's
        # hand-over, after GUIDED the pilot's)
        self._climb_mode: Mode | None = None
        self._engage_modes = _ENGAGE_MODES  # modes that are not a takeover in PRESTREAM/ENGAGING
        self.prestream_s = params.prestream_s  # in effect: params.prestream_s or the autopilot's
        self.limits = params.limits  # in effect: link_loss_coast_s at least the autopilot's
        self._link_lost_s: float | None = None
        # since when setpoints went out every tick, link up (None: the last tick sent none)
        self._streaming_since_s: float | None = None
        # (waypoint, distance to it, since when) at the last progress toward it
        self._progress: tuple[tuple[float, ...], float, float] | None = None

    def use_autopilot(self, prestream_s: float, link_loss_coast_s: float = 0.0) -> None:
        """Wire in what the autopilot needs, once its kind is known (params stay as configured):
        pre-stream at least prestream_s; assume a link loss coasts at least link_loss_coast_s."""
        self.prestream_s = max(self.params.prestream_s, float(prestream_s))
        lim = self.params.limits
        self.limits = replace(lim, link_loss_coast_s=max(lim.link_loss_coast_s,
                                                         float(link_loss_coast_s)))
        log.warning("supervisor autopilot needs prestream_s=%.2f link_loss_coast_s=%.2f "
                    "(configured %.2f, %.2f)", self.prestream_s, self.limits.link_loss_coast_s,
                    self.params.prestream_s, lim.link_loss_coast_s)

    def _zero_after_link_loss(self, obs: Observation) -> Setpoint:
        if self._link_lost_s is not None and obs.now_s - self._link_lost_s < \
                ZERO_AFTER_LINK_LOSS_S:
            return Setpoint.ZERO
        return Setpoint.NONE

    # ------------------------------------------------------------------ helpers
    def _go(self, obs: Observation, to: State, reason: str, **context: object) -> None:
        ctx = " ".join(f"{k}={v}" for k, v in context.items())
        full = f"reason={reason}" + (f" {ctx}" if ctx else "")
        self._transition = Transition(obs.now_s, self.state, to, full)
        log.warning("supervisor from=%s to=%s %s", self.state.value, to.value, full)
        self.state = to
        self._has_engaged = self._has_engaged or to in ENGAGED
        if to is State.TAKEOFF:
            self._climb_mode = obs.mode if obs.armed and obs.mode in _CLIMB_MODES else None
        if to not in (State.FLYING, State.GUARD):
            self._progress = None  # braking / holding is no failure to progress
        if to not in (State.PRESTREAM, State.ENGAGING):
            self._engage_modes = _ENGAGE_MODES
        self._entered_s = obs.now_s
        self._last_request_s.clear()

    def _fail(self, obs: Observation, to: State, reason: str, **context: object) -> None:
        self.exit_reason = reason
        self._go(obs, to, reason, **context)

    def _in_state_s(self, obs: Observation) -> float:
        return 0.0 if self._entered_s is None else obs.now_s - self._entered_s

    def _request(self, obs: Observation, req: Request) -> None:
        """Ask the adapter once, then again every request_retry_s while still wanted."""
        last = self._last_request_s.get(req)
        if last is None or obs.now_s - last >= self.params.request_retry_s:
            self._last_request_s[req] = obs.now_s
            self._requests.append(req)

    def _data_fresh(self, obs: Observation) -> bool:
        return (
            obs.odometry_age_s <= self.params.odometry_timeout_s
            and obs.scan_age_s <= self.params.scan_timeout_s
        )

    def _stale_data_reason(self, obs: Observation) -> str | None:
        if obs.odometry_age_s > self.params.odometry_timeout_s:
            return "stale_odometry"
        if obs.scan_age_s > self.params.scan_timeout_s:
            return "stale_scan"
        if obs.position_fault is not None:
            return "position_invalid"  # dead reckoning: the odometry is fresh but drifts
        return None

    def _brake(self, obs: Observation, reason: str) -> Setpoint:
        self._unhealthy_since_s = obs.now_s
        why = {} if obs.position_fault is None else {"why": obs.position_fault}
        self._go(obs, State.BRAKING, reason, odom_age_s=f"{obs.odometry_age_s:.2f}",
                 scan_age_s=f"{obs.scan_age_s:.2f}", **why)
        return Setpoint.ZERO

    def _stale_reason(self, obs: Observation) -> str | None:
        stale = self._stale_data_reason(obs)
        if stale is not None:
            return stale
        if obs.planner_fault is not None:
            return "planner_" + obs.planner_fault.split(":")[0].replace(" ", "_")
        if obs.plan_vel_ned_m_s is None:
            return "no_plan"
        return None

    def _goal_distance_m(self, obs: Observation) -> float:
        if obs.pos_ned_m is None or obs.goal_ned_m is None:
            return math.inf
        return float(np.linalg.norm(obs.goal_ned_m - obs.pos_ned_m))

    def _predicted_clearance_m(self, obs: Observation) -> float:
        if obs.pos_ned_m is None:
            return math.inf
        vel = obs.vel_ned_m_s
        if vel is not None and obs.drift_ned_m_s is not None:
            vel = vel + obs.drift_ned_m_s
        return predicted_clearance_m(obs.pos_ned_m, vel, obs.hits_ne_m, self.limits)

    def _alt_m(self, obs: Observation) -> float:
        if obs.pos_ned_m is None:
            return 0.0
        return altitude_m(obs.pos_ned_m, obs.autopilot_home_ned_m)

    # ------------------------------------------------------------------ step
    def step(self, obs: Observation) -> Decision:
        """Advance the machine by one tick and say what to send."""
        self._transition = None
        self._requests = []
        if self._entered_s is None:
            self._entered_s = obs.now_s
        setpoint = self._advance(obs)
        vel = self._velocity(obs, setpoint)
        if vel is None or not obs.link_alive:
            self._streaming_since_s = None
        elif self._streaming_since_s is None:
            self._streaming_since_s = obs.now_s
        return Decision(
            state=self.state,
            setpoint=setpoint,
            vel_ned_m_s=vel,
            requests=tuple(self._requests),
            transition=self._transition,
            done=self.state in TERMINAL,
            exit_reason=self.exit_reason,
        )

    def _velocity(self, obs: Observation, setpoint: Setpoint) -> np.ndarray | None:
        lim = self.limits
        if setpoint is Setpoint.NONE:
            return None
        if setpoint is Setpoint.ZERO:
            return _ZERO.copy()
        if setpoint is Setpoint.DESCEND:  # no position needed, and below the altitude band
            return np.array([0.0, 0.0, self.params.position_lost_descent_m_s])
        assert obs.pos_ned_m is not None
        drift = _ZERO if obs.drift_ned_m_s is None else np.asarray(obs.drift_ned_m_s, float)
        if setpoint is Setpoint.BACKAWAY:  # the motion away, whatever the drift does
            vel = backaway_velocity(obs.pos_ned_m, obs.nearest_hit_ne_m, lim,
                                    obs.autopilot_home_ned_m) - drift
        else:
            assert obs.plan_vel_ned_m_s is not None
            vel = obs.plan_vel_ned_m_s
        # the limits judge the motion (setpoint + drift), and hand back a setpoint
        moving = limit_approach(vel + drift, obs.pos_ned_m, obs.hits_ne_m, lim)
        moving = limit_sweep(moving, obs.pos_ned_m, obs.hits_ne_m, lim)
        return clamp_velocity(moving - drift, obs.pos_ned_m, lim, obs.autopilot_home_ned_m)

    def _advance(self, obs: Observation) -> Setpoint:
        """The transition table; returns the setpoint kind for this tick."""
        p = self.params
        s = self.state
        if s in TERMINAL:
            return self._terminal(obs)

        if not obs.link_alive:
            if s in ENGAGED:
                self._link_lost_s = obs.now_s
                if p.reengage_after_link_loss:
                    self._go(obs, State.WAIT_LINK, "link_lost", reengage="yes", was=s.value)
                else:
                    self._fail(obs, State.LINK_LOST, "link_lost", was=s.value)
            elif s is not State.WAIT_LINK:
                self._go(obs, State.WAIT_LINK, "link_lost", was=s.value)
            return self._zero_after_link_loss(obs)

        if s in ENGAGED and (not obs.armed or not obs.in_air):
            # crashed, killed or landed under us (or by our descent): nothing left to fly,
            # never re-arm
            why = "disarmed" if not obs.armed else "landed"
            if s is State.DESCENDING and obs.armed:
                why = "position_lost_landed"  # the daemon's release asks the autopilot to land
            self._fail(obs, State.DISARMED, why, was=s.value, mode=obs.mode.value,
                       alt_m=f"{self._alt_m(obs):.2f}")
            return Setpoint.NONE

        if (s in ENGAGED and self._pilot_took_over(obs)) or (
                s is State.TAKEOFF and self._takeoff_taken_over(obs)):
            self._requests.append(Request.CANCEL_MODE)
            if obs.position_fault is not None:
                # the autopilot's own failsafe (ArduCopter's EKF failsafe: LAND; PX4's: Land /
                # Descend) took the mode from us: not a pilot, and never re-engaged
                self._fail(obs, State.PILOT, "position_lost", mode=obs.mode.value,
                           why=obs.position_fault)
            elif p.reengage_after_pilot:
                self._go(obs, State.WAIT_DATA, "pilot_takeover", mode=obs.mode.value,
                         reengage="when_offboard")
                self._pilot_waiting = True
            else:
                self._fail(obs, State.PILOT, "pilot_takeover", mode=obs.mode.value)
            return Setpoint.NONE

        handler = getattr(self, "_s_" + s.value.lower())
        return handler(obs)

    def _pilot_took_over(self, obs: Observation) -> bool:
        """True when the mode is not ours while we command (HOLD is ours in HOLDING; in
        PRESTREAM / ENGAGING the modes we expect on the way to OFFBOARD)."""
        if self.state in (State.PRESTREAM, State.ENGAGING):
            return obs.mode not in self._engage_modes
        if self.state is State.HOLDING:
            return obs.mode not in (Mode.HOLD, Mode.OFFBOARD)
        return obs.mode is not Mode.OFFBOARD

    def _takeoff_taken_over(self, obs: Observation) -> bool:
        """In TAKEOFF, once armed in the autopilot's takeoff mode (PX4 AUTO.TAKEOFF,
        ArduPilot GUIDED), a mode it would not choose itself: a pilot mode or Land, or Hold
        after GUIDED (Copter takes off and stays in GUIDED). Hold after AUTO.TAKEOFF is PX4's
        own hand-over (``_s_takeoff``). The autopilot's own failsafes (Land, RTL) count too:
        nothing to fight either. Disarmed: ``_s_takeoff``'s to judge."""
        if obs.armed and obs.mode in _CLIMB_MODES:
            self._climb_mode = obs.mode
            return False
        if self._climb_mode is None or not obs.armed:
            return False
        if obs.mode is Mode.HOLD:
            return self._climb_mode is Mode.OFFBOARD
        return obs.mode in (Mode.OTHER, Mode.LAND)

    # ------------------------------------------------------------------ per-state handlers
    def _s_wait_link(self, obs: Observation) -> Setpoint:
        self._go(obs, State.WAIT_DATA, "link_up")
        return Setpoint.NONE

    def _s_wait_data(self, obs: Observation) -> Setpoint:
        if obs.mission_error is not None:
            self._fail(obs, State.FAILED, "mission_rejected", why=obs.mission_error)
            return Setpoint.NONE
        if not self._data_fresh(obs) or not obs.mission_ready:
            return Setpoint.NONE
        ctx = {"odom_age_s": f"{obs.odometry_age_s:.2f}", "scan_age_s": f"{obs.scan_age_s:.2f}"}
        if self._pilot_waiting:
            if obs.mode is Mode.OFFBOARD and obs.armed and obs.in_air:
                self._pilot_waiting = False
                self._go(obs, State.FLYING, "pilot_handed_back", **ctx)
                return self._s_flying(obs)
            return Setpoint.NONE
        if obs.armed and obs.in_air:
            if obs.mode is Mode.OFFBOARD and (
                self._has_engaged or self.params.fly_if_offboard_at_start
            ):
                self._go(obs, State.FLYING, "already_offboard", **ctx)
                return self._s_flying(obs)
            if self._has_engaged:
                # back after a link loss with reengage_after_link_loss: ours to take again,
                # from whatever mode the autopilot's failsafe chose (PX4 with RC: POSCTL)
                self._go(obs, State.PRESTREAM, "reengage", mode=obs.mode.value, **ctx)
                self._engage_modes = _ENGAGE_MODES | {obs.mode}
                return Setpoint.NONE
            # airborne in a pilot mode and not by our takeoff: never grab it. Found in OFFBOARD /
            # GUIDED (fly_if_offboard_at_start false), it is ours once selected again.
            self._stale_offboard = obs.mode is Mode.OFFBOARD
            self._go(obs, State.WAIT_OFFBOARD, "airborne_not_ours", mode=obs.mode.value, **ctx)
            return self._s_wait_offboard(obs)
        elif self._has_engaged:
            # back after a link loss, but the vehicle came down meanwhile: end, do not re-arm
            self._fail(obs, State.DISARMED, "disarmed" if not obs.armed else "landed",
                       was="link_lost", mode=obs.mode.value, **ctx)
        elif self.params.auto_arm_takeoff:
            self._go(obs, State.WAIT_ARMABLE, "data_fresh", **ctx)
        else:
            self._go(obs, State.WAIT_AIRBORNE, "data_fresh", **ctx)
        return Setpoint.NONE

    def _s_wait_airborne(self, obs: Observation) -> Setpoint:
        if obs.armed and obs.in_air:
            self._go(obs, State.WAIT_OFFBOARD, "pilot_airborne", alt_m=f"{self._alt_m(obs):.1f}")
            return self._s_wait_offboard(obs)
        return Setpoint.NONE

    def _s_wait_offboard(self, obs: Observation) -> Setpoint:
        """The pilot flies; we fly once he selects OFFBOARD / GUIDED, and never ask for it.

        Zero velocity is streamed while armed in the air: PX4 accepts a switch to OFFBOARD
        only while setpoints arrive, and both autopilots ignore them in any other mode.
        """
        if obs.mode is not Mode.OFFBOARD:
            self._stale_offboard = False
        elif self._stale_offboard:
            return Setpoint.NONE  # in OFFBOARD since before we started: not ours, send nothing
        if obs.mode is Mode.OFFBOARD and obs.armed and obs.in_air and self._data_fresh(obs):
            self._go(obs, State.FLYING, "pilot_selected_offboard")
            return self._s_flying(obs)
        return Setpoint.ZERO if obs.armed and obs.in_air else Setpoint.NONE

    def _disarmed_in_air(self, obs: Observation) -> bool:
        """Airborne but disarmed (falling, or a stale landed state): never arm in the air."""
        if obs.in_air and not obs.armed:
            self._fail(obs, State.DISARMED, "disarmed", was=self.state.value,
                       alt_m=f"{self._alt_m(obs):.2f}")
            return True
        return False

    def _s_wait_armable(self, obs: Observation) -> Setpoint:
        if self._disarmed_in_air(obs):
            return Setpoint.NONE
        if obs.armed:
            self._go(obs, State.TAKEOFF, "already_armed")
        elif obs.armable:
            self._go(obs, State.ARMING, "armable")
            self._request(obs, Request.ARM)
        elif self._in_state_s(obs) > self.params.armable_timeout_s:
            self._fail(obs, State.FAILED, "not_armable",
                       waited_s=f"{self._in_state_s(obs):.0f}")
        return Setpoint.NONE

    def _s_arming(self, obs: Observation) -> Setpoint:
        if self._disarmed_in_air(obs):
            return Setpoint.NONE
        if obs.armed:
            self._go(obs, State.TAKEOFF, "armed")
            self._request(obs, Request.TAKEOFF)
        elif self._in_state_s(obs) > self.params.arm_timeout_s:
            self._fail(obs, State.FAILED, "arm_refused", waited_s=f"{self._in_state_s(obs):.0f}")
        else:
            self._request(obs, Request.ARM)
        return Setpoint.NONE

    def _s_takeoff(self, obs: Observation) -> Setpoint:
        """Done at 90 % of takeoff_alt_m, or from TAKEOFF_HANDOVER_M short of it (and half of
        it, and alt_min_m) when Hold comes straight after the autopilot's takeoff mode: PX4
        ends AUTO.TAKEOFF that early and creeps the rest in AUTO.LOITER (firmware-differences
        row 26). The flight's altitude hold then takes it to the waypoint's altitude."""
        alt = self._alt_m(obs)
        target = self.params.takeoff_alt_m
        if obs.in_air and alt >= 0.9 * target:
            self._go(obs, State.PRESTREAM, "takeoff_done", alt_m=f"{alt:.2f}")
            return Setpoint.ZERO
        handover_m = max(target - TAKEOFF_HANDOVER_M, 0.5 * target, self.limits.alt_min_m)
        if (self._climb_mode is Mode.TAKEOFF and obs.mode is Mode.HOLD and obs.in_air
                and obs.armed and alt >= handover_m):
            self._go(obs, State.PRESTREAM, "autopilot_takeoff_done", alt_m=f"{alt:.2f}")
            return Setpoint.ZERO
        if not obs.armed and self._in_state_s(obs) > self.params.request_retry_s * 3:
            self._fail(obs, State.FAILED, "disarmed_during_takeoff")
        elif self._in_state_s(obs) > self.params.takeoff_timeout_s:
            self._fail(obs, State.FAILED, "takeoff_timeout", alt_m=f"{alt:.2f}")
        elif not obs.in_air and obs.mode is not Mode.TAKEOFF:
            self._request(obs, Request.TAKEOFF)
        return Setpoint.NONE

    def _s_prestream(self, obs: Observation) -> Setpoint:
        """Stream zero velocity until setpoints have gone out prestream_s, then ask for
        OFFBOARD / GUIDED. The stream a brake or a hold kept up counts: after a hold the
        autopilot's own position hold (PX4's drifts with its estimate) is left at once."""
        if obs.mode is Mode.OFFBOARD:
            self._go(obs, State.FLYING, "offboard_already")
            return Setpoint.ZERO
        since_s = self._streaming_since_s
        streamed_s = 0.0 if since_s is None else obs.now_s - since_s
        if streamed_s >= self.prestream_s:
            self._go(obs, State.ENGAGING, "prestream_done", streamed_s=f"{streamed_s:.1f}")
            self._request(obs, Request.ENGAGE)
        return Setpoint.ZERO

    def _s_engaging(self, obs: Observation) -> Setpoint:
        if obs.mode is Mode.OFFBOARD:
            self._go(obs, State.FLYING, "engaged")
            return Setpoint.ZERO
        if self._in_state_s(obs) > self.params.engage_timeout_s:
            self._fail(obs, State.FAILED, "engage_refused", mode=obs.mode.value)
            return Setpoint.ZERO
        self._request(obs, Request.ENGAGE)
        return Setpoint.ZERO

    def _flight_checks(self, obs: Observation) -> Setpoint | None:
        """Arrival, geofence, guard and health checks shared by the flying states."""
        lim = self.limits
        dist = self._goal_distance_m(obs)
        radius = self.params.arrive_radius_m if obs.arrive_radius_m is None \
            else obs.arrive_radius_m
        if obs.goal_final and dist <= radius:
            self.exit_reason = "reached"
            self._go(obs, State.ARRIVED, "reached", goal_dist_m=f"{dist:.2f}")
            return self._terminal(obs)
        if obs.pos_ned_m is not None and obs.home_ned_m is not None:
            off_m = float(np.linalg.norm((obs.pos_ned_m - obs.home_ned_m)[:2]))
            if off_m > lim.geofence_radius_m:
                self._fail(obs, State.GEOFENCE, "geofence", from_home_m=f"{off_m:.1f}",
                           radius_m=lim.geofence_radius_m)
                return self._terminal(obs)
        return None

    def _no_progress(self, obs: Observation) -> Setpoint | None:
        """NO_PROGRESS once no_progress_s went by without no_progress_m of progress toward
        the current waypoint, else None (FLYING and GUARD)."""
        wait_s = self.params.no_progress_s
        dist = self._goal_distance_m(obs)
        if wait_s <= 0.0 or obs.goal_ned_m is None or not math.isfinite(dist):
            return None
        goal = tuple(float(v) for v in obs.goal_ned_m)
        last = self._progress
        if last is None or last[0] != goal or dist <= last[1] - self.params.no_progress_m:
            self._progress = (goal, dist, obs.now_s)
            return None
        if obs.now_s - last[2] < wait_s:
            return None
        self._fail(obs, State.NO_PROGRESS, "no_progress", goal_dist_m=f"{dist:.2f}",
                   was_m=f"{last[1]:.2f}", for_s=f"{obs.now_s - last[2]:.1f}")
        return self._terminal(obs)

    def _s_flying(self, obs: Observation) -> Setpoint:
        done = self._flight_checks(obs)
        if done is None:
            done = self._no_progress(obs)
        if done is not None:
            return done
        lim = self.limits
        if obs.clearance_m < lim.guard_clearance_m:
            self._go(obs, State.GUARD, "clearance", clearance_m=f"{obs.clearance_m:.2f}",
                     guard_m=lim.guard_clearance_m)
            return Setpoint.BACKAWAY
        predicted = self._predicted_clearance_m(obs)
        if predicted < lim.guard_clearance_m:
            self._go(obs, State.GUARD, "clearance_predicted", predicted_m=f"{predicted:.2f}",
                     clearance_m=f"{obs.clearance_m:.2f}", guard_m=lim.guard_clearance_m)
            return Setpoint.BACKAWAY
        stale = self._stale_reason(obs)
        if stale is not None:
            return self._brake(obs, stale)
        return Setpoint.PLAN

    def _s_guard(self, obs: Observation) -> Setpoint:
        done = self._flight_checks(obs)
        if done is None:
            done = self._no_progress(obs)
        if done is not None:
            return done
        stale = self._stale_data_reason(obs)
        if stale is not None:
            # backing away from a frozen position or an old scan is blind: brake, then hold
            return self._brake(obs, stale)
        lim = self.limits
        release_m = lim.guard_clearance_m + lim.guard_release_m
        if obs.clearance_m >= release_m and self._predicted_clearance_m(obs) >= release_m:
            self._go(obs, State.FLYING, "clearance_ok", clearance_m=f"{obs.clearance_m:.2f}")
            return self._s_flying(obs)
        return Setpoint.BACKAWAY

    def _s_braking(self, obs: Observation) -> Setpoint:
        done = self._flight_checks(obs)
        if done is not None:
            return done
        stale = self._stale_reason(obs)
        if stale is None:
            self._unhealthy_since_s = None
            self._go(obs, State.FLYING, "healthy_again")
            return self._s_flying(obs)
        assert self._unhealthy_since_s is not None
        if stale == "position_invalid":
            # no hold request: Hold / LOITER / BRAKE hold the position that is gone (real
            # firmware refuses them or lands); zero velocity is what still works, until the
            # position is back, we descend, or the autopilot's own failsafe takes the mode
            # (position_lost)
            lost_s = obs.now_s - self._unhealthy_since_s
            if self.params.on_position_lost == "descend" and \
                    lost_s >= self.params.position_lost_wait_s:
                self._go(obs, State.DESCENDING, "position_lost", lost_s=f"{lost_s:.1f}",
                         alt_m=f"{self._alt_m(obs):.2f}", why=obs.position_fault)
                return Setpoint.DESCEND
            return Setpoint.ZERO
        if obs.now_s - self._unhealthy_since_s >= self.params.hold_after_stale_s:
            self._go(obs, State.HOLDING, stale,
                     unhealthy_s=f"{obs.now_s - self._unhealthy_since_s:.1f}")
            self._request(obs, Request.HOLD)
        return Setpoint.ZERO

    def _s_descending(self, obs: Observation) -> Setpoint:
        """Straight down with no horizontal velocity: trunks are vertical, and the
        autopilot's dead-reckoned velocity drifts far less than its blind landing does."""
        if self._stale_reason(obs) is None:
            self._unhealthy_since_s = None
            self._go(obs, State.FLYING, "healthy_again", alt_m=f"{self._alt_m(obs):.2f}")
            return self._s_flying(obs)
        return Setpoint.DESCEND

    def _s_holding(self, obs: Observation) -> Setpoint:
        if self._stale_reason(obs) is None:
            self._unhealthy_since_s = None
            if obs.mode is Mode.OFFBOARD:
                # our hold request may still be on its way (or done, and not yet reported):
                # flying on now would read it as a pilot's mode change when it lands
                asked = self._last_request_s.get(Request.HOLD)
                if asked is not None and obs.now_s - asked < self.params.hold_settle_s:
                    return Setpoint.ZERO
                self._requests.append(Request.CANCEL_MODE)
                self._go(obs, State.FLYING, "healthy_again")
                return self._s_flying(obs)
            self._go(obs, State.PRESTREAM, "healthy_again", mode=obs.mode.value)
            return Setpoint.ZERO
        if obs.mode is not Mode.HOLD:
            self._request(obs, Request.HOLD)
        return Setpoint.ZERO

    def _terminal(self, obs: Observation) -> Setpoint:
        """Arrived / geofence / no progress: zero velocity while still ours (the daemon then
        releases); link lost: zero velocity for ZERO_AFTER_LINK_LOSS_S anyway."""
        if self.state is State.LINK_LOST:
            return self._zero_after_link_loss(obs)
        if (
            self.state in (State.ARRIVED, State.GEOFENCE, State.NO_PROGRESS)
            and obs.link_alive
            and obs.mode is Mode.OFFBOARD
        ):
            return Setpoint.ZERO
        return Setpoint.NONE
