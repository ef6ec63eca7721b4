"""``scp-sim world``: write a seeded random forest or plantation lattice, or show a world's
summary.

    scp-sim world --random --seed N --out FILE [--density D | --count N]
    scp-sim world --lattice --gap G --seed N --out FILE [--jitter J]
    scp-sim world --show NAME_OR_PATH

sim_bridge.cli wires this in with ``add_world_parser(subparsers)`` and calls ``run_world``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from sim_bridge.physics.forest import (
    ForestParams,
    LatticeParams,
    free_path_exists,
    lattice_forest,
    random_forest,
)
from sim_bridge.physics.world import World, WorldError, load_world, save_world


def add_world_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``world`` sub-command to an argparse subparsers object and return it."""
    p = subparsers.add_parser(
        "world", help="generate a random forest or show a world",
        description="Generate a seeded random forest world (YAML) or summarise a world.",
    )
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--random", action="store_true", help="generate a random forest")
    mode.add_argument("--lattice", action="store_true",
                      help="generate a plantation: staggered rows whose only ways through are "
                           "gaps of at least --gap metres")
    mode.add_argument("--show", metavar="NAME_OR_PATH", help="print a summary of a world")
    p.add_argument("--seed", type=int, help="random seed (required with --random)")
    p.add_argument("--out", metavar="FILE", help="output YAML path (required with --random)")
    size = p.add_mutually_exclusive_group()
    size.add_argument("--density", type=float, metavar="D", help="trunks per 100 m^2")
    size.add_argument("--count", type=int, metavar="N", help="number of trunks")
    p.add_argument("--gap", type=float, metavar="G",
                   help="--lattice: smallest trunk surface-to-surface gap, m (default 1.26)")
    p.add_argument("--jitter", type=float, metavar="J",
                   help="--lattice: how far each trunk strays from the lattice, m (default 0.1)")
    p.add_argument("--name", help="world name (default random_SEED or lattice_gG_sSEED)")
    return p


def run_world(args: argparse.Namespace) -> int:
    """Run ``scp-sim world``; returns the process exit code (0 ok, 2 bad input)."""
    try:
        if args.show:
            print(describe_world(load_world(args.show)))
            return 0
        kind = "--lattice" if args.lattice else "--random"
        if args.seed is None or args.out is None:
            print(f"scp-sim world: {kind} needs --seed N and --out FILE", file=sys.stderr)
            return 2
        if args.lattice:
            if args.density is not None or args.count is not None:
                print("scp-sim world: --density and --count go with --random", file=sys.stderr)
                return 2
            world = lattice_forest(args.seed, LatticeParams(**_given(
                gap_m=args.gap, jitter_m=args.jitter)))
        else:
            if args.gap is not None or args.jitter is not None:
                print("scp-sim world: --gap and --jitter go with --lattice", file=sys.stderr)
                return 2
            world = random_forest(args.seed, ForestParams(**_given(
                density_per_100m2=args.density, count=args.count)))
        if args.name:
            world = World(args.name, world.cylinders, world.start, world.goal)
        path = save_world(world, args.out)
    except (WorldError, ValueError, OSError) as exc:
        print(f"scp-sim world: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    print(describe_world(world))
    return 0


def _given(**values: object) -> dict[str, object]:
    """The keyword arguments that were given on the command line (not None)."""
    return {k: v for k, v in values.items() if v is not None}


def describe_world(world: World) -> str:
    """A few lines: trunk count, extent, start/goal distance and corridor check."""
    cyl = world.cylinders
    dist = float(np.linalg.norm(world.goal[:2] - world.start[:2]))
    lines = [
        f"world {world.name}: {len(cyl)} cylinders",
        f"  start [north, east, alt] m: {world.start.tolist()}",
        f"  goal  [north, east, alt] m: {world.goal.tolist()}  ({dist:.1f} m from start)",
        f"  start/goal clearance to trunks: {float(world.clearance_m(world.start[:2])):.2f} m"
        f" / {float(world.clearance_m(world.goal[:2])):.2f} m",
        f"  straight line start-goal clearance: "
        f"{world.segment_clearance_m(world.start[:2], world.goal[:2]):.2f} m",
        f"  1.6 m corridor start-goal: {'yes' if free_path_exists(world, 0.8) else 'NO'}",
    ]
    if len(cyl):
        lines.insert(1, f"  north {cyl[:, 0].min():.1f}..{cyl[:, 0].max():.1f} m, "
                        f"east {cyl[:, 1].min():.1f}..{cyl[:, 1].max():.1f} m, "
                        f"radius {cyl[:, 2].min():.2f}..{cyl[:, 2].max():.2f} m")
    return "\n".join(lines)
