"""World YAML loading, validation errors, presets and geometry helpers."""

import math

import numpy as np
import pytest

from sim_bridge.physics.forest import free_path_exists, random_forest
from sim_bridge.physics.world import World, WorldError, load_world, save_world

GOOD = """name: t
cylinders:
  - [4.0, 0.5, 0.75]
start: [0.0, 0.0, 1.5]
goal: [18.0, 0.0, 1.5]
"""


def write(tmp_path, text, name="w.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_load_good_file_and_ned_conversion(tmp_path):
    w = load_world(write(tmp_path, GOOD))
    assert w.name == "t"
    assert w.cylinders.shape == (1, 3)
    np.testing.assert_array_equal(w.start_ned_m, [0.0, 0.0, -1.5])
    np.testing.assert_array_equal(w.goal_ned_m, [18.0, 0.0, -1.5])
    assert not w.cylinders.flags.writeable


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (GOOD + "wind: 3\n", "unknown key 'wind'"),
        (GOOD.replace("goal: [18.0, 0.0, 1.5]\n", ""), "missing key 'goal'"),
        (GOOD.replace("[4.0, 0.5, 0.75]", "[4.0, 0.5]"), "cylinders[0]"),
        (GOOD.replace("[4.0, 0.5, 0.75]", "[4.0, 0.5, -0.75]"), "radius_m must be > 0"),
        (GOOD.replace("[4.0, 0.5, 0.75]", "[4.0, .nan, 0.75]"), "finite"),
        (GOOD.replace("[4.0, 0.5, 0.75]", "[4.0, true, 0.75]"), "expected numbers"),
        (GOOD.replace("[4.0, 0.5, 0.75]", "[4.0, '0.5', 0.75]"), "expected numbers"),
        (GOOD.replace("start: [0.0, 0.0, 1.5]", "start: [0.0, 0.0]"), "start"),
        (GOOD.replace("start: [0.0, 0.0, 1.5]", "start: [4.0, 0.6, 1.5]"), "inside a cylinder"),
        (GOOD.replace("name: t", "name: 5"), "name"),
        ("cylinders: [[1, 2\n", "invalid YAML at line"),
        ("- 1\n- 2\n", "expected a mapping"),
        ("", "expected a mapping"),
    ],
)
def test_bad_files_give_world_error_naming_file_and_key(tmp_path, text, needle):
    p = write(tmp_path, text)
    with pytest.raises(WorldError) as exc:
        load_world(p)
    assert needle in str(exc.value)
    assert str(p) in str(exc.value)


def test_missing_file_and_unknown_preset(tmp_path):
    with pytest.raises(WorldError, match="cannot read"):
        load_world(tmp_path / "absent.yaml")
    with pytest.raises(WorldError, match="forest_a"):
        load_world("no_such_forest")


def test_preset_dir_from_environment(tmp_path, monkeypatch):
    write(tmp_path, GOOD.replace("name: t", "name: mine"), "mine.yaml")
    monkeypatch.setenv("SCP_SIM_WORLDS_DIR", str(tmp_path))
    assert load_world("mine").name == "mine"


def test_save_load_round_trip(tmp_path):
    w = random_forest(4)
    p = save_world(w, tmp_path / "rt.yaml")
    back = load_world(p)
    assert back.name == w.name
    np.testing.assert_array_equal(back.cylinders, w.cylinders)
    np.testing.assert_array_equal(back.start, w.start)
    np.testing.assert_array_equal(back.goal, w.goal)


def test_save_empty_world_round_trip(tmp_path):
    w = World("empty", np.zeros((0, 3)), np.array([0, 0, 1.0]), np.array([1e-5, 3, 1.0]))
    back = load_world(save_world(w, tmp_path / "e.yaml"))
    assert back.cylinders.shape == (0, 3)
    assert back.goal[0] == 0.0  # written with 4 decimals, never as an exponent


def test_clearance_and_segment_clearance():
    w = World("c", np.array([[5.0, 0.0, 1.0], [0.0, 10.0, 2.0]]), np.array([0.0, 0.0, 1.0]),
              np.array([9.0, 0.0, 1.0]))
    pts = np.array([[[0.0, 0.0], [5.0, 2.0]], [[5.0, 0.5], [0.0, 7.0]]])  # (2, 2, 2)
    np.testing.assert_allclose(w.clearance_m(pts), [[4.0, 1.0], [-0.5, 1.0]])
    # the segment start -> goal passes through the first trunk's centre
    assert w.segment_clearance_m(w.start[:2], w.goal[:2]) == pytest.approx(-1.0)
    assert w.segment_clearance_m([0.0, 3.0], [9.0, 3.0]) == pytest.approx(2.0)
    empty = World("e", np.zeros((0, 3)), np.array([0, 0, 1.0]), np.array([1, 0, 1.0]))
    assert math.isinf(float(empty.clearance_m(np.zeros(2))))


@pytest.mark.parametrize("name", ["forest_a", "forest_b", "forest_c"])
def test_presets_load_and_have_a_corridor(name):
    w = load_world(name)
    assert w.name == name
    assert np.all(w.cylinders[:, 2] == 0.75)
    assert 15.0 <= np.linalg.norm(w.goal[:2] - w.start[:2]) <= 20.0
    assert w.clearance_m(w.start[:2]) >= 1.5 and w.clearance_m(w.goal[:2]) >= 1.5
    # a 1.6 m corridor (vehicle radius 0.3 + margin, doubled) inside the forest's own box
    box = (w.cylinders[:, 0].min() - 3, w.cylinders[:, 0].max() + 3,
           w.cylinders[:, 1].min(), w.cylinders[:, 1].max())
    assert free_path_exists(w, 0.8, bounds_ne_m=box)


@pytest.mark.parametrize("name", ["forest_b", "forest_c"])
def test_hard_presets_block_the_straight_line(name):
    w = load_world(name)
    assert w.segment_clearance_m(w.start[:2], w.goal[:2]) < 0.0


def test_presets_get_harder():
    counts = [len(load_world(n).cylinders) for n in ("forest_a", "forest_b", "forest_c")]
    assert counts == sorted(counts)
