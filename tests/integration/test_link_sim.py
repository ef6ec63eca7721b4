"""Link + adapters against scp-sim as a separate process over UDP loopback: contact,
telemetry, arming, takeoff, the offboard mode, a velocity leg and hold on exit."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from companion.autopilot import make_autopilot
from companion.link import LinkParams, MavlinkLink
from companion.link import events as ev
from companion.perception import ObstacleScan
from tests.integration.support import free_udp_port

SCP_SIM = Path(sys.executable).with_name("scp-sim")


class Recorder:
    """Keeps the latest odometry and counts scans while the adapter polls the link."""

    def __init__(self) -> None:
        self.odometry: ev.Odometry | None = None
        self.scans = 0

    def __call__(self, event: object) -> None:
        if isinstance(event, ev.Odometry):
            self.odometry = event
        elif isinstance(event, ObstacleScan):
            self.scans += 1


def run_until(ap, rec: Recorder, predicate, timeout_s: float, what: str,
              vel_ned_m_s=None) -> None:
    """Poll (streaming vel_ned_m_s at 20 Hz when given) until predicate() or fail."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        if vel_ned_m_s is not None:
            ap.send_velocity(vel_ned_m_s)
        ap._pump(0.05, rec)


@pytest.mark.slow
@pytest.mark.skipif(not SCP_SIM.exists(), reason="scp-sim is not installed in this venv")
@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_fly_a_leg_against_scp_sim(kind):
    port = free_udp_port()
    sim = subprocess.Popen(
        [str(SCP_SIM), "--world", "forest_a", "--autopilot", kind,
         "--connect", f"udpout:127.0.0.1:{port}", "--boot-time", "0.5", "--duration", "40",
         "--log-level", "WARNING"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )
    link = MavlinkLink(LinkParams(url=f"udpin:127.0.0.1:{port}"))
    try:
        link.open()
        deadline = time.monotonic() + 10.0
        while not link.connected:
            assert time.monotonic() < deadline, "no heartbeat from scp-sim"
            assert sim.poll() is None, sim.stderr.read()
            link.poll(0.1)
        assert link.autopilot_kind == kind
        ap = make_autopilot(link, link.autopilot_kind)
        rec = Recorder()
        run_until(ap, rec, lambda: rec.odometry is not None and ap.status is not None, 5.0,
                  "odometry")
        ap.wait_armable(15.0, on_event=rec)
        run_until(ap, rec, lambda: ap.home is not None, 5.0, "HOME_POSITION (asked until sent)")
        if ap.arm_in_offboard_mode:
            ap.wait(ap.request_offboard(), on_event=rec)
        ap.wait(ap.request_arm(), on_event=rec)
        ap.wait(ap.request_takeoff(1.5), on_event=rec)
        run_until(ap, rec, lambda: -rec.odometry.pos_ned_m[2] > 1.3
                  and abs(rec.odometry.vel_ned_m_s[2]) < 0.15
                  and ap.status.mode_name != "AUTO.TAKEOFF", 20.0, "takeoff to 1.5 m")
        assert -rec.odometry.pos_ned_m[2] < 1.8
        if not ap.is_offboard():
            t_end = time.monotonic() + ap.needs_prestream_s
            run_until(ap, rec, lambda: time.monotonic() >= t_end, 3.0, "prestream",
                      vel_ned_m_s=(0.0, 0.0, 0.0))
            pending = ap.request_offboard()
            run_until(ap, rec, lambda: pending.done, 5.0, "offboard ack",
                      vel_ned_m_s=(0.0, 0.0, 0.0))
            pending.raise_for_result()
        run_until(ap, rec, ap.is_offboard, 3.0, "offboard mode", vel_ned_m_s=(0.0, 0.0, 0.0))
        start = rec.odometry.pos_ned_m.copy()
        t_end = time.monotonic() + 2.0
        run_until(ap, rec, lambda: time.monotonic() >= t_end, 4.0, "velocity leg",
                  vel_ned_m_s=(-1.0, 0.0, 0.0))   # south: forest_a has no trunk there
        moved = rec.odometry.pos_ned_m - start
        assert moved[0] < -0.6, moved  # 2 s south at 1 m/s: ArduCopter's shaping eats ~1.2 m
        assert abs(moved[1]) < 0.3 and abs(moved[2]) < 0.3, moved
        assert rec.odometry.vel_ned_m_s[0] < -0.5
        assert rec.scans > 5
        assert math.isfinite(rec.odometry.yaw_rad)
        ap.wait(ap.release(), on_event=rec)
        hold = "AUTO.LOITER" if kind == "px4" else "LOITER"
        run_until(ap, rec, lambda: ap.status.mode_name == hold, 5.0, f"{hold} after release")
        speed = float(np.linalg.norm(rec.odometry.vel_ned_m_s))
        run_until(ap, rec, lambda: float(np.linalg.norm(rec.odometry.vel_ned_m_s)) < 0.3, 5.0,
                  f"stop in {hold} (speed was {speed:.2f})")
        assert link.counters["rejected_stranger"] == 0
    finally:
        link.close()
        sim.terminate()
        try:
            sim.wait(5.0)
        except subprocess.TimeoutExpired:
            sim.kill()
            sim.wait()
