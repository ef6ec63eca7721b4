"""Supervisor state machine driven by hand-made observations and injected time."""

import math
from dataclasses import replace

import numpy as np
import pytest

from companion.supervisor import (
    LimitParams,
    Mode,
    Request,
    Setpoint,
    State,
    Supervisor,
    SupervisorParams,
)
from tests.unit.companion.observations import GOAL, engage, obs


def flying(params: SupervisorParams | None = None, t: float = 0.0) -> Supervisor:
    """A supervisor that has reached FLYING (vehicle already airborne and offboard)."""
    sup = Supervisor(params or SupervisorParams())
    d = engage(sup, t)
    assert d.state is State.FLYING
    return sup


def test_waits_for_link_then_data():
    sup = Supervisor(SupervisorParams())
    pilot = dict(mode=Mode.OTHER)
    d = sup.step(obs(0.0, link_alive=False, **pilot))
    assert d.state is State.WAIT_LINK and d.setpoint is Setpoint.NONE
    d = sup.step(obs(0.1, odometry_age_s=math.inf, scan_age_s=math.inf, **pilot))
    assert d.state is State.WAIT_DATA and d.transition.reason.startswith("reason=link_up")
    d = sup.step(obs(0.2, scan_age_s=math.inf, **pilot))
    assert d.state is State.WAIT_DATA and d.setpoint is Setpoint.NONE
    d = sup.step(obs(0.3, **pilot))
    assert d.state is State.WAIT_OFFBOARD and d.setpoint is Setpoint.ZERO
    d = sup.step(obs(0.4))
    assert d.state is State.FLYING and d.setpoint is Setpoint.PLAN


def test_auto_arm_takeoff_prestream_engage_sequence():
    p = SupervisorParams(auto_arm_takeoff=True, takeoff_alt_m=2.0, prestream_s=1.0)
    sup = Supervisor(p)
    ground = dict(mode=Mode.OTHER, armed=False, in_air=False, pos_ned_m=np.zeros(3))
    sup.step(obs(0.0, **ground))
    d = sup.step(obs(0.1, **ground, armable=False))
    assert d.state is State.WAIT_ARMABLE
    d = sup.step(obs(0.2, **ground))
    assert d.state is State.ARMING and d.requests == (Request.ARM,)
    d = sup.step(obs(0.3, **ground))
    assert d.requests == ()  # not re-sent before request_retry_s
    d = sup.step(obs(1.3, **ground))
    assert d.requests == (Request.ARM,)
    armed = dict(ground, armed=True)
    d = sup.step(obs(1.4, **armed))
    assert d.state is State.TAKEOFF and d.requests == (Request.TAKEOFF,)
    d = sup.step(obs(3.0, **dict(armed, mode=Mode.TAKEOFF, in_air=True,
                                  pos_ned_m=np.array([0, 0, -1.0]))))
    assert d.state is State.TAKEOFF and d.setpoint is Setpoint.NONE and d.requests == ()
    up = dict(armed, mode=Mode.HOLD, in_air=True, pos_ned_m=np.array([0, 0, -1.9]))
    d = sup.step(obs(4.0, **up))
    assert d.state is State.PRESTREAM and d.setpoint is Setpoint.ZERO
    d = sup.step(obs(4.5, **up))
    assert d.state is State.PRESTREAM and np.all(d.vel_ned_m_s == 0)
    d = sup.step(obs(5.0, **up))
    assert d.state is State.ENGAGING and d.requests == (Request.ENGAGE,)
    d = sup.step(obs(6.1, **up))
    assert d.state is State.ENGAGING and d.requests == (Request.ENGAGE,)
    d = sup.step(obs(6.2, **dict(up, mode=Mode.OFFBOARD)))
    assert d.state is State.FLYING


def test_takeoff_ends_when_the_autopilot_ends_it_from_half_the_altitude():
    p = SupervisorParams(auto_arm_takeoff=True, takeoff_alt_m=2.0)
    sup = Supervisor(p)
    ground = dict(mode=Mode.OTHER, armed=False, in_air=False, pos_ned_m=np.zeros(3))
    sup.step(obs(0.0, **ground))
    sup.step(obs(0.1, **ground))
    assert sup.step(obs(0.2, **dict(ground, armed=True))).state is State.TAKEOFF
    air = dict(ground, armed=True, in_air=True)
    guided_hold = dict(air, mode=Mode.HOLD, pos_ned_m=np.array([0, 0, -1.2]))
    assert sup.step(obs(2.0, **guided_hold)).state is State.TAKEOFF  # not after TAKEOFF mode
    climbing = dict(air, mode=Mode.TAKEOFF, pos_ned_m=np.array([0, 0, -1.5]))
    assert sup.step(obs(3.0, **climbing)).state is State.TAKEOFF
    low_hold = dict(air, mode=Mode.HOLD, pos_ned_m=np.array([0, 0, -0.9]))
    assert sup.step(obs(4.0, **low_hold)).state is State.TAKEOFF
    d = sup.step(obs(5.0, **dict(air, mode=Mode.HOLD, pos_ned_m=np.array([0, 0, -1.1]))))
    assert d.state is State.PRESTREAM and d.setpoint is Setpoint.ZERO
    assert d.transition.reason == "reason=autopilot_takeoff_done alt_m=1.10"


def _in_takeoff(params: SupervisorParams | None = None, mode: Mode = Mode.OTHER) -> Supervisor:
    """A supervisor that armed the vehicle (on the ground, in ``mode``) and asked for takeoff."""
    sup = Supervisor(params or SupervisorParams(auto_arm_takeoff=True, takeoff_alt_m=2.0))
    ground = dict(mode=mode, armed=False, in_air=False, pos_ned_m=np.zeros(3))
    sup.step(obs(0.0, **ground))
    sup.step(obs(0.1, **ground))
    assert sup.step(obs(0.2, **ground)).requests == (Request.ARM,)
    d = sup.step(obs(0.3, **dict(ground, armed=True)))
    assert d.state is State.TAKEOFF and d.requests == (Request.TAKEOFF,)
    return sup


@pytest.mark.parametrize("pilot_mode", [Mode.OTHER, Mode.LAND])
def test_a_pilot_mode_during_the_autopilots_takeoff_is_a_takeover(pilot_mode):
    """PX4: AUTO.TAKEOFF, then the pilot's POSCTL or Land: ours no more, even when it comes
    down again (no second takeoff), and the Hold that may follow ends nothing."""
    sup = _in_takeoff()
    air = dict(armed=True, in_air=True, pos_ned_m=np.array([0, 0, -1.5]))
    assert sup.step(obs(3.0, **dict(air, mode=Mode.TAKEOFF))).state is State.TAKEOFF
    d = sup.step(obs(3.5, **dict(air, mode=pilot_mode)))
    assert d.state is State.PILOT and d.exit_reason == "pilot_takeover"
    assert d.requests == (Request.CANCEL_MODE,) and d.setpoint is Setpoint.NONE
    assert d.transition.reason == f"reason=pilot_takeover mode={pilot_mode.value}"
    landed = dict(air, in_air=False, pos_ned_m=np.zeros(3))
    for t, kw in ((4.0, dict(air, mode=Mode.HOLD, pos_ned_m=np.array([0, 0, -1.9]))),
                  (9.0, dict(landed, mode=pilot_mode)), (12.0, dict(landed, mode=Mode.HOLD))):
        d = sup.step(obs(t, **kw))
        assert d.state is State.PILOT and d.requests == () and d.setpoint is Setpoint.NONE


def test_hold_during_a_guided_takeoff_is_the_pilots():
    """ArduCopter takes off in GUIDED and stays in it: a LOITER at 95 % of the altitude is the
    pilot's, not a takeoff done (which would ask for GUIDED again)."""
    sup = _in_takeoff(mode=Mode.OFFBOARD)
    air = dict(armed=True, in_air=True, mode=Mode.OFFBOARD)
    assert sup.step(obs(2.0, **dict(air, pos_ned_m=np.array([0, 0, -1.0])))).state \
        is State.TAKEOFF
    d = sup.step(obs(3.0, **dict(air, mode=Mode.HOLD, pos_ned_m=np.array([0, 0, -1.9]))))
    assert d.state is State.PILOT and d.requests == (Request.CANCEL_MODE,)


def test_a_pilot_mode_before_a_guided_takeoff_leaves_the_vehicle_to_the_pilot():
    """Armed in GUIDED on the ground, the pilot selects LOITER: no GUIDED asked again."""
    sup = _in_takeoff(mode=Mode.OFFBOARD)
    d = sup.step(obs(0.5, mode=Mode.HOLD, armed=True, in_air=False, pos_ned_m=np.zeros(3)))
    assert d.state is State.PILOT and d.requests == (Request.CANCEL_MODE,)
    d = sup.step(obs(5.0, mode=Mode.HOLD, armed=True, in_air=False, pos_ned_m=np.zeros(3)))
    assert d.requests == ()


def test_modes_before_the_autopilot_climbs_are_no_takeover():
    """Until its takeoff mode is seen, the mode is what arming left (PX4: Hold or a pilot
    mode on the ground; HEARTBEAT may lag the climb): the takeoff is asked again."""
    sup = _in_takeoff(mode=Mode.HOLD)
    d = sup.step(obs(1.5, mode=Mode.OTHER, armed=True, in_air=False, pos_ned_m=np.zeros(3)))
    assert d.state is State.TAKEOFF and d.requests == (Request.TAKEOFF,)
    d = sup.step(obs(2.0, mode=Mode.HOLD, armed=True, in_air=True,
                     pos_ned_m=np.array([0, 0, -0.4])))
    assert d.state is State.TAKEOFF and d.requests == ()


def test_a_takeoff_taken_over_is_flown_again_when_the_pilot_hands_it_back():
    sup = _in_takeoff(SupervisorParams(auto_arm_takeoff=True, takeoff_alt_m=2.0,
                                       reengage_after_pilot=True))
    air = dict(armed=True, in_air=True, pos_ned_m=np.array([0, 0, -1.5]))
    sup.step(obs(3.0, **dict(air, mode=Mode.TAKEOFF)))
    d = sup.step(obs(3.5, **dict(air, mode=Mode.OTHER)))
    assert d.state is State.WAIT_DATA and d.requests == (Request.CANCEL_MODE,)
    assert sup.step(obs(5.0, **dict(air, mode=Mode.OTHER))).state is State.WAIT_DATA
    assert sup.step(obs(6.0, **dict(air, mode=Mode.OFFBOARD))).state is State.FLYING


def test_the_autopilots_land_failsafe_during_takeoff_is_position_lost():
    sup = _in_takeoff()
    air = dict(armed=True, in_air=True, pos_ned_m=np.array([0, 0, -1.5]))
    sup.step(obs(3.0, **dict(air, mode=Mode.TAKEOFF)))
    d = sup.step(obs(3.5, **dict(air, mode=Mode.LAND, position_fault="gps_no_fix")))
    assert d.state is State.PILOT and d.exit_reason == "position_lost"


def test_without_auto_takeoff_waits_for_pilot_airborne():
    sup = Supervisor(SupervisorParams(auto_arm_takeoff=False))
    ground = dict(mode=Mode.OTHER, armed=False, in_air=False)
    sup.step(obs(0.0, **ground))
    d = sup.step(obs(0.1, **ground))
    assert d.state is State.WAIT_AIRBORNE and d.requests == ()
    d = sup.step(obs(5.0, **ground))
    assert d.state is State.WAIT_AIRBORNE and d.requests == ()
    d = sup.step(obs(6.0, mode=Mode.OTHER))
    assert d.state is State.WAIT_OFFBOARD and d.requests == ()


def test_not_armable_times_out():
    p = SupervisorParams(auto_arm_takeoff=True, armable_timeout_s=5.0)
    sup = Supervisor(p)
    ground = dict(mode=Mode.OTHER, armed=False, in_air=False, armable=False)
    sup.step(obs(0.0, **ground))
    sup.step(obs(0.1, **ground))
    d = sup.step(obs(5.2, **ground))
    assert d.state is State.FAILED and d.done and d.exit_reason == "not_armable"


def test_engage_refused_times_out():
    sup = flying(SupervisorParams(engage_timeout_s=2.0, prestream_s=0.5, hold_after_stale_s=0.0))
    sup.step(obs(0.1, scan_age_s=1.0))
    assert sup.step(obs(0.15, scan_age_s=1.0)).state is State.HOLDING
    o = dict(mode=Mode.HOLD)
    assert sup.step(obs(0.3, **o)).state is State.PRESTREAM
    d = sup.step(obs(0.8, **o))
    assert d.state is State.ENGAGING
    d = sup.step(obs(2.9, **o))
    assert d.state is State.FAILED and d.exit_reason == "engage_refused"


def test_pilot_takeover_stops_at_once_and_stays_stopped():
    sup = flying()
    d = sup.step(obs(1.0, mode=Mode.OTHER))
    assert d.state is State.PILOT and d.setpoint is Setpoint.NONE and d.vel_ned_m_s is None
    assert d.done and d.exit_reason == "pilot_takeover"
    d = sup.step(obs(2.0, mode=Mode.OFFBOARD))
    assert d.state is State.PILOT and d.setpoint is Setpoint.NONE and d.requests == ()


def test_pilot_takeover_reengages_only_when_configured_and_handed_back():
    sup = flying(SupervisorParams(reengage_after_pilot=True))
    d = sup.step(obs(1.0, mode=Mode.OTHER))
    assert d.setpoint is Setpoint.NONE and not d.done
    for t in (1.5, 3.0, 10.0):
        d = sup.step(obs(t, mode=Mode.OTHER))
        assert d.setpoint is Setpoint.NONE and d.requests == ()
    d = sup.step(obs(11.0, mode=Mode.OFFBOARD))
    assert d.state is State.FLYING and d.setpoint is Setpoint.PLAN


def test_stale_scan_brakes_then_holds_then_resumes():
    sup = flying(SupervisorParams(hold_after_stale_s=2.0))
    d = sup.step(obs(1.0, scan_age_s=0.7))
    assert d.state is State.BRAKING and d.setpoint is Setpoint.ZERO
    assert np.all(d.vel_ned_m_s == 0) and "stale_scan" in d.transition.reason
    d = sup.step(obs(2.9, scan_age_s=2.6))
    assert d.state is State.BRAKING and d.requests == ()
    d = sup.step(obs(3.0, scan_age_s=2.7))
    assert d.state is State.HOLDING and d.requests == (Request.HOLD,)
    d = sup.step(obs(3.5, scan_age_s=3.2, mode=Mode.HOLD))
    assert d.state is State.HOLDING and d.requests == ()
    d = sup.step(obs(5.0, mode=Mode.HOLD))
    assert d.state is State.PRESTREAM
    d = sup.step(obs(6.0, mode=Mode.HOLD))
    assert d.state is State.ENGAGING and d.requests == (Request.ENGAGE,)
    d = sup.step(obs(6.3, mode=Mode.OFFBOARD))
    assert d.state is State.FLYING


def test_short_stale_odometry_brakes_and_resumes_without_hold():
    sup = flying()
    d = sup.step(obs(1.0, odometry_age_s=0.6))
    assert d.state is State.BRAKING and "stale_odometry" in d.transition.reason
    d = sup.step(obs(1.5))
    assert d.state is State.FLYING and d.setpoint is Setpoint.PLAN


def test_pilot_mode_change_while_holding_is_takeover():
    sup = flying(SupervisorParams(hold_after_stale_s=0.0))
    sup.step(obs(1.0, scan_age_s=1.0))
    d = sup.step(obs(1.1, scan_age_s=1.1))
    assert d.state is State.HOLDING
    d = sup.step(obs(1.2, scan_age_s=1.2, mode=Mode.OTHER))
    assert d.state is State.PILOT and d.setpoint is Setpoint.NONE


@pytest.mark.parametrize(
    ("fault", "reason"),
    [("overrun", "planner_overrun"), ("exception: boom", "planner_exception"),
     ("non-finite", "planner_non-finite")],
)
def test_planner_fault_brakes(fault, reason):
    sup = flying()
    d = sup.step(obs(1.0, planner_fault=fault))
    assert d.state is State.BRAKING and reason in d.transition.reason
    assert d.setpoint is Setpoint.ZERO
    d = sup.step(obs(1.1))
    assert d.state is State.FLYING


def test_expired_plan_brakes():
    sup = flying()
    d = sup.step(obs(1.0, plan_vel_ned_m_s=None))
    assert d.state is State.BRAKING and "no_plan" in d.transition.reason


def test_link_loss_while_flying_is_terminal_by_default():
    sup = flying()
    d = sup.step(obs(1.0, link_alive=False))
    # zero velocity anyway: ends ArduPilot's 3 s coast if the autopilot still hears us
    assert d.state is State.LINK_LOST and d.done and d.setpoint is Setpoint.ZERO
    d = sup.step(obs(2.0))
    assert d.state is State.LINK_LOST and d.setpoint is Setpoint.NONE


def test_link_loss_reengages_when_configured():
    sup = flying(SupervisorParams(reengage_after_link_loss=True, prestream_s=0.5))
    d = sup.step(obs(1.0, link_alive=False))
    assert d.state is State.WAIT_LINK and not d.done
    d = sup.step(obs(5.0, mode=Mode.HOLD))
    assert d.state is State.WAIT_DATA
    d = sup.step(obs(5.05, mode=Mode.HOLD))
    assert d.state is State.PRESTREAM and d.setpoint is Setpoint.NONE
    d = sup.step(obs(5.1, mode=Mode.HOLD))
    assert d.state is State.PRESTREAM and d.setpoint is Setpoint.ZERO  # the stream starts
    d = sup.step(obs(5.6, mode=Mode.HOLD))
    assert d.state is State.ENGAGING
    d = sup.step(obs(5.7))
    assert d.state is State.FLYING


def test_arrival_is_terminal_with_zero_velocity():
    sup = flying()
    d = sup.step(obs(1.0, pos_ned_m=GOAL + np.array([0.3, 0.0, 0.0])))
    assert d.state is State.ARRIVED and d.done and d.exit_reason == "reached"
    assert d.setpoint is Setpoint.ZERO


def test_geofence_stops():
    p = SupervisorParams(limits=LimitParams(geofence_radius_m=10.0))
    sup = flying(p)
    d = sup.step(obs(1.0, pos_ned_m=np.array([10.5, 0.0, -1.5])))
    assert d.state is State.GEOFENCE and d.exit_reason == "geofence"
    assert d.setpoint is Setpoint.ZERO


def _hover(sup, t0, t1, north_m=1.0, **kw):
    """Steps every 0.5 s from t0 to t1 at north_m; the last Decision."""
    for t in np.arange(t0, t1 + 1e-9, 0.5):
        d = sup.step(obs(float(t), pos_ned_m=np.array([north_m, 0.0, -1.5]), **kw))
        if d.state not in (State.FLYING, State.GUARD):
            return d
    return d


def test_no_progress_toward_the_waypoint_gives_up_into_hold():
    sup = flying(SupervisorParams(no_progress_s=20.0, no_progress_m=0.5))
    d = _hover(sup, 0.5, 10.0, north_m=1.0)
    d = _hover(sup, 10.5, 15.0, north_m=1.4)  # 0.4 m closer: not progress
    assert d.state is State.FLYING
    d = _hover(sup, 15.5, 20.5, north_m=1.4)
    assert d.state is State.NO_PROGRESS and d.exit_reason == "no_progress"
    assert d.setpoint is Setpoint.ZERO  # still ours: zero, then the daemon releases to hold
    assert "goal_dist_m=18.60" in d.transition.reason and "was_m=19.00" in d.transition.reason
    assert sup.step(obs(21.0, mode=Mode.HOLD)).setpoint is Setpoint.NONE


def test_progress_a_new_waypoint_or_a_hold_restarts_the_no_progress_clock():
    p = SupervisorParams(no_progress_s=20.0, no_progress_m=0.5)
    sup = flying(p)
    assert _hover(sup, 0.5, 15.0, north_m=1.0).state is State.FLYING
    assert _hover(sup, 15.5, 34.0, north_m=1.6).state is State.FLYING  # 0.6 m closer at 15.5
    d = _hover(sup, 34.5, 35.5, north_m=1.6)
    assert d.state is State.NO_PROGRESS, d.transition
    # the next waypoint starts its own clock
    sup = flying(p)
    _hover(sup, 0.5, 15.0, north_m=1.0)
    assert _hover(sup, 15.5, 34.0, goal_ned_m=np.array([1.0, 20.0, -1.5])).state is State.FLYING
    # stale data brakes: the time spent braking / holding is not counted
    sup = flying(p)
    _hover(sup, 0.5, 15.0)
    assert sup.step(obs(15.5, scan_age_s=5.0)).state is State.BRAKING
    assert sup.step(obs(16.0)).state is State.FLYING
    assert _hover(sup, 16.5, 35.5).state is State.FLYING
    assert _hover(sup, 36.0, 37.0).state is State.NO_PROGRESS
    # 0 switches it off
    sup = flying(replace(p, no_progress_s=0.0))
    assert _hover(sup, 0.5, 300.0).state is State.FLYING


def test_clearance_guard_backs_away_then_releases():
    p = SupervisorParams(limits=LimitParams(guard_clearance_m=0.5, guard_release_m=0.2,
                                            guard_speed_m_s=0.4))
    sup = flying(p)
    pos = np.array([1.0, 0.0, -1.5])
    d = sup.step(obs(1.0, clearance_m=0.3, nearest_hit_ne_m=np.array([1.3, 0.0]), pos_ned_m=pos))
    assert d.state is State.GUARD and d.setpoint is Setpoint.BACKAWAY
    np.testing.assert_allclose(d.vel_ned_m_s, [-0.4, 0.0, 0.0], atol=1e-12)
    d = sup.step(obs(1.1, clearance_m=0.6, nearest_hit_ne_m=np.array([1.6, 0.0]), pos_ned_m=pos))
    assert d.state is State.GUARD
    d = sup.step(obs(1.2, clearance_m=0.8, pos_ned_m=pos))
    assert d.state is State.FLYING and d.setpoint is Setpoint.PLAN


def test_plan_setpoint_is_clamped():
    p = SupervisorParams(limits=LimitParams(speed_max_m_s=1.0, alt_max_m=5.0))
    sup = flying(p)
    d = sup.step(obs(1.0, plan_vel_ned_m_s=np.array([3.0, 4.0, -2.0]),
                     pos_ned_m=np.array([1.0, 0.0, -5.5])))
    np.testing.assert_allclose(np.hypot(*d.vel_ned_m_s[:2]), 1.0)
    assert d.vel_ned_m_s[2] > 0  # above the ceiling: must descend


def test_every_transition_is_logged_at_warning(caplog):
    sup = Supervisor(SupervisorParams())
    with caplog.at_level("WARNING", logger="companion.supervisor.machine"):
        sup.step(obs(0.0, mode=Mode.OTHER))
        sup.step(obs(0.1, mode=Mode.OTHER))
        sup.step(obs(0.2))
        sup.step(obs(0.3, mode=Mode.OTHER))
    msgs = [r.getMessage() for r in caplog.records]
    assert msgs == [
        "supervisor from=WAIT_LINK to=WAIT_DATA reason=link_up",
        "supervisor from=WAIT_DATA to=WAIT_OFFBOARD reason=airborne_not_ours mode=other "
        "odom_age_s=0.05 scan_age_s=0.05",
        "supervisor from=WAIT_OFFBOARD to=FLYING reason=pilot_selected_offboard",
        "supervisor from=FLYING to=PILOT reason=pilot_takeover mode=other",
    ]


def test_params_validation_names_the_field():
    with pytest.raises(ValueError, match="prestream_s"):
        SupervisorParams(prestream_s=-1)
    with pytest.raises(ValueError, match="on_arrival"):
        SupervisorParams(on_arrival="crash")
    with pytest.raises(ValueError, match="alt_min_m"):
        LimitParams(alt_min_m=5.0, alt_max_m=4.0)
    assert replace(SupervisorParams(), on_arrival="land").on_arrival == "land"


def test_a_hold_still_on_its_way_when_the_data_returns_is_ours():
    """The race seen on ArduCopter SITL: HOLDING asked for BRAKE, the data came back 0.1 s later
    with the firmware still in GUIDED, then BRAKE took effect. The supervisor waits for the
    hold it asked for instead of flying on and reading BRAKE as a pilot's mode change."""
    sup = flying(SupervisorParams(hold_after_stale_s=0.0, hold_settle_s=2.5))
    sup.step(obs(1.0, scan_age_s=1.0))
    d = sup.step(obs(1.1, scan_age_s=1.1))
    assert d.state is State.HOLDING and d.requests == (Request.HOLD,)
    for t in (1.2, 2.0, 3.5):  # healthy, still OFFBOARD: zero velocity, no new request
        d = sup.step(obs(t))
        assert d.state is State.HOLDING and d.setpoint is Setpoint.ZERO and d.requests == ()
    d = sup.step(obs(3.7, mode=Mode.HOLD))  # the hold lands: ours, re-engage as after any hold
    assert d.state is State.PRESTREAM and not d.done


def test_a_hold_that_never_lands_is_cancelled_before_flying_on():
    sup = flying(SupervisorParams(hold_after_stale_s=0.0, hold_settle_s=2.5))
    sup.step(obs(1.0, scan_age_s=1.0))
    assert sup.step(obs(1.1, scan_age_s=1.1)).state is State.HOLDING
    assert sup.step(obs(3.5)).state is State.HOLDING
    d = sup.step(obs(3.6))
    assert d.state is State.FLYING and d.setpoint is Setpoint.PLAN
    assert d.requests == (Request.CANCEL_MODE,)  # the adapter stops re-sending the hold


def test_disarmed_in_a_landing_mode_during_takeoff_is_no_takeover():
    """Disarmed in Land (crash, kill switch): the takeoff's own disarm rule judges it."""
    sup = _in_takeoff()
    sup.step(obs(3.0, mode=Mode.TAKEOFF, armed=True, in_air=True,
                 pos_ned_m=np.array([0, 0, -1.0])))
    d = sup.step(obs(3.5, mode=Mode.LAND, armed=False, in_air=False, pos_ned_m=np.zeros(3)))
    assert d.state is State.FAILED and d.exit_reason == "disarmed_during_takeoff"


def test_a_takeoff_taken_over_on_the_ground_is_not_flown_from_the_ground():
    """Handed back (GUIDED) before the pilot took off: nothing to fly until airborne."""
    sup = _in_takeoff(SupervisorParams(auto_arm_takeoff=True, takeoff_alt_m=2.0,
                                       reengage_after_pilot=True), mode=Mode.OFFBOARD)
    ground = dict(armed=True, in_air=False, pos_ned_m=np.zeros(3))
    assert sup.step(obs(0.5, mode=Mode.HOLD, **ground)).state is State.WAIT_DATA
    assert sup.step(obs(1.0, mode=Mode.OFFBOARD, **ground)).state is State.WAIT_DATA
    d = sup.step(obs(3.0, mode=Mode.OFFBOARD, **dict(ground, in_air=True,
                                                       pos_ned_m=np.array([0, 0, -1.5]))))
    assert d.state is State.FLYING
