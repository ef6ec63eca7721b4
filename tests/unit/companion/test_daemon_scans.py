"""The daemon assembles fine-mode OBSTACLE_DISTANCE messages into whole revolutions before
perception and the raw-scan clearance guard see them (FakeLink, injected time)."""

import math

import numpy as np

from companion.autopilot import make_autopilot
from companion.daemon import Daemon, DaemonParams
from companion.link import events as ev
from companion.link.fake import FakeLink
from companion.perception import Perception, scan_from_distance_sensor, scan_from_obstacle_distance
from companion.planner import PlannerConfig, make_planner
from companion.supervisor import Supervisor, SupervisorParams
from sim_bridge.mavlink.obstacle_distance import encode_obstacle_distance
from sim_bridge.physics.lidar import LidarParams, cast_scan

# one trunk behind-left of the vehicle: bearing ~225 deg FRD, in the third fine-mode message
CYL = np.array([[-2.0, -2.0, 0.4]])
LIDAR = LidarParams(beams=288, range_max_m=10.0)
NEAREST_M = math.hypot(2.0, 2.0) - 0.4


def make_daemon():
    t = {"now": 50.0}
    link = FakeLink("px4", clock=lambda: t["now"])
    planner = make_planner(PlannerConfig(kind="scp").with_changes(
        mppi={"num_samples": 10}, dynamics={"horizon_steps": 20}), np.random.default_rng(0))
    daemon = Daemon(link, lambda kind: make_autopilot(link, kind, clock=lambda: t["now"]),
                    planner, Perception(), Supervisor(SupervisorParams()),
                    np.array([10.0, 0.0, -1.5]), DaemonParams(planner_thread=False),
                    clock=lambda: t["now"])
    link.inject(ev.LinkStatus(t["now"], True, "heartbeat"),
                ev.Odometry(t["now"], (0.0, 0.0, -1.5), (0.0, 0.0, 0.0), 0.0, "odometry"))
    daemon.tick(t["now"])
    return daemon, link, t


def decoded(time_s, fine):
    """The OBSTACLE_DISTANCE messages of one revolution, decoded as the link decodes them."""
    scan = cast_scan(CYL, np.zeros(2), 0.0, LIDAR)
    return [scan_from_obstacle_distance(time_s, m["distances"], m["increment"], m["increment_f"],
                                        m["angle_offset"], m["min_distance"], m["max_distance"],
                                        m["frame"])
            for m in encode_obstacle_distance(scan, fine=fine)]


def test_fine_mode_parts_reach_perception_as_one_revolution():
    daemon, link, t = make_daemon()
    parts = decoded(t["now"], fine=True)
    assert len(parts) == 4 and all(p.bearings_rad.shape == (72,) for p in parts)
    for part in parts[:3]:  # the trunk is in part 3, but the revolution is not complete yet
        link.inject(part)
        daemon.tick(t["now"])
        assert daemon.perception.latest_scan is None
        assert daemon.observe(t["now"]).clearance_m == math.inf
    link.inject(parts[3])
    daemon.tick(t["now"])
    latest = daemon.perception.latest_scan
    assert latest is not None and latest.bearings_rad.shape == (288,)
    assert np.all(np.diff(latest.bearings_rad) > 0)
    clearance = daemon.observe(t["now"]).clearance_m
    assert abs(clearance - NEAREST_M) < 0.1
    assert abs(daemon.perception.min_clearance_raw() - NEAREST_M) < 0.1


def test_next_revolution_flushes_a_cut_off_one():
    daemon, link, t = make_daemon()
    first = decoded(t["now"], fine=True)
    link.inject(*first[:2])  # the rest of this revolution is lost
    daemon.tick(t["now"])
    assert daemon.perception.latest_scan is None
    t["now"] += 0.2
    link.inject(decoded(t["now"], fine=True)[0])
    daemon.tick(t["now"])
    latest = daemon.perception.latest_scan
    assert latest is not None and latest.bearings_rad.shape == (144,)


def test_coarse_scan_and_distance_sensor_pass_at_once():
    daemon, link, t = make_daemon()
    (coarse,) = decoded(t["now"], fine=False)
    link.inject(coarse)
    daemon.tick(t["now"])
    assert daemon.perception.latest_scan is coarse
    t["now"] += 0.05
    beam = scan_from_distance_sensor(t["now"], 150, 10, 1000, 0)
    link.inject(beam)
    daemon.tick(t["now"])
    assert daemon.perception.latest_scan is beam
    assert daemon.observe(t["now"]).clearance_m < 1.6
