"""The control loop: link -> state/perception -> planner -> supervisor -> autopilot.

One thread owns the link and the supervisor (:meth:`Daemon.tick`); the planner, a synchronous
pure function, runs in one worker thread (or inline when ``planner_thread`` is False, for
deterministic tests) so a slow step never blocks setpoint streaming. Setpoints go out at
``setpoint_hz`` by sampling the newest plan at the current time: plan ``controls[t]`` apply
over ``[stamp + t * dt, stamp + (t + 1) * dt)`` where ``stamp`` is the time of the odometry
the plan started from.
"""

from __future__ import annotations

import collections
import concurrent.futures
import gc
import logging
import math
import statistics
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from companion.angles import wrap_angle_rad
from companion.autopilot import Autopilot
from companion.config.mission import ControlParams, RateParams
from companion.flightlog import CsvFlightLog, FlightLog
from companion.gcs import GcsReporter
from companion.link import events as ev
from companion.mission.download import MissionWatch
from companion.mission.geo import GeoAnchor, projection_for
from companion.mission.items import EmptyMission, MissionRefused, mission_from_items
from companion.mission.waypoints import WaypointParams, WaypointTracker
from companion.perception import (
    ObstacleScan,
    Perception,
    ScanAssembler,
    min_clearance_raw,
    scan_to_points_ne,
)
from companion.planner import ScanDistanceField, warm_up
from companion.planner.loop import LoopModel, LoopObserver
from companion.planner.types import PlannerState, PlanResult
from companion.state import VehicleStateTracker
from companion.supervisor import (
    TERMINAL,
    ZERO_AFTER_LINK_LOSS_S,
    Decision,
    Mode,
    Observation,
    Request,
    Setpoint,
    State,
    Supervisor,
    SystemdNotifier,
    clamp_velocity,
)
from companion.supervisor.capture import (
    CaptureParams,
    capture_velocity,
    hold_altitude,
    in_capture_zone,
)

log = logging.getLogger(__name__)

# Exit codes of `scp-companion run` (documented in its --help).
EXIT_CODES: dict[str, int] = {
    "reached": 0,
    "error": 1,
    "usage": 2,
    "timeout": 3,
    "pilot_takeover": 4,
    "position_lost": 4,  # the autopilot's failsafe has the vehicle, as after a takeover
    "position_lost_landed": 4,  # our descent after the position was lost touched down
    "link_lost": 5,
    "geofence": 6,
    "not_armable": 7,
    "arm_refused": 7,
    "disarmed_during_takeoff": 7,
    "takeoff_timeout": 7,
    "engage_refused": 7,
    "interrupted": 8,
    "disarmed": 9,
    "landed": 10,
    "planner_hung": 11,
    "no_progress": 12,
    "mission_rejected": 2,
}

# A planner step still running after this many planner_step_max_s is hung: the watchdog is
# no longer fed and the daemon leaves (exit 11) so systemd restarts it (DESIGN.md section 4).
PLANNER_HUNG_STEPS = 10
# A reported position that moves this much further than its velocity explains between two
# odometry messages is an estimator reset (ArduPilot's EKF reset or lane switch, PX4's
# xy_reset_counter; only PX4's ODOMETRY counts them, so the step itself is the sign): the
# points remembered from before it sit in the old frame, and are forgotten.
ESTIMATOR_RESET_M = 1.0
ESTIMATOR_RESET_MAX_GAP_S = 0.5  # judged only between messages at most this far apart


def exit_code(reason: str | None) -> int:
    """Process exit code for an end-of-flight reason (1 for anything unknown)."""
    return EXIT_CODES.get(reason or "error", 1)


# states in which we fly the mission: a waypoint reached here counts
_FLYING_STATES = frozenset({State.FLYING, State.GUARD, State.BRAKING, State.DESCENDING,
                            State.HOLDING})
_HOLD_MODES = frozenset({"AUTO.LOITER", "LOITER", "BRAKE", "POSHOLD"})
_LAND_MODES = frozenset({"AUTO.LAND", "LAND"})
_TAKEOFF_MODES = frozenset({"AUTO.TAKEOFF"})


def classify_mode(status: ev.VehicleStatus | None) -> Mode:
    """What the autopilot's mode means to the supervisor (ours, hold, land, pilot's)."""
    if status is None:
        return Mode.UNKNOWN
    if status.in_offboard_mode:
        return Mode.OFFBOARD
    if status.mode_name in _HOLD_MODES:
        return Mode.HOLD
    if status.mode_name in _LAND_MODES:
        return Mode.LAND
    if status.mode_name in _TAKEOFF_MODES:
        return Mode.TAKEOFF
    return Mode.OTHER


class Planner(Protocol):
    def plan(self, state: PlannerState, goal_ned_m: np.ndarray, distances: Any) -> PlanResult: ...
    def shift(self, elapsed_s: float) -> None: ...
    def reset(self) -> None: ...
    def use_autopilot(self, kind: str | None) -> None: ...
    @property
    def loop_model(self) -> LoopModel | None: ...


@dataclass(frozen=True)
class DaemonParams:
    """The mission's ``rates:`` and ``control:`` sections, the vehicle's radius (the
    planner's ``cost.vehicle_radius_m``: clearance is reported body to obstacle), and whether
    the planner gets a thread of its own (False: inline, for deterministic tests)."""

    rates: RateParams = field(default_factory=RateParams)
    control: ControlParams = field(default_factory=ControlParams)
    vehicle_radius_m: float = 0.3
    planner_thread: bool = True


@dataclass
class _PlanJob:
    future: concurrent.futures.Future | None
    started_s: float
    stamp_s: float
    result: tuple[PlanResult | None, float, str | None] | None = None


def sample_plan(plan: PlanResult, stamp_s: float, now_s: float) -> np.ndarray | None:
    """controls[t] for now_s in [stamp + t dt, stamp + (t + 1) dt); None once the plan ran out."""
    t = math.floor((now_s - stamp_s) / plan.dt_s)
    controls = plan.controls_ned_m_s  # (T, 3)
    if t >= controls.shape[0]:
        return None
    return np.array(controls[max(t, 0)], dtype=float)


def guard_points_ne(scan: ObstacleScan, pos_ned_m: np.ndarray, yaw_rad: float) -> np.ndarray:
    """(3 H, 2) hits for the clearance guard: each sector's range at its centre and both edges.

    An OBSTACLE_DISTANCE sector reports the minimum range anywhere in its width, but the
    decoder places it at the sector's centre; the true nearest point may lie up to half a
    sector aside (0.26 m at 6 m for 5-degree sectors), which matters when sliding past a
    trunk. Repeating the range at both edges makes the guard conservative.
    """
    centre = scan_to_points_ne(scan, pos_ned_m, yaw_rad)  # (H, 2)
    bearings = scan.bearings_rad
    if bearings.shape[0] < 2 or centre.shape[0] == 0:
        return centre
    half_rad = 0.5 * float(np.median(np.abs(np.diff(bearings))))
    edges = [scan_to_points_ne(replace(scan, bearings_rad=bearings + d), pos_ned_m, yaw_rad)
             for d in (-half_rad, half_rad)]
    return np.concatenate([centre, *edges])


class Daemon:
    """Wires link, adapter, perception, planner and supervisor; one ``tick`` per setpoint."""

    def __init__(
        self,
        link: Any,
        make_autopilot: Callable[[str | None], Autopilot],
        planner: Planner,
        perception: Perception,
        supervisor: Supervisor,
        goal_ned_m: np.ndarray | None,
        params: DaemonParams,
        flightlog: FlightLog | CsvFlightLog | None = None,
        notifier: SystemdNotifier | None = None,
        clock: Callable[[], float] = time.monotonic,
        on_status: Callable[[str], None] | None = None,
        goal_relative: bool = False,
        mission: WaypointTracker | None = None,
        mission_watch: MissionWatch | None = None,
        acceptance_radius_m: float | None = None,
    ) -> None:
        """goal_ned_m (with goal_relative: north/east from the start) is the one-waypoint
        mission; ``mission`` (a WaypointTracker) replaces it; ``mission_watch``: the mission
        is the autopilot's own, downloaded (acceptance_radius_m its waypoints' default)."""
        self.link = link
        self._make_autopilot = make_autopilot
        self.autopilot: Autopilot | None = None
        self._early_events: dict[type, object] = {}  # newest of each kind before the adapter
        self._coast_wired_s = math.nan  # the adapter's link_loss_coast_s the supervisor has
        self.planner = planner
        self.perception = perception
        self.supervisor = supervisor
        self.params = params
        self.flightlog = flightlog
        self.notifier = notifier or SystemdNotifier(socket_path="")
        self.clock = clock
        self.on_status = on_status
        self.state = VehicleStateTracker()
        if mission is None and goal_ned_m is not None:
            g = np.asarray(goal_ned_m, dtype=float)
            mission = WaypointTracker(
                (WaypointParams(north_m=float(g[0]), east_m=float(g[1]), alt_m=-float(g[2]),
                                relative=goal_relative),),
                supervisor.params.arrive_radius_m,
                return_home=supervisor.params.on_arrival == "return")
        self.mission = mission
        self.mission_watch = mission_watch
        self._autopilot_mission: object | None = None  # the AutopilotMission being flown
        self._default_radius_m = acceptance_radius_m or supervisor.params.arrive_radius_m
        self.gcs = GcsReporter(link, params.rates.gcs_hz)
        self._mission_error: str | None = None
        self._waypoint_times_s: list[float] = []
        self.home_ned_m: np.ndarray | None = None
        self._perception_lock = threading.Lock()
        self.capture = CaptureParams()  # the goal capture scp-bench also flies
        self._capturing = False
        self._assembler = ScanAssembler(params.control.scan_assembly_window_s)
        self._executor = (
            concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="planner")
            if params.planner_thread else None
        )
        self._job: _PlanJob | None = None
        self._plan: PlanResult | None = None
        self._plan_stamp_s = 0.0
        self._next_plan_s = -math.inf
        self._planner_fault: str | None = None
        self.planner_hung = False  # a step has run PLANNER_HUNG_STEPS x planner_step_max_s
        self._warm_stamp_s: float | None = None  # stamp of the plan() the warm start holds
        self._scan_age_ref_s: float | None = None
        self._recent_hits: deque[tuple[float, np.ndarray]] = deque()  # (time, (P, 2) hits NE)
        self._last_status_s = -math.inf
        self.decision: Decision | None = None
        self.counters: dict[str, int] = {}
        # summary accumulators
        self._plan_done_s: list[float] = []
        self._plan_step_s: list[float] = []
        self._flying_since_s: float | None = None
        self._flight_end_s: float | None = None
        # process CPU seconds (time.process_time: every thread) at construction, when FLYING
        # began and when the flight ended, for the summary's cpu_s and cpu_share
        self._cpu_start_s = time.process_time()
        self._cpu_flying_s: float | None = None
        self._cpu_end_s: float | None = None
        self._path_length_m = 0.0
        self._last_path_pos: np.ndarray | None = None
        self._last_odom: ev.Odometry | None = None  # the previous one: estimator resets
        self._min_clearance_m = math.inf  # nearest raw hit while flying (range, not body)
        self.setpoints_sent = 0
        self.last_setpoint_s: float | None = None
        self._streaming = False  # the previous tick sent a setpoint too
        self._setpoint_gap_max_s = 0.0  # longest gap inside an uninterrupted stream
        self._released = False
        # the autopilot's velocity loop (planner.dynamics.model loop): what our setpoints
        # left in it, for the planner's prediction and for brakes that take its integral out
        self._observer: LoopObserver | None = None

    @property
    def goal_ned_m(self) -> np.ndarray | None:
        """(3,) the current waypoint in local NED, None until it is placed."""
        return None if self.mission is None else self.mission.goal_ned_m

    # ---------------------------------------------------------------- events
    def _count(self, key: str) -> None:
        self.counters[key] = self.counters.get(key, 0) + 1

    def handle_event(self, event: object) -> None:
        """Route one link event to the adapter, the state tracker or perception."""
        if isinstance(event, ev.MissionCurrent | ev.MissionCount | ev.MissionItem | ev.MissionAck):
            if self.mission_watch is not None:
                self.mission_watch.handle(event, self.clock())
            return
        if self.autopilot is not None:
            self.autopilot.observe(event)
        elif not isinstance(event, ObstacleScan | ev.Odometry | ev.CommandAck):
            self._early_events[type(event)] = event
        if isinstance(event, ObstacleScan):
            for scan in self._assemble(event):
                self._on_scan(scan)
            return
        if isinstance(event, ev.Odometry):
            self._on_odometry(event)
        elif isinstance(event, ev.StatusText):
            log.info("autopilot says severity=%d text=%s", event.severity, event.text)
        elif isinstance(event, ev.CommandAck):
            level = logging.INFO if event.result == 0 else logging.WARNING
            log.log(level, "command ack command=%s result=%s", event.command_name,
                    event.result_name)
            if event.result not in (0, 5):  # neither ACCEPTED nor IN_PROGRESS: refused
                self.gcs.refused(event.command_name, event.result_name)
        elif isinstance(event, ev.HomePosition):
            self._on_home(event)
        self.state.update(event)

    def _on_home(self, home: ev.HomePosition) -> None:
        """HOME_POSITION places the lat/lon waypoints (the first one that carries lat/lon)."""
        m = self.mission
        if m is None or not m.needs_anchor or m.anchor is not None or home.lat_deg is None:
            return
        kind = getattr(self.link, "autopilot_kind", None)
        anchor = GeoAnchor(home.lat_deg, home.lon_deg, tuple(float(v) for v in home.pos_ned_m),
                           projection_for(kind))
        m.set_anchor(anchor)
        placed = [None if p is None else np.round(p, 2).tolist() for p in m.resolved_ned_m()]
        log.warning("mission placed from HOME_POSITION lat_deg=%.7f lon_deg=%.7f "
                    "projection=%s waypoints_ned_m=%s", home.lat_deg, home.lon_deg,
                    anchor.projection, placed)
        self._check_fence()
        if self.flightlog is not None:
            self.flightlog.write("mission", home.time_s, anchor_lat_deg=home.lat_deg,
                                 anchor_lon_deg=home.lon_deg, anchor_ned_m=home.pos_ned_m,
                                 projection=anchor.projection, waypoints_ned_m=placed)

    def _check_fence(self) -> None:
        """Once the start and every waypoint are known: refuse a waypoint beyond the fence."""
        m = self.mission
        if m is None or self.home_ned_m is None or not m.ready or self._mission_error:
            return
        self._mission_error = m.outside_fence(self.home_ned_m,
                                              self.supervisor.limits.geofence_radius_m)
        if self._mission_error is not None:
            log.error("mission rejected: %s", self._mission_error)
            self.gcs.text(self._mission_error, 2)

    def _on_odometry(self, odom: ev.Odometry) -> None:
        self._check_estimator_reset(odom)
        self.state.update(odom)
        if self._observer is not None:
            self._observer.measured(np.asarray(odom.vel_ned_m_s), np.asarray(odom.pos_ned_m),
                                    odom.time_s)
        pos = np.asarray(odom.pos_ned_m)
        if self.home_ned_m is None:
            self.home_ned_m = pos.copy()
            if self.mission is not None:
                # relative waypoints: north/east from the start, altitude absolute (down = -alt)
                self.mission.set_start(pos)
                self._check_fence()
            log.info("home set pos_ned_m=%s goal_ned_m=%s", np.round(pos, 2).tolist(),
                     None if self.goal_ned_m is None else np.round(self.goal_ned_m, 2).tolist())
            if self.flightlog is not None:
                self.flightlog.write("goal", odom.time_s, home_ned_m=pos,
                                     goal_ned_m=self.goal_ned_m)
                if self.mission is not None:
                    self.flightlog.write(
                        "waypoint", odom.time_s, index=self.mission.index + 1,
                        total=self.mission.total, event="start", goal_ned_m=self.goal_ned_m,
                        waypoints_ned_m=self.mission.resolved_ned_m())
        if self._flying_since_s is not None and self._flight_end_s is None:
            if self._last_path_pos is not None:
                self._path_length_m += float(np.linalg.norm(pos - self._last_path_pos))
            self._last_path_pos = pos.copy()
        if self.flightlog is not None:
            self.flightlog.write("odometry", odom.time_s, pos_ned_m=pos,
                                 vel_ned_m_s=odom.vel_ned_m_s, yaw_rad=odom.yaw_rad)

    def _check_estimator_reset(self, odom: ev.Odometry) -> None:
        """A position step the velocity does not explain: forget the scan points (and the
        newest scan, whose hits were placed in the old frame) so none turns into a phantom
        trunk, and the loop observer's drift, which would read the step as a 2 m/s drift for
        a second and counter-steer against it; the supervisor brakes until the next scan."""
        last, self._last_odom = self._last_odom, odom
        dt_s = 0.0 if last is None else odom.time_s - last.time_s
        if last is None or not 0.0 <= dt_s <= ESTIMATOR_RESET_MAX_GAP_S:
            return  # after a gap the velocity no longer tells where the vehicle went
        moved = np.asarray(odom.pos_ned_m) - np.asarray(last.pos_ned_m)
        step_m = float(np.linalg.norm((moved - np.asarray(last.vel_ned_m_s) * dt_s)[:2]))
        if step_m > ESTIMATOR_RESET_M:
            with self._perception_lock:
                self.perception.reset()
            if self._observer is not None:  # its drift is (position change - velocity) / 1 s
                self._observer.reset(np.asarray(odom.vel_ned_m_s), odom.time_s)
            self._count("estimator_reset")
            log.warning("estimator reset step_m=%.2f: scan points and drift estimate forgotten",
                        step_m)

    def _assemble(self, scan: ObstacleScan) -> list[ObstacleScan]:
        """Whole revolutions from one OBSTACLE_DISTANCE scan (fine mode sends a revolution as
        several messages); a one-beam DISTANCE_SENSOR scan passes straight through."""
        if scan.bearings_rad.shape[0] < 2:
            return [scan]
        return self._assembler.add_scan(scan)

    def _on_scan(self, scan: ObstacleScan) -> None:
        pose = self.state.pose_at(scan.time_s, self.supervisor.params.odometry_timeout_s)
        if pose is None:
            self._count("scan_without_pose")
            return
        with self._perception_lock:
            accepted = self.perception.add_scan(scan, pose.pos_ned_m, pose.yaw_rad)
        if not accepted:
            return
        if np.isnan(scan.ranges_m).all():
            # every beam unknown (UINT16_MAX sectors): a blind sensor, not a fresh view
            self._count("scan_blind")
            return
        self._scan_age_ref_s = scan.time_s
        if not np.isfinite(scan.ranges_m).any():
            return
        points = scan_to_points_ne(scan, pose.pos_ned_m, pose.yaw_rad)  # (P, 2) raw hits
        self._recent_hits.append((scan.time_s, guard_points_ne(scan, pose.pos_ned_m,
                                                               pose.yaw_rad)))
        clearance_m = min_clearance_raw(scan)
        if self._flying_since_s is not None and self._flight_end_s is None:
            self._min_clearance_m = min(self._min_clearance_m, clearance_m)
        if self.flightlog is not None:
            self.flightlog.write("scan", scan.time_s, points_ne_m=np.round(points, 3),
                                 min_clearance_m=clearance_m)

    # ---------------------------------------------------------------- planner
    def _planner_input(self, now_s: float) -> tuple[PlannerState, float] | None:
        odom = self.state.odometry
        if odom is None or self.goal_ned_m is None:
            return None
        model = self.planner.loop_model
        if self._observer is None or model is None or not self._streaming:
            return PlannerState(odom.pos_ned_m, odom.vel_ned_m_s), odom.time_s
        _, loop = self._observer.state_for(model, odom.time_s)
        return PlannerState(odom.pos_ned_m, odom.vel_ned_m_s, loop), odom.time_s

    def _run_planner(self, state: PlannerState, stamp_s: float, now_s: float):
        """One planner step (worker thread): field, shift, plan. Never raises."""
        started = time.perf_counter()
        try:
            # only the snapshot under the lock: the main thread adds scans under it, and a
            # field build (tens of ms, GIL held) must never delay the setpoint stream
            with self._perception_lock:
                points = self.perception.points(now_s)  # (Q, 2)
            pp = self.perception.params
            distances = ScanDistanceField.from_points(
                points, np.asarray(state.pos_ned_m[:2], dtype=np.float64),
                half_width_m=pp.grid_half_size_m, resolution_m=pp.grid_resolution_m)
            if self._warm_stamp_s is not None:
                self.planner.shift(max(0.0, stamp_s - self._warm_stamp_s))
            self._warm_stamp_s = stamp_s
            plan = self.planner.plan(state, self.goal_ned_m, distances)
        except Exception as exc:  # any planner failure goes to the supervisor, never up
            return None, time.perf_counter() - started, f"exception: {type(exc).__name__}: {exc}"
        step_s = time.perf_counter() - started
        if not np.all(np.isfinite(plan.controls_ned_m_s)) or not math.isfinite(plan.dt_s):
            return None, step_s, "non-finite"
        return plan, step_s, None

    def _service_planner(self, now_s: float, want_plan: bool) -> None:
        p = self.params
        job = self._job
        if job is not None:
            if job.future is not None and job.future.done():
                job.result = job.future.result()
            if job.result is not None:
                self._job = None
                self._finish_plan(job, now_s)
            elif now_s - job.started_s > p.rates.planner_step_max_s and self._planner_fault is None:
                self._planner_fault = "overrun"
                log.warning("planner overrun running_s=%.3f max_s=%.3f",
                            now_s - job.started_s, p.rates.planner_step_max_s)
            if (job.result is None and not self.planner_hung and
                    now_s - job.started_s > PLANNER_HUNG_STEPS * p.rates.planner_step_max_s):
                self.planner_hung = True
                log.error("planner hung running_s=%.1f: watchdog no longer fed, leaving",
                          now_s - job.started_s)
        if not want_plan or self._job is not None or now_s < self._next_plan_s:
            return
        inp = self._planner_input(now_s)
        if inp is None:
            return
        state, stamp_s = inp
        self._next_plan_s = max(self._next_plan_s + 1.0 / p.rates.planner_hz, now_s)
        if self._executor is None:
            job = _PlanJob(None, now_s, stamp_s, self._run_planner(state, stamp_s, now_s))
            self._finish_plan(job, now_s)
        else:
            fut = self._executor.submit(self._run_planner, state, stamp_s, now_s)
            self._job = _PlanJob(fut, now_s, stamp_s)

    def _finish_plan(self, job: _PlanJob, now_s: float) -> None:
        assert job.result is not None
        plan, step_s, fault = job.result
        self._plan_step_s.append(step_s)
        if fault is None and step_s > self.params.rates.planner_step_max_s:
            fault = "overrun"
        if fault is not None:
            if fault != self._planner_fault:
                log.warning("planner fault=%s step_s=%.3f", fault, step_s)
            self._planner_fault = fault
            self._count("planner_" + fault.split(":")[0].replace(" ", "_"))
            # the discarded step already advanced (or spoilt: non-finite) the warm start:
            # start afresh, with nothing to shift next time
            self.planner.reset()
            self._warm_stamp_s = None
            return
        self._planner_fault = None
        self._plan = plan
        self._plan_stamp_s = job.stamp_s
        self._plan_done_s.append(now_s)
        if self.flightlog is not None:
            self.flightlog.write(
                "plan", now_s, step_s=round(step_s, 5), stamp_s=job.stamp_s,
                best_cost=float(np.min(plan.sample_costs)) if plan.sample_costs.size else None,
                collision_free_share=plan.collision_free_share,
                first_control=plan.controls_ned_m_s[0],
                path_ned_m=plan.path_ned_m[:: max(1, len(plan.path_ned_m) // 15)],
            )

    # ---------------------------------------------------------------- one tick
    def _raw_hits(self) -> np.ndarray | None:
        """(H, 2) raw scan hits (north, east) of the newest scan and those of the
        guard_window_s before it.

        The newest scan always counts, however old: hits are fixed in the local frame, so
        they stay true while the vehicle moves, and a late scan (load, a slow sensor) must
        never switch the guard off; stale scans make the supervisor brake anyway.
        """
        window = self.params.control.guard_window_s
        if not self._recent_hits:
            return None
        newest_s = self._recent_hits[-1][0]
        while newest_s - self._recent_hits[0][0] > window:
            self._recent_hits.popleft()
        return np.concatenate([pts for _, pts in self._recent_hits])

    @staticmethod
    def _nearest(hits: np.ndarray | None, pos: np.ndarray | None) -> tuple[float, Any]:
        if hits is None or pos is None or len(hits) == 0:
            return math.inf, None
        d = np.linalg.norm(hits - pos[:2], axis=1)  # (H,)
        i = int(np.argmin(d))
        return float(d[i]), hits[i]

    def _goal_capture(self, pos: np.ndarray | None, plan_vel: np.ndarray,
                      now_s: float) -> np.ndarray:
        """The plan's velocity with the waypoint's altitude held, or near the final goal with a
        clear line to it the goal capture's (companion.supervisor.capture: the rules every
        scp-bench row flies)."""
        goal = self.goal_ned_m
        capture = None
        final = self.mission is None or self.mission.is_final
        if (final and pos is not None and goal is not None
                and in_capture_zone(pos, goal, self.capture)):
            with self._perception_lock:
                points = self.perception.points(now_s)  # (Q, 2)
            capture = capture_velocity(pos, goal, points, self.capture)
        if (capture is not None) != self._capturing:
            self._capturing = capture is not None
            log.info("goal capture %s goal_dist_m=%.2f", "on" if self._capturing else "off",
                     math.inf if goal is None or pos is None else float(np.linalg.norm(goal - pos)))
        return hold_altitude(plan_vel, pos, goal, self.capture) if capture is None else capture

    def observe(self, now_s: float) -> Observation:
        """The supervisor's view of the world right now."""
        odom = self.state.odometry
        pos = None if odom is None else np.asarray(odom.pos_ned_m)
        plan_vel = None
        if self._plan is not None:
            plan_vel = sample_plan(self._plan, self._plan_stamp_s, now_s)
            if plan_vel is not None:
                plan_vel = self._goal_capture(pos, plan_vel, now_s)
        hits = self._raw_hits()
        clearance, nearest = self._nearest(hits, pos)
        scan_age = math.inf if self._scan_age_ref_s is None else max(
            0.0, now_s - self._scan_age_ref_s)
        return Observation(
            now_s=now_s,
            link_alive=bool(self.link.connected) and self.autopilot is not None,
            odometry_age_s=self.state.odometry_age_s(now_s),
            scan_age_s=scan_age,
            mode=classify_mode(self.state.status),
            armed=self.state.armed,
            armable=self.autopilot is not None and self.autopilot.is_armable(),
            in_air=self.state.in_air(),
            pos_ned_m=pos,
            vel_ned_m_s=None if odom is None else np.asarray(odom.vel_ned_m_s),
            home_ned_m=self.home_ned_m,
            autopilot_home_ned_m=(None if self.autopilot is None or self.autopilot.home is None
                                  else self.autopilot.home.pos_ned_m),
            goal_ned_m=self.goal_ned_m,
            goal_final=self.mission is None or self.mission.is_final,
            arrive_radius_m=None if self.mission is None else self.mission.radius_m,
            mission_ready=self.mission is not None and self.mission.ready,
            mission_error=self._mission_error,
            plan_vel_ned_m_s=plan_vel,
            planner_fault=self._planner_fault,
            clearance_m=clearance,
            nearest_hit_ne_m=nearest,
            hits_ne_m=hits,
            drift_ned_m_s=None if self._observer is None else self._observer.drift.copy(),
            position_fault=self.state.position_fault(),
        )

    def _ensure_autopilot(self) -> None:
        """Build the dialect adapter once the link knows which autopilot it talks to."""
        kind = getattr(self.link, "autopilot_kind", None)
        if self.autopilot is not None or kind is None:
            return
        self.autopilot = self._make_autopilot(kind)
        self.planner.use_autopilot(kind)
        model = self.planner.loop_model
        self._observer = None if model is None else LoopObserver(model.params)
        for event in self._early_events.values():
            self.autopilot.observe(event)
        self._early_events.clear()
        self._wire_autopilot_needs()
        log.warning("autopilot adapter kind=%s prestream_s=%.2f link_loss_coast_s=%.2f", kind,
                    self.supervisor.prestream_s, self.supervisor.limits.link_loss_coast_s)

    def _wire_autopilot_needs(self) -> None:
        """The supervisor's pre-stream and link-loss coast from the adapter: again whenever
        the coast changes (the autopilot's own timeout parameter, once it has answered)."""
        ap = self.autopilot
        assert ap is not None
        # a little beyond the autopilot's minimum, so the first OFFBOARD request is accepted
        need_s = ap.needs_prestream_s * self.params.control.prestream_factor
        self._coast_wired_s = ap.link_loss_coast_s
        self.supervisor.use_autopilot(prestream_s=need_s, link_loss_coast_s=self._coast_wired_s)

    def _request(self, req: Request) -> None:
        """One supervisor request, in the adapter's dialect (non-blocking)."""
        ap = self.autopilot
        assert ap is not None
        if req in (Request.ARM, Request.TAKEOFF) and ap.arm_in_offboard_mode and \
                not ap.is_offboard():
            ap.request_offboard()  # ArduPilot arms and takes off in GUIDED; retried next time
            return
        if req is Request.ARM:
            ap.request_arm()
        elif req is Request.TAKEOFF:
            ap.request_takeoff(self.supervisor.params.takeoff_alt_m)
        elif req is Request.ENGAGE:
            ap.request_offboard()
        elif req is Request.HOLD:
            ap.request_hold()
        elif req is Request.LAND:
            ap.request_land()
        elif req is Request.CANCEL_MODE:
            ap.cancel_mode_request()

    def tick(self, now_s: float) -> Decision:
        """Read events, plan if due, decide and send one setpoint (or none)."""
        for event in self.link.poll(0.0):
            self.handle_event(event)
        self._ensure_autopilot()
        if self.autopilot is not None:
            self.autopilot.tick(now_s)
            if self.autopilot.link_loss_coast_s != self._coast_wired_s:
                self._wire_autopilot_needs()
        self._service_mission_watch(now_s)
        self._advance_waypoint(now_s)
        self._service_planner(now_s, want_plan=self.supervisor.state not in TERMINAL)
        obs = self.observe(now_s)
        decision = self.supervisor.step(obs)
        self.decision = decision
        self._act(decision, obs, now_s)
        if not self.planner_hung:
            self.notifier.watchdog(now_s)
        self._status_line(decision, obs, now_s)
        self._tell_gcs(decision, obs, now_s)
        return decision

    def _wp(self) -> tuple[int, int] | None:
        """(current waypoint number, 1-based, total) or None without a mission."""
        return None if self.mission is None else (self.mission.index + 1, self.mission.total)

    # ---------------------------------------------------------------- autopilot's mission
    def _service_mission_watch(self, now_s: float) -> None:
        """mission.source autopilot: download the mission (again when the autopilot
        announces another one) and fly what arrives (companion.mission.download)."""
        w = self.mission_watch
        if w is None or self.autopilot is None:
            return
        if self.autopilot.kind != "ardupilot":
            w.poll_s = None  # PX4 announces every upload (MISSION_CURRENT mission_id)
        items = w.tick(now_s, can_send=bool(self.link.connected))
        if items is not None:
            self._use_autopilot_mission(items, now_s)
        elif w.last_error is not None and self.mission is None and not self._mission_error:
            self._mission_error = f"mission download failed: {w.last_error}"
            self.gcs.text(self._mission_error, 2)

    def _use_autopilot_mission(self, items: list, now_s: float) -> None:
        """Turn the downloaded items into the waypoint list and fly it from its first
        waypoint; at start a mission with an item we do not fly is refused (FAILED, exit 2)
        and an empty one waited for, in flight such a re-upload is refused and the mission
        flown so far goes on."""
        first = self.mission is None
        try:
            am = mission_from_items(items, self.autopilot.kind if self.autopilot else None)
        except EmptyMission as exc:
            if first:  # the pilot has not uploaded yet: wait (WAIT_DATA) for the upload
                log.warning("%s: waiting for an upload", exc)
                return
            self.gcs.text("mission refused: the new mission is empty", 2)
            log.error("re-uploaded mission refused: %s (keeping the mission being flown)", exc)
            return
        except MissionRefused as exc:
            text = f"mission refused: {exc}"
            log.error("%s%s", text, "" if first else " (keeping the mission being flown)")
            self.gcs.text(f"mission refused: {str(exc).split(':')[0]}", 2)  # "item 2 DO_..."
            if first:
                self._mission_error = text
            return
        if am == self._autopilot_mission:  # ArduPilot's item 0 (home) moved at arming
            log.info("autopilot mission changed outside the items flown: nothing to do")
            return
        self._autopilot_mission = am
        if am.on_arrival is not None and am.on_arrival != self.supervisor.params.on_arrival:
            self.supervisor.params = replace(self.supervisor.params, on_arrival=am.on_arrival)
        tracker = WaypointTracker(am.waypoints, self._default_radius_m,
                                  return_home=self.supervisor.params.on_arrival == "return")
        if self.home_ned_m is not None:
            tracker.set_start(self.home_ned_m)
        self.mission = tracker
        home = None if self.autopilot is None else self.autopilot.home
        log.warning("mission from the autopilot: %s first_seq=%d waypoints=%s on_arrival=%s",
                    am.describe(), am.first_seq, [wp.describe() for wp in am.waypoints],
                    self.supervisor.params.on_arrival)
        self.gcs.text(f"{'' if first else 'new '}mission from autopilot: {am.describe()}")
        if home is not None:
            self._on_home(home)
        self._next_plan_s = -math.inf  # replan for the new first waypoint
        if self.flightlog is not None:
            self.flightlog.write("waypoint", now_s, index=1, total=tracker.total,
                                 event="autopilot_mission",
                                 waypoints=[wp.describe() for wp in am.waypoints])

    def _advance_waypoint(self, now_s: float) -> None:
        """Next waypoint once within the current one's acceptance radius (while we fly)."""
        m, odom = self.mission, self.state.odometry
        if m is None or odom is None or self.supervisor.state not in _FLYING_STATES:
            return
        reached = m.index + 1
        if not m.advance(odom.pos_ned_m):
            return
        self._waypoint_times_s.append(now_s)
        dist = m.distance_m(odom.pos_ned_m)
        log.warning("waypoint reached index=%d total=%d next_ned_m=%s next_dist_m=%.1f",
                    reached, m.total, np.round(m.goal_ned_m, 2).tolist(), dist)
        self.gcs.waypoint_reached(reached, m.total, dist, m.is_return_leg)
        # the geodesic goal term's map and the warm start pointed at the old waypoint
        self._next_plan_s = -math.inf
        if self.flightlog is not None:
            self.flightlog.write("waypoint", now_s, index=m.index + 1, total=m.total,
                                 event="return" if m.is_return_leg else "next",
                                 reached=reached, goal_ned_m=m.goal_ned_m,
                                 pos_ned_m=odom.pos_ned_m)

    def _tell_gcs(self, d: Decision, obs: Observation, now_s: float) -> None:
        """MAV_STATE, the waiting-mission notice and NAMED_VALUE_FLOAT (companion.gcs)."""
        waiting = None
        if d.state is State.WAIT_DATA and self.mission is not None:
            waiting = self.mission.waiting_for()
        elif d.state is State.WAIT_DATA and self.mission_watch is not None:
            waiting = "waiting for the autopilot's mission"
        self.gcs.waiting(now_s, waiting)
        dist = math.inf if self.mission is None else self.mission.distance_m(obs.pos_ned_m)
        clearance = obs.clearance_m - self.params.vehicle_radius_m
        values = {"scp_hz": self.planner_hz(now_s), "scp_clr_m": clearance, "scp_wp_m": dist}
        if self.mission is not None:
            values["scp_wp"] = float(self.mission.index + 1)
        self.gcs.tick(now_s, d.state, values)

    def _act(self, d: Decision, obs: Observation, now_s: float) -> None:
        if d.transition is not None:
            dist = math.inf if self.mission is None else self.mission.distance_m(obs.pos_ned_m)
            self.gcs.transition(d.transition, self._wp(), dist)
            self.notifier.status(d.transition.text())
            if self.flightlog is not None:
                self.flightlog.write("state", now_s, from_state=d.transition.from_state.value,
                                     to_state=d.transition.to_state.value,
                                     reason=d.transition.reason)
            if d.state is State.FLYING and self._flying_since_s is None:
                self._flying_since_s = now_s
                self._cpu_flying_s = time.process_time()
                self._last_path_pos = obs.pos_ned_m
            if d.done and self._flight_end_s is None:
                self._flight_end_s = now_s
                self._cpu_end_s = time.process_time()
        for req in d.requests:
            self._request(req)
        if d.setpoint is Setpoint.NONE or d.vel_ned_m_s is None or self.autopilot is None:
            self._streaming = False
            return
        if self._streaming and self.last_setpoint_s is not None:
            self._setpoint_gap_max_s = max(self._setpoint_gap_max_s, now_s - self.last_setpoint_s)
        vel = self._loop_setpoint(d, obs, now_s)
        self._streaming = True
        yaw_rate = self._yaw_rate(vel) if self.params.control.face_travel else None
        self.autopilot.send_velocity(vel, yaw_rate)
        if self._observer is not None:
            self._observer.sent(vel, now_s)
        self.setpoints_sent += 1
        self.last_setpoint_s = now_s
        if self.flightlog is not None:
            self.flightlog.write("setpoint", now_s, source=d.setpoint.value,
                                 vel_ned_m_s=np.round(vel, 4), state=d.state.value)

    def _loop_setpoint(self, d: Decision, obs: Observation, now_s: float) -> np.ndarray:
        """What to send for the supervisor's velocity. A plan already accounts for the
        autopilot's loop; a brake or a back-away is the velocity the vehicle should fly, so
        on a loop with an integrator (PX4) the integral our earlier setpoints left is taken
        out (companion.planner.loop.LoopModel.compensated), then the hard clamps again."""
        vel = d.vel_ned_m_s
        model = self.planner.loop_model
        if self._observer is None or model is None:
            return vel
        if not self._streaming:  # our stream (re)starts: what came before is not ours
            self._observer.reset(obs.vel_ned_m_s if obs.vel_ned_m_s is not None
                                 else np.zeros(3), now_s)
        if d.setpoint not in (Setpoint.ZERO, Setpoint.BACKAWAY) or obs.pos_ned_m is None:
            return vel
        _, loop = self._observer.state_for(model, now_s)
        return clamp_velocity(model.compensated(vel, loop), obs.pos_ned_m,
                              self.supervisor.limits, obs.autopilot_home_ned_m)

    def _yaw_rate(self, vel_ned_m_s: np.ndarray) -> float:
        c = self.params.control
        odom = self.state.odometry
        if odom is None or float(np.hypot(vel_ned_m_s[0], vel_ned_m_s[1])) < c.yaw_min_speed_m_s:
            return 0.0
        err = wrap_angle_rad(math.atan2(vel_ned_m_s[1], vel_ned_m_s[0]) - odom.yaw_rad)
        lim = c.yaw_rate_max_rad_s
        return float(np.clip(c.yaw_gain_1_s * err, -lim, lim))

    def _status_line(self, d: Decision, obs: Observation, now_s: float) -> None:
        hz = self.params.rates.status_hz
        if hz <= 0 or now_s - self._last_status_s < 1.0 / hz:
            return
        self._last_status_s = now_s
        dist = (math.nan if obs.pos_ned_m is None or obs.goal_ned_m is None
                else float(np.linalg.norm(obs.goal_ned_m - obs.pos_ned_m)))
        speed = (math.nan if self.state.odometry is None
                 else float(np.linalg.norm(self.state.odometry.vel_ned_m_s)))
        wp = self._wp()
        text = (f"state={d.state.value} wp={'-' if wp is None else f'{wp[0]}/{wp[1]}'} "
                f"goal_dist_m={dist:.1f} speed_m_s={speed:.2f} "
                f"planner_hz={self.planner_hz(now_s):.1f} mode={self.state.mode_name}")
        if self.on_status is not None:
            self.on_status(text)
        self.notifier.status(text)

    def planner_hz(self, now_s: float, window_s: float = 2.0) -> float:
        """Completed planner steps per second over the last window_s."""
        recent = [t for t in self._plan_done_s[-100:] if now_s - t <= window_s]
        return len(recent) / window_s

    # ---------------------------------------------------------------- run / exit
    def run(self, timeout_s: float | None = None, stop: threading.Event | None = None) -> str:
        """Tick at setpoint_hz until the supervisor is done, timeout or stop; returns reason."""
        period = 1.0 / self.params.rates.setpoint_hz
        t0 = time.perf_counter()
        warm_up()  # before the first tick: compiling must not hold up a setpoint
        # what start-up made (modules, compiled kernels: ~150,000 objects) is never garbage:
        # frozen, a full collection skips it (160-220 ms here, every thread stopped, against
        # 0.2 ms), so the collector cannot hold up a setpoint either
        gc.collect()
        gc.freeze()
        log.info("planner kernels ready in %.2f s", time.perf_counter() - t0)
        start = self.clock()
        next_tick = start
        self.notifier.ready("waiting for autopilot")
        reason: str | None = None
        pending: collections.deque = collections.deque()  # events read, not yet handled
        while True:
            now = self.clock()
            if stop is not None and stop.is_set():
                reason = "interrupted"
                break
            if timeout_s is not None and now - start > timeout_s:
                reason = "timeout"
                log.warning("daemon timeout timeout_s=%.1f state=%s", timeout_s,
                            self.supervisor.state.value)
                break
            if now >= next_tick:
                d = self.tick(now)
                next_tick = max(next_tick + period, now + 0.2 * period)
                if d.done:
                    reason = d.exit_reason or "error"
                    break
                if self.planner_hung:
                    reason = "planner_hung"
                    break
            elif pending:  # one at a time: a burst of events never holds up a setpoint
                self.handle_event(pending.popleft())
            else:
                pending.extend(self.link.poll(min(next_tick - now, period)))
        return reason

    def shutdown(self, reason: str, release_wait_s: float | None = None) -> None:
        """Leave safely: zero velocity and release offboard, unless the pilot has control.

        Keeps streaming zero velocity (PX4 needs the stream until the mode changes) and
        pumping the link for up to release_wait_s (default control.release_wait_s) so the
        mode command is acknowledged.
        """
        if release_wait_s is None:
            release_wait_s = self.params.control.release_wait_s
        if self._flight_end_s is None:
            self._flight_end_s = self.clock()
            self._cpu_end_s = time.process_time()
        self.notifier.stopping()
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
        if self._released:
            return
        self._released = True
        state = self.supervisor.state
        ap = self.autopilot
        if ap is not None and state is State.LINK_LOST:
            self._zero_after_link_loss(ap)
        if ap is None or state is State.PILOT or not self.link.connected:
            log.warning("exit without release reason=%s state=%s", reason, state.value)
            return
        self.gcs.text(f"exit {reason}")
        if not ap.is_offboard():
            log.warning("exit reason=%s mode=%s (not ours, nothing to release)", reason,
                        self.state.mode_name)
            return
        # "return" ends above the start: land there, as the firmwares' RTL does by default;
        # touched down by our descent after the position was lost: LAND mode disarms there
        land = (reason == "reached" and self.supervisor.params.on_arrival in ("land", "return")
                ) or reason == "position_lost_landed"
        log.warning("exit release reason=%s land=%s", reason, land)
        ap.send_velocity(np.zeros(3), None)
        pending = ap.request_land() if land else ap.release()
        deadline = self.clock() + release_wait_s
        while self.clock() < deadline and (ap.is_offboard() or not pending.done):
            for event in self.link.poll(0.05):
                self.handle_event(event)
            ap.tick(self.clock())
            if ap.is_offboard():
                ap.send_velocity(np.zeros(3), None)
        # ArduPilot goes BRAKE first and switches to its hold mode from tick(): let it
        settle_until = min(deadline, self.clock() + ap.params.ardupilot_brake_s + 0.3) \
            if ap.kind == "ardupilot" and not land else self.clock()
        while self.clock() < settle_until:
            for event in self.link.poll(0.05):
                self.handle_event(event)
            ap.tick(self.clock())
        log.warning("released mode=%s ack=%s", self.state.mode_name, pending.describe())
        if self.flightlog is not None:
            self.flightlog.write("state", self.clock(), from_state=state.value, to_state="EXIT",
                                 reason=f"reason={reason} mode={self.state.mode_name}")

    def _zero_after_link_loss(self, ap: Autopilot) -> None:
        """Zero velocity at setpoint rate for ZERO_AFTER_LINK_LOSS_S (counted, not timed):
        harmless if the link is down, and it ends the coast if the autopilot still hears us."""
        period_s = 1.0 / self.params.rates.setpoint_hz
        for _ in range(max(1, math.ceil(ZERO_AFTER_LINK_LOSS_S / period_s))):
            ap.send_velocity(np.zeros(3), None)
            self.setpoints_sent += 1
            for event in self.link.poll(period_s):
                self.handle_event(event)
        log.warning("link lost: sent zero velocity for %.1f s", ZERO_AFTER_LINK_LOSS_S)

    def summary(self, reason: str) -> dict[str, Any]:
        """The one-line JSON summary of the flight."""
        end = self._flight_end_s if self._flight_end_s is not None else self.clock()
        flight_s = 0.0 if self._flying_since_s is None else max(0.0, end - self._flying_since_s)
        intervals = np.diff(self._plan_done_s)
        hz = float(1.0 / statistics.median(intervals)) if len(intervals) else None
        cpu_end = self._cpu_end_s if self._cpu_end_s is not None else time.process_time()
        cpu_flying = (None if self._cpu_flying_s is None or flight_s <= 0
                      else (cpu_end - self._cpu_flying_s) / flight_s)
        return {
            "reached": reason == "reached",
            "reason": reason,
            "exit_code": exit_code(reason),
            "flight_time_s": round(flight_s, 3),
            "path_length_m": round(self._path_length_m, 3),
            "avg_speed_mps": round(self._path_length_m / flight_s, 3) if flight_s > 0 else 0.0,
            "min_clearance_m": (
                round(self._min_clearance_m - self.params.vehicle_radius_m, 3)
                if math.isfinite(self._min_clearance_m) else None),
            "min_range_m": (round(self._min_clearance_m, 3)
                            if math.isfinite(self._min_clearance_m) else None),
            "planner_hz_median": round(hz, 2) if hz is not None else None,
            "planner_step_ms_median": (round(1e3 * statistics.median(self._plan_step_s), 2)
                                       if self._plan_step_s else None),
            "setpoints_sent": self.setpoints_sent,
            "setpoint_gap_max_ms": round(1e3 * self._setpoint_gap_max_s, 1),
            "cpu_s": round(cpu_end - self._cpu_start_s, 3),  # the whole run, every thread
            "cpu_share": round(cpu_flying, 4) if cpu_flying is not None else None,
            "waypoints_reached": (0 if self.mission is None else
                                  len(self._waypoint_times_s) + int(reason == "reached")),
            "waypoints_total": 0 if self.mission is None else self.mission.total,
            "rejected": self.rejected_counts(),
            "before_autopilot": int(getattr(self.link, "counters", {}).get("before_autopilot", 0)),
        }

    def rejected_counts(self) -> dict[str, int]:
        """Malformed, untrusted or unusable input, by reason (link counters + perception +
        ours: scans without a pose, blind scans with every beam unknown).

        Messages that arrived before the autopilot was identified are not counted here: they
        are ordinary traffic, reported as the summary's ``before_autopilot``."""
        out: dict[str, int] = {}
        for key, n in dict(getattr(self.link, "counters", {})).items():
            if key.startswith(("rejected", "bad_data")) and n:
                out[key] = int(n)
        for key, n in self.perception.rejected_counts.items():
            out[f"scan_{key}"] = n
        out.update({k: v for k, v in self.counters.items()
                    if k in ("scan_without_pose", "scan_blind")})
        return out
