"""`scp-bench table`: the paper's Table I as closed-loop flights, in-process and in parallel.

Every (world, method, trial) is one :func:`companion.bench.episode.run_episode`; trials get
seeds derived from ``--seed`` (the same for every method), so the same seed gives the same
table except for the wall-time columns (ms/step, Hz, deadline misses). Episodes are spread
over ``--jobs`` spawned processes, each with single-threaded numpy, or with ``--executor ray``
over a Ray cluster, one task per flight (:mod:`companion.bench.executors`); either way
``results.csv`` grows as flights finish and ``--resume`` flies only what it lacks.

Outputs in ``--out``: ``results.csv`` (one row per flight), ``results.json`` (rows, per-row
summaries and the run's settings), ``summary.csv`` (the summaries), ``table.md`` (per world
and over all worlds: SR %, FT s, AS m/s as in the paper, plus clearance, jerk and planner
rate, with 95 % intervals and a paired test of each row against the reference row; see
:mod:`companion.bench.stats`) and ``<world>.png`` (cylinders, every method's paths, and the
sampled trajectories of one planner step).
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from tqdm import tqdm

from companion.bench import executors, metrics, stats
from companion.bench.episode import FAILURES, EpisodeParams, EpisodeResult, Method, run_episode

log = logging.getLogger(__name__)

DEFAULT_WORLDS = ("forest_a", "forest_b", "forest_c")
DEFAULT_METHODS_FILE = Path(__file__).resolve().parents[2] / "configs" / "bench" / "methods.yaml"
WALL_TIME_COLUMNS = ("planner_ms_median", "planner_ms_max", "deadline_misses")
"""The per-flight columns that depend on the machine's load; all others follow the seed."""


@dataclass(frozen=True)
class Job:
    """One flight to run; picklable so it can cross into a worker process."""

    world: Any  # sim_bridge.physics.world.World
    method: Method
    trial: int
    seed: int
    keep_snapshot: bool
    params: EpisodeParams


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The `scp-bench table` options."""
    parser.add_argument("--worlds", nargs="*", default=list(DEFAULT_WORLDS), metavar="FILE",
                        help="world presets or YAML files (default: %(default)s; none with "
                             "a bare --worlds, e.g. to fly only --random-worlds)")
    parser.add_argument("--random-worlds", type=int, default=0, metavar="N",
                        help="also fly N random forests (sim_bridge random_forest with its "
                             "default density, seeds 1000 * --seed + i)")
    parser.add_argument("--lattice-worlds", type=int, default=0, metavar="N",
                        help="also fly N plantation lattices (sim_bridge lattice_forest, seeds "
                             "1000 * --seed + i)")
    parser.add_argument("--lattice-gap", type=float, default=None, metavar="M",
                        help="the lattices' gap between trunks (default: LatticeParams')")
    parser.add_argument("--methods", nargs="+", default=None, metavar="NAME",
                        help="method names from --methods-file (default: all, in file order)")
    parser.add_argument("--methods-file", type=Path, default=DEFAULT_METHODS_FILE,
                        help="YAML of methods (default: configs/bench/methods.yaml)")
    parser.add_argument("--trials", type=int, default=10, help="flights per world and method")
    parser.add_argument("--jobs", type=int, default=1,
                        help="worker processes (process executor), or the CPUs of the local "
                             "Ray cluster started without --address")
    parser.add_argument("--executor", choices=executors.EXECUTORS, default="process",
                        help="where flights run: a local process pool (default) or Ray, one "
                             "task per flight (pip install 'scp-companion[cluster]')")
    parser.add_argument("--address", default=None, metavar="ADDR",
                        help="with --executor ray: an existing cluster (auto, host:6379 or "
                             "ray://host:10001); default: a local cluster of --jobs CPUs")
    parser.add_argument("--resume", action="store_true",
                        help="keep the flights already in --out/results.csv (a stopped run's "
                             "partial file) and fly only the rest; use the same options")
    parser.add_argument("--reference", default=None, metavar="NAME",
                        help="the method every other row is tested against (paired, exact "
                             "McNemar; default: the first method, SCP-MPPI in methods.yaml)")
    parser.add_argument("--seed", type=int, default=0, help="run seed; trials derive from it")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output directory")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNGs")
    parser.add_argument("--stuck-window-s", type=float, default=EpisodeParams.stuck_window_s,
                        metavar="S", help="a flight whose best distance to the goal has not "
                        "shrunk by 0.5 m for this long (sim s) is stuck (default %(default)s)")
    parser.add_argument("--vehicle", choices=("px4", "ardupilot", "ideal"), default="px4",
                        help="the stand-in's vehicle, fitted to that firmware (default px4; "
                             "ideal: the first-order vehicle of earlier versions)")


def main(args: argparse.Namespace) -> int:
    """Run the table; 0 on success, 2 on bad arguments, input files or executor."""
    try:
        methods = select_methods(load_methods(args.methods_file), args.methods)
        worlds, params = check_run_arguments(args)
        if args.reference is not None and args.reference not in methods:
            raise ValueError(f"--reference {args.reference!r} is not among the methods")
        rows, results, kept, wall_s = fly(build_jobs(worlds, methods, args.trials, args.seed,
                                                     params), args)
    except (ValueError, executors.ExecutorError) as exc:
        print(f"scp-bench table: {exc}", file=sys.stderr)
        return 2
    out: Path = args.out
    summary = summarize(rows, [w.name for w in worlds], list(methods), args.reference)
    write_summary_csv(out / "summary.csv", summary)
    settings = {
        "command": " ".join(["scp-bench", *sys.argv[1:]]),
        "worlds": [w.name for w in worlds],
        "methods": {m.name: {"planner": m.planner, "perception": m.perception,
                             "limits": m.limits}
                    for m in methods.values()},
        "trials": args.trials, "jobs": args.jobs, "seed": args.seed, "wall_time_s": wall_s,
        "executor": args.executor, "resumed_flights": len(kept),
        "episode": params.__dict__,
    }
    write_json(out / "results.json", rows, summary, settings)
    (out / "table.md").write_text(format_table(summary, methods, [w.name for w in worlds]))
    if not args.no_figures:
        from companion.bench import figures

        for world in worlds:  # paths are not in results.csv: the flights of this run only
            figures.world_figure(out / f"{world.name}.png", world,
                                 [r for r in results if r.world == world.name], methods)
    print(f"{len(results)} flights in {wall_s:.1f} s wall time ({args.executor} executor)"
          f"{f', {len(kept)} resumed' if kept else ''}; outputs in {out}", file=sys.stderr)
    print((out / "table.md").read_text())
    return 0


def check_run_arguments(args: argparse.Namespace) -> tuple[list[Any], EpisodeParams]:
    """The worlds and episode parameters of the options shared by table and sweep;
    ValueError naming the bad option."""
    worlds = resolve_worlds(args.worlds, args.random_worlds, args.seed, args.lattice_worlds,
                            args.lattice_gap)
    if args.trials < 1:
        raise ValueError(f"--trials must be >= 1, got {args.trials}")
    if args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    if args.address is not None and args.executor != "ray":
        raise ValueError("--address needs --executor ray")
    try:
        params = EpisodeParams(vehicle=args.vehicle, stuck_window_s=args.stuck_window_s)
    except ValueError as exc:
        raise ValueError(f"--stuck-window-s: {exc}") from None
    executors.require(args.executor)
    return worlds, params


def fly(jobs: Sequence[Job], args: argparse.Namespace
        ) -> tuple[list[dict[str, Any]], list[EpisodeResult], dict[Any, Any], float]:
    """Fly the jobs on ``args.executor``, writing ``args.out/results.csv`` as they finish and
    keeping the flights already there with ``args.resume``. Returns every flight's row in job
    order, the results of the flights flown now, the kept rows by key and the wall time."""
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "results.csv"
    kept = resume_rows(csv_path, jobs) if args.resume else {}
    todo = [j for j in jobs if job_key(j) not in kept]
    if args.resume:
        print(f"scp-bench: --resume: {len(kept)} of {len(jobs)} flights already in "
              f"{csv_path}, {len(todo)} to fly", file=sys.stderr)
    partial = PartialCsv(csv_path, list(kept.values()))
    wall0 = time.monotonic()
    try:
        results = run_jobs(todo, args.jobs, progress=sys.stderr, executor=args.executor,
                           address=args.address, on_result=lambda r: partial.add(r.row()))
    finally:
        partial.close()
    wall_s = time.monotonic() - wall0
    flown = {job_key(j): r.row() for j, r in zip(todo, results, strict=True)}
    rows = [kept.get(job_key(j)) or flown[job_key(j)] for j in jobs]
    write_csv(csv_path, rows)
    return rows, results, kept, wall_s


def load_methods(path: Path) -> dict[str, Method]:
    """Methods from YAML ``{name: {label, planner, [perception], [limits]}}``; ValueError naming
    the file and key. ``limits`` is the mission's ``supervisor.limits`` (LimitParams keys) for
    the bench's hard clamp; without it the supervisor's defaults."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: cannot read methods: {exc}") from None
    if not isinstance(data, dict) or not data:
        raise ValueError(f"{path}: expected a mapping of method names")
    methods = {}
    for name, spec in data.items():
        if (not isinstance(spec, dict) or not {"label", "planner"} <= set(spec)
                or not set(spec) <= {"label", "planner", "perception", "limits"}):
            raise ValueError(f"{path}: {name}: expected the keys label, planner and optionally "
                             "perception and limits")
        method = Method(name=str(name), label=str(spec["label"]), planner=spec["planner"],
                        perception=spec.get("perception") or {},
                        limits=spec.get("limits") or {})
        try:
            method.config()
            method.perception_params()
            method.limit_params()
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{path}: {name}: {exc}") from None
        methods[method.name] = method
    return methods


def select_methods(methods: dict[str, Method], names: Sequence[str] | None) -> dict[str, Method]:
    """The named methods in the given order (all when names is None)."""
    if names is None:
        return methods
    unknown = [n for n in names if n not in methods]
    if unknown:
        raise ValueError(f"unknown method {unknown[0]!r}; choose from {', '.join(methods)}")
    return {n: methods[n] for n in names}


def resolve_worlds(names: Iterable[str], random_worlds: int, seed: int, lattice_worlds: int = 0,
                   lattice_gap_m: float | None = None) -> list[Any]:
    """Presets / files, then ``random_worlds`` seeded random forests, then ``lattice_worlds``
    seeded plantations (gaps of ``lattice_gap_m``, default LatticeParams')."""
    from sim_bridge.physics.forest import lattice_forest, random_forest
    from sim_bridge.physics.world import WorldError, load_world

    worlds = []
    for name in names:
        try:
            worlds.append(load_world(name))
        except (WorldError, OSError) as exc:
            raise ValueError(f"world {name!r}: {exc}") from None
    if random_worlds < 0:
        raise ValueError(f"--random-worlds must be >= 0, got {random_worlds}")
    for i in range(random_worlds):
        worlds.append(random_forest(seed=1000 * seed + i))
    if lattice_worlds < 0:
        raise ValueError(f"--lattice-worlds must be >= 0, got {lattice_worlds}")
    gap = {} if lattice_gap_m is None else {"gap_m": lattice_gap_m}
    for i in range(lattice_worlds):
        worlds.append(lattice_forest(seed=1000 * seed + i, **gap))
    if not worlds:
        raise ValueError("no worlds: give --worlds, --random-worlds or --lattice-worlds")
    seen = set()
    for w in worlds:
        if w.name in seen:
            raise ValueError(f"world name {w.name!r} appears twice")
        seen.add(w.name)
    return worlds


def build_jobs(worlds: Sequence[Any], methods: dict[str, Method], trials: int, seed: int,
               params: EpisodeParams) -> list[Job]:
    """Every (world, method, trial); trial 0 keeps a planner snapshot for the figure."""
    return [Job(world=w, method=m, trial=t, seed=seed, keep_snapshot=(t == 0), params=params)
            for w in worlds for m in methods.values() for t in range(trials)]


def job_key(job: Job) -> tuple[Any, ...]:
    """The :func:`flight_key` of a job's flight."""
    return job.world.name, job.method.name, job.trial, job.seed


def resume_rows(path: Path, jobs: Sequence[Job]) -> dict[tuple[Any, ...], dict[str, Any]]:
    """The flights of ``jobs`` already in a (partial) results.csv, by key; none when the file
    does not exist. Resume with the options of the first run: only the key is checked."""
    if not path.exists():
        return {}
    previous = {flight_key(r): r for r in read_csv(path)}
    return {job_key(j): previous[job_key(j)] for j in jobs if job_key(j) in previous}


def run_job(job: Job) -> EpisodeResult:
    """Top-level (spawn-safe) worker entry point."""
    return run_episode(job.world, job.method, job.trial, job.seed, job.params,
                       keep_snapshot=job.keep_snapshot)


def run_jobs(jobs: Sequence[Job], workers: int, progress: Any = None, executor: str = "process",
             address: str | None = None,
             on_result: Callable[[EpisodeResult], None] | None = None) -> list[EpisodeResult]:
    """Run all jobs on ``executor`` (:mod:`companion.bench.executors`); results in job order,
    each also passed to ``on_result`` as it finishes, with a progress bar on ``progress``."""
    bar = tqdm(total=len(jobs), file=progress, disable=progress is None, unit="flight",
               dynamic_ncols=True)

    def finished(_: int, result: EpisodeResult) -> None:
        if on_result is not None:
            on_result(result)
        bar.update()

    try:
        return executors.run_all(run_job, jobs, executor=executor, workers=workers,
                                 address=address, cost=_job_cost, on_result=finished)
    finally:
        bar.close()


def _job_cost(job: Job) -> float:
    return float(job.method.config().mppi.num_samples)


ALL_WORLDS = "all"
"""The summary's world name for every world of the run pooled (added with two or more)."""


def summarize(rows: Sequence[dict[str, Any]], worlds: Sequence[str], methods: Sequence[str],
              reference: str | None = None) -> list[dict[str, Any]]:
    """One summary per (world, method), plus per method over all worlds when there are two or
    more: SR with its 95 % Wilson interval, means of FT / AS / jerk over successes and of
    clearance over all flights with 95 % t intervals, and the exact McNemar test against the
    ``reference`` method (default: the first) on flights of the same world, seed and trial.
    ``rows``: flights as :meth:`EpisodeResult.row` dicts."""
    reference = reference if reference is not None else (methods[0] if methods else None)
    groups = [(w, [w]) for w in worlds]
    if len(worlds) > 1:
        groups.append((ALL_WORLDS, list(worlds)))
    out = []
    for group, members in groups:
        ref_success = {_pair_key(r): r["success"] for r in rows
                       if r["method"] == reference and r["world"] in members}
        for m in methods:
            mine = [r for r in rows if r["world"] in members and r["method"] == m]
            if not mine:
                continue
            ok = [r for r in mine if r["success"]]
            steps = sum(r["planner_steps"] for r in mine)
            sr_lo, sr_hi = stats.wilson_interval(len(ok), len(mine))
            summary: dict[str, Any] = {
                "world": group, "method": m, "flights": len(mine), "successes": len(ok),
                "success_rate_pct": 100.0 * len(ok) / len(mine),
                "success_rate_pct_ci": [100.0 * sr_lo, 100.0 * sr_hi],
                **{f"{kind}s": sum(r["failure"] == kind for r in mine) for kind in FAILURES},
            }
            for key, pool in (("flight_time_s", ok), ("avg_speed_m_s", ok),
                              ("path_length_m", ok), ("rms_jerk_m_s3", ok),
                              ("min_clearance_m", mine)):
                mean, lo, hi = stats.mean_interval([r[key] for r in pool])
                summary[key] = mean
                summary[f"{key}_ci"] = [lo, hi]
            summary["worst_clearance_m"] = min(r["min_clearance_m"] for r in mine)
            summary["planner_ms_median"] = metrics.median_or_nan(
                [r["planner_ms_median"] for r in mine])
            summary["deadline_miss_pct"] = (100.0 * sum(r["deadline_misses"] for r in mine)
                                            / max(steps, 1))
            if reference is not None and m != reference and ref_success:
                test = stats.mcnemar_exact(ref_success,
                                           {_pair_key(r): r["success"] for r in mine})
                summary["vs_reference"] = {
                    "reference": reference, "pairs": test.pairs,
                    "only_reference": test.only_reference, "only_method": test.only_method,
                    "p_value": test.p_value}
            out.append(summary)
    return out


def _pair_key(row: dict[str, Any]) -> tuple[Any, ...]:
    return row["world"], int(row["seed"]), int(row["trial"])


def _fmt(value: float, digits: int) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def format_ci(s: dict[str, Any], key: str, digits: int) -> str:
    """``mean [low, high]`` of summary key ``key`` (the mean alone without an interval)."""
    lo, hi = s[f"{key}_ci"]
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return _fmt(s[key], digits)
    return f"{_fmt(s[key], digits)} [{lo:.{digits}f}, {hi:.{digits}f}]"


def format_paired(s: dict[str, Any]) -> str:
    """``ref only / this only, p = ...`` of a summary (``ref`` on the reference's own row)."""
    test = s.get("vs_reference")
    if test is None:
        return "ref"
    p = format_p(test["p_value"])
    p = "p < 0.001" if p == "<0.001" else f"p = {p}"
    return f"{test['only_reference']}/{test['only_method']}, {p}"


def format_p(p: float) -> str:
    """A p-value in two significant digits, ``<0.001`` below that."""
    if not math.isfinite(p):
        return "-"
    return f"{p:.2g}" if p >= 0.001 else "<0.001"


def format_table(summary: Sequence[dict[str, Any]], methods: dict[str, Method],
                 worlds: Sequence[str]) -> str:
    """Markdown: one table per world (and one over all worlds) in the paper's layout plus our
    extra columns, each with its 95 % interval and the paired test against the reference."""
    lines = []
    groups = list(worlds) + ([ALL_WORLDS] if any(s["world"] == ALL_WORLDS for s in summary)
                             else [])
    reference = next((s["vs_reference"]["reference"] for s in summary if "vs_reference" in s),
                     None)
    for w in groups:
        lines += [f"### {'all worlds' if w == ALL_WORLDS else w}", "",
                  "| Method | SR [%] | vs ref (ref only / this only, p) | FT [s] | AS [m/s] "
                  "| fail c/s/t | clearance [m] (worst) | jerk [m/s^3] | ms/step | Hz "
                  "| misses [%] |",
                  "|---|---:|:---:|---:|---:|:---:|---:|---:|---:|---:|---:|"]
        for s in summary:
            if s["world"] != w:
                continue
            ms = s["planner_ms_median"]
            hz = 1000.0 / ms if ms and math.isfinite(ms) and ms > 0 else math.nan
            sr_lo, sr_hi = s["success_rate_pct_ci"]
            lines.append(
                f"| {methods[s['method']].label} | {s['success_rate_pct']:.0f} "
                f"[{sr_lo:.0f}, {sr_hi:.0f}] | {format_paired(s)} "
                f"| {format_ci(s, 'flight_time_s', 1)} | {format_ci(s, 'avg_speed_m_s', 3)} "
                f"| {s['collisions']}/{s['stucks']}/{s['timeouts']} "
                f"| {format_ci(s, 'min_clearance_m', 2)} ({_fmt(s['worst_clearance_m'], 2)}) "
                f"| {format_ci(s, 'rms_jerk_m_s3', 2)} | {_fmt(ms, 1)} | {_fmt(hz, 0)} "
                f"| {s['deadline_miss_pct']:.1f} |")
        lines.append("")
    ref_label = methods[reference].label if reference in methods else "the first row"
    lines.append("SR: success rate; FT, AS, jerk: means over successful flights; fail c/s/t: "
                 "collisions / stuck / timeouts; clearance: mean (and worst) per-flight minimum "
                 "gap between the vehicle body and a cylinder (0 = contact); ms/step, Hz, misses: "
                 "planner wall time per step (median), its rate, and steps slower than the "
                 "control period (these depend on the machine's load; everything else is "
                 "determined by the seed). [a, b]: 95 % interval (Wilson for SR, Student t for "
                 f"means). vs ref: flights of the same world and seed where only {ref_label} "
                 "arrived / only this row arrived, and the two-sided exact McNemar p-value "
                 "(binomial test on those discordant pairs); p >= 0.05 is no evidence of a "
                 "difference.")
    return "\n".join(lines) + "\n"


SUMMARY_CSV_FIELDS = (
    "world", "method", "flights", "successes", "success_rate_pct", "success_rate_pct_ci",
    "collisions", "stucks", "timeouts", "flight_time_s", "flight_time_s_ci", "avg_speed_m_s",
    "avg_speed_m_s_ci", "path_length_m", "path_length_m_ci", "rms_jerk_m_s3",
    "rms_jerk_m_s3_ci", "min_clearance_m", "min_clearance_m_ci", "worst_clearance_m",
    "planner_ms_median", "deadline_miss_pct")


def write_summary_csv(path: Path, summary: Sequence[dict[str, Any]]) -> None:
    """One row per summary; intervals as ``_lo`` / ``_hi`` columns, the paired test as
    ``vs_reference_*`` columns (empty on the reference's own rows)."""
    fields = []
    for key in SUMMARY_CSV_FIELDS:
        fields += [f"{key.removesuffix('_ci')}_lo", f"{key.removesuffix('_ci')}_hi"] \
            if key.endswith("_ci") else [key]
    fields += ["vs_reference", "vs_reference_pairs", "vs_reference_only_reference",
               "vs_reference_only_method", "vs_reference_p_value"]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        for s in summary:
            row: dict[str, Any] = {}
            for key in SUMMARY_CSV_FIELDS:
                if key.endswith("_ci"):
                    base = key.removesuffix("_ci")
                    row[f"{base}_lo"], row[f"{base}_hi"] = s[key]
                else:
                    row[key] = s[key]
            test = s.get("vs_reference")
            if test is not None:
                row.update({"vs_reference": test["reference"],
                            "vs_reference_pairs": test["pairs"],
                            "vs_reference_only_reference": test["only_reference"],
                            "vs_reference_only_method": test["only_method"],
                            "vs_reference_p_value": test["p_value"]})
            writer.writerow(row)


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """One row per flight (:meth:`EpisodeResult.row`)."""
    with open(path, "w", newline="") as f:
        if not rows:
            return
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


class PartialCsv:
    """``results.csv`` written one flight at a time as flights finish (flushed), so a run that
    is stopped can be resumed from it; rewritten in job order by :func:`write_csv` at the end."""

    def __init__(self, path: Path, keep: Sequence[dict[str, Any]]) -> None:
        self._path = path
        self._file = open(path, "w", newline="")  # noqa: SIM115 - closed in close()
        self._writer: csv.DictWriter | None = None
        for row in keep:
            self.add(row)

    def add(self, row: dict[str, Any]) -> None:
        if self._writer is None:
            self._writer = csv.DictWriter(self._file, fieldnames=list(row))
            self._writer.writeheader()
        self._writer.writerow(row)
        self._file.flush()

    def close(self) -> None:
        self._file.close()


_INT_COLUMNS = {"trial", "seed", "deadline_misses", "planner_steps", "planner_errors"}
_STR_COLUMNS = {"world", "method", "failure"}


def read_csv(path: Path) -> list[dict[str, Any]]:
    """The flights of a (possibly partial) ``results.csv`` with their types back; a row cut
    short when the run was stopped mid-write is left out."""
    rows = []
    with open(path, newline="") as f:
        for raw in csv.DictReader(f):
            try:
                row: dict[str, Any] = {}
                for key, text in raw.items():
                    if key is None or text is None:
                        raise ValueError("short row")
                    if key in _STR_COLUMNS:
                        row[key] = text
                    elif key == "success":
                        row[key] = {"True": True, "False": False}[text]
                    elif key in _INT_COLUMNS:
                        row[key] = int(text)
                    else:
                        row[key] = float(text)
            except (ValueError, KeyError):
                continue
            rows.append(row)
    return rows


def flight_key(row: dict[str, Any]) -> tuple[Any, ...]:
    """What identifies a flight across runs: world, method, trial and run seed."""
    return row["world"], row["method"], int(row["trial"]), int(row["seed"])


def seeded_differences(a: Sequence[dict[str, Any]], b: Sequence[dict[str, Any]]) -> list[str]:
    """Where two runs' flights differ in anything but the wall-time columns (empty: the same
    results); for checking that a seed gives the same table on every executor."""
    diffs = []
    by_key = {flight_key(r): r for r in b}
    if len(by_key) != len(a) or {flight_key(r) for r in a} != set(by_key):
        diffs.append(f"different flights: {len(a)} against {len(b)}")
    for row in a:
        other = by_key.get(flight_key(row))
        if other is None:
            continue
        for key, value in row.items():
            if key not in WALL_TIME_COLUMNS and other.get(key) != value:
                diffs.append(f"{flight_key(row)} {key}: {value!r} != {other.get(key)!r}")
    return diffs


def write_json(path: Path, rows: Sequence[dict[str, Any]], summary: Sequence[dict[str, Any]],
               settings: dict[str, Any]) -> None:
    """Rows, summaries and settings; non-finite numbers become null."""
    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    doc = {"settings": settings, "summary": list(summary), "flights": list(rows)}
    path.write_text(json.dumps(clean(doc), indent=1, default=str) + "\n")
