"""Random forests: determinism, constraints, guaranteed corridor; path check; scp-sim world."""

import argparse

import numpy as np
import pytest

from sim_bridge.physics.forest import (
    ForestParams,
    free_path_exists,
    lattice_forest,
    random_forest,
)
from sim_bridge.physics.world import World, WorldError, load_world
from sim_bridge.world_cli import add_world_parser, run_world


def test_same_seed_same_world_other_seed_other_world():
    a, b, c = random_forest(7), random_forest(7), random_forest(8)
    np.testing.assert_array_equal(a.cylinders, b.cylinders)
    assert a.cylinders.shape != c.cylinders.shape or not np.array_equal(a.cylinders, c.cylinders)


@pytest.mark.parametrize("seed", range(12))
def test_constraints_and_corridor(seed):
    p = ForestParams(density_per_100m2=10.0)
    w = random_forest(seed, p)
    assert len(w.cylinders) == p.tree_count == round(10.0 * 22 * 16 / 100)
    n0, n1, e0, e1 = p.area_ne_m
    assert np.all((w.cylinders[:, 0] >= n0) & (w.cylinders[:, 0] <= n1))
    assert np.all((w.cylinders[:, 1] >= e0) & (w.cylinders[:, 1] <= e1))
    assert w.clearance_m(w.start[:2]) >= 1.5 and w.clearance_m(w.goal[:2]) >= 1.5
    c = w.cylinders[:, :2]
    gaps = np.linalg.norm(c[:, None] - c[None], axis=-1) - 1.5 + np.eye(len(c)) * 99
    assert gaps.min() >= p.min_gap_m - 1e-9
    assert free_path_exists(w, 0.8)


def test_count_overrides_and_keyword_overrides():
    assert len(random_forest(1, count=5).cylinders) == 5
    assert len(random_forest(1, ForestParams(count=0)).cylinders) == 0
    with pytest.raises(ValueError, match="unknown ForestParams"):
        random_forest(1, densty=3)


def test_impossible_density_is_a_clear_error():
    with pytest.raises(WorldError, match="lower the density"):
        random_forest(1, density_per_100m2=40.0, max_attempts=3)


def test_path_check_sees_a_wall_and_a_gap():
    wall = [[5.0, e, 0.75] for e in np.arange(-6.0, 6.01, 1.4)]
    blocked = World("wall", np.array(wall), np.array([0.0, 0.0, 1.5]), np.array([10.0, 0, 1.5]))
    box = (-1.0, 11.0, -6.0, 6.0)
    assert not free_path_exists(blocked, 0.5, bounds_ne_m=box)
    assert free_path_exists(blocked, 0.5)  # around the end of the wall
    # open a gap of 2.0 m between surfaces: a 1.6 m corridor passes, a 2.4 m one does not
    gap = [c for c in wall if abs(c[1]) > 2.0] + [[5.0, -1.75, 0.75], [5.0, 1.75, 0.75]]
    w = World("gap", np.array(gap), np.array([0.0, 0.0, 1.5]), np.array([10.0, 0.0, 1.5]))
    assert free_path_exists(w, 0.8, bounds_ne_m=box)
    assert not free_path_exists(w, 1.2, bounds_ne_m=box)


def parse(argv):
    p = argparse.ArgumentParser()
    add_world_parser(p.add_subparsers(dest="command"))
    return p.parse_args(argv)


def test_cli_random_writes_a_loadable_world(tmp_path, capsys):
    out = tmp_path / "r.yaml"
    assert run_world(parse(["world", "--random", "--seed", "5", "--out", str(out),
                            "--density", "6"])) == 0
    w = load_world(out)
    np.testing.assert_array_equal(w.cylinders, random_forest(5, density_per_100m2=6.0).cylinders)
    assert "corridor start-goal: yes" in capsys.readouterr().out


def test_cli_show_and_errors(tmp_path, capsys):
    assert run_world(parse(["world", "--show", "forest_b"])) == 0
    assert "world forest_b: 23 cylinders" in capsys.readouterr().out
    assert run_world(parse(["world", "--show", "nowhere"])) == 2
    assert run_world(parse(["world", "--random", "--seed", "1"])) == 2
    assert run_world(parse(["world", "--random", "--seed", "1", "--out",
                            str(tmp_path / "x.yaml"), "--density", "-1"])) == 2
    err = capsys.readouterr().err
    assert "no such world" in err and "--out FILE" in err and "density_per_100m2" in err


# ------------------------------------------------------------------------- lattice forests
LATTICE_BAND = (-2.0, 20.0, -11.0, 11.0)  # start to goal, inside the rows' east extent


def _min_surface_gap(world) -> float:
    c = world.cylinders
    gap = np.hypot(c[:, None, 0] - c[None, :, 0], c[:, None, 1] - c[None, :, 1])
    gap -= c[:, None, 2] + c[None, :, 2]
    np.fill_diagonal(gap, np.inf)
    return float(gap.min())


@pytest.mark.parametrize("gap_m", [1.2, 1.5, 1.8])
@pytest.mark.parametrize("seed", range(3))
def test_lattice_gaps_are_the_only_ways_through(gap_m, seed):
    world = lattice_forest(seed, gap_m=gap_m)
    assert world.name == f"lattice_g{gap_m:g}_s{seed}"
    assert gap_m <= _min_surface_gap(world) <= gap_m + 0.2  # jitter 0.1: within 2 x 0.1
    assert world.clearance_m(world.start[:2]) > 1.5 and world.clearance_m(world.goal[:2]) > 1.5
    # a corridor a little narrower than the gap crosses the rows, a wider one does not
    assert free_path_exists(world, gap_m / 2 - 0.03, bounds_ne_m=LATTICE_BAND)
    assert not free_path_exists(world, gap_m / 2 + 0.15, bounds_ne_m=LATTICE_BAND)


def test_lattice_is_seeded():
    a, b = lattice_forest(4, gap_m=1.3), lattice_forest(4, gap_m=1.3)
    np.testing.assert_array_equal(a.cylinders, b.cylinders)
    assert not np.array_equal(a.cylinders[:10], lattice_forest(5, gap_m=1.3).cylinders[:10])


@pytest.mark.parametrize("bad", [{"gap_m": 0.0}, {"gap_m": float("nan")}, {"jitter_m": -0.1},
                                 {"rows_north_m": (10.0, 5.0)}, {"spacing": 2.0}])
def test_lattice_rejects_bad_parameters(bad):
    with pytest.raises(ValueError):
        lattice_forest(0, **bad)


def test_cli_lattice_writes_a_loadable_world_and_refuses_mixed_flags(tmp_path, capsys):
    out = tmp_path / "l.yaml"
    assert run_world(parse(["world", "--lattice", "--gap", "1.2", "--seed", "2",
                            "--out", str(out)])) == 0
    w = load_world(out)
    assert w.name == "lattice_g1.2_s2"
    np.testing.assert_array_equal(w.cylinders, lattice_forest(2, gap_m=1.2).cylinders)
    capsys.readouterr()
    x = str(tmp_path / "x.yaml")
    assert run_world(parse(["world", "--lattice", "--gap", "-1", "--seed", "0", "--out", x])) == 2
    assert run_world(parse(["world", "--lattice", "--count", "9", "--seed", "0", "--out", x])) == 2
    assert run_world(parse(["world", "--random", "--gap", "1", "--seed", "0", "--out", x])) == 2
    assert run_world(parse(["world", "--lattice", "--gap", "1.2"])) == 2
    err = capsys.readouterr().err
    assert "gap_m must be finite and > 0" in err and "go with --random" in err
    assert "go with --lattice" in err and "--lattice needs --seed N and --out FILE" in err
