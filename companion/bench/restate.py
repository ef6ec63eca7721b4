"""Re-state a finished `scp-bench table` run with intervals and paired tests, from its flights.

    python -m companion.bench.restate docs/table1/results.json [--reference NAME] [--out FILE]

Reads the per-flight rows and settings of a ``results.json`` (older runs included) and prints
the tables of :func:`companion.bench.table.format_table`: per world and over all worlds, SR
with its Wilson interval, FT / AS / clearance / jerk with t intervals and each row against the
reference (default: the run's first method) by exact McNemar. Nothing is flown again; labels
come from configs/bench/methods*.yaml when a method of that name is there.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from companion.bench import table
from companion.bench.episode import Method


def known_labels() -> dict[str, str]:
    """Method name -> label from every methods file shipped in configs/bench."""
    labels: dict[str, str] = {}
    for path in sorted(table.DEFAULT_METHODS_FILE.parent.glob("methods*.yaml")):
        for name, method in table.load_methods(path).items():
            labels.setdefault(name, method.label)
    return labels


def restate(path: Path, reference: str | None = None) -> str:
    """The markdown tables of one run's ``results.json``."""
    doc = json.loads(Path(path).read_text())
    flights = [f for f in doc["flights"] if f.get("min_clearance_m") is not None]
    worlds = list(doc["settings"]["worlds"])
    names = list(doc["settings"]["methods"])
    if reference is not None and reference not in names:
        raise ValueError(f"--reference {reference!r} is not a method of {path}")
    labels = known_labels()
    methods = {n: Method(n, labels.get(n, n), {}) for n in names}
    summary = table.summarize(flights, worlds, names, reference)
    return table.format_table(summary, methods, worlds)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m companion.bench.restate",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("results", type=Path, help="results.json of a scp-bench table run")
    parser.add_argument("--reference", default=None, metavar="NAME")
    parser.add_argument("--out", type=Path, default=None, help="also write the tables here")
    args = parser.parse_args(argv)
    try:
        text = restate(args.results, args.reference)
    except (OSError, ValueError, KeyError) as exc:
        print(f"restate: {args.results}: {exc}", file=sys.stderr)
        return 2
    if args.out is not None:
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
