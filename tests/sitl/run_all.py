"""``make test-sitl``: every real-firmware test.

First the conformance suite (tests/conformance), PX4's and ArduCopter's side by side in two
pytest processes, each in file order (the scenarios of one target build on each other; PX4's
ports are fixed, so each PX4 run gets a network namespace of its own, ArduCopter takes ports of
its own). Then the daemon's flights (tests/sitl), on the firmware and the same ones on the
stand-in, one after another: two flights at once (two planners, two proxies, two firmwares on
two cores) starved PX4 SIH's sensors and it failed safe. Output lines are prefixed with the
part's name; the flights' figures are collected in OUT/flights.jsonl and printed as a table at
the end.

Real firmware is not deterministic (PX4 SIH's estimate wanders, the machine's load delays
its sensors), so a part whose tests failed runs once more: a conformance group whole (its
scenarios build on each other), the flights only those that failed. The exit code is the
second run's; the end of the output lists what failed only once as flaky and what failed
in its last run as failed, each with pytest's summary line.

    python -m tests.sitl.run_all [--out DIR] [pytest arguments...]

Exits 0 with a message when the firmware (``../shared/sitl``) or root is not available.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from sim_bridge.sitl.firmware import missing_reason
from tests.sitl.harness import RESULTS_ENV, daemon_log_tail

REPO = Path(__file__).resolve().parents[2]
GROUPS = ("px4", "arducopter")


def _pump(name: str, proc: subprocess.Popen, failures: list[str]) -> None:
    """Echo a part's output; its failed tests' lines of pytest's short test summary (not the
    "ERROR" log records a failure report may hold) go to ``failures``."""
    in_summary = False
    for line in proc.stdout:
        print(f"[{name}] {line}", end="", flush=True)
        in_summary = in_summary or "short test summary info" in line
        if in_summary and line.startswith(("FAILED ", "ERROR ")) and "::" in line:
            failures.append(line.rstrip())


def _run(parts: dict[str, list[str]], out: Path, env: dict, argv: list[str],
         failures: dict[str, list[str]]) -> dict[str, int]:
    """The parts' pytest processes side by side; their exit codes. Each part's failed tests'
    summary lines go to ``failures[part]``."""
    procs = {}
    for name, args in parts.items():
        procs[name] = subprocess.Popen(
            [sys.executable, "-m", "pytest", "-q", "-m", "sitl", "-p", "no:cacheprovider",
             "--basetemp", str((out / name).resolve()), *args, *argv],
            cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    threads = [threading.Thread(target=_pump, args=(n, p, failures.setdefault(n, [])))
               for n, p in procs.items()]
    for t in threads:
        t.start()
    codes = {n: p.wait() for n, p in procs.items()}
    for t in threads:
        t.join()
    return codes


def failed_node_ids(summary_lines: list[str]) -> list[str]:
    """The node ids of pytest's summary lines ("FAILED <id> - <message>"), each once (a test
    can fail in its call and error in its teardown)."""
    return list(dict.fromkeys(line.partition(" ")[2].split(" - ", 1)[0]
                              for line in summary_lines))


def _with_rerun(parts: dict[str, list[str]], out: Path, env: dict, argv: list[str],
                rerun_args: Callable[[list[str], list[str]], list[str]],
                report: dict[str, list[str]]) -> dict[str, int]:
    """Run the parts; a part whose tests failed (pytest exit 1) runs once more with
    ``rerun_args(its args, its failed node ids)``, and its code is the rerun's. Summary lines
    go to ``report["flaky"]`` (failed once) and ``report["failed"]`` (failed in the last run)."""
    failures: dict[str, list[str]] = {}
    codes = _run(parts, out, env, argv, failures)
    again = {n: rerun_args(parts[n], failed_node_ids(failures[n]))
             for n, c in codes.items() if c == pytest.ExitCode.TESTS_FAILED and failures[n]}
    for n in set(parts) - set(again):
        report["failed"] += [f"[{n}] {line}" for line in failures[n]]
    if not again:
        return codes
    print(f"\ntest-sitl: once more, the parts whose tests failed: {sorted(again)}", flush=True)
    rerun: dict[str, list[str]] = {}
    codes |= {n.removesuffix("-rerun"): c for n, c in _run(
        {f"{n}-rerun": args for n, args in again.items()}, out, env, argv, rerun).items()}
    for n in again:
        still = rerun[f"{n}-rerun"]
        report["failed"] += [f"[{n}-rerun] {line}" for line in still]
        if codes[n] not in (pytest.ExitCode.OK, pytest.ExitCode.TESTS_FAILED):
            # the rerun itself broke (killed, interrupted): the first failures stand
            report["failed"] += [f"[{n}] {line} (rerun exit {codes[n]})" for line in failures[n]]
            continue
        repeated = set(failed_node_ids(still))
        report["flaky"] += [f"[{n}] {line}" for line in failures[n]
                            if failed_node_ids([line])[0] not in repeated]
    return codes


def _table(path: Path) -> str:
    if not path.is_file():
        return "no flights recorded"
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    seen: dict[tuple, int] = {}
    for r in rows:  # a flight flown again (its first attempt failed) is its second row
        key = tuple(str(r.get(k)) for k in ("firmware", "target", "world", "guid_timeout_s"))
        seen[key] = r["attempt"] = seen.get(key, 0) + 1
    head = ("firmware", "target", "world", "guid_timeout_s", "attempt", "rc", "reason", "reached",
            "flight_time_s", "avg_speed_mps", "path_length_m", "truth_min_clearance_m",
            "daemon_min_clearance_m", "collisions")
    lines = [" | ".join(head)]
    for r in sorted(rows, key=lambda r: (r["firmware"], r["world"], str(r.get("guid_timeout_s")),
                                            r["target"], r["attempt"])):
        lines.append(" | ".join(str(round(v, 3) if isinstance(v, float) else v)
                                for v in (r.get(k) for k in head)))
    for r in rows:
        if r["rc"] != 0 and r.get("workdir"):
            lines += ["", f"{r['firmware']} {r['target']} {r['world']}: exit code {r['rc']} "
                      "(some tests expect one), the end of the daemon's log:"]
            tail = daemon_log_tail(Path(r["workdir"])) or f"(no log in {r['workdir']})"
            lines += ["  " + line for line in tail.splitlines()]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    reason = missing_reason()
    if reason is not None:
        print(f"test-sitl: skipped, {reason}")
        return 0
    out = Path("sitl-results")
    if argv[:1] == ["--out"]:
        out, argv = Path(argv[1]), argv[2:]
    out.mkdir(parents=True, exist_ok=True)
    flights = out / "flights.jsonl"
    flights.unlink(missing_ok=True)
    # COLUMNS: pytest cuts its summary lines (the assertion's message) to the terminal's width
    env = dict(os.environ, COLUMNS="240", **{RESULTS_ENV: str(flights.resolve())})
    start = time.monotonic()
    report: dict[str, list[str]] = {"flaky": [], "failed": []}
    # the conformance scenarios build on each other: a group runs again whole
    codes = _with_rerun({g: ["-k", g, "tests/conformance"] for g in GROUPS}, out, env, argv,
                        lambda args, ids: args, report)
    # each flight stands alone: only the failed ones fly again
    codes |= _with_rerun({"flights": ["tests/sitl"]}, out, env, argv, lambda args, ids: ids,
                         report)
    print(f"\ntest-sitl: {time.monotonic() - start:.0f} s, exit codes {codes}")
    print(_table(flights))
    if report["flaky"]:
        print("\nfailed, then passed when run again (flaky):\n" + "\n".join(report["flaky"]))
    if report["failed"]:
        print("\nfailed:\n" + "\n".join(report["failed"]))
    # a part killed by a signal has a negative code: a failure too
    return max((c if c >= 0 else 128 - c) for c in codes.values())


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
