"""scp-companion command line: bad input is one line on stderr and exit 2, never a traceback."""


import pytest

from companion.cli.main import main
from companion.flightlog import FlightLog


@pytest.mark.parametrize("argv", [
    [],
    ["run"],
    ["run", "--config", "configs/sim.yaml", "--goal", "1,2"],
    ["run", "--config", "configs/sim.yaml", "--goal", "a,b,c"],
    ["run", "--config", "configs/sim.yaml", "--timeout-s", "-1"],
    ["run", "--config", "configs/sim.yaml", "--connect", "carrier-pigeon:1"],
    ["run", "--config", "/nonexistent/mission.yaml"],
    ["plot", "/nonexistent.jsonl", "--out", "x.png"],
    ["fly"],
])
def test_bad_input_exits_2_without_traceback(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err


def test_bad_mission_key_names_file_and_key(tmp_path, capsys):
    cfg = tmp_path / "m.yaml"
    cfg.write_text("supervisor:\n  takeof_alt_m: 2\n")
    assert main(["run", "--config", str(cfg), "--goal", "1,0,1.5"]) == 2
    err = capsys.readouterr().err
    assert "m.yaml" in err and "takeof_alt_m" in err


def test_check_config_ok(capsys):
    assert main(["check-config", "configs/sim.yaml"]) == 0
    assert "auto_arm_takeoff: true" in capsys.readouterr().out


def test_plot_writes_png(tmp_path, capsys):
    log = tmp_path / "f.jsonl"
    with FlightLog(log, 0.0) as fl:
        fl.write("goal", 0.0, goal_ned_m=[3.0, 0.0, -1.5])
        for i in range(5):
            fl.write("odometry", 0.1 * i, pos_ned_m=[0.5 * i, 0.0, -1.5])
    out = tmp_path / "p.png"
    assert main(["plot", str(log), "--out", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert str(out) in capsys.readouterr().out
