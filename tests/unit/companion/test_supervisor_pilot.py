"""Never grab a vehicle from the pilot: engage only after our own takeoff, or when the pilot
selects the offboard mode (hand-made observations, injected time)."""

import math

import numpy as np
import pytest

from companion.supervisor import (
    Mode,
    Request,
    Setpoint,
    State,
    Supervisor,
    SupervisorParams,
)
from tests.unit.companion.observations import engage, obs


@pytest.mark.parametrize("auto_arm", [False, True])
@pytest.mark.parametrize("pilot_mode", [Mode.OTHER, Mode.HOLD])
def test_airborne_vehicle_in_a_pilot_mode_is_never_grabbed(auto_arm, pilot_mode):
    # e.g. systemd restarted us after a pilot takeover: armed, flying, POSCTL / LOITER
    sup = Supervisor(SupervisorParams(auto_arm_takeoff=auto_arm, prestream_s=0.5))
    sup.step(obs(0.0, mode=pilot_mode))
    for i in range(1, 400):  # 20 s
        d = sup.step(obs(0.05 * i, mode=pilot_mode))
        assert d.state is State.WAIT_OFFBOARD, d.state
        assert d.requests == ()
        # zero velocity streamed while waiting: PX4 lets the pilot pick OFFBOARD only then
        assert d.setpoint is Setpoint.ZERO and np.all(d.vel_ned_m_s == 0.0)
    d = sup.step(obs(20.0, mode=Mode.OFFBOARD))
    assert d.state is State.FLYING and d.setpoint is Setpoint.PLAN


def test_waiting_for_offboard_streams_only_while_armed_in_the_air():
    sup = Supervisor(SupervisorParams(auto_arm_takeoff=False))
    ground = dict(mode=Mode.OTHER, armed=False, in_air=False)
    sup.step(obs(0.0, **ground))
    d = sup.step(obs(0.1, **ground))
    assert d.state is State.WAIT_AIRBORNE and d.setpoint is Setpoint.NONE
    d = sup.step(obs(1.0, mode=Mode.OTHER))
    assert d.state is State.WAIT_OFFBOARD and d.requests == ()
    d = sup.step(obs(1.1, mode=Mode.OTHER, in_air=False))
    assert d.state is State.WAIT_OFFBOARD and d.setpoint is Setpoint.NONE
    d = sup.step(obs(1.2, mode=Mode.OFFBOARD))
    assert d.state is State.FLYING


def test_own_takeoff_still_engages_by_itself():
    sup = Supervisor(SupervisorParams(auto_arm_takeoff=True, prestream_s=0.5))
    ground = dict(mode=Mode.OTHER, armed=False, in_air=False, pos_ned_m=np.zeros(3))
    sup.step(obs(0.0, **ground))
    assert sup.step(obs(0.1, **ground)).state is State.WAIT_ARMABLE
    assert sup.step(obs(0.2, **ground)).state is State.ARMING
    assert sup.step(obs(0.3, **dict(ground, armed=True))).state is State.TAKEOFF
    up = dict(mode=Mode.HOLD, pos_ned_m=np.array([0.0, 0.0, -2.0]))
    assert sup.step(obs(3.0, **up)).state is State.PRESTREAM
    d = sup.step(obs(3.6, **up))
    assert d.state is State.ENGAGING and d.requests == (Request.ENGAGE,)


def test_link_loss_reengage_from_the_failsafe_mode_is_still_allowed():
    # configured re-engage: PX4's offboard-loss failsafe leaves the vehicle in POSCTL
    sup = Supervisor(SupervisorParams(reengage_after_link_loss=True, prestream_s=0.5))
    engage(sup)
    assert sup.step(obs(1.0, link_alive=False)).state is State.WAIT_LINK
    sup.step(obs(5.0, mode=Mode.OTHER))
    assert sup.step(obs(5.05, mode=Mode.OTHER)).state is State.PRESTREAM
    assert sup.step(obs(5.1, mode=Mode.OTHER)).setpoint is Setpoint.ZERO  # the stream starts
    assert sup.step(obs(5.6, mode=Mode.OTHER)).state is State.ENGAGING
    assert sup.step(obs(5.7)).state is State.FLYING
    assert math.isfinite(sup.step(obs(5.75)).vel_ned_m_s[0])


def test_link_loss_sends_zero_velocity_for_a_moment_then_nothing():
    for reengage in (False, True):
        sup = Supervisor(SupervisorParams(reengage_after_link_loss=reengage))
        engage(sup)
        for t in (1.0, 1.2, 1.45):
            d = sup.step(obs(t, link_alive=False))
            assert d.setpoint is Setpoint.ZERO and np.all(d.vel_ned_m_s == 0.0), (reengage, t)
        d = sup.step(obs(1.55, link_alive=False))
        assert d.setpoint is Setpoint.NONE
    # never streams when the link was lost before we engaged
    sup = Supervisor(SupervisorParams())
    sup.step(obs(0.0, mode=Mode.OTHER))
    assert sup.step(obs(0.1, link_alive=False)).setpoint is Setpoint.NONE


def test_approach_limit_uses_the_autopilot_coast_time():
    hit = np.array([3.0, 0.0])
    o = dict(pos_ned_m=np.array([1.0, 0.0, -1.5]), plan_vel_ned_m_s=np.array([1.5, 0.0, 0.0]),
             hits_ne_m=hit[None], nearest_hit_ne_m=hit, clearance_m=2.0)
    speeds = {}
    for coast_s in (1.3, 3.3):
        sup = Supervisor(SupervisorParams())
        sup.use_autopilot(prestream_s=0.0, link_loss_coast_s=coast_s)
        assert sup.params.limits.link_loss_coast_s == 0.0  # configured value untouched
        d = engage(sup, **o)
        assert d.setpoint is Setpoint.PLAN
        speeds[coast_s] = float(d.vel_ned_m_s[0])
        # coasting that long, then braking at link_loss_decel_m_s2, stops before the margin
        lim = sup.limits
        v = speeds[coast_s]
        travel = v * coast_s + v * v / (2 * lim.link_loss_decel_m_s2)
        assert travel <= 2.0 - lim.link_loss_margin_m + 1e-9
    assert speeds[3.3] < 0.8 * speeds[1.3]


def test_altitude_band_is_above_home_not_the_local_origin():
    # the autopilot's home 3 m below the local origin (EKF origin elsewhere)
    home = np.array([0.0, 0.0, 3.0])
    sup = Supervisor(SupervisorParams())
    o = dict(autopilot_home_ned_m=home, pos_ned_m=np.array([1.0, 0.0, 2.8]),  # 0.2 m above home
             plan_vel_ned_m_s=np.array([1.0, 0.0, 0.5]))  # descending
    d = engage(sup, **o)
    assert d.setpoint is Setpoint.PLAN
    assert d.vel_ned_m_s[2] < 0.0  # below alt_min_m above home: must climb
    o = dict(o, pos_ned_m=np.array([1.0, 0.0, -7.5]),  # 10.5 m above home
             plan_vel_ned_m_s=np.array([1.0, 0.0, -0.5]))
    d = sup.step(obs(0.1, **o))
    assert d.vel_ned_m_s[2] > 0.0  # above alt_max_m above home: must descend
