"""Bad input over real UDP: garbage bytes, truncated packets, unknown message ids, NaN
setpoints, commands targeted at another system, commands from another system id, unknown
commands. Each is ignored or refused with an ACK and a log line; the bridge keeps answering."""

import math
import struct

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.integration.support import SimProcess, client, command, free_udp_port, wait_msg


def _mavlink2_frame(msgid: int, payload: bytes, seq: int = 0) -> bytes:
    """A MAVLink 2 frame with a CRC the receiver cannot check (unknown message id)."""
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, 255, 190,
                         msgid & 0xFFFF, msgid >> 16)
    return header + payload + b"\x00\x00"


def test_bridge_survives_bad_input(tmp_path, rng):
    port = free_udp_port()
    conn = client(port)
    args = ["--world", "forest_b", "--autopilot", "px4", "--connect", f"udpout:127.0.0.1:{port}",
            "--speed", "2", "--boot-time", "0.5", "--log-level", "INFO"]
    with SimProcess(args, tmp_path / "sim.log") as sim:
        wait_msg(conn, "HEARTBEAT", 5.0)
        # line noise, a truncated header, a truncated real packet, an unknown message id;
        # each followed by a quiet line (zeros) longer than any frame so the parser resyncs,
        # as it would on a serial link
        quiet = bytes(300)
        conn.write(rng.integers(0, 256, 300, dtype="u1").tobytes() + quiet)
        conn.write(b"\xfd\x09\x00\x00" + quiet)
        good = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        packet = good.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(good)
        conn.write(packet[: len(packet) // 2] + quiet)
        conn.write(_mavlink2_frame(60001, b"\x01\x02\x03") + quiet)
        # NaN velocity setpoint
        conn.mav.set_position_target_local_ned_send(0, 1, 1, 1, 0x0DC7, 0, 0, 0, math.nan, 0, 0,
                                                    0, 0, 0, 0, 0)
        # a command for system 7: no ACK
        conn.mav.command_long_send(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        assert conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5) is None
        # an unknown command: UNSUPPORTED
        assert command(conn, 31000).result == mavlink.MAV_RESULT_UNSUPPORTED
        # a command from another system id is answered to that sender
        other = mavlink.MAVLink(conn, srcSystem=42, srcComponent=7)
        other.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
        ack = wait_msg(conn, "COMMAND_ACK", 3.0, lambda m: m.command == 512)
        assert (ack.target_system, ack.target_component, ack.result) == (42, 7, 0)
        # still alive and answering
        wait_msg(conn, "HEARTBEAT", 3.0)
        assert command(conn, 400, 1).result == 0
        assert sim.alive()
    log = sim.log_text()
    assert "Traceback" not in log
    assert "ignored nan_setpoint count=1" in log
    assert "ignored foreign_target_command count=1" in log
    assert "ignored unsupported_command count=1" in log
    assert "ignored bad_or_unknown_message" in log
