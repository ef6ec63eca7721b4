"""Mission YAML loading: every mistake is one ConfigError naming the file and the key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from companion.config.check import check_config_main
from companion.config.mission import GoalConfig, load_mission, mission_from_dict
from companion.config.table import parameter_table
from companion.errors import ConfigError

REPO = Path(__file__).resolve().parents[3]


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "mission.yaml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("name", ["sim.yaml", "mission_example.yaml", "sim_waypoints.yaml"])
def test_shipped_configs_load(name):
    mission = load_mission(REPO / "configs" / name)
    assert mission.waypoints()
    assert mission.source.endswith(name)


def test_sim_config_flies_by_itself_on_loopback():
    mission = load_mission(REPO / "configs" / "sim.yaml")
    assert mission.connection.url.startswith("udpin:127.0.0.1:")
    assert mission.supervisor.auto_arm_takeoff
    assert mission.goal.resolve_ned_m(np.zeros(3)).tolist() == [18.0, 0.0, -1.5]


def test_defaults_when_sections_missing(tmp_path):
    mission = load_mission(write(tmp_path, "goal: [10, 0, -2]\n"))
    assert mission.connection.our_compid == 196
    assert mission.rates.setpoint_hz == 20.0
    assert mission.goal == GoalConfig(north_m=10.0, east_m=0.0, alt_m=2.0, relative=False)


def test_relative_goal_resolves_from_start(tmp_path):
    mission = load_mission(write(tmp_path, "goal: {north_m: 5, east_m: -1, alt_m: 3}\n"))
    assert mission.goal.relative
    ned = mission.goal.resolve_ned_m(np.array([2.0, 2.0, -1.0]))
    assert ned.tolist() == [7.0, 1.0, -3.0]


@pytest.mark.parametrize(
    "text, key, fragment",
    [
        ("connection: {urll: 'udpin:127.0.0.1:1'}\n", "connection.urll", "did you mean 'url'"),
        ("speeds: {}\n", "speeds", "unknown section"),
        ("supervisor: {limits: {alt_maxx_m: 3}}\n", "supervisor.limits.alt_maxx_m",
         "unknown key"),
        ("connection: {our_compid: abc}\n", "connection.our_compid", "must be int"),
        ("rates: {setpoint_hz: yes}\n", "rates.setpoint_hz", "must be float"),
        ("supervisor: {auto_arm_takeoff: 1}\n", "supervisor.auto_arm_takeoff",
         "must be true or false"),
        ("connection: {heartbeat_hz: 50}\n", "connection.heartbeat_hz", "must be in [0.2, 10]"),
        ("rates: {setpoint_hz: 1}\n", "rates.setpoint_hz", "must be in [5, 100]"),
        ("logging: {format: xml}\n", "logging.format", "one of jsonl, csv"),
        ("autopilot: {ardupilot_hold_mode: RTL}\n", "autopilot.ardupilot_hold_mode",
         "one of LOITER, BRAKE, POSHOLD"),
        ("connection: {url: 'bogus'}\n", "connection.url", "must be udpin:"),
        ("supervisor: {on_arrival: crash}\n", "supervisor.on_arrival", "one of hold, land"),
        ("supervisor: {limits: {speed_max_m_s: 0}}\n", "supervisor.limits.speed_max_m_s",
         "must be in (0, 20]"),
        ("supervisor: {scan_timeout_s: .nan}\n", "supervisor.scan_timeout_s",
         "must be in (0, 10]"),
        ("supervisor: {limits: {alt_min_m: 20}}\n", "supervisor.limits.alt_min_m",
         "below alt_max_m"),
        ("goal: [1, 2]\n", "goal", "[north_m, east_m, down_m]"),
        ("goal: {north_m: 1, alt: 2}\n", "goal.alt", "did you mean 'alt_m'"),
        ("goal: {north_m: 1, east_m: 0, alt_m: -4}\n", "goal.alt_m", "must be in [0, 500]"),
        ("planner: {kind: astar}\n", "planner.kind", "mppi"),
        ("planner: {mppi: {num_sample: 5}}\n", "planner.mppi.num_sample", "unknown key"),
        ("- just\n- a list\n", "", "top level must be a mapping"),
        ("perception: {memory_seconds: 3}\n", "perception.memory_seconds", "unknown key"),
        ("perception: {memory_s: 0}\n", "perception.memory_s", "must be in (0, 600]"),
        ("perception: {max_points: 2.5}\n", "perception.max_points", "must be int"),
        ("control: {guard_window_s: 0}\n", "control.guard_window_s", "must be in (0, 2]"),
        ("control: {yaw_rate_max_rad_s: 9}\n", "control.yaw_rate_max_rad_s",
         "must be in (0, 3]"),
        ("control: {face_travel: 1}\n", "control.face_travel", "must be true or false"),
        ("logging: {scan_interval_s: -1}\n", "logging.scan_interval_s", "must be in [0, 60]"),
    ],
)
def test_one_clear_error_naming_file_and_key(tmp_path, text, key, fragment):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    assert key in message, message
    assert fragment in message, message
    assert "\n" not in message


def test_perception_and_control_sections_reach_the_daemon(tmp_path):
    from companion.cli.wiring import build_run

    path = write(tmp_path, f"""
goal: [10, 0, -2]
perception: {{memory_s: 2.5, shadow_depth_m: 0.0, grid_half_size_m: 12.0}}
control: {{face_travel: true, guard_window_s: 0.5, scan_assembly_window_s: 0.05,
          release_wait_s: 1.0}}
logging: {{dir: {str(tmp_path / "logs")!r}, scan_interval_s: 0.0}}
""")
    mission = load_mission(path)
    assert mission.perception.memory_s == 2.5 and mission.perception.max_points == 20000
    assert mission.control.face_travel and mission.control.yaw_gain_1_s == 1.5
    assert mission.to_dict()["control"]["guard_window_s"] == 0.5
    run = build_run(str(path))
    try:
        daemon = run.daemon
        assert daemon.perception.params == mission.perception
        assert daemon.params.control == mission.control
        assert daemon.params.rates == mission.rates
        assert run.flightlog is not None and run.flightlog.path.parent == tmp_path / "logs"
        assert run.flightlog.write("scan", 1.0) and run.flightlog.write("scan", 1.01)
        assert run.flightlog.write("odometry", 1.0) and not run.flightlog.write("odometry", 1.01)
    finally:
        run.flightlog.close()
        run.link.close()


def test_broken_yaml_names_line(tmp_path):
    path = write(tmp_path, "connection:\n  url: [unclosed\n")
    with pytest.raises(ConfigError, match=r"mission\.yaml: broken YAML at line \d+"):
        load_mission(path)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match=r"nope\.yaml: no such file"):
        load_mission(tmp_path / "nope.yaml")


def test_cli_goal_and_overrides():
    goal = GoalConfig.from_cli("18,0,1.5")
    assert goal.resolve_ned_m(np.zeros(3)).tolist() == [18.0, 0.0, -1.5]
    with pytest.raises(ConfigError, match="--goal must be NORTH,EAST,ALT"):
        GoalConfig.from_cli("18,0")
    with pytest.raises(ConfigError, match="--goal: alt_m must be in"):
        GoalConfig.from_cli("1,2,-5")
    mission = mission_from_dict({}).with_overrides(
        connect="udpin:0.0.0.0:14550", goal=goal, log_dir="/tmp/x")
    assert mission.connection.url == "udpin:0.0.0.0:14550" and mission.logging.dir == "/tmp/x"
    with pytest.raises(ConfigError, match="command line: url must be"):
        mission.with_overrides(connect="nonsense")


def test_check_config_main_ok_and_error(tmp_path, capsys):
    assert check_config_main(str(REPO / "configs" / "sim.yaml")) == 0
    out = capsys.readouterr().out
    assert "OK" in out and "setpoint_hz: 20.0" in out and "our_compid: 196" in out
    bad = write(tmp_path, "rates: {planner_hz: 0}\n")
    assert check_config_main(str(bad)) == 2
    captured = capsys.readouterr()
    assert "rates.planner_hz: must be in [0.5, 100]" in captured.err
    assert captured.out == ""


def test_parameter_table_lists_every_key_with_range():
    table = parameter_table()
    assert "| connection.heartbeat_hz | float | `1.0` | [0.2, 10] |" in table
    assert "| supervisor.limits.alt_max_m |" in table
    assert "| planner.kind |" in table
    assert table.count("\n") > 40


@pytest.mark.parametrize("fmt, suffix", [("csv", ".csv"), ("jsonl", ".jsonl")])
def test_logging_format_picks_the_flight_log_writer(tmp_path, fmt, suffix):
    from companion.cli.wiring import build_run

    path = write(tmp_path, f"goal: [10, 0, -2]\nlogging: {{dir: {str(tmp_path)!r}, "
                           f"format: {fmt}}}\n")
    run = build_run(str(path))
    try:
        assert run.flightlog.path.suffix == suffix
    finally:
        run.flightlog.close()
        run.link.close()
    if fmt == "csv":
        assert run.flightlog.path.read_text().startswith("t,state,north_m,")
