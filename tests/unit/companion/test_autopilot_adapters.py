"""PX4 / ArduPilot adapters against the FakeLink: messages, modes, acks, retries."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.autopilot import (
    ArduPilotAutopilot,
    AutopilotParams,
    Px4Autopilot,
    make_autopilot,
)
from companion.errors import AutopilotRejected
from companion.link import FakeLink
from companion.link import events as ev
from companion.link.mavlink_link import enum_name, mavlink
from companion.link.modes import is_offboard_mode, mode_name, px4_custom_mode


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def ack(command: int, result: int = mavlink.MAV_RESULT_ACCEPTED) -> ev.CommandAck:
    return ev.CommandAck(0.0, command, enum_name("MAV_CMD", command), result,
                         enum_name("MAV_RESULT", result), 0)


def status(kind: str, custom_mode: int, armed: bool = True) -> ev.VehicleStatus:
    return ev.VehicleStatus(0.0, 1, 1, kind, 2, armed, 129 if armed else 1, custom_mode,
                            mode_name(kind, custom_mode), is_offboard_mode(kind, custom_mode), 4)


@pytest.fixture
def clock() -> Clock:
    return Clock()


def setup(kind: str, clock: Clock, **params):
    link = FakeLink(kind, clock=clock)
    ap = make_autopilot(link, kind, AutopilotParams(**params), clock=clock)
    return link, ap


def feed(ap, link) -> None:
    for event in link.poll(0.0):
        ap.observe(event)


def test_factory_picks_adapter_and_refuses_unknown(clock):
    assert isinstance(setup("px4", clock)[1], Px4Autopilot)
    assert isinstance(setup("ardupilot", clock)[1], ArduPilotAutopilot)
    with pytest.raises(AutopilotRejected, match="unsupported autopilot 'other'"):
        make_autopilot(FakeLink("other"), "other")


def test_link_loss_coast_follows_the_vehicles_guid_timeout():
    # PX4: COM_OF_LOSS_T 1 s + lag; ArduPilot: GUID_TIMEOUT (firmware default 3 s) + lag
    assert make_autopilot(FakeLink("px4"), "px4").link_loss_coast_s == pytest.approx(1.3)
    assert make_autopilot(FakeLink("ardupilot"), "ardupilot").link_loss_coast_s == (
        pytest.approx(3.3))
    fast = AutopilotParams(ardupilot_guid_timeout_s=1.0)
    assert make_autopilot(FakeLink("ardupilot"), "ardupilot", fast).link_loss_coast_s == (
        pytest.approx(1.3))
    with pytest.raises(ValueError, match="ardupilot_guid_timeout_s"):
        AutopilotParams(ardupilot_guid_timeout_s=0.0)


REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


@pytest.mark.parametrize(("kind", "name"), [("px4", "COM_OF_LOSS_T"),
                                            ("ardupilot", "GUID_TIMEOUT")])
def test_link_loss_timeout_is_read_from_the_autopilot(kind, name):
    clock = Clock()
    link = FakeLink(kind, clock=clock)
    ap = make_autopilot(link, kind, clock=clock)
    ap.tick()
    reads = [m.fields["name"] for m in link.sent if m.kind == "param_request_read"]
    assert reads == [name]
    clock.t += 0.5
    ap.tick()  # not re-asked within PARAM_READ_RETRY_S
    assert sum(m.kind == "param_request_read" for m in link.sent) == 1
    ap.observe(ev.ParamValue(clock.t, "SYSID_THISMAV", 0.5, REAL32))  # another parameter
    ap.observe(ev.ParamValue(clock.t, name, 0.5, mavlink.MAV_PARAM_TYPE_INT32))  # not a number
    ap.observe(ev.ParamValue(clock.t, name, 600.0, REAL32))  # out of range
    assert ap.link_loss_timeout_s is None
    ap.observe(ev.ParamValue(clock.t, name, 0.5, REAL32))
    assert ap.link_loss_timeout_s == 0.5 and ap.link_loss_coast_s == pytest.approx(0.8)
    clock.t += 5.0
    ap.tick()  # answered: never asked again
    assert sum(m.kind == "param_request_read" for m in link.sent) == 1


def test_an_unanswered_parameter_is_asked_five_times_then_the_default_stays():
    clock = Clock()
    link = FakeLink("px4", clock=clock)
    ap = make_autopilot(link, "px4", clock=clock)
    for _ in range(20):
        ap.tick()
        clock.t += 0.5
    assert sum(m.kind == "param_request_read" for m in link.sent) == 5
    assert ap.link_loss_timeout_s is None and ap.link_loss_coast_s == pytest.approx(1.3)


def test_parameters_are_not_asked_for_while_the_link_is_down():
    link = FakeLink("ardupilot", connected=False)
    make_autopilot(link, "ardupilot").tick()
    assert not any(m.kind == "param_request_read" for m in link.sent)


def test_px4_offboard_request_when_armed(clock):
    link, ap = setup("px4", clock)
    ap.observe(status("px4", px4_custom_mode(4, 3), armed=True))
    assert ap.needs_prestream_s == 1.5 and not ap.is_offboard()
    ap.request_offboard()
    cmd = link.commands()[-1].fields
    assert cmd["command"] == mavlink.MAV_CMD_DO_SET_MODE
    assert cmd["params"][:3] == (129.0, 6.0, 0.0)     # custom mode enabled | armed, main 6
    ap.observe(status("px4", px4_custom_mode(6)))
    assert ap.is_offboard()


def test_px4_hold_and_land_modes(clock):
    link, ap = setup("px4", clock)
    ap.observe(status("px4", px4_custom_mode(6), armed=False))
    ap.request_hold()
    assert link.commands()[-1].fields["params"][:3] == (1.0, 4.0, 3.0)   # AUTO.LOITER
    ap.request_land()
    assert link.commands()[-1].fields["params"][:3] == (1.0, 4.0, 6.0)   # AUTO.LAND


def test_px4_takeoff_altitude_is_amsl(clock):
    link, ap = setup("px4", clock)
    ap.request_takeoff(3.0)
    assert math.isnan(link.commands()[-1].fields["params"][6])     # home unknown: PX4 default
    ap.observe(ev.HomePosition(0.0, 488.0, np.zeros(3)))
    ap.request_takeoff(3.0)
    cmd = link.commands()[-1].fields
    assert cmd["command"] == mavlink.MAV_CMD_NAV_TAKEOFF
    assert cmd["params"][6] == pytest.approx(491.0)
    with pytest.raises(ValueError, match="alt_m"):
        ap.request_takeoff(math.nan)


def test_px4_takeoff_is_above_the_ground_the_vehicle_stands_on(clock):
    # PX4 SITL: the estimate drifted 0.43 m up between the first HOME_POSITION and arming,
    # where PX4 moves home to the vehicle; 1.5 m above the old home ended 1.09 m above the new
    link, ap = setup("px4", clock)
    ap.observe(ev.HomePosition(0.0, 488.0, np.zeros(3)))
    ap.observe(ev.Odometry(0.0, np.array([0.1, 0.0, -0.43]), np.zeros(3), 0.0, "odometry"))
    ap.request_takeoff(1.5)
    assert link.commands()[-1].fields["params"][6] == pytest.approx(488.0 + 0.43 + 1.5)


@pytest.mark.parametrize("yaw_rate, mask", [(None, 0x0DC7), (0.2, 0x05C7)])
def test_velocity_setpoint_masks(clock, yaw_rate, mask):
    for kind in ("px4", "ardupilot"):
        link, ap = setup(kind, clock)
        ap.send_velocity((1.0, 2.0, -0.5), yaw_rate)
        sp = link.velocities()[-1].fields
        assert sp["type_mask"] == mask and sp["frame"] == 1
        assert sp["vel_ned_m_s"] == (1.0, 2.0, -0.5)


def test_ack_accepted_resolves_pending(clock):
    link, ap = setup("px4", clock)
    link.on_command = lambda command, params: [ack(command)]
    pending = ap.request_arm()
    assert not pending.done
    feed(ap, link)
    assert pending.accepted
    pending.raise_for_result()
    assert link.commands()[-1].fields["params"][0] == 1.0


def test_rejected_raises_naming_command_and_result(clock):
    link, ap = setup("px4", clock)
    link.on_command = lambda command, params: [ack(command, mavlink.MAV_RESULT_DENIED)]
    pending = ap.request_offboard()
    feed(ap, link)
    assert pending.state == "rejected"
    with pytest.raises(AutopilotRejected, match=r"offboard \(MAV_CMD_DO_SET_MODE\).*DENIED"):
        pending.raise_for_result()


def test_retries_then_timeout(clock):
    link, ap = setup("ardupilot", clock, command_attempts=4, command_timeout_s=0.5)
    pending = ap.request_arm()
    for _ in range(10):
        clock.t += 0.26
        ap.tick()
    sends = [c for c in link.commands() if c.fields["command"] == 400]
    assert len(sends) == 4
    assert [c.fields["confirmation"] for c in sends] == [0, 1, 2, 3]
    assert pending.state == "timeout"
    with pytest.raises(AutopilotRejected, match="no COMMAND_ACK after 4 attempts"):
        pending.raise_for_result()


def test_in_progress_extends_without_resend(clock):
    link, ap = setup("px4", clock)
    pending = ap.request_takeoff(2.0)
    clock.t += 0.4
    ap.observe(ack(mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_RESULT_IN_PROGRESS))
    clock.t += 0.4
    ap.tick()
    assert len(link.commands()) == 1 and not pending.done
    ap.observe(ack(mavlink.MAV_CMD_NAV_TAKEOFF))
    assert pending.accepted


def test_newer_command_supersedes(clock):
    _, ap = setup("px4", clock)
    first = ap.request_offboard()
    second = ap.request_hold()        # same command id (DO_SET_MODE)
    assert first.state == "superseded" and not second.done
    ap.observe(ack(mavlink.MAV_CMD_DO_SET_MODE))
    assert second.accepted


def test_blocking_wait_keeps_polling(clock):
    link, ap = setup("px4", clock)
    link.on_command = lambda command, params: [ack(command)]
    seen = []
    ap.wait(ap.request_arm(), on_event=seen.append)
    assert any(isinstance(e, ev.CommandAck) for e in seen)


def test_ardupilot_guided_and_hold_sequence(clock):
    link, ap = setup("ardupilot", clock, ardupilot_brake_s=1.0)
    ap.observe(status("ardupilot", 4))
    assert ap.is_offboard() and ap.arm_in_offboard_mode
    ap.request_offboard()
    assert link.commands()[-1].fields["params"][:2] == (129.0, 4.0)
    ap.release()
    assert link.velocities()[-1].fields["vel_ned_m_s"] == (0.0, 0.0, 0.0)
    assert link.commands()[-1].fields["params"][1] == 17.0                # BRAKE
    ap.observe(status("ardupilot", 17))
    clock.t += 0.5
    ap.tick()
    assert link.commands()[-1].fields["params"][1] == 17.0
    clock.t += 0.6
    ap.tick()
    assert link.commands()[-1].fields["params"][1] == 5.0                 # LOITER


def test_ardupilot_hold_does_not_override_pilot_mode(clock):
    link, ap = setup("ardupilot", clock, ardupilot_brake_s=1.0)
    link.on_command = lambda command, params: [ack(command)]
    ap.request_hold()
    feed(ap, link)
    ap.observe(status("ardupilot", 2))       # the pilot chose ALT_HOLD meanwhile
    clock.t += 2.0
    ap.tick()
    assert [c.fields["params"][1] for c in link.commands()] == [17.0]


def test_ardupilot_takeoff_relative(clock):
    link, ap = setup("ardupilot", clock)
    ap.request_takeoff(2.5)
    assert link.commands()[-1].fields["params"][6] == 2.5


def test_ardupilot_armable_needs_prearm_and_ekf(clock):
    _, ap = setup("ardupilot", clock)
    assert not ap.is_armable() and ap.armable_reason() == "no SYS_STATUS received"
    ap.observe(ev.Health(0.0, True, 12.0, 90))
    assert not ap.is_armable() and "EKF" in ap.armable_reason()
    ap.observe(ev.EkfStatus(0.0, True, 0x1F))
    assert ap.is_armable()


def test_wait_armable_times_out_with_reason(clock):
    link, ap = setup("px4", clock)

    def advance(_timeout):
        clock.t += 0.5
        return [ev.Health(clock.t, False, None, None)]

    link.poll = advance
    with pytest.raises(AutopilotRejected, match=r"not armable after 2 s.*pre-arm checks failing"):
        ap.wait_armable(2.0)
