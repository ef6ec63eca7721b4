"""The raw-scan guard against lag and sideways motion, and the end of a flight when the vehicle
disarms or lands under us (hand-made observations, injected time)."""

import math

import numpy as np

from companion.supervisor import (
    LimitParams,
    Mode,
    Request,
    Setpoint,
    State,
    Supervisor,
    SupervisorParams,
    limit_sweep,
    predicted_clearance_m,
    stop_distance_m,
)
from sim_bridge.mavlink.obstacle_distance import encode_obstacle_distance
from sim_bridge.physics.lidar import LidarParams, cast_scan
from tests.unit.companion.observations import engage, obs

LIM = LimitParams()
# the trunk of the crash in test_link_drop_reengages_when_configured (forest_a)
TRUNK = np.array([[9.064, 0.749, 0.75]])
POS = np.array([9.99, 2.21, -0.9])




def flying(params: SupervisorParams | None = None) -> Supervisor:
    sup = Supervisor(params or SupervisorParams())
    assert engage(sup).state is State.FLYING
    return sup


def trunk_hits(pos, yaw=0.0):
    """Guard points of one 72-sector scan of TRUNK from pos, as the daemon builds them."""
    from companion.daemon import guard_points_ne
    from companion.perception import scan_from_obstacle_distance

    (m,) = encode_obstacle_distance(cast_scan(TRUNK, pos[:2], yaw, LidarParams()))
    scan = scan_from_obstacle_distance(0.0, m["distances"], m["increment"], m["increment_f"],
                                       m["angle_offset"], m["min_distance"], m["max_distance"],
                                       m["frame"])
    return guard_points_ne(scan, pos, yaw)


def swept_clearance(pos, vel, dist_m):
    """Smallest distance from the trunk surface to the straight path pos -> pos + dist along vel."""
    u = vel[:2] / np.linalg.norm(vel[:2])
    rel = TRUNK[0, :2] - pos[:2]
    along = np.clip(rel @ u, 0.0, dist_m)
    return float(np.linalg.norm(rel - along * u)) - TRUNK[0, 2]


def test_sliding_past_a_trunk_is_slowed_to_stop_before_the_guard():
    # the planner's setpoint of the crash, after the speed clamp: almost due west, grazing the
    # trunk's edge; no sector's hit lies ahead of it, so limit_approach alone let it through
    hits = trunk_hits(POS)
    vel = np.array([-0.1629, -1.9934, -0.41])
    assert swept_clearance(POS, vel, stop_distance_m(2.0, LIM)) < 0.1  # would have hit
    out = limit_sweep(vel, POS, hits, LIM)
    speed = float(np.hypot(*out[:2]))
    assert speed < 1.0
    assert swept_clearance(POS, out, stop_distance_m(speed, LIM)) >= LIM.guard_clearance_m - 0.05


def test_no_planner_setpoint_can_steer_into_the_trunk(rng):
    # whatever the planner says (any direction, absurd speeds), the setpoint that goes out
    # can stop before coming within the guard distance of the trunk's surface
    sup = flying()
    for i, pos_ne in enumerate([POS[:2], np.array([9.5, 2.0]), np.array([10.6, 0.4])]):
        pos = np.array([pos_ne[0], pos_ne[1], -1.0])
        hits = trunk_hits(pos)
        for k in range(60):
            ang = rng.uniform(-math.pi, math.pi)
            mag = rng.choice([0.5, 2.0, 50.0])
            plan = np.array([mag * math.cos(ang), mag * math.sin(ang), 0.0])
            d = sup.step(obs(1.0 + 0.01 * (60 * i + k), pos_ned_m=pos, plan_vel_ned_m_s=plan,
                             hits_ne_m=hits, clearance_m=1.0))
            assert d.setpoint is Setpoint.PLAN
            speed = float(np.hypot(*d.vel_ned_m_s[:2]))
            if speed > 1e-6:
                assert swept_clearance(pos, d.vel_ned_m_s, stop_distance_m(speed, LIM)) >= \
                    LIM.guard_clearance_m - 0.1, (pos_ne, plan, d.vel_ned_m_s)


def test_setpoint_toward_a_trunk_survives_a_link_loss():
    # test_link_drop_autopilot_holds (/tmp/pt-safe-0): the link dropped while the setpoint was
    # 2 m/s almost straight at a trunk 2.9 m ahead; PX4 flew it blind for 1 s, then braked
    trunk = np.array([4.841, -6.29])
    pos = np.array([3.46, -2.91, -1.7])
    hits = trunk + 0.75 * np.stack([np.cos(a := np.linspace(0, 2 * np.pi, 72, endpoint=False)),
                                    np.sin(a)], axis=1)
    sup = flying()
    sup.use_autopilot(prestream_s=0.0, link_loss_coast_s=1.3)  # PX4: COM_OF_LOSS_T 1 s + lag
    d = sup.step(obs(1.0, pos_ned_m=pos, plan_vel_ned_m_s=np.array([0.97, -1.75, 0.0]),
                     hits_ne_m=hits, clearance_m=2.9))
    v = d.vel_ned_m_s[:2]
    speed = float(np.linalg.norm(v))
    blind_m = speed * 1.3 + speed**2 / (2 * LIM.link_loss_decel_m_s2)
    u = v / speed
    rel = trunk - pos[:2]
    along = np.clip(rel @ u, 0.0, blind_m)
    assert np.linalg.norm(rel - along * u) - 0.75 >= LIM.link_loss_margin_m - 0.05
    assert speed > 0.5  # still flies, only slower


def test_sweep_keeps_speed_when_the_path_is_clear_and_allows_moving_away():
    hits = np.array([[5.0, 1.0], [5.0, -1.0]])  # a gap 2 m wide straight ahead
    v = limit_sweep(np.array([2.0, 0.0, 0.0]), np.zeros(3), hits, LIM)
    np.testing.assert_allclose(v, [2.0, 0.0, 0.0])
    inside = np.array([[0.3, 0.0]])  # already too close: backing away is not slowed
    np.testing.assert_allclose(limit_sweep(np.array([-0.4, 0.0, 0.0]), np.zeros(3), inside, LIM),
                               [-0.4, 0.0, 0.0])
    assert np.all(limit_sweep(np.array([0.4, 0.0, 0.0]), np.zeros(3), inside, LIM)[:2] == 0)


def test_predicted_clearance_follows_the_actual_velocity():
    hits = np.array([[2.0, 0.2]])
    assert predicted_clearance_m(np.zeros(3), np.array([2.0, 0, 0]), hits, LIM) < 0.25
    assert predicted_clearance_m(np.zeros(3), np.zeros(3), hits, LIM) == math.hypot(2.0, 0.2)
    assert predicted_clearance_m(np.zeros(3), np.array([0, 2.0, 0]), hits, LIM) > 1.9
    assert predicted_clearance_m(np.zeros(3), np.array([2.0, 0, 0]), None, LIM) == math.inf


def test_lagging_vehicle_heading_for_a_hit_trips_the_guard_before_the_raw_clearance():
    # the setpoint already turned away, but the vehicle still flies at 1.4 m/s toward a hit
    sup = flying()
    pos = np.array([1.0, 0.0, -1.5])
    hit = np.array([2.2, 0.1])
    d = sup.step(obs(1.0, pos_ned_m=pos, vel_ned_m_s=np.array([1.4, 0.0, 0.0]),
                     hits_ne_m=hit[None], nearest_hit_ne_m=hit, clearance_m=1.2))
    assert d.state is State.GUARD and "clearance_predicted" in d.transition.reason
    assert d.setpoint is Setpoint.BACKAWAY and d.vel_ned_m_s[0] < 0
    # still moving toward it: stays in GUARD although the raw clearance is fine
    d = sup.step(obs(1.1, pos_ned_m=pos, vel_ned_m_s=np.array([1.0, 0.0, 0.0]),
                     hits_ne_m=hit[None], nearest_hit_ne_m=hit, clearance_m=1.0))
    assert d.state is State.GUARD
    d = sup.step(obs(1.5, pos_ned_m=pos, vel_ned_m_s=np.array([-0.1, 0.0, 0.0]),
                     hits_ne_m=hit[None], nearest_hit_ne_m=hit, clearance_m=1.0))
    assert d.state is State.FLYING and d.setpoint is Setpoint.PLAN


def test_disarm_while_flying_ends_the_flight_at_once():
    for state_kw in ({}, {"clearance_m": 0.3, "nearest_hit_ne_m": np.array([1.3, 0.0])}):
        sup = flying()
        first = sup.step(obs(1.0, **state_kw))  # FLYING or GUARD
        d = sup.step(obs(1.05, armed=False, **state_kw))
        assert d.state is State.DISARMED and d.done and d.exit_reason == "disarmed"
        assert d.setpoint is Setpoint.NONE and d.requests == ()
        assert f"was={first.state.value}" in d.transition.reason
        d = sup.step(obs(2.0, armed=False, in_air=False, **state_kw))
        assert d.state is State.DISARMED and d.setpoint is Setpoint.NONE and d.requests == ()


def test_landing_under_us_ends_the_flight():
    sup = flying(SupervisorParams(hold_after_stale_s=0.0))
    sup.step(obs(1.0, scan_age_s=1.0))
    d = sup.step(obs(1.1, scan_age_s=1.1))
    assert d.state is State.HOLDING
    d = sup.step(obs(1.2, scan_age_s=1.2, mode=Mode.HOLD, in_air=False))
    assert d.state is State.DISARMED and d.exit_reason == "landed"


def test_never_arms_again_after_a_link_loss_with_the_vehicle_down():
    p = SupervisorParams(auto_arm_takeoff=True, reengage_after_link_loss=True)
    sup = flying(p)
    assert sup.step(obs(1.0, link_alive=False)).state is State.WAIT_LINK
    ground = dict(armed=False, in_air=False, mode=Mode.OTHER, pos_ned_m=np.zeros(3))
    d = sup.step(obs(5.0, **ground))
    assert d.state is State.WAIT_DATA
    d = sup.step(obs(5.05, **ground))
    assert d.state is State.DISARMED and d.exit_reason == "disarmed"
    for t in (6.0, 8.0, 20.0):
        d = sup.step(obs(t, **ground))
        assert Request.ARM not in d.requests and Request.TAKEOFF not in d.requests


def test_never_arms_a_vehicle_that_reports_in_air():
    sup = Supervisor(SupervisorParams(auto_arm_takeoff=True))
    air_disarmed = dict(armed=False, in_air=True, mode=Mode.OTHER)
    sup.step(obs(0.0, **air_disarmed))
    d = sup.step(obs(0.1, **air_disarmed))
    assert d.state is State.WAIT_ARMABLE or d.state is State.DISARMED
    d = sup.step(obs(0.2, **air_disarmed))
    assert d.state is State.DISARMED and Request.ARM not in d.requests


def test_guard_with_stale_odometry_brakes_then_holds_instead_of_backing_away():
    # near a trunk the odometry freezes: backing away from a frozen position is blind
    sup = flying(SupervisorParams(hold_after_stale_s=1.0))
    near = dict(clearance_m=0.3, nearest_hit_ne_m=np.array([1.3, 0.0]))
    assert sup.step(obs(1.0, **near)).state is State.GUARD
    d = sup.step(obs(1.05, odometry_age_s=0.6, **near))
    assert d.state is State.BRAKING and "stale_odometry" in d.transition.reason
    assert d.setpoint is Setpoint.ZERO and np.all(d.vel_ned_m_s == 0.0)
    d = sup.step(obs(1.5, odometry_age_s=1.05, **near))
    assert d.state is State.BRAKING and d.setpoint is Setpoint.ZERO
    d = sup.step(obs(2.1, odometry_age_s=1.65, **near))
    assert d.state is State.HOLDING and d.requests == (Request.HOLD,)
    assert d.setpoint is Setpoint.ZERO


def test_guard_with_stale_scan_brakes_then_holds():
    sup = flying(SupervisorParams(hold_after_stale_s=1.0))
    near = dict(clearance_m=0.3, nearest_hit_ne_m=np.array([1.3, 0.0]))
    assert sup.step(obs(1.0, **near)).state is State.GUARD
    d = sup.step(obs(1.05, scan_age_s=0.7, **near))
    assert d.state is State.BRAKING and d.setpoint is Setpoint.ZERO
    d = sup.step(obs(2.1, scan_age_s=1.75, **near))
    assert d.state is State.HOLDING and d.requests == (Request.HOLD,)
    # data fresh again, still close: the guard takes over again (via FLYING's checks)
    d = sup.step(obs(2.5, mode=Mode.HOLD, **near))
    assert d.state is State.PRESTREAM
