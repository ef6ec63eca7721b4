"""The ArduPilot personality over real UDP with pymavlink: silent until asked, ODOMETRY
refused, GUIDED, takeoff, velocity setpoints, the 3 s continue-then-stop, nose into travel."""

import math

from tests.integration.support import SimProcess, client, command, free_udp_port, wait_msg

SPEED = 5.0
VEL_ONLY = 0x0DC7


def _lpn(conn, timeout_s=3.0):
    return wait_msg(conn, "LOCAL_POSITION_NED", timeout_s)


def test_ardupilot_guided_flight_and_guid_timeout(tmp_path):
    port = free_udp_port()
    conn = client(port)
    args = ["--world", "forest_b", "--autopilot", "ardupilot", "--connect",
            f"udpout:127.0.0.1:{port}", "--speed", str(SPEED), "--boot-time", "2"]
    with SimProcess(args, tmp_path / "sim.log") as sim:
        hb = wait_msg(conn, "HEARTBEAT", 5.0)
        assert hb.autopilot == 3 and hb.type == 2 and hb.custom_mode == 0  # APM, quad, STABILIZE
        # streams nothing but HEARTBEAT (and the simulated LiDAR) until asked
        seen = set()
        for _ in range(40):
            m = conn.recv_match(blocking=True, timeout=0.05)
            if m is not None:
                seen.add(m.get_type())
        assert seen <= {"HEARTBEAT", "OBSTACLE_DISTANCE", "STATUSTEXT"}, seen
        assert command(conn, 511, 331, 50000).result == 2  # ODOMETRY: DENIED
        for msg_id in (32, 30, 1, 193):
            assert command(conn, 511, msg_id, 50000).result == 0
        ekf = wait_msg(conn, "EKF_STATUS_REPORT", 5.0, lambda m: m.flags & 16)  # POS_HORIZ_ABS
        assert ekf.flags & 1
        wait_msg(conn, "SYS_STATUS", 3.0, lambda m: m.onboard_control_sensors_health & 1 << 28)
        assert command(conn, 176, 1, 4).result == 0  # GUIDED
        wait_msg(conn, "HEARTBEAT", 3.0, lambda m: m.custom_mode == 4)
        assert command(conn, 22, 0, 0, 0, 0, 0, 0, 2.0).result == 4  # not armed: FAILED
        assert command(conn, 400, 1).result == 0
        assert command(conn, 22, 0, 0, 0, 0, 0, 0, 2.0).result == 0
        wait_msg(conn, "LOCAL_POSITION_NED", 10.0, lambda m: m.z < -1.9)
        wait_msg(conn, "LOCAL_POSITION_NED", 3.0, lambda m: abs(m.vz) < 0.05)

        # one velocity setpoint west (away from the forest), then silence
        conn.mav.set_position_target_local_ned_send(0, 1, 1, 1, VEL_ONLY, 0, 0, 0,
                                                    0.0, -1.0, 0.0, 0, 0, 0, 0, 0)
        t0 = _lpn(conn).time_boot_ms
        still_moving = wait_msg(conn, "LOCAL_POSITION_NED", 3.0,
                                lambda m: m.time_boot_ms - t0 > 2700)
        assert still_moving.vy < -0.9
        att = wait_msg(conn, "ATTITUDE", 1.0)
        assert abs(att.yaw + math.pi / 2) < 0.1  # nose into the direction of travel (west)
        stopped = wait_msg(conn, "LOCAL_POSITION_NED", 3.0, lambda m: m.time_boot_ms - t0 > 4500)
        assert abs(stopped.vy) < 0.1 and abs(stopped.vx) < 0.1
        assert sim.alive()
    assert "Traceback" not in sim.log_text()
