"""scp-sim argument handling: wrong flags are argparse errors (exit 2) with a clear message;
start-up problems are one line on stderr and exit 1, never a traceback."""

import pytest

from sim_bridge.cli import main

URL = ["--connect", "udpout:127.0.0.1:9"]


@pytest.mark.parametrize(("argv", "expected"), [
    (["--autopilot", "inav", *URL], "invalid choice: 'inav'"),
    (["--speed", "-3", *URL], "--speed"),
    (["--world", "forest_b"], "--connect URL is required"),
    (["--odom-freeze", "5", *URL], "AT_S:DURATION_S"),
    (["--lidar-sectors", "100", *URL], "must be in [1, 72]"),
    (["--lidar-dropout", "2", *URL], "lidar_dropout_prob"),
    (["proxy", "--world", "forest_b"], "required"),
])
def test_wrong_flags_exit_2(argv, expected, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert expected in capsys.readouterr().err


def test_startup_errors_exit_1_with_one_line(tmp_path, capsys):
    assert main(["--world", str(tmp_path / "missing.yaml"), *URL]) == 1
    err = capsys.readouterr().err
    assert "missing.yaml" in err and "Traceback" not in err
    bad = tmp_path / "f.yaml"
    bad.write_text("los_pct: 3\n")
    assert main(["--faults", str(bad), *URL]) == 1
    assert "unknown key 'los_pct'" in capsys.readouterr().err
