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


def test_csv_log_rows_from_odometry_with_newest_values(tmp_path):
    from companion.flightlog import CSV_COLUMNS, CsvFlightLog, read_flight_csv

    p = tmp_path / "f.csv"
    with CsvFlightLog(p, start_s=100.0, row_interval_s=0.1) as fl:
        fl.write("start", 100.0, config={"a": 1})
        fl.write("goal", 100.0, goal_ned_m=np.array([5.0, 1.0, -1.5]))
        fl.write("state", 100.0, from_state="WAIT_DATA", to_state="FLYING", reason="x")
        fl.write("plan", 100.0, step_s=0.0123, path_ned_m=np.zeros((3, 3)))
        fl.write("scan", 100.0, points_ne_m=np.zeros((1, 2)), min_clearance_m=2.5)
        fl.write("scan", 100.01, points_ne_m=np.zeros((1, 2)), min_clearance_m=1.5)
        fl.write("setpoint", 100.02, vel_ned_m_s=np.array([1.0, 0.0, 0.0]), state="FLYING")
        assert fl.write("odometry", 100.03, pos_ned_m=np.array([0.5, 0.1, -1.5]),
                        vel_ned_m_s=np.array([0.9, 0.0, 0.0]), yaw_rad=0.1)
        assert not fl.write("odometry", 100.05, pos_ned_m=np.array([0.6, 0.1, -1.5]))
        fl.write("state", 100.1, from_state="FLYING", to_state="PILOT", reason="y")
        assert fl.write("odometry", 100.2, pos_ned_m=np.array([0.7, 0.1, -1.5]),
                        vel_ned_m_s=np.zeros(3), yaw_rad=0.1)
        fl.write("summary", 101.0, reached=False)
    header = p.read_text().splitlines()[0]
    assert header == ",".join(CSV_COLUMNS)
    rows = read_flight_csv(p)
    assert len(rows) == 2
    first, second = rows
    assert first["state"] == "FLYING" and first["t"] == pytest.approx(0.03)
    assert [first["north_m"], first["vn_m_s"], first["sp_vn_m_s"]] == [0.5, 0.9, 1.0]
    assert first["planner_ms"] == pytest.approx(12.3) and first["min_clearance_m"] == 1.5
    assert [first["goal_north_m"], first["goal_down_m"]] == [5.0, -1.5]
    # nothing sent, planned or seen since the previous row: empty cells, not stale values
    assert second["state"] == "PILOT" and second["north_m"] == 0.7
    assert all(np.isnan(second[k]) for k in ("sp_vn_m_s", "planner_ms", "min_clearance_m"))


def test_csv_truncated_last_row_skipped_bad_file_is_an_error(tmp_path):
    from companion.flightlog import CsvFlightLog, read_flight_csv

    p = tmp_path / "f.csv"
    with CsvFlightLog(p, start_s=0.0) as fl:
        for i in range(3):
            fl.write("odometry", 0.1 * i, pos_ned_m=np.array([i, 0.0, -1.5]))
    p.write_text(p.read_text() + "0.4,FLYING,3.")
    assert len(read_flight_csv(p)) == 3
    p.write_text(p.read_text() + "\n0.6" + ",1" * 16 + "\n")
    with pytest.raises(ValueError, match="row 4: wrong number of cells"):
        read_flight_csv(p)
    p.write_text(p.read_text().replace("0.4,FLYING,3.\n", "0.4,FLYING,x" + ",1" * 14 + "\n"))
    with pytest.raises(ValueError, match="row 4: could not convert"):
        read_flight_csv(p)
    (tmp_path / "g.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a flight CSV"):
        read_flight_csv(tmp_path / "g.csv")


def test_plot_reads_a_csv_log(tmp_path):
    from companion.flightlog import CsvFlightLog

    p = tmp_path / "f.csv"
    with CsvFlightLog(p, start_s=0.0) as fl:
        fl.write("goal", 0.0, goal_ned_m=[4.0, 1.0, -1.5])
        for i in range(5):
            fl.write("odometry", 0.1 * i, pos_ned_m=[0.5 * i, 0.0, -1.5])
    tr = log_tracks(p)
    assert tr["path_ne"].shape == (5, 2) and tr["scan_ne"].shape == (0, 2)
    np.testing.assert_allclose(tr["goal_ne"], [4.0, 1.0])
    out = plot_flight(p, tmp_path / "p.png")
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_rotation_bounds_the_log(tmp_path):
    p = tmp_path / "flight-x.jsonl"
    with FlightLog(p, 0.0, max_bytes=2000, max_files=3) as fl:
        for i in range(200):
            assert fl.write("odometry", float(i), pos_ned_m=[i, 0.0, -1.5])
        assert fl.rotations > 3
    files = sorted(tmp_path.iterdir())
    assert [f.name for f in files] == ["flight-x.1.jsonl", "flight-x.2.jsonl", "flight-x.jsonl"]
    assert all(f.stat().st_size <= 2000 for f in files)
    # the newest records are in the current file, the ones before in .1, whole lines each
    last = list(read_flight_log(p))
    older = list(read_flight_log(tmp_path / "flight-x.1.jsonl"))
    assert last[-1]["pos_ned_m"][0] == 199 and older[-1]["t"] + 1 == last[0]["t"]


def test_csv_rotation_starts_each_file_with_the_header(tmp_path):
    from companion.flightlog import CsvFlightLog, read_flight_csv

    p = tmp_path / "f.csv"
    with CsvFlightLog(p, 0.0, max_bytes=1500, max_files=2) as fl:
        for i in range(100):
            fl.write("odometry", float(i), pos_ned_m=[i, 0.0, -1.5], vel_ned_m_s=[0, 0, 0])
    assert len(read_flight_csv(p)) > 3 and len(read_flight_csv(tmp_path / "f.1.csv")) > 3


def test_a_full_disk_stops_the_log_not_the_flight(tmp_path, monkeypatch):
    import errno
    import os as os_module

    p = tmp_path / "f.jsonl"
    fl = FlightLog(p, 0.0)
    assert fl.write("state", 0.0, to_state="FLYING")
    real_write = os_module.write

    def full(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os_module, "write", full)
    assert not fl.write("state", 1.0, to_state="BRAKING")
    assert fl.write_errors == 1
    monkeypatch.setattr(os_module, "write", real_write)
    assert not fl.write("state", 2.0, to_state="FLYING")  # stopped for good, no exception
    fl.close()
    assert [r["to_state"] for r in read_flight_log(p)] == ["FLYING"]


def test_sigkill_leaves_every_written_line_whole(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    p = tmp_path / "f.jsonl"
    script = (
        "import sys, time\n"
        "from companion.flightlog import FlightLog\n"
        f"fl = FlightLog({str(p)!r}, 0.0)\n"
        "i = 0\n"
        "while True:\n"
        "    fl.write('scan', float(i), points_ned_m=[[i, j, -1.5] for j in range(300)])\n"
        "    i += 1\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", script])
    deadline = time.monotonic() + 20.0
    while (not p.exists() or p.stat().st_size < 2_000_000) and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    text = p.read_text()
    assert len(text) > 2_000_000 and text.endswith("\n")  # no half-written last record
    assert len(list(read_flight_log(p))) == text.count("\n")
