"""The firmware tools without firmware: locating the SITL folder, PX4's command links, the
step program and its CSV, and scp-sim calibrate's refusals."""

import numpy as np
import pytest

from sim_bridge.cli import main
from sim_bridge.sitl import firmware as fw
from sim_bridge.sitl import steps


def _fake_sitl(root, links_work: bool):
    root.mkdir(parents=True, exist_ok=True)
    for name in ("start-arducopter", "start-px4"):
        (root / name).write_text("#!/bin/sh\n")
    bin_dir = root / "px4" / "bin"
    bin_dir.mkdir(parents=True)
    (bin_dir / "px4").write_text("binary")
    (bin_dir / "px4-alias.sh").write_text("# aliases\n")
    if links_work:
        (bin_dir / "px4-param").symlink_to("px4")
    else:  # a copy that turned the links into 3-byte files naming their target
        (bin_dir / "px4-param").write_text("px4")
    return root


def test_sitl_folder_from_the_environment_or_a_reason(tmp_path, monkeypatch):
    monkeypatch.setenv(fw.SITL_DIR_ENV, str(tmp_path / "nowhere"))
    assert fw.find_sitl_dir() is None
    assert "no SITL firmware folder" in fw.missing_reason()
    _fake_sitl(tmp_path, links_work=True)
    monkeypatch.setenv(fw.SITL_DIR_ENV, str(tmp_path))
    assert fw.find_sitl_dir() == tmp_path.resolve()


def test_px4_started_through_start_px4_when_its_links_work(tmp_path):
    sitl = _fake_sitl(tmp_path / "sitl", links_work=True)
    command, clients = fw._px4_command(sitl, tmp_path / "work")
    assert command == [str(sitl / "start-px4"), str(tmp_path / "work")]
    assert clients == sitl / "px4" / "bin"


def test_px4_gets_a_bin_of_links_when_the_shared_links_are_plain_files(tmp_path):
    sitl = _fake_sitl(tmp_path / "sitl", links_work=False)
    work = tmp_path / "work"
    command, clients = fw._px4_command(sitl, work)
    assert command[0] == str(work / "bin" / "px4") and command[-1] == str(sitl / "px4" / "etc")
    assert clients == work / "bin"
    assert (work / "bin" / "px4").resolve() == (sitl / "px4" / "bin" / "px4").resolve()
    assert (work / "bin" / "px4-param").readlink().name == "px4"
    assert (work / "bin" / "px4-alias.sh").resolve() == sitl / "px4" / "bin" / "px4-alias.sh"


class _Running:
    """A firmware process that stays up (poll() is None)."""

    def poll(self):
        return None


def _px4_param_client(bin_dir, shown: str):
    """A px4-param that, as PX4 SITL's does, prints nothing for a ``set`` to the value the
    parameter holds and ``shown`` for ``show``."""
    bin_dir.mkdir(parents=True, exist_ok=True)
    client = bin_dir / "px4-param"
    client.write_text("#!/bin/sh\n"
                      f'if [ "$1" = show ]; then echo "x * $2 [51,1455] : {shown}"; fi\n')
    client.chmod(0o755)
    return bin_dir


def test_px4_parameter_already_at_its_value_counts_as_set(tmp_path):
    client = _px4_param_client(tmp_path / "bin", "100000.0000")
    fw._px4_param_set(client, "SIM_BAT_DRAIN", 100000.0, _Running(), timeout_s=5.0)
    with pytest.raises(fw.FirmwareError, match="SIM_BAT_DRAIN not set"):
        fw._px4_param_set(client, "SIM_BAT_DRAIN", 3600.0, _Running(), timeout_s=0.3)


def test_step_program_repeats_and_its_csv_round_trips(tmp_path):
    program = steps.repeated(steps.default_program(), 2)
    names = [s.name for s in program]
    assert names[:2] == ["hover", "step"] and "turn#2" in names and len(names) == 14
    t = np.linspace(0.0, 1.0, 5)
    rec = steps.StepRecord("px4 SITL (test)", t, np.ones((5, 3)), np.full((5, 3), 0.5),
                           np.zeros((5, 3)), program)
    back = steps.StepRecord.from_csv(rec.to_csv(tmp_path / "r.csv"))
    assert back.source == rec.source and back.segments == program
    np.testing.assert_allclose(back.vel_ned_m_s, rec.vel_ned_m_s)
    assert back.segment_start_s("step#2") == pytest.approx(46.0)  # 43 s program + hover


def test_calibrate_refuses_what_it_cannot_fit(tmp_path, capsys):
    rec = steps.StepRecord("a drone", np.zeros(1), np.zeros((1, 3)), np.zeros((1, 3)),
                           np.zeros((1, 3)), steps.default_program())
    path = rec.to_csv(tmp_path / "x.csv")
    assert main(["calibrate", "--from-csv", str(path), "--out", str(tmp_path)]) == 1
    assert "names no firmware" in capsys.readouterr().err
    assert main(["calibrate", "--firmware", "px4", "--repeat", "0", "--out",
                 str(tmp_path)]) == 2
    assert main(["calibrate", "--from-csv", str(tmp_path / "missing.csv"), "--out",
                 str(tmp_path)]) == 1
