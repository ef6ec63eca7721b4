"""scp-sim speaks over TCP too (pymavlink connection string tcp:HOST:PORT, as to SITL 5760),
and SIGINT ends it cleanly with the record written."""

import json
import signal
import socket

from pymavlink import mavutil

from tests.integration.support import SimProcess, command, wait_msg


def test_tcp_client_connection(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = mavutil.mavlink_connection(f"tcpin:127.0.0.1:{port}", source_system=1,
                                        source_component=196, dialect="ardupilotmega")
    args = ["--autopilot", "ardupilot", "--connect", f"tcp:127.0.0.1:{port}", "--speed", "4",
            "--boot-time", "0.5", "--record", str(tmp_path / "rec.json")]
    with SimProcess(args, tmp_path / "sim.log") as sim:
        hb = wait_msg(server, "HEARTBEAT", 8.0)
        assert hb.autopilot == 3
        assert command(server, 511, 32, 100000).result == 0
        wait_msg(server, "LOCAL_POSITION_NED", 3.0)
        assert sim.alive()
        assert sim.stop(signal.SIGINT) == 0
    server.close()
    rec = json.loads((tmp_path / "rec.json").read_text())
    assert rec["summary"]["samples"] > 0 and rec["world"]["name"] == "forest_b"
