"""Figures for `scp-bench table` (matplotlib, imported only when drawing).

One PNG per world: the cylinders with every method's flown paths overlaid, and next to it, for
one planner step (the first time trial 0 is half way to the goal), the sampled trajectories
of up to two methods, like the paper's Fig. 1. Axes: east to the right, north up.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from companion.bench.episode import EpisodeResult, Method

_COLORS = ("tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown",
           "tab:pink", "tab:olive")
_MAX_SNAPSHOT_PANELS = 2


def world_figure(path: Path, world: Any, results: Sequence[EpisodeResult],
                 methods: dict[str, Method]) -> None:
    """Draw ``path`` (PNG) for one world from its flights."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    snaps = [(m, next((r.snapshot for r in results if r.method == m and r.snapshot), None))
             for m in methods]
    snaps = [(m, s) for m, s in snaps if s is not None][:_MAX_SNAPSHOT_PANELS]
    fig, axes = plt.subplots(1, 1 + len(snaps), figsize=(6.0 * (1 + len(snaps)), 6.0),
                             squeeze=False)
    ax = axes[0, 0]
    _draw_world(ax, world)
    for i, (name, method) in enumerate(methods.items()):
        color = _COLORS[i % len(_COLORS)]
        flights = [r for r in results if r.method == name]
        ok = sum(r.success for r in flights)
        for j, r in enumerate(flights):
            p = r.path_ne_m
            ax.plot(p[:, 1], p[:, 0], color=color, lw=1.0, alpha=0.6,
                    label=f"{method.label}: {ok}/{len(flights)}" if j == 0 else None)
            if not r.success:
                ax.plot(p[-1, 1], p[-1, 0], "x", color=color, ms=7, mew=2)
    ax.set_title(f"{world.name}: flown paths (x = failure)")
    ax.legend(loc="best", fontsize=7)
    for k, (name, snap) in enumerate(snaps, start=1):
        ax = axes[0, k]
        _draw_world(ax, world)
        for s in snap.samples_path_ned_m:
            ax.plot(s[:, 1], s[:, 0], color="0.5", lw=0.5, alpha=0.4)
        ax.plot(snap.path_ned_m[:, 1], snap.path_ned_m[:, 0], color="tab:red", lw=2.0,
                label="optimal plan")
        if snap.points_ne_m.size:
            ax.plot(snap.points_ne_m[:, 1], snap.points_ne_m[:, 0], ".", color="k", ms=3,
                    label="sensed points")
        ax.plot(snap.pos_ned_m[1], snap.pos_ned_m[0], "o", color="tab:red", ms=6)
        ax.set_title(f"{methods[name].label}: {len(snap.samples_path_ned_m)} samples "
                     f"at t = {snap.time_s:.1f} s")
        ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _draw_world(ax: Any, world: Any) -> None:
    from matplotlib.patches import Circle

    for n, e, r in np.asarray(world.cylinders).reshape(-1, 3):
        ax.add_patch(Circle((e, n), r, color="0.3", alpha=0.8))
    ax.plot(world.start[1], world.start[0], "o", color="orange", ms=10, label="start")
    ax.plot(world.goal[1], world.goal[0], "o", color="tab:blue", ms=10, label="goal")
    pts = np.vstack([np.asarray(world.cylinders).reshape(-1, 3)[:, :2],
                     world.start[None, :2], world.goal[None, :2]])
    lo, hi = pts.min(axis=0) - 2.0, pts.max(axis=0) + 2.0
    ax.set_xlim(lo[1], hi[1])
    ax.set_ylim(lo[0], hi[0])
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
