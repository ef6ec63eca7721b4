"""A pilot who takes over while the daemon is on its way back to OFFBOARD (PRESTREAM /
ENGAGING) gets no more mode requests: the pending DO_SET_MODE is cancelled, not re-sent
(FakeLink that never acknowledges, kinematic vehicle, injected time)."""

from companion.autopilot import make_autopilot
from companion.autopilot.params import AutopilotParams
from companion.link.fake import FakeLink
from companion.supervisor import State, SupervisorParams
from tests.unit.companion import test_daemon as td

MAV_CMD_DO_SET_MODE = 176
MAV_CMD_NAV_TAKEOFF = 22


def mode_commands(link, command=MAV_CMD_DO_SET_MODE):
    return [m for m in link.commands() if m.fields["command"] == command]


def test_pilot_takeover_while_engaging_cancels_the_mode_request(monkeypatch):
    mode = {"now": None}  # None: the rig's pilot (POSCTL, then OFFBOARD)
    monkeypatch.setattr(td, "status", lambda t, offboard: td.ev.VehicleStatus(
        *_status_fields(t, mode["now"] or ("offboard" if offboard else "posctl"))))
    rig = td.Rig(SupervisorParams(hold_after_stale_s=0.2))
    rig.run_until(lambda d: d.state is State.FLYING)
    rig.scans_on = False
    rig.run_until(lambda d: d.state is State.HOLDING, max_s=2.0)
    mode["now"] = "hold"
    rig.scans_on = True
    rig.run_until(lambda d: d.state is State.ENGAGING, max_s=5.0)
    engage_cmds = len(mode_commands(rig.link))
    mode["now"] = "posctl"  # the pilot flips the switch; our OFFBOARD request is unanswered
    d = rig.step()
    assert d.state is State.PILOT and d.done
    for _ in range(60):  # 3 s: the tracker would re-send every command_timeout_s
        rig.step()
    assert len(mode_commands(rig.link)) == engage_cmds


def _status_fields(t, name):
    main_sub = {"offboard": (td.PX4_MAIN_OFFBOARD, 0),
                "hold": (td.PX4_MAIN_AUTO, td.PX4_SUB_LOITER), "posctl": (3, 0)}[name]
    names = {"offboard": "OFFBOARD", "hold": "AUTO.LOITER", "posctl": "POSCTL"}
    return (t, 1, 1, "px4", 2, True, 1 | 128, td.px4_custom_mode(*main_sub), names[name],
            name == "offboard", 4)


def test_cancelled_command_is_not_resent():
    t = [0.0]
    link = FakeLink("px4", clock=lambda: t[0])
    ap = make_autopilot(link, "px4", AutopilotParams(command_timeout_s=0.5),
                        clock=lambda: t[0])
    pending = ap.request_offboard()
    ap.cancel_mode_request()
    for i in range(1, 20):
        t[0] = 0.25 * i
        ap.tick(t[0])
    assert len(mode_commands(link)) == 1
    assert pending.state == "cancelled" and "cancelled" in pending.describe()
    assert not ap.commands.busy


def test_a_takeover_cancels_an_unanswered_takeoff_too():
    """PX4's NAV_TAKEOFF is a mode change (AUTO.TAKEOFF): a retry after the pilot's POSCTL
    would take the vehicle back."""
    t = [0.0]
    link = FakeLink("px4", clock=lambda: t[0])
    ap = make_autopilot(link, "px4", AutopilotParams(command_timeout_s=0.5),
                        clock=lambda: t[0])
    pending = ap.request_takeoff(1.5)
    ap.cancel_mode_request()
    for i in range(1, 20):
        t[0] = 0.25 * i
        ap.tick(t[0])
    assert len(mode_commands(link, MAV_CMD_NAV_TAKEOFF)) == 1
    assert pending.state == "cancelled"
