"""The autopilot's mission items -> the daemon's waypoint list (``mission.source: autopilot``).

What is flown, item by item (anything else refuses the whole mission, naming the item):

- ``NAV_WAYPOINT`` (16) in a relative-altitude global frame (``GLOBAL_RELATIVE_ALT`` 3 or
  ``_INT`` 6, what QGroundControl and Mission Planner write): a lat/lon waypoint at z metres
  above home; param2 > 0 is its acceptance radius (ArduPilot keeps it in whole metres: 0.8
  comes back as 0, measured), else the mission's default. param1 (hold time) is not flown.
- ``NAV_TAKEOFF`` (22) before the first waypoint: the daemon takes off as configured
  (``supervisor.takeoff_alt_m``); the item's altitude is only logged.
- ``NAV_LAND`` (21) or ``NAV_RETURN_TO_LAUNCH`` (20) as the last item: ``on_arrival`` land
  (at the item's lat/lon first, when it has one) or return.

ArduPilot's item 0 is home (frame GLOBAL, altitude above sea level, zeros until the EKF
origin is set; measured): it is skipped, never flown.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.link import events as ev
from companion.link.mavlink_link import enum_name
from companion.mission.waypoints import WaypointParams

NAV_WAYPOINT, NAV_RTL, NAV_LAND, NAV_TAKEOFF = 16, 20, 21, 22
RELATIVE_FRAMES = frozenset({3, 6})  # MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT)


class MissionRefused(ValueError):  # noqa: N818 (a refusal, not a fault of ours)
    """The autopilot's mission holds an item the daemon does not fly; the message names it."""


class EmptyMission(MissionRefused):
    """The autopilot holds no waypoint (yet): at start the daemon waits for an upload."""


@dataclass(frozen=True)
class AutopilotMission:
    """What the items mean here: waypoints in order and what happens after the last."""

    waypoints: tuple[WaypointParams, ...]
    on_arrival: str | None  # "land" / "return" from the last item, None: the config's
    first_seq: int  # the autopilot's seq of the first item flown (1 on ArduPilot: 0 is home)

    def describe(self) -> str:
        end = f", then {self.on_arrival}" if self.on_arrival else ""
        return f"{len(self.waypoints)} wp{end}"


def _name(item: ev.MissionItem) -> str:
    return enum_name("MAV_CMD", item.command).removeprefix("MAV_CMD_")


def _refuse(item: ev.MissionItem, why: str) -> MissionRefused:
    return MissionRefused(f"item {item.seq} {_name(item)}: {why}")


def _lat_lon(item: ev.MissionItem) -> tuple[float, float] | None:
    """Degrees, or None for the "here" of (0, 0)."""
    if item.x == 0 and item.y == 0:
        return None
    lat, lon = item.x / 1e7, item.y / 1e7
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise _refuse(item, f"lat/lon {lat:g}, {lon:g} out of range")
    return lat, lon


def _alt_m(item: ev.MissionItem) -> float:
    if item.frame not in RELATIVE_FRAMES:
        raise _refuse(item, f"frame {enum_name('MAV_FRAME', item.frame)} (give the altitude "
                      f"relative to home)")
    if not math.isfinite(item.z):
        raise _refuse(item, "altitude is not a number")
    return float(item.z)


def mission_from_items(items: Sequence[ev.MissionItem], autopilot_kind: str | None
                       ) -> AutopilotMission:
    """The waypoint list of a downloaded mission; MissionRefused naming the first item that
    cannot be flown (or an empty mission)."""
    first = 1 if autopilot_kind == "ardupilot" else 0
    flown = list(items)[first:]
    waypoints: list[WaypointParams] = []
    on_arrival: str | None = None
    for i, item in enumerate(flown):
        last = i == len(flown) - 1
        if item.command == NAV_WAYPOINT:
            where = _lat_lon(item)
            if where is None:
                raise _refuse(item, "no lat/lon")
            radius = item.params[1]
            try:
                waypoints.append(WaypointParams(
                    lat_deg=where[0], lon_deg=where[1], alt_m=_alt_m(item),
                    acceptance_radius_m=(float(radius) if math.isfinite(radius)
                                         and radius > 0 else None)))
            except ValueError as exc:
                raise _refuse(item, str(exc)) from None
        elif item.command == NAV_TAKEOFF:
            if waypoints:
                raise _refuse(item, "a takeoff after the first waypoint")
        elif item.command in (NAV_LAND, NAV_RTL):
            if not last:
                raise _refuse(item, "only as the last item")
            on_arrival = "land" if item.command == NAV_LAND else "return"
            where = _lat_lon(item) if item.command == NAV_LAND else None
            if where is not None and waypoints:
                waypoints.append(WaypointParams(lat_deg=where[0], lon_deg=where[1],
                                                alt_m=waypoints[-1].alt_m))
        else:
            raise _refuse(item, "not flown by the companion (NAV_WAYPOINT, NAV_TAKEOFF, "
                          "NAV_LAND, NAV_RETURN_TO_LAUNCH only)")
    if not waypoints:
        raise EmptyMission("the autopilot's mission has no NAV_WAYPOINT"
                             + (" (item 0 is home)" if first else ""))
    return AutopilotMission(tuple(waypoints), on_arrival, first)
