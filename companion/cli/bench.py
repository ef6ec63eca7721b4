"""`scp-bench`: benchmarks and experiments.

    scp-bench speed [--json FILE] [--repeats N]   median planner step time, single thread
    scp-bench peer [--json FILE] [--repeats N] [--samples K] [--horizon T]
                                                  our MPPI against pytorch-mppi (the peer extra)
    scp-bench table ...                           experiment table (companion.bench.table)
    scp-bench sweep --set KEY=V1,V2 ...           a grid of settings (companion.bench.sweep)

Numerical thread pools are limited to one thread here, before numpy is first imported, so the
speed numbers are single-thread numbers (threadpoolctl is not a dependency); ``peer`` also
limits torch to one thread.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402


def _table_module():
    """companion.bench.table, written separately; None when it is not installed yet."""
    try:
        return importlib.import_module("companion.bench.table")
    except ModuleNotFoundError as exc:
        if exc.name != "companion.bench.table":
            raise
        return None


def build_parser() -> argparse.ArgumentParser:
    from companion.bench import peer, speed

    parser = argparse.ArgumentParser(prog="scp-bench", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    speed_parser = sub.add_parser("speed", help="median ms per planner step, single thread")
    speed.add_arguments(speed_parser)
    speed_parser.set_defaults(run=speed.main)
    peer_parser = sub.add_parser("peer", help="our MPPI against pytorch-mppi, same problem")
    peer.add_arguments(peer_parser)
    peer_parser.set_defaults(run=peer.main)
    table_parser = sub.add_parser("table", help="experiment table (companion.bench.table)")
    table = _table_module()
    if table is not None:
        table.add_arguments(table_parser)
        table_parser.set_defaults(run=table.main)
        from companion.bench import sweep

        sweep_parser = sub.add_parser("sweep", help="a grid of settings (companion.bench.sweep)")
        sweep.add_arguments(sweep_parser)
        sweep_parser.set_defaults(run=sweep.run)
    else:
        table_parser.set_defaults(run=None)
    return parser


def _exit_on_sigterm(signum: int, _frame: object) -> None:
    """SIGTERM (kill, systemd, a CI timeout) leaves as Ctrl-C does: through the finally
    blocks, so a run's process pool is terminated with it instead of orphaned."""
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    previous = signal.signal(signal.SIGTERM, _exit_on_sigterm)
    try:
        return _main(argv)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if args.run is None:
        print("scp-bench table: companion.bench.table is not available in this checkout yet")
        return 2
    if extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    return int(args.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
