"""`scp-companion`: run the daemon, check a mission file, plot a flight log.

Exit codes of ``run``: 0 goal (the last waypoint) reached; 1 internal error; 2 bad flags or
config (or a waypoint the daemon refused at start, e.g. beyond the geofence);
3 --timeout-s elapsed; 4 the pilot took over; 5 link lost (not re-engaged);
6 geofence; 7 the autopilot could not be armed, taken off or engaged; 8 SIGINT/SIGTERM;
9 the vehicle disarmed while we flew (crash, kill switch); 10 it landed under us;
11 the planner hung; 12 no progress toward the waypoint for
``supervisor.no_progress_s`` (released into the autopilot's hold).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from companion.daemon import EXIT_CODES, exit_code
from companion.errors import CompanionError

log = logging.getLogger("companion.cli")


class _UsageError(Exception):
    """Bad command-line input: printed as one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse would print usage and exit 2 itself
        raise _UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    codes = ", ".join(f"{code}={name}" for name, code in sorted(
        {n: c for n, c in EXIT_CODES.items()}.items(), key=lambda kv: kv[1]))
    parser = _Parser(prog="scp-companion", description=__doc__.splitlines()[0],
                     epilog=f"exit codes: {codes}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="fly the mission (the daemon)",
                         description=__doc__.split("\n\n", 1)[1])
    run.add_argument("--config", required=True, help="mission YAML")
    run.add_argument("--connect", help="MAVLink URL, overrides connection.url")
    run.add_argument("--goal", type=str, action="append",
                     help="NORTH,EAST,ALT (m, local NED) or latlon:LAT,LON,ALT (degrees, m "
                     "above home); repeat for waypoints in order; replaces the file's goal "
                     "and mission.waypoints")
    run.add_argument("--log-dir", help="directory for the flight log (logging.format)")
    run.add_argument("--summary-json", help="also write the one-line summary to this file")
    run.add_argument("--timeout-s", type=float, help="give up after this many seconds")

    chk = sub.add_parser("check-config", help="validate a mission YAML and print it resolved")
    chk.add_argument("file")

    plot = sub.add_parser("plot", help="draw a flight log as PNG")
    plot.add_argument("log", help="flight log (.jsonl or .csv)")
    plot.add_argument("--out", required=True, help="output PNG")
    plot.add_argument("--world", help="world YAML to draw the cylinders from")
    return parser


def _setup_logging(verbose: bool) -> None:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        stream=sys.stdout,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )


def _cmd_plot(args: argparse.Namespace) -> int:
    from companion.plot import plot_flight

    if not Path(args.log).is_file():
        raise _UsageError(f"no such flight log: {args.log}")
    out = plot_flight(args.log, args.out, args.world)
    print(out)
    return 0


def _cmd_check_config(args: argparse.Namespace) -> int:
    from companion.config.check import check_config_main

    return check_config_main(args.file)


def _cmd_run(args: argparse.Namespace) -> int:
    from companion.cli.wiring import build_run

    if args.timeout_s is not None and not (math.isfinite(args.timeout_s) and args.timeout_s > 0):
        raise _UsageError(f"--timeout-s must be a positive number, got {args.timeout_s}")
    run = build_run(args.config, connect=args.connect, goal=args.goal, log_dir=args.log_dir,
                    on_status=lambda text: print(text, file=sys.stderr, flush=True))
    stop = threading.Event()

    def _on_signal(signum: int, _frame: object) -> None:
        log.warning("signal received signal=%s", signal.Signals(signum).name)
        stop.set()

    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    reason = "error"
    try:
        run.open()
        reason = run.daemon.run(timeout_s=args.timeout_s, stop=stop)
    except CompanionError as exc:
        log.error("daemon stopped error=%s", exc)
        reason = "error"
    except Exception:  # leaving for any reason must still release the vehicle
        log.exception("daemon crashed")
        reason = "error"
    finally:
        run.close(reason)
        for s, h in previous.items():
            signal.signal(s, h)
    summary = run.daemon.summary(reason)
    line = json.dumps(summary, separators=(",", ":"))
    print(line, flush=True)
    if args.summary_json:
        Path(args.summary_json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.summary_json).write_text(line + "\n", encoding="utf-8")
    return exit_code(reason)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `scp-companion`."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        print(f"scp-companion: error: {exc}", file=sys.stderr)
        return 2
    _setup_logging(args.verbose)
    handlers = {"run": _cmd_run, "check-config": _cmd_check_config, "plot": _cmd_plot}
    started = time.monotonic()
    try:
        return handlers[args.command](args)
    except (_UsageError, ValueError, OSError) as exc:
        print(f"scp-companion {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except CompanionError as exc:
        print(f"scp-companion {args.command}: error: {exc}", file=sys.stderr)
        return 1
    finally:
        log.debug("command=%s took_s=%.2f", args.command, time.monotonic() - started)


if __name__ == "__main__":
    sys.exit(main())
