"""The daemon's side of the guard and of the end of a flight: which raw hits the supervisor
sees, the planner's field build never blocking scan intake, and a disarm while flying
(FakeLink, injected time)."""

import threading

import numpy as np

import companion.daemon as daemon_mod
from companion.daemon import exit_code, guard_points_ne
from companion.link import events as ev
from companion.perception import ObstacleScan, scan_to_points_ne
from companion.supervisor import Setpoint, State
from sim_bridge.physics.lidar import cast_scan
from tests.unit.companion.test_daemon import CYL, LIDAR, Rig, status


def scan_at(t, pos):
    s = cast_scan(CYL, pos[:2], 0.0, LIDAR)
    return ObstacleScan(t, s.bearings_frd_rad, s.ranges_m, "body_frd", LIDAR.range_min_m,
                        LIDAR.range_max_m)


def test_guard_points_repeat_each_range_at_both_sector_edges():
    pos = np.array([0.0, 0.0, -1.5])
    scan = scan_at(0.0, pos)
    centre = scan_to_points_ne(scan, pos, 0.3)
    pts = guard_points_ne(scan, pos, 0.3)
    assert pts.shape == (3 * len(centre), 2)
    np.testing.assert_allclose(pts[: len(centre)], centre)
    r_c = np.linalg.norm(centre, axis=1)
    for k in (1, 2):  # same ranges, bearings half a 5-degree sector aside
        edge = pts[k * len(centre): (k + 1) * len(centre)]
        np.testing.assert_allclose(np.linalg.norm(edge, axis=1), r_c)
        ang = np.abs(np.angle(np.exp(1j * (np.arctan2(edge[:, 1], edge[:, 0])
                                           - np.arctan2(centre[:, 1], centre[:, 0])))))
        np.testing.assert_allclose(ang, np.deg2rad(2.5), atol=1e-9)


def test_newest_scan_keeps_guarding_however_late_it_is():
    rig = Rig()
    rig.run_until(lambda d: d.state is State.FLYING and d.setpoint is Setpoint.PLAN)
    rig.scans_on = False
    for _ in range(8):  # 0.4 s without scans: past guard_window_s (0.3 s), before scan_timeout
        rig.step()
    obs = rig.daemon.observe(rig.clock.t)
    assert obs.scan_age_s > rig.daemon.params.control.guard_window_s
    assert obs.hits_ne_m is not None and len(obs.hits_ne_m) > 0
    assert np.isfinite(obs.clearance_m) and obs.vel_ned_m_s is not None


def test_field_build_runs_outside_the_perception_lock(monkeypatch):
    # the planner thread's field build must never make the main thread wait to add a scan
    rig = Rig()
    rig.run_until(lambda d: d.state is State.FLYING)
    entered, release = threading.Event(), threading.Event()
    real = daemon_mod.ScanDistanceField.from_points

    def slow_from_points(*args, **kwargs):
        entered.set()
        release.wait(5.0)
        return real(*args, **kwargs)

    monkeypatch.setattr(daemon_mod.ScanDistanceField, "from_points", slow_from_points)
    state, stamp = rig.daemon._planner_input(rig.clock.t)
    worker = threading.Thread(target=rig.daemon._run_planner, args=(state, stamp, rig.clock.t))
    worker.start()
    try:
        assert entered.wait(5.0)
        added = threading.Event()

        def add():
            rig.daemon.handle_event(scan_at(rig.clock.t + 0.01, rig.pos))
            added.set()

        threading.Thread(target=add, daemon=True).start()
        assert added.wait(3.0), "scan intake blocked by the planner's field build"
    finally:
        release.set()
        worker.join(5.0)


def test_disarm_in_flight_ends_with_its_own_reason_and_no_more_setpoints():
    rig = Rig()
    rig.run_until(lambda d: d.state is State.FLYING and d.setpoint is Setpoint.PLAN)
    rig.step()
    crashed = status(rig.clock.t)
    crashed = ev.VehicleStatus(**{**crashed.__dict__, "armed": False, "base_mode": 1})
    rig.link.inject(crashed)
    n = len(rig.link.velocities())
    d = rig.daemon.tick(rig.clock.t)
    assert d.state is State.DISARMED and d.done and d.exit_reason == "disarmed"
    assert len(rig.link.velocities()) == n
    assert exit_code("disarmed") == 9 and exit_code("landed") == 10
    s = rig.daemon.summary("disarmed")
    assert s["reason"] == "disarmed" and s["exit_code"] == 9 and not s["reached"]
    commands = len(rig.link.commands())
    rig.daemon.shutdown("disarmed", release_wait_s=0.0)
    arms = [c for c in rig.link.commands()[commands:] if c.fields["command"] == 400]
    assert not arms
