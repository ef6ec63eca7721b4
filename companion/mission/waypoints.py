"""The waypoint list (``mission:`` section) and progress along it.

A waypoint is local (north_m / east_m: from where the mission starts when ``relative``, the
default, else local NED) or global (lat_deg / lon_deg, projected through the autopilot's
HOME_POSITION, companion.mission.geo); alt_m is above home in both cases. The list is plain
data, so it can come from the mission file, the command line, or later from the autopilot's
own mission (MISSION_ITEM_INT NAV_WAYPOINT: lat/lon, relative altitude, param2 = acceptance
radius).

:class:`WaypointTracker` resolves the list into local NED as the start position and the
anchor become known, gives the current waypoint to the planner and advances when the vehicle
is within its acceptance radius. With ``return_home`` a last leg back above the start point
(at the last waypoint's altitude) is appended.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from companion.config.fields import bounded, check_fields, documented
from companion.mission.geo import GeoAnchor


@dataclass(frozen=True)
class WaypointParams:
    """One waypoint: north_m + east_m, or lat_deg + lon_deg; alt_m above home."""

    north_m: float | None = bounded(None, lo=-10000.0, hi=10000.0, doc="local north (m)")
    east_m: float | None = bounded(None, lo=-10000.0, hi=10000.0, doc="local east (m)")
    lat_deg: float | None = bounded(None, lo=-90.0, hi=90.0, doc="latitude (degrees, WGS-84)")
    lon_deg: float | None = bounded(None, lo=-180.0, hi=180.0,
                                    doc="longitude (degrees, WGS-84)")
    alt_m: float = bounded(1.5, lo=0.0, hi=500.0, doc="altitude above home (m)")
    relative: bool | None = documented(
        None, "local only: north/east from where the mission starts (null = true)")
    acceptance_radius_m: float | None = bounded(
        None, lo=0.0, hi=100.0, lo_open=True,
        doc="reached within this distance (null = mission.acceptance_radius_m)")

    def __post_init__(self) -> None:
        check_fields(self)
        local = (self.north_m is not None, self.east_m is not None)
        glob = (self.lat_deg is not None, self.lon_deg is not None)
        if any(local) and any(glob):
            raise ValueError("give north_m/east_m or lat_deg/lon_deg, not both")
        if not all(local) and not all(glob):
            missing = ("east_m" if local[0] else "north_m") if any(local) else (
                ("lon_deg" if glob[0] else "lat_deg") if any(glob) else
                "north_m/east_m or lat_deg/lon_deg")
            raise ValueError(f"missing {missing}")
        if all(glob) and self.relative is not None:
            raise ValueError("relative applies to north_m/east_m waypoints only")

    @property
    def is_global(self) -> bool:
        return self.lat_deg is not None

    def describe(self) -> str:
        """"N 4.0 E 2.0 alt 1.5 (relative)" or "lat 47.3978 lon 8.5456 alt 1.5"."""
        if self.is_global:
            return f"lat {self.lat_deg:.7f} lon {self.lon_deg:.7f} alt {self.alt_m:g}"
        rel = " (relative)" if self.relative is not False else ""
        return f"N {self.north_m:g} E {self.east_m:g} alt {self.alt_m:g}{rel}"


@dataclass(frozen=True)
class MissionParams:
    """The ``mission:`` section: the waypoints in order and their default acceptance, or
    ``source: autopilot``: the mission the pilot uploaded to the flight controller
    (companion.mission.download, companion.mission.items)."""

    source: Literal["file", "autopilot"] = documented(
        "file", "file: the waypoints here (or goal); autopilot: download the autopilot's own "
        "mission (NAV_WAYPOINT / TAKEOFF / LAND / RETURN_TO_LAUNCH items) and follow re-uploads")
    autopilot_poll_s: float = bounded(
        2.0, lo=0.2, hi=60.0,
        doc="source autopilot, ArduPilot: download again this often (it does not announce a "
            "re-upload of as many items; PX4 does, by MISSION_CURRENT mission_id)")
    waypoints: tuple[WaypointParams, ...] = documented(
        (), "the waypoints in order, each as below (or [north_m, east_m, down_m] local NED)")
    acceptance_radius_m: float | None = bounded(
        None, lo=0.0, hi=100.0, lo_open=True,
        doc="default acceptance radius of every waypoint (null = supervisor.arrive_radius_m)")

    def __post_init__(self) -> None:
        check_fields(self)


class WaypointTracker:
    """Where we are in the waypoint list. Indices are 0-based; ``total`` counts the return
    leg. ``goal_ned_m`` is None until the current waypoint is resolved."""

    def __init__(self, waypoints: Sequence[WaypointParams], default_radius_m: float,
                 return_home: bool = False) -> None:
        if not waypoints:
            raise ValueError("a mission needs at least one waypoint")
        self.waypoints = tuple(waypoints)
        self.return_home = return_home
        self._radius_m = [wp.acceptance_radius_m or default_radius_m for wp in waypoints]
        self._ned: list[np.ndarray | None] = [
            None if wp.is_global or wp.relative is not False
            else np.array([wp.north_m, wp.east_m, -wp.alt_m]) for wp in waypoints]
        if return_home:
            self._radius_m.append(default_radius_m)
            self._ned.append(None)
        self.index = 0
        self.start_ned_m: np.ndarray | None = None
        self.anchor: GeoAnchor | None = None

    # ------------------------------------------------------------ resolving
    def set_start(self, start_ned_m: np.ndarray) -> None:
        """Where the mission starts: resolves relative waypoints and the return leg."""
        if self.start_ned_m is not None:
            return
        self.start_ned_m = np.asarray(start_ned_m, dtype=float).copy()
        for i, wp in enumerate(self.waypoints):
            if not wp.is_global and wp.relative is not False:
                self._ned[i] = np.array([self.start_ned_m[0] + wp.north_m,
                                         self.start_ned_m[1] + wp.east_m, -wp.alt_m])
        self._resolve_return()

    def set_anchor(self, anchor: GeoAnchor) -> None:
        """The autopilot's home in both frames: resolves lat/lon waypoints (first one only)."""
        if self.anchor is not None:
            return
        self.anchor = anchor
        for i, wp in enumerate(self.waypoints):
            if wp.is_global:
                self._ned[i] = anchor.to_ned_m(wp.lat_deg, wp.lon_deg, wp.alt_m)
        self._resolve_return()

    def _resolve_return(self) -> None:
        last = self._ned[len(self.waypoints) - 1]
        if self.return_home and self.start_ned_m is not None and last is not None:
            self._ned[-1] = np.array([self.start_ned_m[0], self.start_ned_m[1], last[2]])

    @property
    def needs_anchor(self) -> bool:
        return any(wp.is_global for wp in self.waypoints)

    @property
    def ready(self) -> bool:
        """Every waypoint is known in local NED."""
        return all(p is not None for p in self._ned)

    def waiting_for(self) -> str | None:
        """What the mission still waits for, or None when ready."""
        if self.ready:
            return None
        if self.needs_anchor and self.anchor is None:
            first = next(i for i, wp in enumerate(self.waypoints) if wp.is_global)
            return f"wp {first + 1} is lat/lon: waiting for HOME_POSITION"
        return "waiting for the start position"

    def resolved_ned_m(self) -> list[np.ndarray | None]:
        """(3,) local NED of every waypoint (the return leg last), None if not yet known."""
        return [None if p is None else p.copy() for p in self._ned]

    # ------------------------------------------------------------ progress
    @property
    def total(self) -> int:
        return len(self._ned)

    @property
    def is_final(self) -> bool:
        return self.index == self.total - 1

    @property
    def is_return_leg(self) -> bool:
        return self.return_home and self.is_final

    @property
    def goal_ned_m(self) -> np.ndarray | None:
        p = self._ned[self.index]
        return None if p is None else p.copy()

    @property
    def radius_m(self) -> float:
        return self._radius_m[self.index]

    def distance_m(self, pos_ned_m: np.ndarray | None) -> float:
        """3D distance from pos to the current waypoint (inf if either is unknown)."""
        goal = self._ned[self.index]
        if goal is None or pos_ned_m is None:
            return math.inf
        return float(np.linalg.norm(goal - np.asarray(pos_ned_m)))

    def advance(self, pos_ned_m: np.ndarray | None) -> bool:
        """Move to the next waypoint when pos is within the current one's acceptance radius;
        the final waypoint is never passed (arrival there is the supervisor's)."""
        if self.is_final or self.distance_m(pos_ned_m) > self.radius_m:
            return False
        self.index += 1
        return True

    def outside_fence(self, centre_ned_m: np.ndarray, radius_m: float) -> str | None:
        """"wp 2 is 83.1 m from home (geofence 80 m)" for the first resolved waypoint beyond
        the horizontal geofence, else None."""
        for i, p in enumerate(self._ned):
            if p is None:
                continue
            off = float(np.hypot(*(p[:2] - np.asarray(centre_ned_m)[:2])))
            if off > radius_m:
                return f"wp {i + 1} is {off:.1f} m from home (geofence {radius_m:g} m)"
        return None
