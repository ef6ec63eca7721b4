"""One closed-loop flight, in-process and in sim time (faster than real time).

The loop is the daemon's, without sockets: every control period the simulated LiDAR scan is
encoded as OBSTACLE_DISTANCE exactly as ``scp-sim`` sends it, decoded by the daemon's
perception (``scan_from_obstacle_distance`` -> ``Perception``), and the planner plans on the
sensed distance field only, never on the true cylinders. Between planner steps setpoints go
out at the daemon's rate (``setpoint_hz``), the plan sampled at the time elapsed since it was
made, through the daemon's hard speed and altitude clamp (``supervisor.limits.clamp_velocity``
with the method's ``limits``, by default the supervisor's ``LimitParams()`` as a mission
without a ``supervisor.limits`` section flies; the supervisor's clearance guard is left out,
so the table measures the planner); a failed
planner step sends the daemon's brake. Within the daemon's goal-capture radius, with a clear
straight line to the goal, the daemon's capture setpoint replaces the plan
(``companion.supervisor.capture``, the same rule and ``CaptureParams`` for every row and for
the daemon). The vehicle is the stand-in's, fitted to a firmware
(``EpisodeParams.vehicle``: PX4 SIH by default), and the planner predicts with that
firmware's fitted loop, its state tracked from the setpoints sent (``LoopObserver``), as the
daemon does. Wall time is measured per planner step (ms/step, deadline misses) but never
feeds back into the flight, so the outcome depends only on the world, the method and the
seed.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from companion.bench import metrics
from companion.config.loader import build
from companion.errors import ConfigError, PlannerError
from companion.perception import (
    Perception,
    PerceptionParams,
    scan_from_obstacle_distance,
    scan_to_points_ne,
)
from companion.planner import PlannerConfig, PlannerState, make_planner
from companion.planner.loop import LoopObserver, LoopParams
from companion.supervisor.capture import (
    CaptureParams,
    capture_velocity,
    hold_altitude,
    in_capture_zone,
)
from companion.supervisor.limits import LimitParams, clamp_velocity
from sim_bridge.mavlink.obstacle_distance import encode_obstacle_distance
from sim_bridge.physics.sim import SimParams, Simulation
from sim_bridge.physics.vehicles import BY_NAME as VEHICLES
from sim_bridge.physics.world import World

log = logging.getLogger(__name__)

CAPTURE_REACH_M = 1.0  # the capture zone is watched from this much farther out (> 0.1 s of flight)
FAILURES = ("collision", "stuck", "timeout")
"""Failure kinds, in the order they are checked each sim step."""
# The planner's loop for each stand-in vehicle (dynamics.loop: auto): the firmware's fit, and
# for the ideal vehicle (sim_bridge.physics.vehicles.IDEAL) its own P loop.
VEHICLE_LOOPS: dict[str, Any] = {
    "px4": "px4", "ardupilot": "ardupilot",
    "ideal": LoopParams(delay_s=0.0, vel_p_1_s=1.0 / 0.3, vel_i_1_s2=0.0, accel_tau_s=0.02,
                        drag_1_s=0.0),
}


@dataclass(frozen=True)
class EpisodeParams:
    """How one flight is run and judged."""

    control_rate_hz: float = 10.0  # planner steps per second of sim time (the daemon's rate)
    sim_rate_hz: float = 100.0  # vehicle steps per second of sim time
    setpoint_hz: float = 20.0  # setpoints per second (the daemon's rate)
    vehicle: str = "px4"  # the stand-in's fitted vehicle: px4, ardupilot or ideal
    timeout_s: float = 90.0  # sim time after which a flight that has not arrived fails
    # no progress toward the goal for this long = stuck; 10 s called slow detours stuck: in
    # lattice (1.2 m gaps), dense and two random forests every "stuck" flight of SCP-MPPI
    # reached with 30 s (docs/results.md, "The stuck rule")
    stuck_window_s: float = 30.0
    stuck_progress_m: float = 0.5  # ... where progress means the best distance shrank this much
    lidar_sectors: int = 72  # OBSTACLE_DISTANCE sectors, as scp-sim sends them
    snapshot_max_samples: int = 200  # sampled trajectories kept for the Fig. 1 style plot
    # the daemon's goal capture, for every row (arrival stays the sim's 0.5 m sphere)
    capture: CaptureParams = field(default_factory=CaptureParams)

    def __post_init__(self) -> None:
        for name in ("control_rate_hz", "sim_rate_hz", "setpoint_hz", "timeout_s",
                     "stuck_window_s", "stuck_progress_m"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"EpisodeParams.{name} must be a positive number, got {value!r}")
        if self.sim_rate_hz < self.control_rate_hz:
            raise ValueError(
                f"EpisodeParams.sim_rate_hz ({self.sim_rate_hz}) must be >= control_rate_hz "
                f"({self.control_rate_hz})")
        for fast, slow in (("sim_rate_hz", "setpoint_hz"), ("setpoint_hz", "control_rate_hz")):
            ratio = getattr(self, fast) / getattr(self, slow)
            if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(
                    f"EpisodeParams.{fast} must be a whole multiple of {slow}, got "
                    f"{getattr(self, fast)} / {getattr(self, slow)}")
        if self.vehicle not in VEHICLES:
            raise ValueError(f"EpisodeParams.vehicle must be one of {', '.join(VEHICLES)}, "
                             f"got {self.vehicle!r}")
        if self.lidar_sectors <= 0:
            raise ValueError(f"EpisodeParams.lidar_sectors must be > 0, got {self.lidar_sectors}")
        if self.snapshot_max_samples < 0:
            raise ValueError("EpisodeParams.snapshot_max_samples must be >= 0, got "
                             f"{self.snapshot_max_samples}")

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def substeps(self) -> int:
        """Vehicle steps per control period."""
        return round(self.sim_rate_hz / self.control_rate_hz)

    @property
    def steps_per_setpoint(self) -> int:
        return round(self.sim_rate_hz / self.setpoint_hz)


@dataclass(frozen=True)
class Method:
    """One row of the table: a label, the planner configuration (nested dict), optional
    PerceptionParams overrides (empty: the perception defaults, as the daemon uses them) and
    optional LimitParams overrides, the mission's ``supervisor.limits`` (empty: the
    supervisor's defaults, e.g. the 2 m/s horizontal clamp)."""

    name: str
    label: str
    planner: dict[str, Any]
    perception: dict[str, Any] = field(default_factory=dict)
    limits: dict[str, Any] = field(default_factory=dict)

    def config(self) -> PlannerConfig:
        return PlannerConfig.from_dict(self.planner)

    def limit_params(self) -> LimitParams:
        """The hard clamp's limits, checked as a mission's ``supervisor.limits`` is (unknown
        keys, types, ranges); ValueError "limits.<key>: message"."""
        try:
            return build(LimitParams, self.limits, "", "limits")
        except ConfigError as exc:  # "<file>: key: message", here without a file
            raise ValueError(str(exc).removeprefix(": ")) from None

    def perception_params(self) -> PerceptionParams:
        unknown = set(self.perception) - {f.name for f in fields(PerceptionParams)}
        if unknown:
            raise ValueError(f"perception: unknown key perception.{sorted(unknown)[0]}")
        return PerceptionParams(**self.perception)


@dataclass(frozen=True)
class Snapshot:
    """One planner step kept for the Fig. 1 style plot."""

    time_s: float
    pos_ned_m: np.ndarray  # (3,)
    path_ned_m: np.ndarray  # (T+1, 3) optimal plan
    samples_path_ned_m: np.ndarray  # (k, T+1, 3) final sampled trajectories, k <= K
    points_ne_m: np.ndarray  # (P, 2) sensed obstacle points at that step


@dataclass(frozen=True)
class EpisodeResult:
    """Outcome and metrics of one flight, plus what the figures need."""

    world: str
    method: str
    trial: int
    seed: int
    success: bool
    failure: str  # "" on success, else one of FAILURES
    flight_time_s: float
    path_length_m: float
    avg_speed_m_s: float
    min_clearance_m: float  # vehicle body (centre - radius) to nearest cylinder, ground truth
    rms_jerk_m_s3: float  # of the commanded velocity sampled at the control rate
    planner_ms_median: float
    planner_ms_max: float
    deadline_misses: int  # planner steps slower than the control period (wall time)
    planner_steps: int
    planner_errors: int  # steps where the planner raised; the vehicle braked instead
    final_dist_to_goal_m: float
    path_ne_m: np.ndarray = field(repr=False)  # (N, 2) vehicle track at the control rate
    snapshot: Snapshot | None = field(default=None, repr=False)
    captured_s: float = 0.0  # time flown on the goal-capture setpoint instead of the plan

    def row(self) -> dict[str, Any]:
        """The scalar fields, for CSV/JSON."""
        return {
            "world": self.world, "method": self.method, "trial": self.trial, "seed": self.seed,
            "success": self.success, "failure": self.failure,
            "flight_time_s": self.flight_time_s, "path_length_m": self.path_length_m,
            "avg_speed_m_s": self.avg_speed_m_s, "min_clearance_m": self.min_clearance_m,
            "rms_jerk_m_s3": self.rms_jerk_m_s3, "planner_ms_median": self.planner_ms_median,
            "planner_ms_max": self.planner_ms_max, "deadline_misses": self.deadline_misses,
            "planner_steps": self.planner_steps, "planner_errors": self.planner_errors,
            "final_dist_to_goal_m": self.final_dist_to_goal_m,
            "captured_s": self.captured_s,
        }


def episode_seeds(seed: int, trial: int) -> tuple[int, np.random.Generator]:
    """Sim seed and planner generator of one trial, derived from the run seed.

    The same trial index gets the same seeds for every method, so rows differ only by method.
    """
    ss = np.random.SeedSequence([seed, trial])
    sim_ss, planner_ss = ss.spawn(2)
    return int(sim_ss.generate_state(1)[0]), np.random.default_rng(planner_ss)


def run_episode(world: World, method: Method, trial: int, seed: int,
                params: EpisodeParams | None = None, keep_snapshot: bool = False) -> EpisodeResult:
    """Fly one closed-loop episode and measure it (see the module docstring)."""
    params = params or EpisodeParams()
    sim_seed, planner_rng = episode_seeds(seed, trial)
    config = method.config()
    if config.dynamics.model == "loop" and config.dynamics.loop == "auto":
        config = config.with_changes(dynamics={"loop": VEHICLE_LOOPS[params.vehicle]})
    planner = make_planner(config, planner_rng)
    loop = planner.loop_model
    observer = None if loop is None else LoopObserver(loop.params)
    perception = Perception(method.perception_params())
    sim = Simulation(world, SimParams(vehicle=VEHICLES[params.vehicle]),
                     np.random.default_rng(sim_seed))
    goal_ned_m = np.asarray(world.goal_ned_m, dtype=float)
    cylinders = np.asarray(world.cylinders, dtype=float).reshape(-1, 3)
    vehicle_radius_m = sim.params.vehicle.radius_m
    limits = method.limit_params()
    capture_params = params.capture
    capture_points = None  # (Q, 2) sensed points of this control period, near the zone
    captured_setpoints = 0
    period_s = params.control_period_s
    sim_dt_s = 1.0 / params.sim_rate_hz

    start_ned_m = np.array(sim.vehicle.pos_ned_m, dtype=float)
    half_dist_m = 0.5 * float(np.linalg.norm(goal_ned_m - start_ned_m))
    monitor = metrics.ProgressMonitor(params.stuck_window_s, params.stuck_progress_m)
    track_ned_m = [start_ned_m.copy()]  # every sim step
    track_ne_m = [start_ned_m[:2].copy()]  # every control period
    vel_cmd_ned_m_s: list[np.ndarray] = []  # first command of every control period
    planner_ms: list[float] = []
    planner_errors = 0
    snapshot: Snapshot | None = None
    failure = ""
    arrived = False
    t0_s = sim.time_s

    def setpoint(plan: Any, plan_s: float) -> np.ndarray:
        """What the daemon sends now: the goal capture or the plan sampled with the altitude
        held (clamped), or its brake."""
        nonlocal captured_setpoints
        now_s = sim.time_s
        pos = sim.vehicle.pos_ned_m
        if plan is not None:
            capture = (None if capture_points is None
                       else capture_velocity(pos, goal_ned_m, capture_points, capture_params))
            if capture is not None:
                captured_setpoints += 1
                return clamp_velocity(capture, pos, limits)
            controls = plan.controls_ned_m_s
            idx = min(int((now_s - plan_s + 1e-9) / plan.dt_s), controls.shape[0] - 1)
            return clamp_velocity(hold_altitude(controls[idx], pos, goal_ned_m, capture_params),
                                  pos, limits)
        if observer is None:
            return np.zeros(3)
        _, state = observer.state_for(loop, now_s)
        return clamp_velocity(loop.compensated(np.zeros(3), state), pos, limits)

    while not arrived and not failure:
        now_s = sim.time_s
        pos_ned_m = np.array(sim.vehicle.pos_ned_m, dtype=float)
        vel_ned_m_s = np.array(sim.vehicle.vel_ned_m_s, dtype=float)
        yaw_rad = float(sim.vehicle.yaw_rad)
        lidar = sim.scan()
        for msg in encode_obstacle_distance(lidar, sectors=params.lidar_sectors):
            scan = scan_from_obstacle_distance(
                now_s, msg["distances"], msg["increment"], msg["increment_f"],
                msg["angle_offset"], msg["min_distance"], msg["max_distance"], msg["frame"])
            perception.add_scan(scan, pos_ned_m, yaw_rad)
        distances = perception.field(pos_ned_m[:2], now_s)
        # the points the capture checks, whenever the zone is within reach of this period
        capture_points = (perception.points(now_s)
                          if in_capture_zone(pos_ned_m, goal_ned_m, capture_params, CAPTURE_REACH_M)
                          else None)
        loop_state = None if observer is None else observer.state_for(loop, now_s)[1]
        state = PlannerState(pos_ned_m=pos_ned_m, vel_ned_m_s=vel_ned_m_s, loop=loop_state)
        if planner_ms:
            planner.shift(period_s)
        wall0 = time.perf_counter()
        try:
            plan = planner.plan(state, goal_ned_m, distances)
        except PlannerError as exc:  # the daemon's supervisor brakes for this period
            log.warning("planner error world=%s method=%s trial=%d t=%.2f: %s",
                        world.name, method.name, trial, now_s, exc)
            plan = None
            planner_errors += 1
        planner_ms.append(1000.0 * (time.perf_counter() - wall0))
        if keep_snapshot and snapshot is None and plan is not None:
            last_step = (now_s - t0_s, pos_ned_m, plan, scan, yaw_rad)
            if float(np.linalg.norm(goal_ned_m - pos_ned_m)) <= half_dist_m:
                snapshot = _snapshot(*last_step, params)

        u = np.zeros(3)
        for sub in range(params.substeps):
            if sub % params.steps_per_setpoint == 0:
                u = setpoint(plan, now_s)
                if sub == 0:
                    vel_cmd_ned_m_s.append(u)
                if observer is not None:
                    observer.sent(u, sim.time_s)
            sim.step(sim_dt_s, u)
            if observer is not None:
                observer.measured(sim.vehicle.vel_ned_m_s, sim.vehicle.pos_ned_m, sim.time_s)
            pos = np.array(sim.vehicle.pos_ned_m, dtype=float)
            track_ned_m.append(pos)
            t_s = sim.time_s - t0_s
            dist_m = float(np.linalg.norm(goal_ned_m - pos))
            if sim.collided:
                failure = "collision"
            elif sim.reached_goal:
                arrived = True
            elif monitor.update(t_s, dist_m):
                failure = "stuck"
            elif t_s >= params.timeout_s:
                failure = "timeout"
            if failure or arrived:
                break
        track_ne_m.append(np.array(sim.vehicle.pos_ned_m[:2], dtype=float))

    if keep_snapshot and snapshot is None:  # never half way: show the last step instead
        snapshot = _snapshot(*last_step, params)
    flight_time_s = sim.time_s - t0_s
    track = np.asarray(track_ned_m)
    length_m = metrics.path_length_m(track)
    return EpisodeResult(
        world=world.name, method=method.name, trial=trial, seed=seed,
        success=arrived, failure=failure, flight_time_s=flight_time_s,
        path_length_m=length_m,
        avg_speed_m_s=metrics.average_speed_m_s(length_m, flight_time_s),
        min_clearance_m=metrics.min_clearance_m(track[:, :2], cylinders, vehicle_radius_m),
        rms_jerk_m_s3=metrics.rms_jerk_m_s3(np.asarray(vel_cmd_ned_m_s), period_s),
        planner_ms_median=float(np.median(planner_ms)),
        planner_ms_max=float(np.max(planner_ms)),
        deadline_misses=int(sum(ms > 1000.0 * period_s for ms in planner_ms)),
        planner_steps=len(planner_ms),
        planner_errors=planner_errors,
        final_dist_to_goal_m=float(np.linalg.norm(goal_ned_m - track[-1])),
        captured_s=captured_setpoints / params.setpoint_hz,
        path_ne_m=np.asarray(track_ne_m),
        snapshot=snapshot,
    )


def _snapshot(time_s: float, pos_ned_m: np.ndarray, plan: Any, scan: Any, yaw_rad: float,
              params: EpisodeParams) -> Snapshot:
    """The plan of one step, its samples (at most snapshot_max_samples) and the sensed hits."""
    samples = np.asarray(plan.samples_path_ned_m, dtype=float)  # (K, T+1, 3)
    k = samples.shape[0]
    if k > params.snapshot_max_samples:
        keep = np.linspace(0, k - 1, params.snapshot_max_samples).round().astype(int)
        samples = samples[keep]
    return Snapshot(
        time_s=time_s, pos_ned_m=pos_ned_m.copy(),
        path_ned_m=np.asarray(plan.path_ned_m, dtype=float).copy(),
        samples_path_ned_m=samples.copy(),
        points_ne_m=np.asarray(scan_to_points_ne(scan, pos_ned_m, yaw_rad), dtype=float),
    )
