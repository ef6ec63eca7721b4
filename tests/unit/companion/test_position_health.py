"""The autopilot's position estimate going bad (GPS loss, EKF without an absolute position)
while the odometry stays fresh: the tracker names it, the supervisor brakes, then descends
and lands (or only brakes), resumes when it is good again, and a failsafe mode change is
position_lost, not a pilot."""

import numpy as np

from companion.daemon import exit_code
from companion.link import events as ev
from companion.state import VehicleStateTracker
from companion.supervisor import Mode, Request, Setpoint, State, Supervisor, SupervisorParams
from tests.unit.companion.observations import engage, obs

EKF_GOOD = 1 | 2 | 4 | 8 | 16 | 32  # attitude, velocities, rel / abs horizontal, vertical


def health(t: float, gps_ok: bool | None) -> ev.Health:
    return ev.Health(t, True, 12.0, 90, gps_ok=gps_ok)


def test_tracker_names_a_gps_that_was_healthy_and_no_longer_is():
    st = VehicleStateTracker()
    st.update(health(0.0, None))  # never present (no GPS on this vehicle): not a fault
    assert st.position_fault() is None
    st.update(health(1.0, False))  # present, not healthy yet (no fix before takeoff)
    assert st.position_fault() is None
    st.update(health(2.0, True))
    assert st.position_fault() is None
    st.update(health(3.0, False))  # PX4: health bit cleared
    assert st.position_fault() == "gps_lost"
    st.update(health(4.0, None))  # ArduPilot: present cleared too (NO_GPS)
    assert st.position_fault() == "gps_lost"
    st.update(health(5.0, True))
    assert st.position_fault() is None


def test_tracker_names_a_gps_fix_lost_after_it_had_one():
    st = VehicleStateTracker()
    st.update(ev.GpsFix(0.0, 1))  # no fix yet on the ground: not a loss
    assert st.position_fault() is None
    st.update(ev.GpsFix(1.0, 3))
    assert st.position_fault() is None
    st.update(ev.GpsFix(2.0, 1))  # ArduCopter 0.5 s after SIM_GPS1_ENABLE 0
    st.update(health(2.0, True))  # while SYS_STATUS still says healthy
    assert st.position_fault() == "gps_no_fix"
    st.update(ev.GpsFix(3.0, 6))
    assert st.position_fault() is None


def test_tracker_names_an_ekf_without_absolute_position_after_the_gps_was_good():
    st = VehicleStateTracker()
    st.update(ev.EkfStatus(0.0, False, 1 | 128))  # booting: constant position mode
    assert st.position_fault() is None  # on the ground before the first fix: not a loss
    st.update(health(1.0, True))
    st.update(ev.EkfStatus(1.0, True, EKF_GOOD))
    assert st.position_fault() is None
    st.update(ev.EkfStatus(2.0, False, EKF_GOOD & ~16))
    assert st.position_fault() == "ekf_no_position"
    st.update(ev.EkfStatus(3.0, True, EKF_GOOD | 128))  # abs flag but no aiding
    assert st.position_fault() == "ekf_no_position"


def test_invalid_position_brakes_without_asking_for_a_hold_then_resumes():
    # a hold mode holds the position that is gone: zero velocity in OFFBOARD is what works
    sup = Supervisor(SupervisorParams(hold_after_stale_s=1.0, on_position_lost="brake"))
    assert engage(sup).state is State.FLYING
    d = sup.step(obs(1.0, position_fault="gps_lost"))
    assert d.state is State.BRAKING and d.setpoint is Setpoint.ZERO
    assert "reason=position_invalid" in d.transition.reason
    assert "why=gps_lost" in d.transition.reason
    for t in (1.5, 2.1, 5.0, 20.0):
        d = sup.step(obs(t, position_fault="gps_lost"))
        assert (d.state, d.setpoint, d.requests) == (State.BRAKING, Setpoint.ZERO, ())
    d = sup.step(obs(20.5))  # GPS back
    assert d.state is State.FLYING and "reason=healthy_again" in d.transition.reason
    assert d.setpoint is Setpoint.PLAN


def test_position_invalid_in_the_guard_brakes_instead_of_backing_away():
    sup = Supervisor(SupervisorParams())
    engage(sup)
    assert sup.step(obs(0.5, clearance_m=0.2)).state is State.GUARD
    d = sup.step(obs(0.6, clearance_m=0.2, position_fault="ekf_no_position"))
    assert d.state is State.BRAKING and d.setpoint is Setpoint.ZERO


def test_the_autopilot_failsafe_taking_the_mode_is_position_lost_not_a_takeover():
    sup = Supervisor(SupervisorParams(reengage_after_pilot=True))
    engage(sup)
    sup.step(obs(1.0, position_fault="gps_lost"))
    d = sup.step(obs(2.0, position_fault="gps_lost", mode=Mode.LAND))  # EKF failsafe: LAND
    assert d.state is State.PILOT and d.done and d.exit_reason == "position_lost"
    assert "why=gps_lost" in d.transition.reason and d.requests == (Request.CANCEL_MODE,)
    for t in (2.5, 5.0):  # never re-engaged, nothing sent
        d = sup.step(obs(t, mode=Mode.LAND))
        assert d.setpoint is Setpoint.NONE and d.requests == ()
    assert exit_code(d.exit_reason) == 4  # as a takeover: systemd does not restart it


def test_position_lost_brakes_then_descends_and_lands():
    """GPS lost (dead reckoning): zero velocity, no hold asked; after position_lost_wait_s
    straight down, below the altitude band; touching down ends the flight for LAND."""
    sup = Supervisor(SupervisorParams(position_lost_wait_s=3.0, position_lost_descent_m_s=0.6))
    assert engage(sup).state is State.FLYING
    lost = dict(position_fault="gps_no_fix")
    d = sup.step(obs(1.0, **lost))
    assert d.state is State.BRAKING and d.setpoint is Setpoint.ZERO and d.requests == ()
    d = sup.step(obs(3.9, **lost))
    assert d.state is State.BRAKING and np.all(d.vel_ned_m_s == 0)
    d = sup.step(obs(4.0, **lost))
    assert d.state is State.DESCENDING and d.transition.reason.startswith("reason=position_lost")
    assert d.setpoint is Setpoint.DESCEND and np.allclose(d.vel_ned_m_s, [0.0, 0.0, 0.6])
    low = np.array([1.0, 0.0, -0.05])  # far below the altitude band: still straight down
    d = sup.step(obs(6.0, pos_ned_m=low, **lost))
    assert d.state is State.DESCENDING and np.allclose(d.vel_ned_m_s, [0.0, 0.0, 0.6])
    d = sup.step(obs(6.5, pos_ned_m=low, in_air=False, **lost))
    assert d.state is State.DISARMED and d.done and d.exit_reason == "position_lost_landed"


def test_position_back_while_descending_flies_on():
    sup = Supervisor(SupervisorParams(position_lost_wait_s=1.0))
    engage(sup)
    sup.step(obs(1.0, position_fault="gps_no_fix"))
    assert sup.step(obs(2.0, position_fault="gps_no_fix")).state is State.DESCENDING
    d = sup.step(obs(2.5))
    assert d.state is State.FLYING and d.setpoint is Setpoint.PLAN


def test_failsafe_land_while_descending_is_position_lost():
    sup = Supervisor(SupervisorParams(position_lost_wait_s=1.0))
    engage(sup)
    sup.step(obs(1.0, position_fault="ekf_no_position"))
    assert sup.step(obs(2.0, position_fault="ekf_no_position")).state is State.DESCENDING
    d = sup.step(obs(2.5, position_fault="ekf_no_position", mode=Mode.LAND))
    assert d.state is State.PILOT and d.exit_reason == "position_lost"
    assert d.setpoint is Setpoint.NONE

