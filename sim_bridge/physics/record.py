"""Ground-truth flight record: trajectory, clearance, collisions and events.

Clearance is the gap between the vehicle's body circle and the nearest trunk:
``clearance_m = (distance from vehicle centre to nearest cylinder surface) - vehicle_radius_m``
measured horizontally (trunks are infinite vertical cylinders). ``clearance_m <= 0`` is a
collision. Between two samples the straight segment is checked too, so a fast vehicle (or a
coarse dt) cannot pass through a trunk unseen; ``min_clearance_m`` is the minimum over those
segments. A collision is counted once per contact episode (when contact begins).

The record only observes; what a collision does to the vehicle is the caller's decision
(:class:`sim_bridge.physics.sim.Simulation` crashes it). It is also usable on its own, e.g. by
a proxy that records a real autopilot's reported positions against a virtual forest.
"""

from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim_bridge.physics.world import World


@dataclass(frozen=True)
class Event:
    """Something worth knowing in a flight: time_s (sim time), kind (short tag), text."""

    time_s: float
    kind: str
    text: str


class FlightRecord:
    """Collects samples of one flight in ``world``; see the module docstring for clearance."""

    def __init__(self, world: World, vehicle_radius_m: float, goal_radius_m: float) -> None:
        if not (math.isfinite(vehicle_radius_m) and vehicle_radius_m > 0.0):
            raise ValueError(f"vehicle_radius_m must be finite and > 0, got {vehicle_radius_m}")
        if not (math.isfinite(goal_radius_m) and goal_radius_m > 0.0):
            raise ValueError(f"goal_radius_m must be finite and > 0, got {goal_radius_m}")
        self.world = world
        self.vehicle_radius_m = float(vehicle_radius_m)
        self.goal_radius_m = float(goal_radius_m)
        self._rows: list[tuple[float, ...]] = []  # t, n, e, d, vn, ve, vd, yaw, clearance
        self.events: list[Event] = []
        self.collisions: list[dict[str, Any]] = []
        self.min_clearance_m = math.inf
        self.in_collision = False
        self.goal_time_s: float | None = None
        self.meta: dict[str, Any] = {}  # what the recorder says of its samples, in summary()

    @property
    def reached_goal(self) -> bool:
        return self.goal_time_s is not None

    def add_event(self, time_s: float, kind: str, text: str) -> None:
        self.events.append(Event(float(time_s), kind, text))

    def add_sample(
        self, time_s: float, pos_ned_m: np.ndarray, vel_ned_m_s: np.ndarray, yaw_rad: float
    ) -> float:
        """Record one ground-truth sample; returns its clearance_m (segment minimum)."""
        pos = np.asarray(pos_ned_m, dtype=float)
        vel = np.asarray(vel_ned_m_s, dtype=float)
        if pos.shape != (3,) or vel.shape != (3,):
            raise ValueError(f"pos and vel must be (3,), got {pos.shape}, {vel.shape}")
        point_c = float(self.world.clearance_m(pos[:2])) - self.vehicle_radius_m
        if self._rows:
            prev = np.array(self._rows[-1][1:3])
            seg_c = self.world.segment_clearance_m(prev, pos[:2]) - self.vehicle_radius_m
        else:
            seg_c = point_c
        self._rows.append((float(time_s), *pos.tolist(), *vel.tolist(), float(yaw_rad), point_c))
        self.min_clearance_m = min(self.min_clearance_m, seg_c)
        contact = seg_c <= 0.0
        if contact and not self.in_collision:
            self.collisions.append(
                {"time_s": float(time_s), "pos_ned_m": pos.tolist(), "clearance_m": seg_c}
            )
            self.add_event(
                time_s, "collision",
                f"collision at north={pos[0]:.2f} east={pos[1]:.2f} clearance={seg_c:.3f} m",
            )
        self.in_collision = contact
        if self.goal_time_s is None:
            gap = float(np.linalg.norm(pos - self.world.goal_ned_m))
            if gap <= self.goal_radius_m:
                self.goal_time_s = float(time_s)
                self.add_event(time_s, "goal_reached", f"within {gap:.2f} m of the goal")
        return seg_c

    def trajectory(self) -> dict[str, np.ndarray]:
        """Samples as arrays.

        time_s (S,), pos_ned_m (S,3), vel_ned_m_s (S,3), yaw_rad (S,), clearance_m (S,).
        """
        a = np.array(self._rows, dtype=float).reshape(-1, 9)
        return {
            "time_s": a[:, 0], "pos_ned_m": a[:, 1:4], "vel_ned_m_s": a[:, 4:7],
            "yaw_rad": a[:, 7], "clearance_m": a[:, 8],
        }

    def summary(self) -> dict[str, Any]:
        """Headline numbers of the flight (JSON-ready: non-finite values become None)."""
        tr = self.trajectory()
        pos = tr["pos_ned_m"]
        n = len(pos)
        steps = np.linalg.norm(np.diff(pos, axis=0), axis=1) if n > 1 else np.zeros(0)
        speed = np.linalg.norm(tr["vel_ned_m_s"], axis=1)
        duration = float(tr["time_s"][-1] - tr["time_s"][0]) if n > 1 else 0.0
        goal_gap = float(np.linalg.norm(pos[-1] - self.world.goal_ned_m)) if n else None
        return _jsonable({
            "world": self.world.name,
            "samples": n,
            "duration_s": duration,
            "path_length_m": float(steps.sum()),
            "min_clearance_m": self.min_clearance_m,
            "vehicle_radius_m": self.vehicle_radius_m,
            "collisions": len(self.collisions),
            "reached_goal": self.reached_goal,
            "goal_time_s": self.goal_time_s,
            "final_goal_distance_m": goal_gap,
            "max_speed_m_s": float(speed.max()) if n else None,
            "mean_speed_m_s": float(steps.sum() / duration) if duration > 0 else None,
            "events": len(self.events),
            **self.meta,
        })

    def to_dict(self) -> dict[str, Any]:
        tr = self.trajectory()
        return _jsonable({
            "summary": self.summary(),
            "world": self.world.to_dict(),
            "trajectory": {k: v.tolist() for k, v in tr.items()},
            "collisions": self.collisions,
            "events": [{"time_s": e.time_s, "kind": e.kind, "text": e.text} for e in self.events],
        })

    def to_json(self, path: str | os.PathLike) -> Path:
        """Write summary, world, trajectory, collisions and events as strict JSON."""
        out = Path(path)
        out.write_text(json.dumps(self.to_dict(), allow_nan=False) + "\n", encoding="utf-8")
        return out

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the trajectory (one row per sample); events and summary are JSON-only."""
        out = Path(path)
        with out.open("w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(["time_s", "north_m", "east_m", "down_m", "vn_m_s", "ve_m_s",
                        "vd_m_s", "yaw_rad", "clearance_m"])
            w.writerows(self._rows)
        return out


def _jsonable(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value
