"""Malformed and untrusted MAVLink injected into a running daemon is rejected and counted,
never planned on: the flight through forest_a still ends at the goal without a collision."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.integration.test_e2e_flights import Flight, check_clean_arrival


def _packer(sysid: int, compid: int) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    return mav


def malformed_packets() -> list[bytes]:
    """One of each kind of bad input, as the autopilot (1/1) or a stranger (77/1) sends it."""
    ap, stranger = _packer(1, 1), _packer(77, 1)
    far = [300] * 72
    good_scan = ap.obstacle_distance_encode(0, 1, far, 5, 20, 1200, 0.0, 0.0, 12)
    out = [
        # NaN odometry
        ap.local_position_ned_encode(0, math.nan, 0.0, -1.5, 0.0, 0.0, 0.0).pack(ap),
        ap.odometry_encode(0, 1, 12, math.nan, 0, -1.5, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0,
                           [math.nan] * 21, [math.nan] * 21).pack(ap),
        # increment 0 and increment_f 0
        ap.obstacle_distance_encode(0, 1, far, 0, 20, 1200, 0.0, 0.0, 12).pack(ap),
        # min_distance > max_distance
        ap.obstacle_distance_encode(0, 1, far, 5, 1200, 20, 0.0, 0.0, 12).pack(ap),
        # sectors beyond 360 degrees: 72 x 10 degrees
        ap.obstacle_distance_encode(0, 1, far, 10, 20, 1200, 0.0, 0.0, 12).pack(ap),
        # a stranger's scan claiming an obstacle right in front, and its heartbeat
        stranger.obstacle_distance_encode(0, 1, [30] * 72, 5, 20, 1200, 0.0, 0.0, 12)
        .pack(stranger),
        stranger.heartbeat_encode(2, 12, 0, 0, 4).pack(stranger),
        # truncated packets
        good_scan.pack(ap)[:40],
        ap.local_position_ned_encode(0, 1.0, 0.0, -1.5, 0, 0, 0).pack(ap)[:15],
    ]
    return out


@pytest.mark.slow
def test_malformed_input_is_rejected_and_counted(tmp_path):
    f = Flight(tmp_path, "px4")
    try:
        f.wait_for_state("FLYING", 60.0)
        packets = malformed_packets()
        deadline = time.monotonic() + 4.0
        while time.monotonic() < deadline:
            for data in packets:
                f.relay.inject_to_daemon(data)
            time.sleep(0.05)
        rc = f.companion.wait(90)
    finally:
        f.finish()
    check_clean_arrival(f, rc)
    rejected = f.daemon_summary()["rejected"]
    for key in ("rejected_stranger", "rejected_obstacle_distance", "bad_data"):
        assert rejected.get(key, 0) > 0, (key, rejected)
    assert rejected.get("rejected_local_position_ned", 0) + \
        rejected.get("rejected_odometry", 0) > 0, rejected
    summary = [r for r in f.flight_log() if r["kind"] == "summary"]
    assert summary and summary[-1]["rejected"] == rejected
    for rec in f.flight_log():
        if rec["kind"] == "setpoint":
            assert all(v is not None and math.isfinite(v) for v in rec["vel_ned_m_s"])
