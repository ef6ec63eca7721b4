"""Flight log writer/reader and the plot drawn from it."""

import json

import numpy as np
import pytest

from companion.flightlog import FlightLog, read_flight_log
from companion.plot import load_cylinders, log_tracks, plot_flight


def write_log(path):
    with FlightLog(path, start_s=100.0, throttle_s={"scan": 0.5}) as fl:
        fl.write("goal", 100.0, goal_ned_m=np.array([5.0, 1.0, -1.5]))
        for i in range(10):
            t = 100.0 + 0.1 * i
            fl.write("odometry", t, pos_ned_m=np.array([0.5 * i, 0.1 * i, -1.5]))
            fl.write("scan", t, points_ne_m=np.array([[3.0, 0.5 + i * 0.01]]))
        fl.write("summary", 101.0, min_clearance_m=float("inf"), reached=True)
        return fl.dropped


def test_roundtrip_throttle_and_non_finite(tmp_path):
    p = tmp_path / "f.jsonl"
    dropped = write_log(p)
    recs = list(read_flight_log(p))
    kinds = [r["kind"] for r in recs]
    assert kinds.count("odometry") == 10
    assert kinds.count("scan") == 2 and dropped == {"scan": 8}
    assert recs[0]["t"] == 0.0 and recs[-1]["min_clearance_m"] is None
    assert recs[1]["pos_ned_m"] == [0.0, 0.0, -1.5]


def test_truncated_last_line_is_skipped_corrupt_middle_is_an_error(tmp_path):
    p = tmp_path / "f.jsonl"
    write_log(p)
    text = p.read_text()
    p.write_text(text + '{"t": 1, "ki')
    assert len(list(read_flight_log(p))) == len(text.splitlines())
    p.write_text('{"t": 0, "kind": "start"}\nnot json\n{"t": 1, "kind": "x"}\n')
    with pytest.raises(ValueError, match=r"f.jsonl:2"):
        list(read_flight_log(p))


def test_tracks_and_plot(tmp_path):
    p = tmp_path / "f.jsonl"
    write_log(p)
    tr = log_tracks(p)
    assert tr["path_ne"].shape == (10, 2) and tr["scan_ne"].shape == (2, 2)
    np.testing.assert_allclose(tr["goal_ne"], [5.0, 1.0])
    world = tmp_path / "w.yaml"
    world.write_text(json.dumps({"name": "w", "cylinders": [[3.0, 0.8, 0.3]],
                                 "start": [0, 0, 1.5], "goal": [5, 1, 1.5]}))
    out = plot_flight(p, tmp_path / "out" / "f.png", world)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_world_file(tmp_path):
    w = tmp_path / "w.yaml"
    w.write_text("name: x\n")
    with pytest.raises(ValueError, match="cylinders"):
        load_cylinders(w)
    with pytest.raises(ValueError, match="cannot read"):
        load_cylinders(tmp_path / "missing.yaml")
