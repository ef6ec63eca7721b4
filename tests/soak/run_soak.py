"""Soak: fly a patrol on scp-sim for many minutes with faults sprinkled in, and watch the daemon.

    .venv/bin/python -m tests.soak.run_soak --minutes 30 --out soak-results    # make soak

The daemon patrols between the start and the goal of a world (a mission of many waypoints)
while scp-sim drops and delays packets, drops LiDAR scans, freezes odometry, sends a NaN burst
and cuts the link (each shorter than the daemon's link timeout, so the flight goes on). Once a
second the sampler records the daemon's RSS and CPU (from /proc) and, from the new lines of its
flight log, the largest gap between setpoints and the planner rate. At the end the daemon gets
SIGTERM; the result is soak.json (the series and a summary with PASS/FAIL against the limits
below) and soak.png.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

from companion.cli.processes import free_udp_port, stop_process

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
WARM_UP_S = 120.0  # RSS growth is measured from here on
LIMITS = {"rss_growth_mb": 10.0, "setpoint_gap_max_ms": 100.0}
CLEAN_EXITS = (0, 8)  # reached the last waypoint; SIGTERM at the end of the soak


def patrol_mission(out: Path, legs: int, port: int) -> Path:
    """configs/sim.yaml flying forest_b's start -> goal -> start ... ``legs`` times."""
    data = yaml.safe_load((REPO / "configs" / "sim.yaml").read_text())
    data.pop("goal", None)
    data["connection"]["url"] = f"udpin:127.0.0.1:{port}"
    ends = ({"north_m": 18.0, "east_m": 0.0, "alt_m": 1.5},
            {"north_m": 0.0, "east_m": 0.0, "alt_m": 1.5})
    data["mission"] = {"waypoints": [dict(ends[i % 2], relative=False) for i in range(legs)]}
    path = out / "patrol.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def fault_file(out: Path, minutes: float) -> Path:
    """Brief faults at 30, 50 and 70 % of the run (sim time), each shorter than the daemon's
    link timeout and the link drop shorter than PX4's offboard-loss timeout (COM_OF_LOSS_T
    1 s: a longer silence makes PX4 leave OFFBOARD, which the daemon rightly takes as the
    pilot's), over steady loss, latency and LiDAR dropouts."""
    span = minutes * 60.0
    faults = {"loss_pct": 1.0, "latency_ms": 20.0, "lidar_dropout_prob": 0.02,
              "odom_freeze_at_s": 0.3 * span, "odom_freeze_s": 0.4,
              "nan_at_s": 0.5 * span, "nan_s": 0.3,
              "link_drop_at_s": 0.7 * span, "link_drop_s": 0.5}
    path = out / "faults.yaml"
    path.write_text(yaml.safe_dump(faults))
    return path


class ProcSampler:
    """RSS (MB) and CPU seconds of one process, from /proc."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.ticks = os.sysconf("SC_CLK_TCK")

    def sample(self) -> tuple[float, float] | None:
        try:
            status = Path(f"/proc/{self.pid}/status").read_text()
            stat = Path(f"/proc/{self.pid}/stat").read_text()
        except OSError:
            return None
        rss = [line.split()[1] for line in status.splitlines() if line.startswith("VmRSS:")]
        if not rss:  # exited: a zombie has no memory left
            return None
        rss_kb = int(rss[0])
        fields = stat.rsplit(")", 1)[1].split()
        cpu_s = (int(fields[11]) + int(fields[12])) / self.ticks  # utime + stime
        return rss_kb / 1024.0, cpu_s


class LogTail:
    """New records of the growing flight log (jsonl), one call per second."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.path: Path | None = None
        self.offset = 0
        self.last_setpoint_t: float | None = None

    def read(self) -> list[dict]:
        if self.path is None:
            logs = sorted(self.log_dir.glob("flight-*.jsonl"))
            if not logs:
                return []
            self.path = logs[0]
        with self.path.open("rb") as fh:
            fh.seek(self.offset)
            data = fh.read()
        end = data.rfind(b"\n") + 1  # whole lines only
        self.offset += end
        return [json.loads(line) for line in data[:end].splitlines() if line.strip()]

    def second(self) -> tuple[float, int]:
        """(largest gap between setpoints in ms, plan records) since the last call."""
        gap, plans = 0.0, 0
        for rec in self.read():
            if rec.get("kind") == "setpoint":
                if self.last_setpoint_t is not None:
                    gap = max(gap, 1e3 * (rec["t"] - self.last_setpoint_t))
                self.last_setpoint_t = rec["t"]
            elif rec.get("kind") == "plan":
                plans += 1
        return gap, plans


def run(minutes: float, out: Path, nice: int = 0) -> dict:
    """Fly the soak and return its summary (also written to out/soak.json); the daemon (and
    scp-sim, standing in for the autopilot's own hardware) at ``nice``
    (systemd/scp-companion.service runs the daemon at Nice=-10)."""
    out.mkdir(parents=True, exist_ok=True)
    port = free_udp_port()
    legs = max(4, int(minutes * 60.0 / 15.0))  # more legs than the time allows
    mission = patrol_mission(out, legs, port)
    faults = fault_file(out, minutes)
    niced = ["nice", "-n", str(nice)] if nice else []
    sim = subprocess.Popen(  # the autopilot: its own hardware on a vehicle, never starved
        [*niced, str(BIN / "scp-sim"), "--world", "forest_b", "--autopilot", "px4", "--connect",
         f"udpout:127.0.0.1:{port}", "--faults", str(faults), "--seed", "1"],
        stdout=subprocess.DEVNULL, stderr=(out / "sim.log").open("w"))
    daemon = subprocess.Popen(
        [*niced, str(BIN / "scp-companion"), "run", "--config", str(mission), "--log-dir",
         str(out / "logs"), "--summary-json", str(out / "summary.json")],
        stdout=subprocess.DEVNULL, stderr=(out / "daemon.log").open("w"))
    sampler, tail = ProcSampler(daemon.pid), LogTail(out / "logs")
    series: list[dict] = []
    t0 = time.monotonic()
    last_cpu = None
    try:
        while time.monotonic() - t0 < minutes * 60.0 and daemon.poll() is None:
            time.sleep(1.0)
            sample = sampler.sample()
            if sample is None:
                break
            rss_mb, cpu_s = sample
            gap_ms, plans = tail.second()
            series.append({"t_s": round(time.monotonic() - t0, 2), "rss_mb": round(rss_mb, 2),
                           "cpu_share": None if last_cpu is None else round(cpu_s - last_cpu, 3),
                           "setpoint_gap_ms": round(gap_ms, 1), "planner_hz": plans})
            last_cpu = cpu_s
    finally:
        if daemon.poll() is None:
            daemon.send_signal(signal.SIGTERM)
        try:
            daemon.wait(15.0)
        except subprocess.TimeoutExpired:
            daemon.kill()
            daemon.wait()
        stop_process(sim)
    return summarize(series, daemon.returncode, out, minutes)


def summarize(series: list[dict], rc: int, out: Path, minutes: float) -> dict:
    """The figures of a soak and its PASS/FAIL against LIMITS; writes soak.json."""
    flying = [s for s in series if s["t_s"] >= 15.0]  # after boot, takeoff, the first plan
    warm = [s["rss_mb"] for s in series if s["t_s"] >= WARM_UP_S] or [s["rss_mb"] for s in series]
    logs = sorted((out / "logs").glob("flight-*"))
    summary = {
        "minutes": minutes, "seconds_sampled": len(series), "exit_code": rc,
        "load_average": os.getloadavg(),
        "rss_start_mb": warm[0] if warm else None, "rss_end_mb": warm[-1] if warm else None,
        "rss_growth_mb": round(warm[-1] - warm[0], 2) if warm else None,
        "rss_max_mb": max(s["rss_mb"] for s in series) if series else None,
        "cpu_share_median": _median([s["cpu_share"] for s in flying]),
        "setpoint_gap_max_ms": max((s["setpoint_gap_ms"] for s in flying), default=None),
        "planner_hz_median": _median([s["planner_hz"] for s in flying]),
        "log_files": len(logs), "log_mb": round(sum(p.stat().st_size for p in logs) / 1e6, 2),
    }
    checks = {
        "rss_growth_mb": summary["rss_growth_mb"] is not None
        and summary["rss_growth_mb"] < LIMITS["rss_growth_mb"],
        "setpoint_gap_max_ms": summary["setpoint_gap_max_ms"] is not None
        and summary["setpoint_gap_max_ms"] < LIMITS["setpoint_gap_max_ms"],
        "exit_code": rc in CLEAN_EXITS,
    }
    summary["checks"] = {k: "PASS" if v else "FAIL" for k, v in checks.items()}
    (out / "soak.json").write_text(json.dumps({"summary": summary, "limits": LIMITS,
                                               "series": series}, indent=1))
    return summary


def _median(values: list) -> float | None:
    vals = sorted(v for v in values if v is not None)
    return vals[len(vals) // 2] if vals else None


def plot(out: Path) -> Path:
    """soak.png: RSS, CPU share, setpoint gap and planner rate against time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = json.loads((out / "soak.json").read_text())
    series = data["series"]
    t = [s["t_s"] / 60.0 for s in series]
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    for ax, key, label in zip(axes, ("rss_mb", "cpu_share", "setpoint_gap_ms", "planner_hz"),
                              ("RSS [MB]", "CPU [s per s]", "largest setpoint gap [ms]",
                               "planner steps [Hz]"), strict=True):
        ax.plot(t, [s[key] if s[key] is not None else float("nan") for s in series], lw=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[2].axhline(LIMITS["setpoint_gap_max_ms"], color="r", lw=0.8, ls="--")
    axes[-1].set_xlabel("time since start [min]")
    s = data["summary"]
    fig.suptitle(f"soak: {s['minutes']:g} min on scp-sim forest_b patrol with faults; RSS "
                 f"growth {s['rss_growth_mb']} MB, largest setpoint gap "
                 f"{s['setpoint_gap_max_ms']} ms", fontsize=9)
    fig.tight_layout()
    path = out / "soak.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--out", type=Path, default=Path("soak-results"))
    parser.add_argument("--nice", type=int, default=0,
                        help="run the daemon at this niceness (the systemd unit: -10; < 0 needs "
                             "root)")
    args = parser.parse_args()
    if args.minutes <= 0:
        print(f"run_soak: --minutes must be > 0, got {args.minutes}")
        return 2
    summary = run(args.minutes, args.out, args.nice)
    plot(args.out)
    print(json.dumps(summary, indent=1))
    return 0 if all(v == "PASS" for v in summary["checks"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
