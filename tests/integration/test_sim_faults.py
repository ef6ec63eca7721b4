"""Faults and LiDAR options over real UDP: a link drop silences the bridge for its window and
it comes back; odometry freeze repeats timestamps; NaN bursts; fine LiDAR sends 4 messages
per revolution with increment_f and angle_offset."""

import math
import time

from tests.integration.support import SimProcess, client, free_udp_port, wait_msg

SPEED = 4.0


def _collect_until(conn, until_ms, timeout_s=10.0):
    """Everything received until a LOCAL_POSITION_NED stamped until_ms or later."""
    out = []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = conn.recv_match(blocking=True, timeout=0.05)
        if m is None or m.get_type() == "BAD_DATA":
            continue
        out.append(m)
        if m.get_type() == "LOCAL_POSITION_NED" and m.time_boot_ms >= until_ms:
            break
    return out


def test_link_drop_freeze_nan_and_fine_lidar(tmp_path):
    port = free_udp_port()
    conn = client(port)
    # sim seconds: freeze [1, 2), NaN [2.5, 3), link drop [4, 6)
    args = ["--world", "forest_b", "--autopilot", "px4", "--connect", f"udpout:127.0.0.1:{port}",
            "--speed", str(SPEED), "--boot-time", "0.5", "--lidar-fine",
            "--odom-freeze", "1:1", "--nan-burst", "2.5:0.5", "--link-drop", "4:2"]
    with SimProcess(args, tmp_path / "sim.log") as sim:
        msgs = _collect_until(conn, 7000)
        assert sim.alive()
    lpn = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    hb_t = [m.get_srcSystem() for m in msgs if m.get_type() == "HEARTBEAT"]
    assert len(hb_t) >= 4
    times = [m.time_boot_ms for m in lpn]
    frozen = [t for t in times if 1000 <= t < 2000]
    assert len(set(frozen)) == 1 and len(frozen) > 10  # one sample repeated
    nan_msgs = [m for m in lpn if math.isnan(m.x)]
    assert nan_msgs and all(2500 <= m.time_boot_ms < 3000 for m in nan_msgs)
    # link drop: no position report stamped inside [4, 6) s, and reports after it
    assert not [t for t in times if 4050 <= t < 6000]
    assert [t for t in times if t >= 6000]
    od = [m for m in msgs if m.get_type() == "OBSTACLE_DISTANCE"]
    offsets = {round(m.angle_offset) for m in od}
    assert offsets == {0, 90, 180, 270}
    assert all(m.increment_f == 1.25 and m.frame == 12 for m in od)
    # one revolution shares one time_usec
    by_time = {}
    for m in od:
        by_time.setdefault(m.time_usec, set()).add(round(m.angle_offset))
    assert max(len(v) for v in by_time.values()) == 4
    assert "Traceback" not in sim.log_text()


def test_fine_scan_decodes_to_the_nearest_trunk_of_forest_b(tmp_path):
    """Fine-mode elements decode (ArduPilot rule: angle_offset + j*increment_f) to the trunk
    positions of forest_b seen from the start."""
    port = free_udp_port()
    conn = client(port)
    args = ["--world", "forest_b", "--autopilot", "px4", "--connect", f"udpout:127.0.0.1:{port}",
            "--speed", "2", "--boot-time", "0.5", "--lidar-fine"]
    with SimProcess(args, tmp_path / "sim.log"):
        first = wait_msg(conn, "OBSTACLE_DISTANCE", 5.0, lambda m: m.angle_offset == 0)
        parts = [first] + [wait_msg(conn, "OBSTACLE_DISTANCE", 2.0) for _ in range(3)]
    assert {p.time_usec for p in parts} == {first.time_usec}
    nearest = min((d / 100, p.angle_offset + j * p.increment_f)
                  for p in parts for j, d in enumerate(p.distances)
                  if p.min_distance <= d <= p.max_distance)
    # forest_b: start clearance to the nearest trunk surface is 3.11 m (scp-sim world --show)
    assert abs(nearest[0] - 3.11) < 0.05
