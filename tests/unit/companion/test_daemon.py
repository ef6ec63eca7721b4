"""The daemon's control loop against FakeLink, with a kinematic vehicle and injected time.

The vehicle follows the last velocity setpoint exactly; scans are cast from one cylinder with
sim_bridge's exact LiDAR (tests may import the simulator; companion never does).
"""

import math

import numpy as np
import pytest

from companion.autopilot import make_autopilot
from companion.config.mission import ControlParams
from companion.daemon import Daemon, DaemonParams, classify_mode, exit_code, sample_plan
from companion.flightlog import CsvFlightLog, FlightLog, read_flight_csv, read_flight_log
from companion.link import events as ev
from companion.link.fake import FakeLink
from companion.link.modes import PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD, PX4_SUB_LOITER, px4_custom_mode
from companion.perception import ObstacleScan, Perception
from companion.planner import PlannerConfig, PlanResult, make_planner
from companion.supervisor import Mode, Setpoint, State, Supervisor, SupervisorParams
from sim_bridge.physics.lidar import LidarParams, cast_scan
from tests.unit.companion.planners import WrappedPlanner

CYL = np.array([[4.0, 0.6, 0.5]])
LIDAR = LidarParams(beams=72, range_max_m=10.0)
GOAL = np.array([8.0, 0.0, -1.5])
MAV_CMD_DO_SET_MODE = 176


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def status(t, offboard=True, hold=False):
    main, sub = (PX4_MAIN_OFFBOARD, 0) if offboard else (
        (PX4_MAIN_AUTO, PX4_SUB_LOITER) if hold else (3, 0))
    names = {PX4_MAIN_OFFBOARD: "OFFBOARD", PX4_MAIN_AUTO: "AUTO.LOITER", 3: "POSCTL"}
    return ev.VehicleStatus(t, 1, 1, "px4", 2, True, 1 | 128, px4_custom_mode(main, sub),
                            names[main], offboard, 4)


class Rig:
    """Daemon + fake link + kinematic vehicle, advanced in fixed ticks.

    The vehicle starts airborne in POSCTL; the pilot selects OFFBOARD once, when the daemon
    first waits for it (as a user hands a flying vehicle to the daemon).
    """

    def __init__(self, params: SupervisorParams | None = None, planner=None, tmp_path=None,
                 control: ControlParams | None = None, csv_log: bool = False):
        self.clock = Clock()
        self.link = FakeLink("px4", clock=self.clock)
        self.pos = np.array([0.0, 0.0, -1.5])
        self.vel = np.zeros(3)
        self.offboard = False
        self.handed_over = False
        self.scans_on = True
        self.log_path = None if tmp_path is None else tmp_path / (
            "flight.csv" if csv_log else "flight.jsonl")
        log_class = CsvFlightLog if csv_log else FlightLog
        cfg = PlannerConfig(kind="scp").with_changes(
            mppi={"num_samples": 30}, dynamics={"horizon_steps": 60, "dt_s": 0.05})
        self.daemon = Daemon(
            self.link, lambda kind: make_autopilot(self.link, kind, clock=self.clock),
            planner or make_planner(cfg, np.random.default_rng(3)),
            Perception(), Supervisor(params or SupervisorParams()), GOAL,
            DaemonParams(control=control or ControlParams(), planner_thread=False),
            flightlog=None if self.log_path is None else log_class(self.log_path, 100.0),
            clock=self.clock,
        )
        self.link.inject(ev.LinkStatus(self.clock.t, True, "heartbeat"),
                         ev.LandedStateChanged(self.clock.t, "in_air"))

    def step(self, dt=0.05):
        t = self.clock.t
        sent = self.link.velocities()
        if sent and sent[-1].time_s >= t - 0.3:
            self.vel = np.array(sent[-1].fields["vel_ned_m_s"])
        self.pos = self.pos + self.vel * dt
        self.link.inject(status(t, self.offboard),
                         ev.Odometry(t, self.pos, self.vel, 0.0, "odometry"))
        if self.scans_on:
            s = cast_scan(CYL, self.pos[:2], 0.0, LIDAR)
            self.link.inject(ObstacleScan(t, s.bearings_frd_rad, s.ranges_m, "body_frd",
                                          LIDAR.range_min_m, LIDAR.range_max_m))
        d = self.daemon.tick(t)
        self.pilot(d)
        self.clock.t += dt
        return d

    def pilot(self, d) -> None:
        """The pilot's one selection of OFFBOARD, when the daemon first waits for it."""
        if not self.handed_over and d.state is State.WAIT_OFFBOARD:
            self.offboard = self.handed_over = True

    def run_until(self, cond, max_s=30.0):
        d = None
        for _ in range(int(max_s / 0.05)):
            d = self.step()
            if cond(d):
                return d
        raise AssertionError(f"condition not reached; state={d.state if d else None}")


def test_flies_to_goal_around_obstacle(tmp_path):
    rig = Rig(tmp_path=tmp_path)
    d = rig.run_until(lambda d: d.done, max_s=25.0)
    assert d.state is State.ARRIVED and d.exit_reason == "reached"
    rig.daemon.shutdown("reached", release_wait_s=0.0)
    last = rig.link.velocities()[-1].fields["vel_ned_m_s"]
    assert last == (0.0, 0.0, 0.0)
    hold = rig.link.commands()[-1].fields
    assert hold["command"] == MAV_CMD_DO_SET_MODE
    assert hold["params"][1:3] == (PX4_MAIN_AUTO, PX4_SUB_LOITER)
    s = rig.daemon.summary("reached")
    assert s["reached"] and s["exit_code"] == 0 and s["path_length_m"] > 7.5
    assert 0.0 < s["min_clearance_m"] < 5.0 and s["planner_hz_median"] > 5
    assert s["cpu_s"] > 0.0 and s["cpu_share"] > 0.0
    rig.daemon.flightlog.close()
    kinds = {r["kind"] for r in read_flight_log(rig.log_path)}
    assert {"state", "setpoint", "odometry", "scan", "plan"} <= kinds


def test_csv_flight_log_of_a_whole_flight(tmp_path):
    rig = Rig(tmp_path=tmp_path, csv_log=True)
    rig.run_until(lambda d: d.done, max_s=25.0)
    rig.daemon.flightlog.close()
    rows = read_flight_csv(rig.log_path)
    assert len(rows) > 50
    flying = [r for r in rows if r["state"] == "FLYING"]
    assert flying and all(np.isfinite(r["sp_vn_m_s"]) for r in flying[1:])
    assert any(np.isfinite(r["planner_ms"]) for r in flying)
    clearances = [r["min_clearance_m"] for r in rows if np.isfinite(r["min_clearance_m"])]
    assert clearances and min(clearances) == pytest.approx(
        rig.daemon.summary("reached")["min_range_m"], abs=1e-3)  # the log keeps the range
    assert rows[-1]["north_m"] > 7.0 and rows[-1]["goal_north_m"] == GOAL[0]


def test_every_setpoint_respects_the_speed_clamp():
    rig = Rig(SupervisorParams())
    rig.run_until(lambda d: d.done, max_s=25.0)
    speeds = [math.hypot(*m.fields["vel_ned_m_s"][:2]) for m in rig.link.velocities()]
    assert max(speeds) <= rig.daemon.supervisor.params.limits.speed_max_m_s + 1e-9


def test_face_travel_sends_a_bounded_yaw_rate():
    rig = Rig(control=ControlParams(face_travel=True, yaw_rate_max_rad_s=0.4))
    rig.run_until(lambda d: d.state is State.FLYING and d.setpoint is Setpoint.PLAN)
    for _ in range(20):
        rig.step()
    flying = [m.fields for m in rig.link.velocities()[-20:]]
    assert all(f["type_mask"] == 0x05C7 for f in flying)
    assert all(abs(f["yaw_rate_rad_s"]) <= 0.4 for f in flying)
    assert any(f["yaw_rate_rad_s"] != 0.0 for f in flying)
    plain = Rig()
    plain.run_until(lambda d: d.state is State.FLYING and d.setpoint is Setpoint.PLAN)
    assert plain.link.velocities()[-1].fields["type_mask"] == 0x0DC7


def test_pilot_takeover_stops_setpoints_within_one_tick():
    rig = Rig()
    rig.run_until(lambda d: d.state is State.FLYING and d.setpoint is Setpoint.PLAN)
    for _ in range(10):
        rig.step()
    n_before = len(rig.link.velocities())
    rig.offboard = False
    d = rig.step()
    assert d.state is State.PILOT and d.done
    assert len(rig.link.velocities()) == n_before
    n_commands = len(rig.link.commands())
    rig.daemon.shutdown("pilot_takeover", release_wait_s=0.0)
    for _ in range(10):
        rig.step()
    assert len(rig.link.velocities()) == n_before
    assert len(rig.link.commands()) == n_commands


def test_scan_dropout_brakes_then_resumes():
    rig = Rig(SupervisorParams(hold_after_stale_s=5.0))
    rig.run_until(lambda d: d.state is State.FLYING and d.setpoint is Setpoint.PLAN)
    for _ in range(10):
        rig.step()
    rig.scans_on = False
    d = rig.run_until(lambda d: d.state is State.BRAKING, max_s=1.0)
    assert d.setpoint is Setpoint.ZERO
    # zero velocity, less the little integral PX4's loop holds so soon after take-off
    assert np.hypot(*rig.link.velocities()[-1].fields["vel_ned_m_s"][:2]) < 0.05
    texts = [m.fields["text"] for m in rig.link.sent if m.kind == "statustext"]
    assert any("BRAKING" in t for t in texts)
    rig.scans_on = True
    d = rig.run_until(lambda d: d.state is State.FLYING, max_s=1.0)
    d = rig.run_until(lambda d: d.done, max_s=25.0)
    assert d.exit_reason == "reached"


class ExplodingPlanner(WrappedPlanner):
    def __init__(self, inner, fail_from: int, fail_to: int, nan: bool = False):
        super().__init__(inner)
        self.calls, self.fail_from, self.fail_to, self.nan = 0, fail_from, fail_to, nan

    def plan(self, state, goal, field):
        self.calls += 1
        res = self.inner.plan(state, goal, field)
        if self.fail_from <= self.calls < self.fail_to:
            if self.nan:
                return PlanResult(res.controls_ned_m_s * np.nan, res.dt_s, res.path_ned_m,
                                  res.samples_path_ned_m, res.sample_costs,
                                  res.collision_free_share)
            raise FloatingPointError("boom")
        return res


@pytest.mark.parametrize("nan", [False, True])
def test_planner_failure_brakes(nan):
    cfg = PlannerConfig(kind="scp").with_changes(mppi={"num_samples": 20},
                                                 dynamics={"horizon_steps": 40})
    planner = ExplodingPlanner(make_planner(cfg, np.random.default_rng(0)), 8, 12, nan=nan)
    rig = Rig(planner=planner)
    d = rig.run_until(lambda d: d.state is State.BRAKING, max_s=5.0)
    assert ("non-finite" if nan else "exception") in d.transition.reason
    # zero velocity, less the little integral PX4's loop holds so soon after take-off
    assert np.hypot(*rig.link.velocities()[-1].fields["vel_ned_m_s"][:2]) < 0.05
    rig.run_until(lambda d: d.state is State.FLYING, max_s=2.0)


def test_stale_odometry_then_hold_request():
    rig = Rig(SupervisorParams(hold_after_stale_s=0.5))
    rig.run_until(lambda d: d.state is State.FLYING)
    rig.link.inject = lambda *e: FakeLink.inject(
        rig.link, *[x for x in e if not isinstance(x, ev.Odometry)])
    d = rig.run_until(lambda d: d.state is State.HOLDING, max_s=2.0)
    modes = [m.fields["params"][1:3] for m in rig.link.commands()
             if m.fields["command"] == MAV_CMD_DO_SET_MODE]
    assert (PX4_MAIN_AUTO, PX4_SUB_LOITER) in modes and d.setpoint is Setpoint.ZERO


def test_helpers():
    res = PlanResult(np.arange(6, dtype=float).reshape(3, 2).repeat(1, 0)[:, [0, 1, 1]], 0.1,
                     np.zeros((4, 3)), np.zeros((1, 4, 3)), np.zeros(1), 1.0)
    np.testing.assert_allclose(sample_plan(res, 10.0, 10.15), res.controls_ned_m_s[1])
    np.testing.assert_allclose(sample_plan(res, 10.0, 9.0), res.controls_ned_m_s[0])
    assert sample_plan(res, 10.0, 10.31) is None
    assert classify_mode(None) is Mode.UNKNOWN
    assert classify_mode(status(0.0, offboard=False, hold=True)) is Mode.HOLD
    assert classify_mode(status(0.0, offboard=False)) is Mode.OTHER
    assert exit_code("reached") == 0 and exit_code("pilot_takeover") == 4
    assert exit_code("something odd") == 1


def test_summary_reports_early_messages_apart_from_rejected_input():
    rig = Rig()
    rig.link.counters.update({"messages": 400, "before_autopilot": 7, "rejected_stranger": 3,
                              "bad_data": 2, "rejected_odometry": 1, "sent": 50})
    s = rig.daemon.summary("reached")
    assert s["rejected"] == {"rejected_stranger": 3, "bad_data": 2, "rejected_odometry": 1}
    assert s["before_autopilot"] == 7


class HoverPlanner(WrappedPlanner):
    """Plans as the inner planner does, but always sends a hover: a planner that cannot
    capture the goal by itself (vanilla MPPI's near-goal hover)."""

    def plan(self, state, goal, field):
        r = self.inner.plan(state, goal, field)
        return PlanResult(np.zeros_like(r.controls_ned_m_s), r.dt_s, r.path_ned_m,
                          r.samples_path_ned_m, r.sample_costs, r.collision_free_share)


def _hover_rig():
    cfg = PlannerConfig(kind="scp").with_changes(
        mppi={"num_samples": 10}, dynamics={"horizon_steps": 20, "dt_s": 0.05})
    rig = Rig(planner=HoverPlanner(make_planner(cfg, np.random.default_rng(3))))
    rig.pos = np.array([6.6, 0.0, -2.2])  # 1.4 m short of the goal, 0.7 m too high
    return rig


def test_goal_capture_finishes_a_flight_the_planner_hovers_short_of():
    from companion.supervisor.capture import CaptureParams

    rig = _hover_rig()
    d = rig.run_until(lambda d: d.done, max_s=10.0)
    assert d.state is State.ARRIVED and d.exit_reason == "reached"
    off = _hover_rig()
    off.daemon.capture = CaptureParams(capture_radius_m=0.0)
    with pytest.raises(AssertionError, match="condition not reached"):
        off.run_until(lambda d: d.done, max_s=5.0)
