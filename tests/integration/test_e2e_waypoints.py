"""End to end: the daemon flies a three-waypoint mission through forest_a on scp-sim, one
waypoint given in lat/lon, while a pymavlink ground station on scp-sim's --gcs port watches
the daemon's STATUSTEXT, NAMED_VALUE_FLOAT and HEARTBEAT (forwarded by the autopilot).

The lat/lon waypoint is made with scp-sim's own projection (sim_bridge.mavlink.geodesy) about
a home set with --home, so the daemon's inverse (companion.mission.geo) is checked against an
independent implementation by where the vehicle really flies (the sim's ground truth).
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
import yaml

from sim_bridge.mavlink.geodesy import ned_to_lat_lon_deg
from tests.integration.test_e2e_flights import REPO, Flight, check_clean_arrival

HOME = (59.3293, 18.0686, 30.0)  # not a SITL default: --home is what places the waypoint
WAYPOINTS_NED = [(4.5, 2.2, -1.5), (11.0, -1.5, -2.0), (18.0, 0.0, -1.5)]  # free of trunks
RADIUS_M = 0.8


class GroundStation:
    """A pymavlink listener on loopback collecting what the companion (compid 196) sends."""

    def __init__(self, port: int) -> None:
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                               source_component=190, dialect="ardupilotmega")
        self.texts: list[tuple[float, int, str]] = []
        self.values: dict[str, list[float]] = {}
        self.statuses: list[int] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.1)
            if m is None or m.get_srcComponent() != 196:
                continue
            kind = m.get_type()
            if kind == "STATUSTEXT":
                self.texts.append((time.monotonic(), m.severity, m.text))
            elif kind == "NAMED_VALUE_FLOAT":
                self.values.setdefault(m.name, []).append(m.value)
            elif kind == "HEARTBEAT":
                self.statuses.append(m.system_status)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.conn.close()


def mission_file(tmp_path) -> tuple[object, list[dict]]:
    lat, lon = ned_to_lat_lon_deg(*WAYPOINTS_NED[1][:2], HOME[0], HOME[1], "aeqd")  # PX4's
    waypoints = [
        {"north_m": WAYPOINTS_NED[0][0], "east_m": WAYPOINTS_NED[0][1], "alt_m": 1.5},
        {"lat_deg": lat, "lon_deg": lon, "alt_m": 2.0},
        list(WAYPOINTS_NED[2]),
    ]
    mission = yaml.safe_load((REPO / "configs" / "sim.yaml").read_text())
    del mission["goal"]
    mission["mission"] = {"acceptance_radius_m": RADIUS_M, "waypoints": waypoints}
    path = tmp_path / "waypoints.yaml"
    path.write_text(yaml.safe_dump(mission, sort_keys=False))
    return path, waypoints


@pytest.mark.slow
def test_px4_flies_three_waypoints_one_in_lat_lon_and_tells_the_ground_station(tmp_path):
    config, _ = mission_file(tmp_path)
    home = ",".join(str(v) for v in HOME)
    f = Flight(tmp_path, "px4", goal=(), config=config, gcs=True,
               sim_args=("--home", home))
    gcs = GroundStation(f.gcs_port)
    try:
        rc = f.wait(200)
    finally:
        gcs.close()
    s = check_clean_arrival(f, rc)
    print("summary", json.dumps(s))
    assert s["waypoints_reached"] == 3 and s["waypoints_total"] == 3

    # in order, by the daemon's log and by the vehicle's true path
    log = f.flight_log()
    wp = [r for r in log if r["kind"] == "waypoint"]
    assert [(r["event"], r["index"]) for r in wp] == [("start", 1), ("next", 2), ("next", 3)]
    placed = next(r for r in log if r["kind"] == "mission")
    assert placed["projection"] == "aeqd"
    assert np.allclose(placed["waypoints_ned_m"][1], WAYPOINTS_NED[1], atol=0.01)
    rec = json.loads(f.record.read_text())
    truth = np.array(rec["trajectory"]["pos_ned_m"])
    closest = []
    for ned in WAYPOINTS_NED:
        d = np.linalg.norm(truth - np.array(ned), axis=1)
        assert d.min() < RADIUS_M + 0.4, (ned, d.min())  # + PX4's estimate drift
        closest.append(int(np.argmin(d)))
    assert closest == sorted(closest)
    assert rec["summary"]["collisions"] == 0
    print(f"truth clearance {rec['summary']['min_clearance_m']:.3f} m, flight "
          f"{s['flight_time_s']:.1f} s, daemon clearance {s['min_clearance_m']:.3f} m")

    # what the ground station saw
    texts = [t for _, _, t in gcs.texts]
    print("statustext", texts)
    assert all(len(t) <= 50 and t.startswith("scp: ") for t in texts)
    assert any(t.startswith("scp: FLYING wp 1/3, ") and t.endswith("m to go (engaged)")
               for t in texts), texts
    reached = [t for t in texts if " reached, " in t]
    assert [t.split()[2] for t in reached] == ["1/3", "2/3"], texts
    assert any(t.startswith("scp: ARRIVED wp 3/3") for t in texts)
    assert {"scp_hz", "scp_clr_m", "scp_wp_m", "scp_wp"} <= set(gcs.values)
    assert set(gcs.values["scp_wp"]) == {1.0, 2.0, 3.0}
    assert max(gcs.values["scp_hz"]) > 3.0
    assert 4 in gcs.statuses  # MAV_STATE_ACTIVE while flying
