"""A speed sweep from one `scp-bench table` run: success, average speed and clearance per
world group against the planner's ``cost.speed_max_m_s`` (issue 10, docs/results.md "Speed").

    python -m companion.bench.sweep docs/table1/speed/results.json \\
        --group presets=forest_a,forest_b,forest_c --group random=random_0,... --out DIR

Each method of the run is one point, at the ``cost.speed_max_m_s`` of its planner settings
(the planner's default, 1.5, when it sets none). Writes ``sweep.md`` (one row per group and
speed) and ``sweep.png`` (three panels, matplotlib, imported only when drawing) to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from companion.bench import metrics

_COLORS = {"presets": "tab:red", "random": "tab:blue", "dense": "tab:green", "all": "k"}


def method_speed_m_s(planner: dict[str, Any]) -> float:
    """The planner's |u_max| of one method's planner settings."""
    from companion.planner import PlannerConfig

    return float(PlannerConfig.from_dict(planner).cost.speed_max_m_s)


def summarize(flights: Sequence[dict[str, Any]], speeds: dict[str, float],
              groups: dict[str, Sequence[str]]) -> list[dict[str, Any]]:
    """One row per (group, speed): flights, successes, failures, AS / FT over successes,
    clearance mean and worst over all flights. ``speeds``: method -> speed_max; ``groups``:
    name -> world names ("all" is added: every world of the groups)."""
    groups = {**groups, "all": [w for ws in groups.values() for w in ws]}
    out = []
    for group, worlds in groups.items():
        for method, speed in sorted(speeds.items(), key=lambda kv: kv[1]):
            rows = [f for f in flights if f["method"] == method and f["world"] in worlds]
            if not rows:
                continue
            ok = [f for f in rows if f["success"]]
            per_world = [sum(f["success"] for f in rows if f["world"] == w) for w in worlds]
            out.append({
                "group": group, "method": method, "speed_max_m_s": speed, "flights": len(rows),
                "successes": len(ok), "success_pct": 100.0 * len(ok) / len(rows),
                "worst_world_successes": min(per_world),
                "collisions": sum(f["failure"] == "collision" for f in rows),
                "stucks": sum(f["failure"] == "stuck" for f in rows),
                "timeouts": sum(f["failure"] == "timeout" for f in rows),
                "avg_speed_m_s": metrics.mean_or_nan([f["avg_speed_m_s"] for f in ok]),
                "flight_time_s": metrics.mean_or_nan([f["flight_time_s"] for f in ok]),
                "rms_jerk_m_s3": metrics.mean_or_nan([f["rms_jerk_m_s3"] for f in ok]),
                "clearance_mean_m": metrics.mean_or_nan([f["min_clearance_m"] for f in rows]),
                "clearance_worst_m": min(f["min_clearance_m"] for f in rows),
            })
    return out


def _fmt(v: float, digits: int) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def format_markdown(rows: Sequence[dict[str, Any]]) -> str:
    lines = ["| group | speed_max [m/s] | successes | worst world | fail c/s/t | AS [m/s] "
             "| FT [s] | clearance mean / worst [m] | jerk [m/s^3] |",
             "|---|---:|---:|---:|:---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(
            f"| {r['group']} | {r['speed_max_m_s']:.1f} | {r['successes']}/{r['flights']} "
            f"| {r['worst_world_successes']} | {r['collisions']}/{r['stucks']}/{r['timeouts']} "
            f"| {_fmt(r['avg_speed_m_s'], 2)} | {_fmt(r['flight_time_s'], 1)} "
            f"| {_fmt(r['clearance_mean_m'], 2)} / {_fmt(r['clearance_worst_m'], 2)} "
            f"| {_fmt(r['rms_jerk_m_s3'], 1)} |")
    return "\n".join(lines) + "\n"


def sweep_figure(path: Path, rows: Sequence[dict[str, Any]], title: str = "") -> None:
    """Success, average speed and clearance (mean solid, worst dashed) against speed_max."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(16.0, 4.8))
    groups = list(dict.fromkeys(r["group"] for r in rows))
    for i, g in enumerate(groups):
        rs = [r for r in rows if r["group"] == g]
        x = [r["speed_max_m_s"] for r in rs]
        color = _COLORS.get(g, f"C{i}")
        lw = 2.5 if g == "all" else 1.5
        axes[0].plot(x, [r["success_pct"] for r in rs], "o-", color=color, lw=lw, label=g)
        axes[1].plot(x, [r["avg_speed_m_s"] for r in rs], "o-", color=color, lw=lw, label=g)
        axes[2].plot(x, [r["clearance_mean_m"] for r in rs], "o-", color=color, lw=lw,
                     label=f"{g}: mean")
        axes[2].plot(x, [r["clearance_worst_m"] for r in rs], "s--", color=color, lw=1.0,
                     label=f"{g}: worst")
    xs = sorted({r["speed_max_m_s"] for r in rows})
    axes[0].axhline(90.0, color="0.5", ls=":", label="target 90 %")
    axes[0].set_ylabel("success [%]")
    axes[0].set_ylim(-5, 105)
    axes[1].plot(xs, xs, color="0.7", ls="-", lw=1.0, label="= speed_max")
    axes[1].axhline(2.0, color="0.5", ls=":", label="target 2 m/s")
    axes[1].set_ylabel("average speed over successes [m/s]")
    axes[2].axhline(0.0, color="k", lw=0.8)
    axes[2].axhline(0.2, color="0.5", ls=":", label="0.2 m (SITL floor)")
    axes[2].set_ylabel("per-flight min clearance [m]")
    for ax in axes:
        ax.set_xlabel("planner cost.speed_max_m_s [m/s]")
        ax.set_xticks(xs)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m companion.bench.sweep",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("results", type=Path, nargs="+",
                        help="results.json of scp-bench table runs (flights pooled)")
    parser.add_argument("--group", action="append", default=[], metavar="NAME=W1,W2",
                        help="a world group (repeat); default: one group per world")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--title", default="")
    args = parser.parse_args(argv)
    flights: list[dict[str, Any]] = []
    speeds: dict[str, float] = {}
    for p in args.results:
        doc = json.loads(p.read_text())
        flights += doc["flights"]
        for name, m in doc["settings"]["methods"].items():
            speeds[name] = method_speed_m_s(m["planner"])
    groups: dict[str, list[str]] = {}
    for spec in args.group:
        name, _, worlds = spec.partition("=")
        if not name or not worlds:
            print(f"--group {spec!r}: expected NAME=W1,W2,...", file=sys.stderr)
            return 2
        groups[name] = worlds.split(",")
    if not groups:
        groups = {w: [w] for w in dict.fromkeys(f["world"] for f in flights)}
    rows = summarize(flights, speeds, groups)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sweep.md").write_text(format_markdown(rows))
    (args.out / "sweep.json").write_text(json.dumps(rows, indent=1) + "\n")
    sweep_figure(args.out / "sweep.png", rows, args.title)
    print(format_markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
