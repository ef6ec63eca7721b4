"""In-process simulation: start pose, stepping, scans, collisions, determinism."""

import math

import numpy as np
import pytest

from sim_bridge.physics.lidar import LidarParams, cast_scan
from sim_bridge.physics.sim import SimParams, Simulation
from sim_bridge.physics.vehicle import VehicleState
from sim_bridge.physics.world import World, load_world

DT = 0.02


def straight_to_goal(sim, seconds, speed=2.0):
    for _ in range(round(seconds / DT)):
        d = sim.world.goal_ned_m - sim.vehicle.pos_ned_m
        sim.step(DT, speed * d / max(np.linalg.norm(d), 1e-9))


def test_starts_at_world_start_facing_goal():
    w = World("s", np.zeros((0, 3)), np.array([1.0, 2.0, 1.5]), np.array([1.0, 12.0, 1.5]))
    sim = Simulation(w)
    np.testing.assert_array_equal(sim.vehicle.pos_ned_m, [1.0, 2.0, -1.5])
    assert sim.vehicle.yaw_rad == pytest.approx(math.pi / 2)
    assert sim.time_s == 0.0 and len(sim.record.trajectory()["time_s"]) == 1


def test_empty_world_flight_reaches_goal():
    w = World("s", np.zeros((0, 3)), np.array([0.0, 0.0, 1.5]), np.array([10.0, 0.0, 1.5]))
    sim = Simulation(w)
    straight_to_goal(sim, 10.0)
    assert sim.reached_goal and not sim.collided
    assert sim.time_s == pytest.approx(10.0)
    s = sim.record.summary()
    assert s["reached_goal"] and s["goal_time_s"] < 7.0


@pytest.mark.parametrize("name", ["forest_b", "forest_c"])
def test_straight_line_flight_crashes_into_the_trap(name):
    sim = Simulation(load_world(name))
    straight_to_goal(sim, 15.0)
    assert sim.collided and sim.crashed and not sim.reached_goal
    assert sim.vehicle.state is VehicleState.CRASHED
    pos = sim.vehicle.pos_ned_m.copy()
    straight_to_goal(sim, 1.0)
    np.testing.assert_array_equal(sim.vehicle.pos_ned_m, pos)  # crashed: stays put
    kinds = [e.kind for e in sim.record.events]
    assert "collision" in kinds and kinds.count("collision") == 1
    assert sim.record.summary()["min_clearance_m"] <= 0.0


def test_without_stop_on_collision_the_vehicle_flies_through():
    w = World("one", np.array([[5.0, 0.0, 0.75]]), np.array([0.0, 0.0, 1.5]),
              np.array([10.0, 0.0, 1.5]))
    sim = Simulation(w, SimParams(stop_on_collision=False))
    straight_to_goal(sim, 10.0)
    assert sim.reached_goal and len(sim.record.collisions) == 1 and not sim.crashed


def test_scan_is_cast_from_vehicle_pose_and_seeded(seed):
    w = load_world("forest_a")
    params = SimParams(lidar=LidarParams(noise_std_m=0.02, dropout_prob=0.05))
    a = Simulation(w, params, np.random.default_rng(seed))
    b = Simulation(w, params, np.random.default_rng(seed))
    for sim in (a, b):
        sim.step(DT, np.array([1.0, 0.5, 0.0]), 0.3)
    sa, sb = a.scan(), b.scan()
    np.testing.assert_array_equal(sa.ranges_m, sb.ranges_m)
    exact = cast_scan(w.cylinders, a.vehicle.pos_ned_m[:2], a.vehicle.yaw_rad, LidarParams())
    hit = np.isfinite(exact.ranges_m) & np.isfinite(sa.ranges_m)
    assert hit.sum() > 10
    assert np.max(np.abs(sa.ranges_m[hit] - exact.ranges_m[hit])) < 0.2


def test_ground_start_takeoff_and_land_events():
    w = load_world("forest_a")
    sim = Simulation(w, SimParams(start_in_air=False))
    assert sim.vehicle.on_ground
    sim.takeoff()
    for _ in range(500):
        sim.step(DT, None)
    assert sim.vehicle.state is VehicleState.FLYING
    assert sim.vehicle.alt_m == pytest.approx(w.start[2], abs=0.05)
    sim.land()
    for _ in range(250):
        sim.step(DT, None)
    assert sim.vehicle.on_ground
    texts = [e.text for e in sim.record.events if e.kind == "state"]
    assert texts == ["landed -> taking_off", "taking_off -> flying", "flying -> landing",
                     "landing -> landed"]


def test_bad_params():
    with pytest.raises(ValueError, match="goal_radius_m"):
        SimParams(goal_radius_m=0.0)
    with pytest.raises(ValueError, match="lidar"):
        SimParams(lidar={"beams": 10})
