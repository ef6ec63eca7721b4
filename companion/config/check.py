"""`scp-companion check-config FILE`: print the resolved mission or the one error."""

from __future__ import annotations

import sys

import yaml

from companion.config.mission import load_mission
from companion.errors import ConfigError

EXIT_OK = 0
EXIT_CONFIG_ERROR = 2


def check_config_main(path: str) -> int:
    """Validate a mission file: prints the resolved config as YAML (exit 0) or the error on
    stderr (exit 2)."""
    try:
        mission = load_mission(path)
    except ConfigError as exc:
        print(f"config error: {exc}", file=sys.stderr)
        return EXIT_CONFIG_ERROR
    print(f"# {path}: OK (resolved, defaults filled in)")
    print(yaml.safe_dump(mission.to_dict(), sort_keys=False, default_flow_style=False), end="")
    waypoints = mission.waypoints()
    if not waypoints:
        print("# note: no goal or mission.waypoints in the file; `run` needs --goal N,E,ALT")
    else:
        latlon = sum(wp.is_global for wp in waypoints)
        placed = (f", {latlon} in lat/lon (placed from HOME_POSITION at run time and checked "
                  "against the geofence then)" if latlon else "")
        print(f"# mission: {len(waypoints)} waypoint(s){placed}; at the last: "
              f"{mission.supervisor.on_arrival}")
    return EXIT_OK
