"""End to end on scp-sim: the daemon starts with ``mission.source: autopilot`` and an empty
autopilot mission, waits, a pymavlink ground station on --gcs uploads three waypoints (as
QGroundControl would), the daemon downloads and flies them through forest_a, and the ground
station sees the STATUSTEXT lines. The same flow as tests/sitl/test_mission_flights.py on
the real firmware."""

from __future__ import annotations

import json
import threading

import pytest
import yaml
from pymavlink import mavutil

from sim_bridge.sitl import mission_client
from tests.integration.test_e2e_flights import REPO, Flight, check_clean_arrival

POINTS = [(4.5, 2.2, 1.5), (11.0, -1.5, 2.0), (18.0, 0.0, 1.5)]  # north, east, alt above home
HOMES = {"px4": (47.397742, 8.545594, "aeqd"), "ardupilot": (-35.363261, 149.165230,
                                                             "equirect")}


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_ground_station_uploads_and_the_daemon_flies_it(tmp_path, autopilot):
    config = yaml.safe_load((REPO / "configs" / "sim.yaml").read_text())
    del config["goal"]
    config["mission"] = {"source": "autopilot", "acceptance_radius_m": 0.8}
    path = tmp_path / "autopilot.yaml"
    path.write_text(yaml.safe_dump(config))
    f = Flight(tmp_path, autopilot, goal=(), config=path, gcs=True)
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{f.gcs_port}", source_system=255,
                                     source_component=190, dialect="ardupilotmega")
    texts: list[str] = []
    stop = threading.Event()
    listener: threading.Thread | None = None
    try:
        assert gcs.wait_heartbeat(timeout=20) is not None
        lat0, lon0, projection = HOMES[autopilot]
        items = mission_client.waypoint_items(POINTS, lat0, lon0, projection,
                                              home_item=autopilot == "ardupilot")
        up = mission_client.upload(gcs, 1, 1, items)
        assert up.result == 0, up

        def listen() -> None:
            while not stop.is_set():
                m = gcs.recv_match(type="STATUSTEXT", blocking=True, timeout=0.1)
                if m is not None and m.get_srcComponent() == 196:
                    texts.append(m.text)

        listener = threading.Thread(target=listen, daemon=True)
        listener.start()
        rc = f.wait(200)
    finally:
        stop.set()
        if listener is not None:
            listener.join(2.0)
        gcs.close()
    s = check_clean_arrival(f, rc)
    print("summary", json.dumps(s), "statustext", texts)
    assert s["waypoints_reached"] == 3 and s["waypoints_total"] == 3
    assert "scp: mission from autopilot: 3 wp" in texts, texts
    assert any(t.startswith("scp: ARRIVED wp 3/3") for t in texts), texts
