"""Flight record: clearance definition, collision episodes, goal, JSON and CSV output."""

import csv
import json

import numpy as np
import pytest

from sim_bridge.physics.record import FlightRecord
from sim_bridge.physics.world import World

WORLD = World("r", np.array([[5.0, 0.0, 1.0]]), np.array([0.0, 0.0, 1.0]),
              np.array([10.0, 0.0, 1.0]))
V0 = np.zeros(3)


def rec():
    return FlightRecord(WORLD, vehicle_radius_m=0.3, goal_radius_m=0.5)


def test_clearance_is_body_gap_to_trunk_surface():
    r = rec()
    assert r.add_sample(0.0, np.array([0.0, 0.0, -1.0]), V0, 0.0) == pytest.approx(3.7)
    # the return value is the minimum over the segment flown since the last sample ...
    assert r.add_sample(0.1, np.array([0.0, 2.0, -1.0]), V0, 0.0) == pytest.approx(3.7)
    # ... the trajectory keeps the clearance at each sample
    assert r.trajectory()["clearance_m"][1] == pytest.approx(np.hypot(5.0, 2.0) - 1.3)
    r.add_sample(0.2, np.array([4.0, 0.0, -1.0]), V0, 0.0)
    assert r.min_clearance_m == pytest.approx(-0.3)
    assert len(r.collisions) == 1


def test_collision_counted_once_per_contact_episode():
    r = rec()
    for t, north in enumerate([3.0, 3.75, 3.8, 3.0, 2.9, 3.75, 2.0]):
        r.add_sample(float(t), np.array([north, 0.0, -1.0]), V0, 0.0)
    assert len(r.collisions) == 2
    assert r.collisions[0]["time_s"] == 1.0
    assert r.min_clearance_m == pytest.approx(-0.1)
    assert [e.kind for e in r.events].count("collision") == 2


def test_passing_through_a_trunk_between_samples_is_a_collision():
    r = rec()
    r.add_sample(0.0, np.array([2.0, 0.0, -1.0]), V0, 0.0)
    r.add_sample(1.0, np.array([8.0, 0.0, -1.0]), V0, 0.0)  # both ends clear
    assert len(r.collisions) == 1
    assert r.min_clearance_m == pytest.approx(-1.3)


def test_goal_summary_and_outputs(tmp_path):
    r = rec()
    pts = [[0.0, 3.0], [5.0, 3.0], [10.0, 3.0], [10.0, 0.2]]
    for t, (n, e) in enumerate(pts):
        r.add_sample(float(t), np.array([n, e, -1.0]), np.array([1.0, 0.0, 0.0]), 0.1)
    r.add_event(3.5, "note", "hello")
    s = r.summary()
    assert s["reached_goal"] and s["goal_time_s"] == 3.0
    assert s["path_length_m"] == pytest.approx(12.8)
    assert s["duration_s"] == 3.0
    assert s["min_clearance_m"] == pytest.approx(3.0 - 1.3)
    assert s["collisions"] == 0
    data = json.loads(r.to_json(tmp_path / "f.json").read_text())
    assert data["summary"] == s
    assert data["world"]["name"] == "r"
    assert len(data["trajectory"]["pos_ned_m"]) == 4
    assert data["events"][-1] == {"time_s": 3.5, "kind": "note", "text": "hello"}
    with (r.to_csv(tmp_path / "f.csv")).open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    assert float(rows[1]["north_m"]) == 5.0 and float(rows[1]["clearance_m"]) == pytest.approx(1.7)


def test_empty_world_json_is_strict(tmp_path):
    w = World("e", np.zeros((0, 3)), np.array([0.0, 0.0, 1.0]), np.array([5.0, 0.0, 1.0]))
    r = FlightRecord(w, 0.3, 0.5)
    r.add_sample(0.0, np.array([0.0, 0.0, -1.0]), V0, 0.0)
    text = r.to_json(tmp_path / "e.json").read_text()
    assert json.loads(text)["summary"]["min_clearance_m"] is None
    assert "Infinity" not in text


def test_bad_args():
    with pytest.raises(ValueError, match="vehicle_radius_m"):
        FlightRecord(WORLD, 0.0, 0.5)
    with pytest.raises(ValueError, match="pos and vel"):
        rec().add_sample(0.0, np.zeros(2), V0, 0.0)
