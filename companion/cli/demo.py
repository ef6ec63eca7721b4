"""`make demo`: scp-sim (PX4 personality) and scp-companion as two processes over UDP loopback
through forest_b; prints the summary, writes the path plot, exits with the daemon's code.

    python -m companion.cli.demo [--world forest_b] [--autopilot px4] [--out demo-out]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import yaml

from companion.cli.processes import free_udp_port, stop_process

REPO = Path(__file__).resolve().parents[2]


def _world_file(name: str) -> Path:
    path = Path(name)
    if path.suffix in (".yaml", ".yml"):
        return path
    return REPO / "configs" / "worlds" / f"{name}.yaml"


def _goal_text(world: Path) -> str:
    """"NORTH,EAST,ALT" of the world's goal; ValueError if the file has none."""
    data = yaml.safe_load(world.read_text(encoding="utf-8"))
    goal = data.get("goal") if isinstance(data, dict) else None
    if not (isinstance(goal, list) and len(goal) == 3):
        raise ValueError(f"{world}: no goal [north_m, east_m, alt_m]")
    return ",".join(f"{float(v):g}" for v in goal)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m companion.cli.demo", description=__doc__)
    p.add_argument("--world", default="forest_b")
    p.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4")
    p.add_argument("--out", default="demo-out", help="output directory")
    p.add_argument("--timeout-s", type=float, default=120.0)
    args = p.parse_args(argv)
    world = _world_file(args.world)
    try:
        goal = _goal_text(world)
    except (OSError, ValueError, yaml.YAMLError) as exc:
        print(f"demo: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    port = free_udp_port()
    bindir = Path(sys.executable).parent
    sim_cmd = [str(bindir / "scp-sim"), "--world", str(world), "--autopilot", args.autopilot,
               "--connect", f"udpout:127.0.0.1:{port}", "--record", str(out / "record.json"),
               "--boot-time", "2", "--log-level", "WARNING"]
    summary = out / "summary.json"
    daemon_cmd = [str(bindir / "scp-companion"), "run", "--config",
                  str(REPO / "configs" / "sim.yaml"), "--connect", f"udpin:127.0.0.1:{port}",
                  "--goal", goal, "--log-dir", str(out / "logs"), "--summary-json",
                  str(summary), "--timeout-s", str(args.timeout_s)]
    print(f"demo: {world.stem} with {args.autopilot}, goal {goal}, MAVLink on udp {port}",
          flush=True)
    with open(out / "sim.log", "w") as sim_log, open(out / "companion.log", "w") as dlog:
        sim = subprocess.Popen(sim_cmd, stdout=sim_log, stderr=subprocess.STDOUT)
        daemon = subprocess.Popen(daemon_cmd, stdout=dlog, stderr=sys.stderr)
        try:
            rc = daemon.wait()
        except KeyboardInterrupt:
            print("demo: interrupted, stopping both processes", file=sys.stderr)
            stop_process(daemon)
            rc = daemon.returncode
        finally:
            time.sleep(0.5)
            stop_process(sim)
    if summary.is_file():
        print(summary.read_text(encoding="utf-8").strip())
        record = out / "record.json"
        if record.is_file():
            truth = json.loads(record.read_text(encoding="utf-8"))["summary"]
            print(f"demo: simulator ground truth collisions={truth['collisions']} "
                  f"min_clearance_m={truth['min_clearance_m']:.2f}")
    logs = sorted((out / "logs").glob("flight-*.jsonl"))
    if logs:
        from companion.plot import plot_flight

        png = plot_flight(logs[-1], out / f"{world.stem}.png", world)
        print(f"demo: path plot {png}")
    print(f"demo: daemon exit code {rc}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
