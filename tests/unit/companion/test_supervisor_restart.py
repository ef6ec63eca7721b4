"""A daemon started (or restarted by systemd after a crash) while the vehicle is airborne and
already in OFFBOARD / GUIDED: by default (fly_if_offboard_at_start false) it is not ours until
the pilot selects that mode again (ArduPilot stays in GUIDED after our killed run)."""

from companion.supervisor import Mode, Setpoint, State, Supervisor, SupervisorParams
from tests.unit.companion.observations import obs


def test_offboard_found_at_start_waits_for_a_fresh_selection():
    sup = Supervisor(SupervisorParams())
    sup.step(obs(0.0))
    d = sup.step(obs(0.05))
    assert d.state is State.WAIT_OFFBOARD and "reason=airborne_not_ours" in d.transition.reason
    for i in range(40):  # 2 s in GUIDED: nothing sent, nothing asked
        d = sup.step(obs(0.1 + 0.05 * i))
        assert (d.state, d.setpoint, d.requests) == (State.WAIT_OFFBOARD, Setpoint.NONE, ())
    d = sup.step(obs(2.2, mode=Mode.OTHER))  # the pilot takes it (LOITER) ...
    assert (d.state, d.setpoint, d.requests) == (State.WAIT_OFFBOARD, Setpoint.ZERO, ())
    d = sup.step(obs(2.3))  # ... and selects GUIDED again: now it is ours
    assert d.state is State.FLYING and "reason=pilot_selected_offboard" in d.transition.reason
    assert d.setpoint is Setpoint.PLAN


def test_offboard_at_start_is_flown_at_once_when_configured():
    sup = Supervisor(SupervisorParams(fly_if_offboard_at_start=True))
    sup.step(obs(0.0))
    d = sup.step(obs(0.05))
    assert d.state is State.FLYING and "reason=already_offboard" in d.transition.reason
