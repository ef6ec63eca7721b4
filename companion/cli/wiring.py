"""Build a ready-to-run daemon from parameters (and from a mission YAML): the only place that
constructs the real link, adapter, planner, perception and supervisor together."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from companion.autopilot import AutopilotParams, make_autopilot
from companion.config.mission import LoggingParams, load_mission, waypoint_from_cli
from companion.daemon import Daemon, DaemonParams
from companion.errors import ConfigError
from companion.flightlog import CsvFlightLog, FlightLog
from companion.link.mavlink_link import MavlinkLink
from companion.link.params import LinkParams
from companion.mission.download import MissionWatch
from companion.mission.waypoints import WaypointParams, WaypointTracker
from companion.perception import Perception, PerceptionParams
from companion.planner import PlannerConfig, make_planner
from companion.supervisor import Supervisor, SupervisorParams, SystemdNotifier

log = logging.getLogger(__name__)


@dataclass
class Run:
    """A daemon with the resources it owns (link, flight log, systemd notifier)."""

    daemon: Daemon
    link: MavlinkLink
    flightlog: FlightLog | CsvFlightLog | None
    notifier: SystemdNotifier

    def open(self) -> None:
        self.link.open()

    def close(self, reason: str) -> None:
        """Release the vehicle (unless the pilot has it), write the summary, close all."""
        try:
            self.daemon.shutdown(reason)
        finally:
            if self.flightlog is not None:
                self.flightlog.write("summary", time.monotonic(), **self.daemon.summary(reason))
                self.flightlog.close()
            self.link.close()
            self.notifier.close()


def build_daemon(
    link_params: LinkParams,
    autopilot_params: AutopilotParams,
    planner_config: PlannerConfig,
    perception_params: PerceptionParams,
    supervisor_params: SupervisorParams,
    daemon_params: DaemonParams,
    goal_ned_m: np.ndarray | None,
    goal_relative: bool = False,
    logging_params: LoggingParams | None = None,
    seed: int = 0,
    resolved_config: dict | None = None,
    on_status=None,
    waypoints: tuple[WaypointParams, ...] | None = None,
    acceptance_radius_m: float | None = None,
    autopilot_mission_poll_s: float | None = None,
) -> Run:
    """All parts wired; nothing is opened yet (``Run.open``). No flight log without
    logging_params. waypoints (acceptance_radius_m their default, else the supervisor's
    arrive_radius_m) replace goal_ned_m. autopilot_mission_poll_s (not None): fly the
    autopilot's own mission (companion.mission.download), downloaded again this often on
    ArduPilot."""
    link = MavlinkLink(link_params)
    notifier = SystemdNotifier()
    flightlog = None
    start_s = time.monotonic()
    if logging_params is not None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        base = Path(logging_params.dir) / f"flight-{stamp}"
        bound = {"max_bytes": int(logging_params.max_mb * 1e6),
                 "max_files": logging_params.max_files}
        if logging_params.format == "csv":
            flightlog = CsvFlightLog(base.with_suffix(".csv"), start_s,
                                     row_interval_s=logging_params.odometry_interval_s, **bound)
        else:
            flightlog = FlightLog(
                base.with_suffix(".jsonl"), start_s,
                throttle_s={"scan": logging_params.scan_interval_s,
                            "odometry": logging_params.odometry_interval_s}, **bound,
            )
        flightlog.write("start", start_s, monotonic_s=start_s, goal_ned_m=goal_ned_m,
                        goal_relative=goal_relative,
                        waypoints=[wp.describe() for wp in waypoints or ()],
                        config=resolved_config or {})
        log.info("flight log path=%s", flightlog.path)
    mission = None
    if waypoints:
        mission = WaypointTracker(
            waypoints, acceptance_radius_m or supervisor_params.arrive_radius_m,
            return_home=supervisor_params.on_arrival == "return")
    daemon = Daemon(
        link,
        lambda kind: make_autopilot(link, kind, autopilot_params),
        make_planner(planner_config, np.random.default_rng(seed)),
        Perception(perception_params),
        Supervisor(supervisor_params),
        goal_ned_m,
        daemon_params,
        flightlog=flightlog,
        notifier=notifier,
        on_status=on_status,
        goal_relative=goal_relative,
        mission=mission,
        mission_watch=(None if autopilot_mission_poll_s is None
                       else MissionWatch(link, autopilot_mission_poll_s)),
        acceptance_radius_m=acceptance_radius_m,
    )
    return Run(daemon, link, flightlog, notifier)


def build_run(
    config_path: str,
    connect: str | None = None,
    goal: str | list[str] | None = None,
    log_dir: str | None = None,
    on_status=None,
) -> Run:
    """A Run from a mission YAML plus the command line's overrides (goal: one or more --goal,
    which replace the file's goal and waypoints); ConfigError if invalid."""
    goals = [goal] if isinstance(goal, str) else goal
    mission = load_mission(config_path).with_overrides(
        connect=connect,
        waypoints=tuple(waypoint_from_cli(g) for g in goals) if goals else None,
        log_dir=log_dir,
    )
    waypoints = mission.waypoints()
    from_autopilot = mission.mission.source == "autopilot"
    if not waypoints and not from_autopilot:
        raise ConfigError(f"{config_path}: no goal: add a goal or mission.waypoints section, or "
                          f"pass --goal N,E,ALT")
    logging.getLogger("companion").setLevel(mission.logging.level)
    log.info("mission source=%s url=%s waypoints=%s on_arrival=%s planner=%s", mission.source,
             mission.connection.url, "; ".join(wp.describe() for wp in waypoints),
             mission.supervisor.on_arrival, mission.planner.kind)
    first = waypoints[0] if waypoints else None
    return build_daemon(
        mission.connection,
        mission.autopilot,
        mission.planner,
        mission.perception,
        mission.supervisor,
        DaemonParams(rates=mission.rates, control=mission.control,
                     vehicle_radius_m=mission.planner.cost.vehicle_radius_m),
        None if first is None or first.is_global
        else np.array([first.north_m, first.east_m, -first.alt_m]),
        goal_relative=first is not None and first.relative is not False,
        logging_params=mission.logging,
        resolved_config=mission.to_dict(),
        on_status=on_status,
        waypoints=waypoints,
        acceptance_radius_m=mission.acceptance_radius_m,
        autopilot_mission_poll_s=mission.mission.autopilot_poll_s if from_autopilot else None,
    )
