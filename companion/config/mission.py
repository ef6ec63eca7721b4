"""The mission YAML: sections, their dataclasses, and load_mission().

    connection:  LinkParams        how to reach the autopilot (companion.link)
    autopilot:   AutopilotParams   command retries, ArduPilot hold mode (companion.autopilot)
    goal:        [north_m, east_m, down_m] in local NED, or
                 {north_m, east_m, alt_m} relative to where the mission starts
    mission:     MissionParams     waypoints in order (local or lat/lon), acceptance radius
                                   (companion.mission); goal is the one-waypoint mission
    supervisor:  SupervisorParams  arming/takeoff policy, arrival, stale-data timeouts, with
      limits:    LimitParams       speed/altitude clamps, geofence, clearance guard
    planner:     PlannerConfig     kind and parameters (companion.planner)
    perception:  PerceptionParams  point memory, shadow depth, distance-field grid
    rates:       RateParams        planner, setpoint and status-line rates
    control:     ControlParams     the loop's own tuning: heading, clearance-guard window, exit
    logging:     LoggingParams     flight log directory, format and throttling, log level

Every section is optional (defaults apply) except that a flight needs a goal or waypoints,
from the file or from ``--goal``; ``goal`` and ``mission.waypoints`` exclude each other.
Waypoints are checked against the supervisor's altitude limits and geofence here (lat/lon
ones again at run time, once HOME_POSITION places them). Errors are one ConfigError:
"FILE: key.path: what is allowed".
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from companion.autopilot.params import AutopilotParams
from companion.config.fields import bounded, check_fields, documented
from companion.config.loader import build
from companion.errors import ConfigError
from companion.link.params import LinkParams
from companion.link.signing import SigningSetupError, check_signing
from companion.mission.waypoints import MissionParams, WaypointParams
from companion.perception import PerceptionParams
from companion.planner import PlannerConfig
from companion.supervisor.machine import SupervisorParams

SECTIONS = ("connection", "autopilot", "goal", "mission", "supervisor", "planner", "perception",
            "rates", "control", "logging")


@dataclass(frozen=True)
class GoalConfig:
    """Where to fly. relative=False: (north_m, east_m) in local NED; relative=True: offsets
    from the position where the mission starts. alt_m: altitude above the local origin
    (home), positive up, i.e. NED z = -alt_m, in both cases."""

    north_m: float = bounded(0.0, lo=-10000.0, hi=10000.0, doc="goal north (m)")
    east_m: float = bounded(0.0, lo=-10000.0, hi=10000.0, doc="goal east (m)")
    alt_m: float = bounded(1.5, lo=0.0, hi=500.0, doc="goal altitude above home (m)")
    relative: bool = documented(False, "north/east relative to where the mission starts")

    def __post_init__(self) -> None:
        check_fields(self)

    def resolve_ned_m(self, start_ned_m: np.ndarray) -> np.ndarray:
        """The goal in local NED, start_ned_m: (3,) where the mission started -> (3,)."""
        north, east = self.north_m, self.east_m
        if self.relative:
            north += float(start_ned_m[0])
            east += float(start_ned_m[1])
        return np.array([north, east, -self.alt_m])

    def as_waypoint(self) -> WaypointParams:
        """The goal as the one waypoint of a mission."""
        return WaypointParams(north_m=self.north_m, east_m=self.east_m, alt_m=self.alt_m,
                              relative=self.relative)

    @classmethod
    def from_cli(cls, text: str) -> GoalConfig:
        """--goal NORTH,EAST,ALT (local NED north/east, altitude up); ConfigError if bad."""
        parts = text.split(",")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            values = []
        if len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise ConfigError(f"--goal must be NORTH,EAST,ALT (three numbers), got {text!r}")
        try:
            return cls(north_m=values[0], east_m=values[1], alt_m=values[2])
        except ValueError as exc:
            raise ConfigError(f"--goal: {exc}") from None


def waypoint_from_cli(text: str) -> WaypointParams:
    """One --goal: NORTH,EAST,ALT (local NED, as before) or latlon:LAT,LON,ALT (degrees,
    altitude above home); ConfigError if bad."""
    if not text.startswith("latlon:"):
        return GoalConfig.from_cli(text).as_waypoint()
    parts = text[len("latlon:"):].split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ConfigError(f"--goal latlon: must be latlon:LAT,LON,ALT (three numbers), "
                          f"got {text!r}")
    try:
        return WaypointParams(lat_deg=values[0], lon_deg=values[1], alt_m=values[2])
    except ValueError as exc:
        raise ConfigError(f"--goal {text}: {exc}") from None


@dataclass(frozen=True)
class RateParams:
    """How often things run in the daemon's loop."""

    planner_hz: float = bounded(10.0, lo=0.5, hi=100.0, doc="planner steps per second")
    setpoint_hz: float = bounded(
        20.0, lo=5.0, hi=100.0, doc="velocity setpoints per second (PX4 needs > 2)"
    )
    status_hz: float = bounded(1.0, lo=0.0, hi=1.0, doc="status lines per second (0 = off)")
    gcs_hz: float = bounded(
        1.0, lo=0.0, hi=2.0,
        doc="NAMED_VALUE_FLOAT (scp_hz, scp_clr_m, scp_wp_m, scp_wp) per second (0 = off)",
    )
    planner_step_max_s: float = bounded(
        0.5, lo=0.01, hi=5.0, lo_open=False, doc="a planner step longer than this is an overrun"
    )

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class ControlParams:
    """The control loop's own tuning: heading control, the raw-scan guard, leaving."""

    face_travel: bool = documented(
        False, "send a yaw rate (type_mask 0x05C7) so the nose points along the velocity"
    )
    yaw_gain_1_s: float = bounded(
        1.5, lo=0.0, hi=10.0, lo_open=True, doc="face_travel: yaw rate per radian of heading error"
    )
    yaw_rate_max_rad_s: float = bounded(
        1.0, lo=0.0, hi=3.0, lo_open=True, doc="face_travel: largest yaw rate sent"
    )
    yaw_min_speed_m_s: float = bounded(
        0.2, lo=0.0, hi=5.0, doc="face_travel: below this horizontal speed the yaw rate is 0"
    )
    guard_window_s: float = bounded(
        0.3, lo=0.0, hi=2.0, lo_open=True,
        doc="raw scan hits this recent feed the minimum-clearance guard",
    )
    scan_assembly_window_s: float = bounded(
        0.1, lo=0.0, hi=1.0,
        doc="fine-mode OBSTACLE_DISTANCE messages within this of a revolution's first join it",
    )
    prestream_factor: float = bounded(
        1.3, lo=1.0, hi=5.0,
        doc="setpoints stream this times the autopilot's minimum before the mode request",
    )
    release_wait_s: float = bounded(
        3.0, lo=0.0, hi=30.0,
        doc="on exit, stream zero velocity up to this long until the hold mode is confirmed",
    )

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class LoggingParams:
    """Flight log and log level."""

    dir: str = documented("logs", "directory of the flight logs")
    format: Literal["jsonl", "csv"] = documented(
        "jsonl", "jsonl: every record; csv: one flat row per odometry record (no scan points)"
    )
    level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = documented("INFO", "log level")
    scan_interval_s: float = bounded(
        0.5, lo=0.0, hi=60.0, doc="at most one scan record per this long (0 = every scan)"
    )
    odometry_interval_s: float = bounded(
        0.1, lo=0.0, hi=60.0, doc="at most one odometry record per this long (0 = every one)"
    )
    max_mb: float = bounded(
        100.0, lo=0.1, hi=100000.0,
        doc="a flight log file past this size is rotated (flight-X.jsonl -> flight-X.1.jsonl)",
    )
    max_files: int = bounded(
        5, lo=1, hi=1000, doc="flight log files kept per flight, the current one included"
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.dir:
            raise ValueError("dir must be a non-empty path")


@dataclass(frozen=True)
class MissionConfig:
    """A whole mission file, resolved. source: the file it came from ("" if built in code)."""

    connection: LinkParams = dataclasses.field(default_factory=LinkParams)
    autopilot: AutopilotParams = dataclasses.field(default_factory=AutopilotParams)
    goal: GoalConfig | None = None
    mission: MissionParams = dataclasses.field(default_factory=MissionParams)
    supervisor: SupervisorParams = dataclasses.field(default_factory=SupervisorParams)
    planner: PlannerConfig = dataclasses.field(default_factory=PlannerConfig)
    perception: PerceptionParams = dataclasses.field(default_factory=PerceptionParams)
    rates: RateParams = dataclasses.field(default_factory=RateParams)
    control: ControlParams = dataclasses.field(default_factory=ControlParams)
    logging: LoggingParams = dataclasses.field(default_factory=LoggingParams)
    source: str = ""

    def with_overrides(
        self,
        connect: str | None = None,
        goal: GoalConfig | None = None,
        log_dir: str | None = None,
        waypoints: tuple[WaypointParams, ...] | None = None,
    ) -> MissionConfig:
        """A copy with the CLI's --connect / --goal / --log-dir applied (ConfigError if bad);
        waypoints (repeated --goal) replace both the file's goal and its waypoints."""
        changes: dict[str, Any] = {}
        try:
            if connect is not None:
                changes["connection"] = dataclasses.replace(self.connection, url=connect)
            if log_dir is not None:
                changes["logging"] = dataclasses.replace(self.logging, dir=log_dir)
        except ValueError as exc:
            raise ConfigError(f"command line: {exc}") from None
        if goal is not None:
            changes["goal"] = goal
            changes["mission"] = dataclasses.replace(self.mission, waypoints=())
        if waypoints is not None:
            changes["goal"] = None
            changes["mission"] = dataclasses.replace(self.mission, waypoints=tuple(waypoints))
        out = dataclasses.replace(self, **changes)
        if goal is not None or waypoints is not None:
            check_waypoints(out, "command line --goal")
        return out

    def waypoints(self) -> tuple[WaypointParams, ...]:
        """The waypoints to fly: mission.waypoints, or the goal as one, or none."""
        if self.mission.waypoints:
            return self.mission.waypoints
        return () if self.goal is None else (self.goal.as_waypoint(),)

    @property
    def acceptance_radius_m(self) -> float:
        """The default acceptance radius: mission.acceptance_radius_m or the supervisor's."""
        return self.mission.acceptance_radius_m or self.supervisor.arrive_radius_m

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict of every resolved value (for logging and check-config)."""
        out = {name: _plain(getattr(self, name)) for name in SECTIONS}
        out["source"] = self.source
        return out


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def _goal(data: Any, file: str) -> GoalConfig | None:
    if data is None:
        return None
    if isinstance(data, list):
        if len(data) != 3 or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in data
        ):
            raise ConfigError(f"{file}: goal: a list goal must be [north_m, east_m, down_m] "
                              f"(local NED, three numbers), got {data!r}")
        north, east, down = (float(v) for v in data)
        try:
            return GoalConfig(north_m=north, east_m=east, alt_m=-down)
        except ValueError as exc:
            raise ConfigError(f"{file}: goal: {exc} (down_m = -alt_m)") from None
    if isinstance(data, dict):
        return build(GoalConfig, {"relative": True, **data}, file, "goal")
    raise ConfigError(f"{file}: goal: must be [north_m, east_m, down_m] or "
                      f"{{north_m, east_m, alt_m}}, got {data!r}")


def _waypoint(item: Any, file: str, key: str) -> WaypointParams:
    if isinstance(item, list):
        if len(item) != 3 or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in item
        ):
            raise ConfigError(f"{file}: {key}: a list waypoint must be [north_m, east_m, "
                              f"down_m] (local NED, three numbers), got {item!r}")
        try:
            return WaypointParams(north_m=float(item[0]), east_m=float(item[1]),
                                  alt_m=-float(item[2]), relative=False)
        except ValueError as exc:
            raise ConfigError(f"{file}: {key}: {exc} (down_m = -alt_m)") from None
    if isinstance(item, dict):
        return build(WaypointParams, item, file, key)
    raise ConfigError(f"{file}: {key}: must be {{north_m, east_m, alt_m}}, "
                      f"{{lat_deg, lon_deg, alt_m}} or [north_m, east_m, down_m], got {item!r}")


def _mission(data: Any, file: str) -> MissionParams:
    if data is None:
        return MissionParams()
    if not isinstance(data, dict):
        raise ConfigError(f"{file}: mission: must be a mapping of keys, got {data!r}")
    rest = {k: v for k, v in data.items() if k != "waypoints"}
    base = build(MissionParams, rest, file, "mission")
    if "waypoints" not in data:
        return base
    items = data["waypoints"]
    if not isinstance(items, list):
        raise ConfigError(f"{file}: mission.waypoints: must be a list of waypoints, "
                          f"got {items!r}")
    if not items:
        raise ConfigError(f"{file}: mission.waypoints: empty: give at least one waypoint "
                          f"(or leave the key out and use goal)")
    wps = tuple(_waypoint(it, file, f"mission.waypoints[{i}]") for i, it in enumerate(items))
    return dataclasses.replace(base, waypoints=wps)


def check_waypoints(mission: MissionConfig, file: str) -> None:
    """One ConfigError for the first waypoint outside the supervisor's altitude limits or
    (local ones) its geofence around the start. Relative waypoints are measured from the
    start, absolute local ones from the local origin (home, where the mission normally
    starts); lat/lon ones are checked by the daemon once HOME_POSITION places them."""
    if mission.goal is not None and mission.mission.waypoints:
        raise ConfigError(f"{file}: goal: give goal or mission.waypoints, not both "
                          f"(goal is the one-waypoint mission)")
    if mission.mission.source == "autopilot" and mission.waypoints():
        key = "mission.waypoints" if mission.mission.waypoints else "goal"
        raise ConfigError(f"{file}: {key}: mission.source is autopilot: the waypoints come "
                          f"from the autopilot's mission; remove {key} (or --goal)")
    lim = mission.supervisor.limits
    for i, wp in enumerate(mission.waypoints()):
        key = f"mission.waypoints[{i}]" if mission.mission.waypoints else "goal"
        if not lim.alt_min_m <= wp.alt_m <= lim.alt_max_m:
            raise ConfigError(
                f"{file}: {key}.alt_m: {wp.alt_m:g} m is outside supervisor.limits "
                f"[alt_min_m, alt_max_m] = [{lim.alt_min_m:g}, {lim.alt_max_m:g}]")
        if not wp.is_global:
            off = math.hypot(wp.north_m, wp.east_m)
            if off > lim.geofence_radius_m:
                where = "the start" if wp.relative is not False else "home (the local origin)"
                raise ConfigError(
                    f"{file}: {key}: {off:.1f} m from {where} is outside the geofence "
                    f"(supervisor.limits.geofence_radius_m = {lim.geofence_radius_m:g})")


def mission_from_dict(data: Any, file: str = "<mission>") -> MissionConfig:
    """MissionConfig from a parsed YAML document; ConfigError naming file and key."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{file}: the top level must be a mapping of sections, got {data!r}")
    unknown = [k for k in data if k not in SECTIONS]
    if unknown:
        raise ConfigError(f"{file}: {unknown[0]}: unknown section; allowed: {', '.join(SECTIONS)}")
    try:
        planner = PlannerConfig.from_dict(data.get("planner") or {}, prefix="planner")
    except ValueError as exc:
        raise ConfigError(f"{file}: {exc}") from None
    mission = MissionConfig(
        connection=build(LinkParams, data.get("connection"), file, "connection"),
        autopilot=build(AutopilotParams, data.get("autopilot"), file, "autopilot"),
        goal=_goal(data.get("goal"), file),
        mission=_mission(data.get("mission"), file),
        supervisor=build(SupervisorParams, data.get("supervisor"), file, "supervisor"),
        planner=planner,
        perception=build(PerceptionParams, data.get("perception"), file, "perception"),
        rates=build(RateParams, data.get("rates"), file, "rates"),
        control=build(ControlParams, data.get("control"), file, "control"),
        logging=build(LoggingParams, data.get("logging"), file, "logging"),
        source=file,
    )
    check_waypoints(mission, file)
    try:
        check_signing(mission.connection.signing)
    except SigningSetupError as exc:
        raise ConfigError(f"{file}: connection.signing: {exc}") from None
    return mission


def load_mission(path: str | Path) -> MissionConfig:
    """Read and validate a mission YAML file; ConfigError for a missing file, broken YAML,
    an unknown key, a wrong type or an out-of-range value."""
    file = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{file}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{file}: cannot read: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{file}: broken YAML{where}: {problem}") from None
    return mission_from_dict(data, file)
