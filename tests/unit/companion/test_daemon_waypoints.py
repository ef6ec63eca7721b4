"""The daemon flies a waypoint mission on FakeLink: lat/lon placed from HOME_POSITION,
waypoints advanced in order, and what the ground station is told (STATUSTEXT within 50
characters, NAMED_VALUE_FLOAT, our HEARTBEAT's MAV_STATE)."""

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion import gcs
from companion.autopilot import make_autopilot
from companion.config.mission import ControlParams, RateParams
from companion.daemon import Daemon, DaemonParams
from companion.flightlog import FlightLog, read_flight_log
from companion.link import events as ev
from companion.mission.geo import unproject_deg
from companion.mission.waypoints import WaypointParams, WaypointTracker
from companion.perception import Perception
from companion.planner import PlannerConfig, make_planner
from companion.plot import log_tracks
from companion.supervisor import State, Supervisor, SupervisorParams
from tests.unit.companion.test_daemon import Rig

HOME = (47.397742, 8.545594)


def mission_rig(tmp_path, waypoints, home=True, **sup):
    rig = Rig()
    cfg = PlannerConfig(kind="scp").with_changes(
        mppi={"num_samples": 30}, dynamics={"horizon_steps": 60, "dt_s": 0.05})
    params = SupervisorParams(**sup)
    rig.log_path = tmp_path / "flight.jsonl"
    rig.daemon = Daemon(
        rig.link, lambda kind: make_autopilot(rig.link, kind, clock=rig.clock),
        make_planner(cfg, np.random.default_rng(3)), Perception(), Supervisor(params), None,
        DaemonParams(rates=RateParams(gcs_hz=2.0), control=ControlParams(),
                     planner_thread=False),
        flightlog=FlightLog(rig.log_path, 100.0), clock=rig.clock,
        mission=WaypointTracker(waypoints, params.arrive_radius_m,
                                return_home=params.on_arrival == "return"))
    if home:
        rig.link.inject(ev.HomePosition(rig.clock.t, 488.0, np.zeros(3), *HOME))
    return rig


def test_flies_waypoints_in_order_and_tells_the_ground_station(tmp_path):
    lat, lon = unproject_deg(6.0, -2.0, *HOME, "aeqd")  # PX4's projection
    rig = mission_rig(tmp_path, (
        WaypointParams(north_m=3.0, east_m=-2.0, alt_m=1.5, relative=False,
                       acceptance_radius_m=1.0),
        WaypointParams(lat_deg=lat, lon_deg=lon, alt_m=1.5, acceptance_radius_m=1.0),
        WaypointParams(north_m=8.0, east_m=0.0, alt_m=1.5, relative=False)))
    statuses = []
    for _ in range(int(60 / 0.05)):
        d = rig.step()
        statuses.append(rig.link.system_status)
        if d.done:
            break
    assert d.state is State.ARRIVED and d.exit_reason == "reached"
    assert rig.daemon.mission.resolved_ned_m()[1] == pytest.approx(
        [6.0, -2.0, -1.5], abs=1e-6)
    s = rig.daemon.summary("reached")
    assert s["waypoints_reached"] == 3 and s["waypoints_total"] == 3
    rig.daemon.flightlog.close()
    wps = [r for r in read_flight_log(rig.log_path) if r["kind"] == "waypoint"]
    assert [(r["event"], r["index"]) for r in wps] == [("start", 1), ("next", 2), ("next", 3)]
    tracks = log_tracks(rig.log_path)  # what `scp-companion plot` draws
    assert np.allclose(tracks["waypoints_ne"], [[3.0, -2.0], [6.0, -2.0], [8.0, 0.0]])
    assert tracks["goal_ne"].tolist() == [8.0, 0.0]
    texts = [m.fields["text"] for m in rig.link.sent if m.kind == "statustext"]
    assert all(len(t) <= 50 and t.startswith("scp: ") for t in texts)
    assert any(t.startswith("scp: FLYING wp 1/3, ") and "m to go" in t for t in texts), texts
    assert "scp: wp 1/3 reached" in " ".join(texts) and any("wp 2/3 reached" in t for t in texts)
    assert any(t.startswith("scp: ARRIVED wp 3/3") for t in texts)
    values = [m.fields for m in rig.link.sent if m.kind == "named_value_float"]
    names = {v["name"] for v in values}
    assert names == {"scp_hz", "scp_clr_m", "scp_wp_m", "scp_wp"}
    assert all(len(n) <= 10 for n in names)
    assert {v["value"] for v in values if v["name"] == "scp_wp"} == {1.0, 2.0, 3.0}
    # 2 Hz over the flight, not one per tick
    times = [m.time_s for m in rig.link.sent if m.kind == "named_value_float"
             and m.fields["name"] == "scp_hz"]
    assert min(np.diff(times)) >= 0.45 and max(np.diff(times)) <= 0.55
    assert gcs.MAV_STATE_ACTIVE in statuses and statuses[-1] == gcs.MAV_STATE_STANDBY


def test_waits_for_home_before_engaging_and_says_why(tmp_path):
    lat, lon = unproject_deg(5.0, 0.0, *HOME, "aeqd")
    rig = mission_rig(tmp_path, (WaypointParams(lat_deg=lat, lon_deg=lon, alt_m=1.5),),
                      home=False)
    for _ in range(40):
        d = rig.step()
    assert d.state is State.WAIT_DATA and not rig.link.velocities()
    texts = [m.fields for m in rig.link.sent if m.kind == "statustext"]
    assert {"text": "scp: wp 1 is lat/lon: waiting for HOME_POSITION",
            "severity": gcs.MAV_SEVERITY_NOTICE} in texts
    rig.link.inject(ev.HomePosition(rig.clock.t, 488.0, np.zeros(3), *HOME))
    d = rig.run_until(lambda d: d.state is State.FLYING, max_s=2.0)
    assert rig.daemon.goal_ned_m[:2] == pytest.approx([5.0, 0.0], abs=1e-6)


def test_a_lat_lon_waypoint_beyond_the_geofence_is_refused(tmp_path):
    from companion.supervisor import LimitParams

    lat, lon = unproject_deg(150.0, 0.0, *HOME, "aeqd")
    rig = mission_rig(tmp_path, (WaypointParams(lat_deg=lat, lon_deg=lon, alt_m=1.5),),
                      limits=LimitParams(geofence_radius_m=100.0))
    d = rig.run_until(lambda d: d.done, max_s=2.0)
    assert d.state is State.FAILED and d.exit_reason == "mission_rejected"
    assert rig.daemon.summary("mission_rejected")["exit_code"] == 2
    texts = [m.fields["text"] for m in rig.link.sent if m.kind == "statustext"]
    assert "scp: wp 1 is 150.0 m from home (geofence 100 m)" in texts
    assert not rig.link.velocities()


def test_return_flies_back_to_the_start_and_lands(tmp_path):
    rig = mission_rig(tmp_path, (WaypointParams(north_m=4.0, east_m=-1.5, alt_m=1.5),),
                      on_arrival="return")
    d = rig.run_until(lambda d: d.done, max_s=40.0)
    assert d.exit_reason == "reached" and rig.daemon.mission.is_return_leg
    assert np.hypot(*rig.pos[:2]) < 0.5  # the start was (0, 0)
    texts = [m.fields["text"] for m in rig.link.sent if m.kind == "statustext"]
    assert any(t.startswith("scp: wp 1/2 reached, home: ") for t in texts), texts
    rig.daemon.shutdown("reached", release_wait_s=0.0)
    land = rig.link.commands()[-1].fields
    assert land["command"] == mavlink.MAV_CMD_DO_SET_MODE and land["params"][1:3] == (4, 6)


def test_state_text_fits_statustext_and_constants_match_mavlink():
    long = gcs.state_text(State.HOLDING, (12, 15), 1234.5, "planner_exception_very_long")
    assert len(long) <= 50 and long == "scp: HOLDING wp 12/15, 1234.5 m to go"
    assert gcs.state_text(State.GUARD, (2, 5), 3.25, "clearance") == \
        "scp: GUARD wp 2/5, 3.2 m to go (clearance)"
    assert gcs.system_status(State.GUARD) == gcs.MAV_STATE_CRITICAL
    assert gcs.system_status(State.WAIT_DATA) == gcs.MAV_STATE_STANDBY
    assert gcs.system_status(State.FLYING) == gcs.MAV_STATE_ACTIVE
    assert (gcs.MAV_STATE_STANDBY, gcs.MAV_STATE_ACTIVE, gcs.MAV_STATE_CRITICAL) == (
        mavlink.MAV_STATE_STANDBY, mavlink.MAV_STATE_ACTIVE, mavlink.MAV_STATE_CRITICAL)
    assert (gcs.MAV_SEVERITY_CRITICAL, gcs.MAV_SEVERITY_WARNING, gcs.MAV_SEVERITY_NOTICE,
            gcs.MAV_SEVERITY_INFO) == (mavlink.MAV_SEVERITY_CRITICAL,
                                       mavlink.MAV_SEVERITY_WARNING,
                                       mavlink.MAV_SEVERITY_NOTICE, mavlink.MAV_SEVERITY_INFO)
