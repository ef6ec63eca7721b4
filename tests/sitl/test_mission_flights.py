"""Issue 12's "must show" on real firmware: a script acting as the ground station uploads a
three-waypoint mission to PX4 SITL and ArduCopter SITL, the daemon (``mission.source:
autopilot``) flies it through forest_a via ``scp-sim proxy``, and the same script sees the
daemon's STATUSTEXT lines (routed by the firmware from the companion's link to its own).
About 50 s (PX4) and 80 s (ArduCopter, most of it its EKF start) of wall time."""


import pytest

from tests.sitl.harness import MIN_CLEARANCE_M, report_flight
from tests.sitl.mission_flight import fly_mission


@pytest.mark.parametrize("kind", ["px4", "arducopter"])
def test_ground_station_uploads_the_daemon_flies_it(tmp_path, kind):
    m = fly_mission("autopilot", kind, tmp_path)
    f = m.flight
    row = f.row() | {"guid_timeout_s": 1.0 if kind == "arducopter" else None,
                     "world": f"{f.world} (autopilot mission)"}
    report_flight(row, {"projection": m.projection_m, "home": m.home})
    assert f.rc == 0 and f.summary.get("reached"), (row, f.tail())
    assert f.summary["waypoints_reached"] == 3, f.summary
    assert f.ground_truth["collisions"] == 0, row
    assert f.ground_truth["min_clearance_m"] >= MIN_CLEARANCE_M[kind], row
    texts = m.texts
    assert "scp: mission from autopilot: 3 wp" in texts, texts
    assert any(t.startswith("scp: FLYING wp 1/3") for t in texts), texts
    assert any(t.startswith("scp: wp 2/3 reached") for t in texts), texts
    assert any(t.startswith("scp: ARRIVED wp 3/3") for t in texts), texts
    assert not any(t.startswith("scp: new mission") for t in texts), texts  # no false alarm
