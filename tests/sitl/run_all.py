"""``make test-sitl``: every real-firmware test.

First the conformance suite (tests/conformance), PX4's and ArduCopter's side by side in two
pytest processes, each in file order (the scenarios of one target build on each other; PX4's
ports are fixed, so each PX4 run gets a network namespace of its own, ArduCopter takes ports of
its own). Then the daemon's flights (tests/sitl), on the firmware and the same ones on the
stand-in, one after another: two flights at once (two planners, two proxies, two firmwares on
two cores) starved PX4 SIH's sensors and it failed safe. Output lines are prefixed with the
part's name; the flights' figures are collected in OUT/flights.jsonl and printed as a table at
the end.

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
from pathlib import Path

from sim_bridge.sitl.firmware import missing_reason
from tests.sitl.harness import daemon_log_tail

REPO = Path(__file__).resolve().parents[2]
GROUPS = ("px4", "arducopter")
RESULTS_ENV = "SCP_SITL_RESULTS"


def _pump(name: str, proc: subprocess.Popen, failures: list[str]) -> None:
    for line in proc.stdout:
        print(f"[{name}] {line}", end="", flush=True)
        if line.startswith(("FAILED ", "ERROR ")):
            failures.append(f"[{name}] {line.rstrip()}")


def _run(parts: dict[str, list[str]], out: Path, env: dict, argv: list[str],
         failures: list[str]) -> dict[str, int]:
    """The parts' pytest processes side by side; their exit codes. Their failed tests' summary
    lines are appended to ``failures``."""
    procs = {}
    for name, args in parts.items():
        procs[name] = subprocess.Popen(
            [sys.executable, "-m", "pytest", "-q", "-m", "sitl", "-p", "no:cacheprovider", "-rfE",
             "--basetemp", str((out / name).resolve()), *args, *argv],
            cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    threads = [threading.Thread(target=_pump, args=(n, p, failures)) for n, p in procs.items()]
    for t in threads:
        t.start()
    codes = {n: p.wait() for n, p in procs.items()}
    for t in threads:
        t.join()
    return codes


def _table(path: Path) -> str:
    if not path.is_file():
        return "no flights recorded"
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    head = ("firmware", "target", "world", "guid_timeout_s", "rc", "reason", "reached",
            "flight_time_s", "avg_speed_mps", "path_length_m", "truth_min_clearance_m",
            "daemon_min_clearance_m", "collisions")
    lines = [" | ".join(head)]
    for r in sorted(rows, key=lambda r: (r["firmware"], r["world"], str(r["guid_timeout_s"]),
                                            r["target"])):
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
    env = dict(os.environ, **{RESULTS_ENV: str(flights.resolve())})
    start = time.monotonic()
    failures: list[str] = []
    codes = _run({g: ["-k", g, "tests/conformance"] for g in GROUPS}, out, env, argv, failures)
    codes |= _run({"flights": ["tests/sitl"]}, out, env, argv, failures)
    print(f"\ntest-sitl: {time.monotonic() - start:.0f} s, exit codes {codes}")
    print(_table(flights))
    if failures:
        print("\nfailed tests:\n" + "\n".join(failures))
    return max(codes.values())


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
