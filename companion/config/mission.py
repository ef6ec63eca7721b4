"""The mission YAML: sections, their dataclasses, and load_mission().

    connection:  LinkParams        how to reach the autopilot (companion.link)
    autopilot:   AutopilotParams   command retries, ArduPilot hold mode (companion.autopilot)
    goal:        [north_m, east_m, down_m] in local NED, or
                 {north_m, east_m, alt_m} relative to where the mission starts
    supervisor:  SupervisorParams  arming/takeoff policy, arrival, stale-data timeouts, with
      limits:    LimitParams       speed/altitude clamps, geofence, clearance guard
    planner:     PlannerConfig     kind and parameters (companion.planner)
    perception:  PerceptionParams  point memory, shadow depth, distance-field grid
    rates:       RateParams        planner, setpoint and status-line rates
    control:     ControlParams     the loop's own tuning: heading, clearance-guard window, exit
    logging:     LoggingParams     flight log directory, format and throttling, log level

Every section is optional (defaults apply) except that a flight needs a goal, from the file
or from ``--goal``. Errors are one ConfigError: "FILE: key.path: what is allowed".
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
from companion.perception import PerceptionParams
from companion.planner import PlannerConfig
from companion.supervisor.machine import SupervisorParams

SECTIONS = ("connection", "autopilot", "goal", "supervisor", "planner", "perception", "rates",
            "control", "logging")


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


@dataclass(frozen=True)
class RateParams:
    """How often things run in the daemon's loop."""

    planner_hz: float = bounded(10.0, lo=0.5, hi=100.0, doc="planner steps per second")
    setpoint_hz: float = bounded(
        20.0, lo=5.0, hi=100.0, doc="velocity setpoints per second (PX4 needs > 2)"
    )
    status_hz: float = bounded(1.0, lo=0.0, hi=1.0, doc="status lines per second (0 = off)")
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
    ) -> MissionConfig:
        """A copy with the CLI's --connect / --goal / --log-dir applied (ConfigError if bad)."""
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
        return dataclasses.replace(self, **changes)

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
    return MissionConfig(
        connection=build(LinkParams, data.get("connection"), file, "connection"),
        autopilot=build(AutopilotParams, data.get("autopilot"), file, "autopilot"),
        goal=_goal(data.get("goal"), file),
        supervisor=build(SupervisorParams, data.get("supervisor"), file, "supervisor"),
        planner=planner,
        perception=build(PerceptionParams, data.get("perception"), file, "perception"),
        rates=build(RateParams, data.get("rates"), file, "rates"),
        control=build(ControlParams, data.get("control"), file, "control"),
        logging=build(LoggingParams, data.get("logging"), file, "logging"),
        source=file,
    )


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
