"""A pilot mode during PRESTREAM / ENGAGING is a takeover, and every takeover cancels our
pending mode request (hand-made observations, injected time)."""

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


def to_prestream_from_hold(t0=0.0) -> Supervisor:
    """FLYING -> stale scan -> HOLDING (autopilot in hold) -> scans back -> PRESTREAM."""
    sup = Supervisor(SupervisorParams(hold_after_stale_s=0.0, prestream_s=0.5))
    assert engage(sup, t0).state is State.FLYING
    sup.step(obs(t0 + 1.0, scan_age_s=1.0))
    assert sup.step(obs(t0 + 1.1, scan_age_s=1.1)).state is State.HOLDING
    assert sup.step(obs(t0 + 1.5, scan_age_s=1.5, mode=Mode.HOLD)).state is State.HOLDING
    assert sup.step(obs(t0 + 2.0, mode=Mode.HOLD)).state is State.PRESTREAM
    return sup


@pytest.mark.parametrize("pilot_mode", [Mode.OTHER, Mode.LAND])
def test_pilot_mode_during_prestream_is_a_takeover(pilot_mode):
    sup = to_prestream_from_hold()
    d = sup.step(obs(2.2, mode=pilot_mode))
    assert d.state is State.PILOT and d.done and d.exit_reason == "pilot_takeover"
    assert d.setpoint is Setpoint.NONE and Request.ENGAGE not in d.requests
    assert Request.CANCEL_MODE in d.requests
    for t in (2.5, 3.0, 5.0):
        d = sup.step(obs(t, mode=pilot_mode))
        assert d.setpoint is Setpoint.NONE and d.requests == ()


def test_pilot_mode_during_engaging_is_a_takeover_and_cancels_the_request():
    sup = to_prestream_from_hold()
    d = sup.step(obs(2.6, mode=Mode.HOLD))
    assert d.state is State.ENGAGING and d.requests == (Request.ENGAGE,)
    d = sup.step(obs(2.8, mode=Mode.OTHER))
    assert d.state is State.PILOT and d.requests == (Request.CANCEL_MODE,)
    for t in (3.0, 4.0, 6.0):
        d = sup.step(obs(t, mode=Mode.OTHER))
        assert Request.ENGAGE not in d.requests and d.setpoint is Setpoint.NONE


def test_pilot_takeover_while_flying_cancels_pending_mode_requests():
    sup = Supervisor(SupervisorParams())
    engage(sup)
    d = sup.step(obs(1.0, mode=Mode.OTHER))
    assert d.state is State.PILOT and d.requests == (Request.CANCEL_MODE,)


def test_takeoff_mode_then_hold_is_ours_during_prestream():
    sup = Supervisor(SupervisorParams(auto_arm_takeoff=True, prestream_s=0.5))
    ground = dict(mode=Mode.OTHER, armed=False, in_air=False, pos_ned_m=np.zeros(3))
    sup.step(obs(0.0, **ground))
    sup.step(obs(0.1, **ground))
    sup.step(obs(0.2, **ground))
    sup.step(obs(0.3, **dict(ground, armed=True)))
    up = dict(pos_ned_m=np.array([0.0, 0.0, -2.0]))
    assert sup.step(obs(3.0, mode=Mode.TAKEOFF, **up)).state is State.PRESTREAM
    assert sup.step(obs(3.2, mode=Mode.HOLD, **up)).state is State.PRESTREAM
    assert sup.step(obs(3.6, mode=Mode.HOLD, **up)).state is State.ENGAGING


def test_after_a_hold_the_stream_kept_up_counts_as_the_prestream():
    """Zero velocity went out through the brake and the hold: OFFBOARD is asked for at the
    first PRESTREAM tick, not prestream_s later (PX4's Hold drifts with its estimate)."""
    sup = Supervisor(SupervisorParams(hold_after_stale_s=0.0, prestream_s=1.0))
    assert engage(sup).state is State.FLYING  # streaming from t = 0.05
    for t in (1.0, 1.1, 1.5):
        d = sup.step(obs(t, scan_age_s=t, mode=Mode.HOLD if t > 1.1 else Mode.OFFBOARD))
        assert d.setpoint is Setpoint.ZERO
    assert d.state is State.HOLDING
    d = sup.step(obs(1.6, mode=Mode.HOLD))
    assert d.state is State.PRESTREAM and d.setpoint is Setpoint.ZERO
    d = sup.step(obs(1.65, mode=Mode.HOLD))
    assert d.state is State.ENGAGING and d.requests == (Request.ENGAGE,)


def test_a_stream_that_stopped_starts_the_prestream_again():
    """Back from a link loss the autopilot heard nothing meanwhile: prestream_s anew."""
    sup = Supervisor(SupervisorParams(reengage_after_link_loss=True, prestream_s=2.0))
    engage(sup)
    assert sup.step(obs(1.0, link_alive=False)).state is State.WAIT_LINK
    sup.step(obs(2.0, mode=Mode.HOLD))
    assert sup.step(obs(2.05, mode=Mode.HOLD)).state is State.PRESTREAM
    for t in np.arange(2.1, 4.05, 0.05):
        d = sup.step(obs(float(t), mode=Mode.HOLD))
        assert d.state is State.PRESTREAM and d.setpoint is Setpoint.ZERO
    assert sup.step(obs(4.15, mode=Mode.HOLD)).state is State.ENGAGING
