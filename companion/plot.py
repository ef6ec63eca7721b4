"""Draw a flight log: the flown path, the scan points seen, and (optionally) the world.

Reads either log format: ``.csv`` (flat rows: path and goal, no scan points) or JSON lines.

matplotlib is imported only when a plot is drawn, so the daemon never needs it. The world is
read from the simulator's world YAML (``cylinders: [[north_m, east_m, radius_m], ...]``)
without importing ``sim_bridge``: companion and the simulator meet only over MAVLink.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from companion.flightlog import read_flight_csv, read_flight_log


def load_cylinders(path: str | Path) -> np.ndarray:
    """cylinders (N, 3) [north_m, east_m, radius_m] from a world YAML; ValueError if bad."""
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"{path}: cannot read world file: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: invalid YAML: {exc}") from None
    if not isinstance(data, dict) or "cylinders" not in data:
        raise ValueError(f"{path}: a world file needs a 'cylinders' list")
    try:
        cyl = np.array(data["cylinders"] or [], dtype=float).reshape(-1, 3)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: cylinders must be [north_m, east_m, radius_m] rows") from None
    if not np.isfinite(cyl).all():
        raise ValueError(f"{path}: cylinders must be finite numbers")
    return cyl


def _csv_tracks(path: str | Path) -> dict[str, np.ndarray]:
    rows = read_flight_csv(path)
    path_ne = [[r["north_m"], r["east_m"]] for r in rows
               if np.isfinite(r["north_m"]) and np.isfinite(r["east_m"])]
    goals: list[list[float]] = []  # the goal columns follow the current waypoint
    for r in rows:
        g = [r["goal_north_m"], r["goal_east_m"]]
        if np.all(np.isfinite(g)) and (not goals or goals[-1] != g):
            goals.append(g)
    return {
        "path_ne": np.array(path_ne, dtype=float).reshape(-1, 2),
        "scan_ne": np.empty((0, 2)),
        "goal_ne": np.array(goals[-1] if goals else [], dtype=float),
        "waypoints_ne": np.array(goals, dtype=float).reshape(-1, 2),
    }


def log_tracks(path: str | Path) -> dict[str, np.ndarray]:
    """path_ne (P, 2) from odometry, scan_ne (S, 2) from scan records, goal_ne (2,) or empty,
    waypoints_ne (W, 2) the placed waypoints in order; from a JSON-lines log, or a CSV log
    (``.csv``: no scan points, waypoints as the goal columns changed)."""
    if Path(path).suffix.lower() == ".csv":
        return _csv_tracks(path)
    path_ne: list[list[float]] = []
    scan_ne: list[list[float]] = []
    goal: list[float] = []
    waypoints: list[list[float]] = []
    for rec in read_flight_log(path):
        kind = rec["kind"]
        if kind == "odometry" and rec.get("pos_ned_m"):
            path_ne.append(rec["pos_ned_m"][:2])
        elif kind == "scan" and rec.get("points_ne_m"):
            scan_ne.extend(p for p in rec["points_ne_m"] if p is not None and None not in p)
        elif kind == "goal" and rec.get("goal_ned_m"):
            goal = rec["goal_ned_m"][:2]
        elif kind in ("waypoint", "mission") and rec.get("waypoints_ned_m"):
            waypoints = [p[:2] for p in rec["waypoints_ned_m"] if p is not None]
    if waypoints:
        goal = waypoints[-1]
    return {
        "path_ne": np.array(path_ne, dtype=float).reshape(-1, 2),
        "scan_ne": np.array(scan_ne, dtype=float).reshape(-1, 2),
        "goal_ne": np.array(goal, dtype=float),
        "waypoints_ne": np.array(waypoints, dtype=float).reshape(-1, 2),
    }


def plot_flight(
    log_path: str | Path, out_path: str | Path, world_path: str | Path | None = None
) -> Path:
    """Write a PNG (east to the right, north up) of one flight; returns out_path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    tracks = log_tracks(log_path)
    fig, ax = plt.subplots(figsize=(7, 7))
    if world_path is not None:
        for n, e, r in load_cylinders(world_path):
            ax.add_patch(Circle((e, n), r, color="saddlebrown", alpha=0.5, lw=0))
    scan = tracks["scan_ne"]
    if len(scan):
        ax.scatter(scan[:, 1], scan[:, 0], s=2, c="tab:gray", alpha=0.4, label="scan hits")
    path = tracks["path_ne"]
    if len(path):
        ax.plot(path[:, 1], path[:, 0], c="tab:blue", lw=1.5, label="flown path")
        ax.plot(path[0, 1], path[0, 0], "go", label="start")
    wps = tracks["waypoints_ne"]
    if len(wps) > 1:
        ax.plot(wps[:, 1], wps[:, 0], "r^", ms=9, label="waypoints")
        for i, (n, e) in enumerate(wps, start=1):
            ax.annotate(str(i), (e, n), textcoords="offset points", xytext=(6, 6), color="r")
    goal = tracks["goal_ne"]
    if goal.shape == (2,):
        ax.plot(goal[1], goal[0], "r*", ms=14, label="goal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(Path(log_path).name)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return out
