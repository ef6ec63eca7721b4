"""Sweeps: `scp-bench sweep` flies a grid of settings; ``python -m companion.bench.sweep``
re-reads a speed sweep from `scp-bench table` runs.

    scp-bench sweep --set planner.mppi.num_samples=50,100,200 --set planner.svgd.iterations=1,3 \\
        --random-worlds 50 --trials 1 [--executor ray] --out DIR

flies the cartesian grid of the ``--set`` values (keys ``planner.*``, ``perception.*``,
``limits.*`` of a method; values parsed as YAML) applied to the base method (``--methods``,
default the first of the methods file) over the chosen worlds (presets, ``--random-worlds``,
``--lattice-worlds``), with every option of `scp-bench table` (executor, resume, seed). It
writes ``results.csv`` / ``results.json`` (every flight), ``sweep.md`` and ``summary.csv``
(one row per setting, pooled over the worlds, with 95 % intervals and the exact McNemar test
against the first setting) and ``grid.png`` (success and average speed against each swept
parameter, one line per value of the others).

The speed sweep of issue 10 (docs/results.md "Speed"): success, average speed and clearance
per world group against the planner's ``cost.speed_max_m_s``:

    python -m companion.bench.sweep docs/table1/speed/results.json \\
        --group presets=forest_a,forest_b,forest_c --group random=random_0,... --out DIR

Each method of the run is one point, at the ``cost.speed_max_m_s`` of its planner settings
(the planner's default, 1.5, when it sets none). Writes ``sweep.md`` (one row per group and
speed) and ``sweep.png`` (three panels, matplotlib, imported only when drawing) to ``--out``.
"""

from __future__ import annotations

import argparse
import copy
import itertools
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from companion.bench import metrics, table
from companion.bench.episode import Method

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


SET_SECTIONS = ("planner", "perception", "limits")


def parse_set(spec: str) -> tuple[str, list[Any]]:
    """``planner.mppi.num_samples=50,100`` -> ``("planner.mppi.num_samples", [50, 100])``;
    each value is parsed as YAML (numbers, booleans, strings); ValueError naming the spec."""
    key, sep, values = spec.partition("=")
    parts = key.strip().split(".")
    if not sep or not values or len(parts) < 2 or parts[0] not in SET_SECTIONS or not all(parts):
        raise ValueError(f"--set {spec!r}: expected SECTION.KEY=V1,V2,... with SECTION one of "
                         f"{', '.join(SET_SECTIONS)}")
    try:
        parsed = [yaml.safe_load(v) for v in values.split(",")]
    except yaml.YAMLError as exc:
        raise ValueError(f"--set {spec!r}: {exc}") from None
    if len(set(map(repr, parsed))) != len(parsed):
        raise ValueError(f"--set {spec!r}: a value appears twice")
    return key.strip(), parsed


def grid(sets: Sequence[tuple[str, Sequence[Any]]]) -> list[dict[str, Any]]:
    """The cartesian product of the ``--set`` values, the last key varying fastest."""
    keys = [k for k, _ in sets]
    if len(set(keys)) != len(keys):
        raise ValueError("a --set key appears twice")
    return [dict(zip(keys, combo, strict=True))
            for combo in itertools.product(*(values for _, values in sets))]


def setting_name(point: dict[str, Any]) -> str:
    """``mppi.num_samples=50,svgd.iterations=1`` (planner keys without their prefix)."""
    return ",".join(f"{k.removeprefix('planner.')}={v}" for k, v in point.items())


def grid_methods(base: Method, points: Sequence[dict[str, Any]]) -> dict[str, Method]:
    """One method per grid point: ``base`` with the point's values set; ValueError naming the
    setting when the planner, perception or limits reject it."""
    out = {}
    for point in points:
        sections = {name: copy.deepcopy(getattr(base, name)) for name in SET_SECTIONS}
        for key, value in point.items():
            section, *path = key.split(".")
            node = sections[section]
            for part in path[:-1]:
                node = node.setdefault(part, {})
                if not isinstance(node, dict):
                    raise ValueError(f"--set {key}: {part} is not a section")
            node[path[-1]] = value
        name = f"{base.name}[{setting_name(point)}]"
        method = Method(name=name, label=name, **sections)
        try:
            method.config()
            method.perception_params()
            method.limit_params()
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{setting_name(point)}: {exc}") from None
        out[name] = method
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The `scp-bench sweep` options: those of `scp-bench table` plus ``--set``."""
    table.add_arguments(parser)
    parser.add_argument("--set", dest="sets", action="append", required=True,
                        metavar="KEY=V1,V2", help="a swept setting of the base method "
                        "(--methods, default here: the first of --methods-file), e.g. "
                        "planner.mppi.num_samples=50,100,200; repeat for a grid")


def run(args: argparse.Namespace) -> int:
    """`scp-bench sweep`; 0 on success, 2 on bad arguments, input files or executor."""
    try:
        known = table.load_methods(args.methods_file)
        bases = table.select_methods(known, args.methods or [next(iter(known))])
        sets = [parse_set(spec) for spec in args.sets]
        points = grid(sets)
        methods: dict[str, Method] = {}
        for base in bases.values():
            methods.update(grid_methods(base, points))
        if args.reference is not None and args.reference not in methods:
            raise ValueError(f"--reference {args.reference!r} is not a grid point; choose "
                             f"from {', '.join(methods)}")
        worlds, params = table.check_run_arguments(args)
        jobs = table.build_jobs(worlds, methods, args.trials, args.seed, params)
        rows, _, kept, wall_s = table.fly(jobs, args)
    except (ValueError, table.executors.ExecutorError) as exc:
        print(f"scp-bench sweep: {exc}", file=sys.stderr)
        return 2
    names = [w.name for w in worlds]
    pooled = table.ALL_WORLDS if len(names) > 1 else names[0]
    summary = [s for s in table.summarize(rows, names, list(methods), args.reference)
               if s["world"] == pooled]
    point_of = {name: {**p, "method": b} for b in bases for p, name in
                zip(points, grid_methods(bases[b], points), strict=True)}
    for s in summary:
        s["setting"] = point_of[s["method"]]
    out: Path = args.out
    table.write_summary_csv(out / "summary.csv", summary)
    settings = {
        "command": " ".join(["scp-bench", *sys.argv[1:]]), "worlds": names,
        "grid": dict(sets), "base_methods": list(bases),
        "methods": {m.name: {"planner": m.planner, "perception": m.perception,
                             "limits": m.limits} for m in methods.values()},
        "trials": args.trials, "jobs": args.jobs, "seed": args.seed, "wall_time_s": wall_s,
        "executor": args.executor, "resumed_flights": len(kept), "episode": params.__dict__,
    }
    table.write_json(out / "results.json", rows, summary, settings)
    keys = [k for k, _ in sets]
    (out / "sweep.md").write_text(format_grid(summary, keys, len(names)))
    if not args.no_figures:
        grid_figure(out / "grid.png", summary, keys)
    print(f"{len(rows) - len(kept)} flights in {wall_s:.1f} s wall time ({args.executor} "
          f"executor){f', {len(kept)} resumed' if kept else ''}; outputs in {out}",
          file=sys.stderr)
    print((out / "sweep.md").read_text())
    return 0


def format_grid(summary: Sequence[dict[str, Any]], keys: Sequence[str], worlds: int) -> str:
    """Markdown: one row per setting, pooled over the worlds, with 95 % intervals."""
    bases = list(dict.fromkeys(s["setting"]["method"] for s in summary))
    head = (["method"] if len(bases) > 1 else []) + [k.removeprefix("planner.") for k in keys]
    lines = ["| " + " | ".join(head) + " | flights | SR [%] | vs ref (ref only / this only, p) "
             "| FT [s] | AS [m/s] | fail c/s/t | clearance [m] (worst) | jerk [m/s^3] "
             "| ms/step |",
             "|" + "---|" * len(head) + "---:|---:|:---:|---:|---:|:---:|---:|---:|---:|"]
    for s in summary:
        cells = ([s["setting"]["method"]] if len(bases) > 1 else []) + [
            str(s["setting"][k]) for k in keys]
        lo, hi = s["success_rate_pct_ci"]
        lines.append(
            "| " + " | ".join(cells) + f" | {s['flights']} | {s['success_rate_pct']:.0f} "
            f"[{lo:.0f}, {hi:.0f}] | {table.format_paired(s)} "
            f"| {table.format_ci(s, 'flight_time_s', 1)} "
            f"| {table.format_ci(s, 'avg_speed_m_s', 2)} "
            f"| {s['collisions']}/{s['stucks']}/{s['timeouts']} "
            f"| {table.format_ci(s, 'min_clearance_m', 2)} ({_fmt(s['worst_clearance_m'], 2)}) "
            f"| {table.format_ci(s, 'rms_jerk_m_s3', 1)} | {_fmt(s['planner_ms_median'], 1)} |")
    lines += ["", f"Pooled over {worlds} world(s). [a, b]: 95 % interval (Wilson for SR, "
              "Student t for the means; FT, AS, jerk over successes). vs ref: flights of the "
              "same world and seed where only the first row / only this row arrived, and the "
              "exact McNemar p-value. ms/step depends on the machine's load."]
    return "\n".join(lines) + "\n"


def grid_figure(path: Path, summary: Sequence[dict[str, Any]], keys: Sequence[str]) -> None:
    """Success (Wilson bars) and average speed (t bars) against each swept parameter, one
    line per combination of the other parameters (and base methods)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(keys), figsize=(5.5 * len(keys), 8.0), squeeze=False)
    many_bases = len({s["setting"]["method"] for s in summary}) > 1
    for col, key in enumerate(keys):
        values = list(dict.fromkeys(s["setting"][key] for s in summary))
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        others = [k for k in [*keys, "method"] if k != key]
        lines = list(dict.fromkeys(tuple(s["setting"][k] for k in others) for s in summary))
        for i, line in enumerate(lines):
            rs = [s for s in summary if tuple(s["setting"][k] for k in others) == line]
            rs.sort(key=lambda s: values.index(s["setting"][key]))
            x = [s["setting"][key] if numeric else values.index(s["setting"][key]) for s in rs]
            label = ", ".join(f"{k.removeprefix('planner.')}={v}" for k, v in
                              zip(others, line, strict=True)
                              if k != "method" or many_bases)
            sr = [s["success_rate_pct"] for s in rs]
            sr_err = [[s["success_rate_pct"] - s["success_rate_pct_ci"][0] for s in rs],
                      [s["success_rate_pct_ci"][1] - s["success_rate_pct"] for s in rs]]
            axes[0, col].errorbar(x, sr, yerr=sr_err, fmt="o-", color=f"C{i}", capsize=3,
                                  label=label or None)
            avg = [s["avg_speed_m_s"] for s in rs]
            avg_err = [[_nan0(s["avg_speed_m_s"] - s["avg_speed_m_s_ci"][0]) for s in rs],
                       [_nan0(s["avg_speed_m_s_ci"][1] - s["avg_speed_m_s"]) for s in rs]]
            axes[1, col].errorbar(x, avg, yerr=avg_err, fmt="o-", color=f"C{i}", capsize=3,
                                  label=label or None)
        for row, ylabel in ((0, "success [%] (95 % Wilson)"),
                            (1, "average speed over successes [m/s] (95 % t)")):
            ax = axes[row, col]
            ax.set_xlabel(key)
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
            if numeric:
                ax.set_xticks(values)
            else:
                ax.set_xticks(range(len(values)), [str(v) for v in values])
            if len(lines) > 1:
                ax.legend(loc="best", fontsize=7)
        axes[0, col].set_ylim(-5, 105)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _nan0(v: float) -> float:
    return v if math.isfinite(v) else 0.0


if __name__ == "__main__":
    sys.exit(main())
