"""Build a ready-to-run daemon from parameters (and from a mission YAML): the only place that
constructs the real link, adapter, planner, perception and supervisor together."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from companion.autopilot import AutopilotParams, make_autopilot
from companion.daemon import Daemon, DaemonParams
from companion.flightlog import FlightLog
from companion.link.mavlink_link import MavlinkLink
from companion.link.params import LinkParams
from companion.perception import Perception, PerceptionParams
from companion.planner import PlannerConfig, make_planner
from companion.supervisor import Supervisor, SupervisorParams, SystemdNotifier

log = logging.getLogger(__name__)


@dataclass
class Run:
    """A daemon with the resources it owns (link, flight log, systemd notifier)."""

    daemon: Daemon
    link: MavlinkLink
    flightlog: FlightLog | None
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
    log_dir: str | Path | None = None,
    seed: int = 0,
    resolved_config: dict | None = None,
    on_status=None,
) -> Run:
    """All parts wired; nothing is opened yet (``Run.open``)."""
    link = MavlinkLink(link_params)
    notifier = SystemdNotifier()
    flightlog = None
    start_s = time.monotonic()
    if log_dir is not None:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        flightlog = FlightLog(
            Path(log_dir) / f"flight-{stamp}.jsonl", start_s,
            throttle_s={"scan": daemon_params.scan_log_interval_s,
                        "odometry": daemon_params.odometry_log_interval_s},
        )
        flightlog.write("start", start_s, goal_ned_m=goal_ned_m, goal_relative=goal_relative,
                        config=resolved_config or {})
        log.info("flight log path=%s", flightlog.path)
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
    )
    return Run(daemon, link, flightlog, notifier)
