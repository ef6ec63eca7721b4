"""Fly the daemon against real autopilot firmware: SITL on loopback, `scp-sim proxy` adding the
virtual forest in between. Skipped unless SCP_SITL_ARDUCOPTER or SCP_SITL_PX4 names a binary.

    SCP_SITL_ARDUCOPTER=/path/to/arducopter pytest -m sitl tests/integration/test_e2e_sitl.py
    SCP_SITL_PX4=/path/to/px4 pytest -m sitl tests/integration/test_e2e_sitl.py

ArduCopter SITL is started as ``arducopter --model + --speedup 1 -I0 --defaults FILE`` with
its serial0 on TCP 5760 (its default); PX4 SITL (SIH) is expected to send MAVLink to UDP 14540
(its onboard link) once started with ``PX4_SIM_MODEL=sihsim_quadx``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.integration.test_e2e_flights import free_udp_port

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


def _run_pair(tmp: Path, autopilot_cmd: list[str], autopilot_url: str, env: dict) -> dict:
    port = free_udp_port()
    record = tmp / "record.json"
    summary = tmp / "summary.json"
    procs = []
    try:
        procs.append(subprocess.Popen(autopilot_cmd, cwd=tmp, env=env,
                                      stdout=open(tmp / "sitl.log", "w"),  # noqa: SIM115
                                      stderr=subprocess.STDOUT))
        time.sleep(5.0)
        procs.append(subprocess.Popen(
            [str(BIN / "scp-sim"), "proxy", "--world", "forest_a", "--autopilot-url",
             autopilot_url, "--companion-url", f"udpout:127.0.0.1:{port}", "--record",
             str(record)], cwd=REPO, stdout=open(tmp / "proxy.log", "w"),  # noqa: SIM115
            stderr=subprocess.STDOUT))
        daemon = subprocess.Popen(
            [str(BIN / "scp-companion"), "run", "--config", str(REPO / "configs" / "sim.yaml"),
             "--connect", f"udpin:127.0.0.1:{port}", "--goal", "18,0,1.5", "--log-dir",
             str(tmp / "logs"), "--summary-json", str(summary), "--timeout-s", "240"],
            cwd=REPO, stdout=open(tmp / "companion.log", "w"),  # noqa: SIM115
            stderr=subprocess.STDOUT)
        procs.append(daemon)
        rc = daemon.wait(300)
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(15)
                except subprocess.TimeoutExpired:
                    proc.kill()
    result = json.loads(summary.read_text())
    result["rc"] = rc
    if record.is_file():
        result["collisions"] = json.loads(record.read_text())["summary"]["collisions"]
    return result


@pytest.mark.sitl
@pytest.mark.skipif(not os.environ.get("SCP_SITL_ARDUCOPTER"),
                    reason="set SCP_SITL_ARDUCOPTER to an arducopter SITL binary")
def test_arducopter_sitl_flies_forest_a(tmp_path):
    binary = os.environ["SCP_SITL_ARDUCOPTER"]
    cmd = [binary, "--model", "+", "--speedup", "1", "-I0", "--home", "47.397742,8.545594,488,0"]
    r = _run_pair(tmp_path, cmd, "tcp:127.0.0.1:5760", dict(os.environ))
    assert r["rc"] == 0 and r["reached"], r
    assert r.get("collisions", 0) == 0


@pytest.mark.sitl
@pytest.mark.skipif(not os.environ.get("SCP_SITL_PX4"),
                    reason="set SCP_SITL_PX4 to a PX4 SITL binary (bin/px4)")
def test_px4_sitl_flies_forest_a(tmp_path):
    binary = os.environ["SCP_SITL_PX4"]
    env = dict(os.environ, PX4_SIM_MODEL="sihsim_quadx", PX4_SYS_AUTOSTART="10040")
    r = _run_pair(tmp_path, [binary], "udpin:127.0.0.1:14540", env)
    assert r["rc"] == 0 and r["reached"], r
    assert r.get("collisions", 0) == 0
