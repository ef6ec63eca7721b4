"""Waypoint missions: the mission section, --goal, check-config's errors, the tracker."""

from pathlib import Path

import numpy as np
import pytest

from companion.config.check import check_config_main
from companion.config.mission import load_mission, mission_from_dict, waypoint_from_cli
from companion.errors import ConfigError
from companion.mission.geo import GeoAnchor, unproject_deg
from companion.mission.waypoints import WaypointParams, WaypointTracker

REPO = Path(__file__).resolve().parents[3]
WPS = """mission:
  acceptance_radius_m: 0.8
  waypoints:
    - {north_m: 4, east_m: 2, alt_m: 1.5}
    - {lat_deg: 47.3978, lon_deg: 8.5456, alt_m: 2.0, acceptance_radius_m: 1.5}
    - [18.0, 0.0, -1.5]
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "mission.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def test_waypoints_parse_in_order(tmp_path):
    m = load_mission(write(tmp_path, WPS))
    wps = m.waypoints()
    assert [wp.is_global for wp in wps] == [False, True, False]
    assert wps[0].relative is None and wps[2].relative is False and wps[2].alt_m == 1.5
    assert wps[1].acceptance_radius_m == 1.5 and m.acceptance_radius_m == 0.8
    assert m.to_dict()["mission"]["waypoints"][1]["lat_deg"] == 47.3978


def test_goal_is_the_one_waypoint_mission(tmp_path):
    m = load_mission(write(tmp_path, "goal: {north_m: 5, east_m: 1, alt_m: 2}\n"))
    (wp,) = m.waypoints()
    assert (wp.north_m, wp.east_m, wp.alt_m, wp.relative) == (5.0, 1.0, 2.0, True)
    assert m.acceptance_radius_m == m.supervisor.arrive_radius_m


def test_shipped_example_has_waypoints():
    m = load_mission(REPO / "configs" / "mission_example.yaml")
    assert len(m.waypoints()) >= 3 and any(wp.is_global for wp in m.waypoints())


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("mission: {waypoints: []}\n", "mission.waypoints: empty"),
        ("mission: {waypoints: {north_m: 1}}\n", "mission.waypoints: must be a list"),
        ("mission: {waypoints: [{lat_deg: 91, lon_deg: 8}]}\n",
         "mission.waypoints[0].lat_deg: must be in [-90, 90], got 91"),
        ("mission: {waypoints: [{lat_deg: 47, lon_deg: 181}]}\n",
         "mission.waypoints[0].lon_deg: must be in [-180, 180]"),
        ("mission: {waypoints: [{north_m: 1, east_m: 1}, {lat_deg: 47}]}\n",
         "mission.waypoints[1]: missing lon_deg"),
        ("mission: {waypoints: [{north_m: 1, east_m: 1, lat_deg: 47, lon_deg: 8}]}\n",
         "give north_m/east_m or lat_deg/lon_deg, not both"),
        ("mission: {waypoints: [{alt_m: 2}]}\n", "missing north_m/east_m or lat_deg/lon_deg"),
        ("mission: {waypoints: [{lat_deg: 47, lon_deg: 8, relative: true}]}\n",
         "relative applies to north_m/east_m waypoints only"),
        ("mission: {waypoints: [{north_m: 1, east_m: 1, acceptance_radius_m: 0}]}\n",
         "mission.waypoints[0].acceptance_radius_m: must be in (0, 100]"),
        ("mission: {acceptance_radius_m: -1, waypoints: [[1, 0, -2]]}\n",
         "mission.acceptance_radius_m: must be in (0, 100]"),
        ("mission: {waypoints: [[1, 0]]}\n", "mission.waypoints[0]: a list waypoint"),
        ("mission: {waypoints: [7]}\n", "mission.waypoints[0]: must be {north_m"),
        ("mission: {waypoints: [{north_m: 1, east_m: 0, alt: 2}]}\n",
         "mission.waypoints[0].alt: unknown key (did you mean 'alt_m'?)"),
        ("mission: {waypoint: []}\n", "mission.waypoint: unknown key"),
        ("goal: [1, 0, -2]\nmission: {waypoints: [[1, 0, -2]]}\n",
         "goal: give goal or mission.waypoints, not both"),
        ("supervisor: {limits: {geofence_radius_m: 20}}\n"
         "mission: {waypoints: [[1, 0, -2], {north_m: 15, east_m: 15}]}\n",
         "mission.waypoints[1]: 21.2 m from the start is outside the geofence"),
        ("supervisor: {limits: {alt_max_m: 4}}\nmission: {waypoints: [{north_m: 1, "
         "east_m: 0, alt_m: 6}]}\n", "mission.waypoints[0].alt_m: 6 m is outside"),
        ("supervisor: {on_arrival: fly_away}\n", "one of hold, land, return"),
    ],
)
def test_each_mistake_is_one_clear_error(tmp_path, capsys, text, fragment):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    assert str(info.value).startswith(f"{path}: ") and fragment in str(info.value)
    assert check_config_main(str(path)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err and "Traceback" not in err


def test_check_config_summarises_the_mission(tmp_path, capsys):
    assert check_config_main(str(write(tmp_path, WPS))) == 0
    out = capsys.readouterr().out
    assert "# mission: 3 waypoint(s), 1 in lat/lon" in out and "at the last: hold" in out


def test_repeated_goal_on_the_command_line():
    wps = (waypoint_from_cli("4,2,1.5"), waypoint_from_cli("latlon:47.3978,8.5456,2"))
    m = mission_from_dict({"goal": [1, 0, -2]}).with_overrides(waypoints=wps)
    assert m.goal is None and m.waypoints() == wps and wps[1].is_global
    assert wps[0].relative is False  # --goal is local NED, as it always was
    for bad, fragment in (("latlon:95,8,2", "lat_deg must be in [-90, 90]"),
                          ("latlon:47,8", "latlon:LAT,LON,ALT"), ("1,2", "NORTH,EAST,ALT")):
        with pytest.raises(ConfigError, match=fragment.replace("[", r"\[")):
            waypoint_from_cli(bad)
    with pytest.raises(ConfigError, match=r"command line --goal: mission\.waypoints"):
        mission_from_dict({}).with_overrides(waypoints=(waypoint_from_cli("500,0,2"),))


def test_cli_reports_a_bad_goal_without_a_traceback(capsys):
    from companion.cli.main import main

    rc = main(["run", "--config", str(REPO / "configs" / "sim.yaml"), "--goal", "1,0,1.5",
               "--goal", "latlon:47.39,200,1.5"])
    err = capsys.readouterr().err
    assert rc == 2 and "lon_deg must be in [-180, 180]" in err and "Traceback" not in err


def test_tracker_resolves_advances_and_returns():
    home = GeoAnchor(47.397742, 8.545594, (0.0, 0.0, 0.0), "aeqd")
    lat, lon = unproject_deg(10.0, -2.0, home.lat_deg, home.lon_deg, "aeqd")
    t = WaypointTracker((WaypointParams(north_m=4.0, east_m=2.0, alt_m=1.5),
                         WaypointParams(lat_deg=lat, lon_deg=lon, alt_m=2.0,
                                        acceptance_radius_m=1.2),
                         WaypointParams(north_m=18.0, east_m=0.0, alt_m=1.5, relative=False)),
                        default_radius_m=0.5, return_home=True)
    assert t.total == 4 and not t.ready and t.goal_ned_m is None
    t.set_start(np.array([1.0, 1.0, 0.0]))
    assert t.goal_ned_m.tolist() == [5.0, 3.0, -1.5]
    assert t.waiting_for() == "wp 2 is lat/lon: waiting for HOME_POSITION"
    t.set_anchor(home)
    assert t.ready and t.waiting_for() is None
    placed = t.resolved_ned_m()
    assert placed[1] == pytest.approx([10.0, -2.0, -2.0], abs=1e-6)
    assert placed[3].tolist() == [1.0, 1.0, -1.5]  # above the start, last waypoint's altitude
    assert not t.advance(np.array([5.0, 3.6, -1.5]))  # 0.6 m > 0.5 m
    assert t.advance(np.array([5.0, 3.4, -1.5])) and t.index == 1 and t.radius_m == 1.2
    assert t.advance(np.array([10.0, -0.9, -2.0])) and t.index == 2
    assert t.advance(np.array([18.0, 0.0, -1.5])) and t.is_final and t.is_return_leg
    assert not t.advance(np.array([1.0, 1.0, -1.5]))  # the last one is the supervisor's
    assert t.outside_fence(np.zeros(3), 17.0) == "wp 3 is 18.0 m from home (geofence 17 m)"
    assert t.outside_fence(np.zeros(3), 20.0) is None
    with pytest.raises(ValueError, match="at least one waypoint"):
        WaypointTracker((), 0.5)
