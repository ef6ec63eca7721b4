"""Autopilot personalities in-process (no sockets): HEARTBEAT encoding, ACK results, PX4
offboard recency rule and loss failsafe, modes while disarmed, takeoff, ArduPilot GUIDED 3 s
timeout, frames, NaN setpoints. tests/conformance holds the same facts against firmware."""

import dataclasses
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.mavlink import ardupilot, inbound, px4, telemetry
from sim_bridge.physics import vehicles
from sim_bridge.physics.sim import SimParams, Simulation
from sim_bridge.physics.world import World

DT = 0.01
VEL_ONLY = 0x0DC7
VEL_YAW_RATE = 0x05C7
GCS = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)


def _world():
    return World("empty", np.zeros((0, 3)), np.array([0.0, 0.0, 1.5]),
                 np.array([18.0, 0.0, 1.5]))


def _make(kind):
    # the fitted vehicle without the estimate's drift: these tests measure positions
    vehicle = dataclasses.replace(vehicles.BY_NAME[kind], drift_m_s=0.0)
    sim = Simulation(_world(), SimParams(vehicle=vehicle, start_in_air=False),
                     np.random.default_rng(0), yaw_rad=0.0)
    if kind == "px4":
        return px4.Px4(px4.px4_params(boot_time_s=0.5), sim)
    return ardupilot.ArduPilot(ardupilot.ardupilot_params(boot_time_s=0.5), sim)


def _msg(m):
    """Round-trip through bytes so the message carries a real header (src system etc.)."""
    buf = m.pack(GCS)
    return mavlink.MAVLink(None).parse_char(buf)


def _cmd(ap, command, *params, target=1):
    p = list(params) + [0.0] * (7 - len(params))
    return inbound.handle(ap, _msg(GCS.command_long_encode(target, 1, command, 0, *p)),
                          ap.sim.time_s)


def _ack(replies):
    acks = [r.msg for r in replies if r.msg.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1
    return acks[0]


def _run(ap, seconds, every=None):
    for i in range(round(seconds / DT)):
        if every is not None:
            every(i)
        now = ap.sim.time_s
        ap.update(now)
        vel, rate = ap.control(now)
        ap.sim.step(DT, vel, rate)
        ap.take_pending()


def _vel_sp(ap, vn, ve, vd, mask=VEL_ONLY, frame=1, yaw_rate=0.0, target=1):
    m = GCS.set_position_target_local_ned_encode(0, target, 1, frame, mask, 0, 0, 0, vn, ve, vd,
                                                 0, 0, 0, 0, yaw_rate)
    return inbound.handle(ap, _msg(m), ap.sim.time_s)


def _airborne(ap, alt=2.0):
    _run(ap, 0.6)  # boot
    if ap.name == "ardupilot":
        assert _ack(_cmd(ap, 176, 1, ardupilot.GUIDED)).result == 0
    assert _ack(_cmd(ap, 400, 1)).result == 0
    p7 = math.nan if ap.name == "px4" else alt
    assert _ack(_cmd(ap, 22, 0, 0, 0, 0, 0, 0, p7)).result == 0
    _run(ap, 6.0)
    assert ap.sim.vehicle.state.value == "flying"


def test_px4_heartbeat_encoding_and_boot_health():
    ap = _make("px4")
    hb = telemetry.build(ap, 0, 0.0)
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4 and hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert hb.custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    st = telemetry.build(ap, 1, 0.0)
    assert not st.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert _ack(_cmd(ap, 400, 1)).result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    _run(ap, 0.6)
    st = telemetry.build(ap, 1, ap.sim.time_s)
    assert st.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert st.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_SENSOR_GPS
    ack = _ack(_cmd(ap, 400, 1))
    assert ack.result == 0 and ack.target_system == 255 and ack.target_component == 190
    assert telemetry.build(ap, 0, ap.sim.time_s).base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_px4_offboard_needs_a_fresh_setpoint_then_fails_over():
    ap = _make("px4")
    _airborne(ap)
    assert ap.mode == px4.HOLD
    _run(ap, 1.1)  # armed, no setpoint for longer than COM_OF_LOSS_T
    assert _ack(_cmd(ap, 176, 129, 6)).result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    _vel_sp(ap, 1.0, 0, 0)  # one setpoint, then the mode at once (MAVSDK's flow)
    assert _ack(_cmd(ap, 176, 129, 6)).result == 0
    assert telemetry.build(ap, 0, ap.sim.time_s).custom_mode == 6 << 16
    n0 = ap.sim.vehicle.pos_ned_m[0]
    _run(ap, 2.0, every=lambda i: i % 5 == 0 and _vel_sp(ap, 1.0, 0.0, 0.0))
    assert ap.sim.vehicle.pos_ned_m[0] - n0 > 0.9  # PX4 SIH: ~80 % of 1 m/s after 1 s
    assert ap.mode == px4.OFFBOARD
    _run(ap, 0.9)
    assert ap.mode == px4.OFFBOARD  # holds the last setpoint within COM_OF_LOSS_T
    _run(ap, 0.2)
    assert ap.mode == px4.POSCTL
    _run(ap, 2.0)
    assert np.linalg.norm(ap.sim.vehicle.vel_ned_m_s) < 0.05


def test_px4_any_mode_while_disarmed_and_takeoff_selects_takeoff():
    ap = _make("px4")
    _run(ap, 0.6)
    assert _ack(_cmd(ap, 176, 1, 6)).result == 0 and ap.mode == px4.OFFBOARD  # no setpoint
    assert _ack(_cmd(ap, 176, 1, 77)).result == 0 and ap.mode == px4.OFFBOARD  # unknown: as is
    assert _ack(_cmd(ap, 22, math.nan, 0, 0, math.nan, math.nan, math.nan,
                     488.0 + 2.0)).result == 0
    assert ap.mode == px4.TAKEOFF and ap.sim.vehicle.on_ground
    assert _ack(_cmd(ap, 400, 1)).result == 0
    _run(ap, px4.PX4_TAKEOFF_SPOOL_S - 0.2)
    assert ap.sim.vehicle.on_ground  # spooling up
    _run_while_taking_off(ap)
    # AUTO.TAKEOFF ends 0.8 m (NAV_MC_ALT_RAD) short of 2 m; the climb goes on in AUTO.LOITER
    assert ap.mode == px4.HOLD and ap.sim.vehicle.alt_m == pytest.approx(1.2, abs=0.05)
    _run(ap, 6.0)
    assert ap.mode == px4.HOLD and ap.sim.vehicle.alt_m == pytest.approx(2.0, abs=0.1)
    # in the air without sticks, POSCTL is refused
    assert _ack(_cmd(ap, 176, 129, 3)).result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED


def _run_while_taking_off(ap, timeout_s=15.0):
    for _ in range(round(timeout_s / DT)):
        if ap.mode != px4.TAKEOFF:
            return
        _run(ap, DT)
    raise AssertionError(f"still in AUTO.TAKEOFF after {timeout_s} s")


def _take_off_px4(ap, alt_m):
    _run(ap, 0.6)
    _cmd(ap, 22, math.nan, 0, 0, math.nan, math.nan, math.nan, 488.0 + alt_m)
    _cmd(ap, 400, 1)


def test_px4_offboard_after_the_takeoff_mode_ends_the_climb_where_it_is():
    ap = _make("px4")
    _take_off_px4(ap, 2.0)
    _run_while_taking_off(ap)
    _vel_sp(ap, 0.0, 0.0, 0.0)
    assert _ack(_cmd(ap, 176, 1, 6)).result == 0 and ap.mode == px4.OFFBOARD
    _run(ap, 3.0, every=lambda i: i % 10 == 0 and _vel_sp(ap, 0.0, 0.0, 0.0))
    # the setpoints fly it (stopping within its lag), not the climb to 2 m
    assert ap.sim.vehicle.alt_m < 1.5 and abs(ap.sim.vehicle.vel_ned_m_s[2]) < 0.05


def test_px4_hold_selected_during_the_takeoff_stops_the_climb_and_a_short_one_ends_at_half():
    ap = _make("px4")
    _take_off_px4(ap, 3.0)
    _run(ap, px4.PX4_TAKEOFF_SPOOL_S + 1.5)
    assert ap.mode == px4.TAKEOFF and 0.3 < ap.sim.vehicle.alt_m < 2.0
    assert _ack(_cmd(ap, 176, 29, 4, 3)).result == 0 and ap.mode == px4.HOLD
    _run(ap, 3.0)
    assert ap.sim.vehicle.alt_m < 2.1 and abs(ap.sim.vehicle.vel_ned_m_s[2]) < 0.05
    short = _make("px4")
    _take_off_px4(short, 0.6)  # shorter than NAV_MC_ALT_RAD: done at half of it
    _run(short, px4.PX4_TAKEOFF_SPOOL_S)
    _run_while_taking_off(short)
    assert short.sim.vehicle.alt_m == pytest.approx(0.3, abs=0.05)


def test_px4_rejects_frames_other_than_1_and_8_and_nan():
    ap = _make("px4")
    _airborne(ap)
    _vel_sp(ap, 1.0, 0, 0, frame=12)
    _vel_sp(ap, math.nan, 0, 0)
    assert ap.counters.bad_frame_setpoints == 1 and ap.counters.nan_setpoints == 1
    assert ap.setpoint is None
    # NaN in an ignored field is fine: position is masked out by 0x0DC7
    m = GCS.set_position_target_local_ned_encode(0, 1, 1, 1, VEL_ONLY, math.nan, math.nan,
                                                 math.nan, 0.5, 0, 0, 0, 0, 0, 0, 0)
    inbound.handle(ap, _msg(m), ap.sim.time_s)
    assert ap.setpoint is not None and ap.setpoint.vel_ned_m_s[0] == 0.5


def test_ardupilot_guided_keeps_velocity_3s_then_brakes_and_faces_travel():
    ap = _make("ardupilot")
    hb = telemetry.build(ap, 0, 0.0)
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 0
    assert ap.intervals_s == {0: 1.0}  # nothing but HEARTBEAT until asked
    assert _ack(_cmd(ap, 511, 331, 100000)).result == mavlink.MAV_RESULT_DENIED
    assert _ack(_cmd(ap, 511, 32, 100000)).result == 0 and ap.intervals_s[32] == 0.1
    _airborne(ap)
    assert ap.mode == ardupilot.GUIDED
    _vel_sp(ap, 0.0, 1.0, 0.0)   # east, yaw and yaw rate ignored
    _run(ap, 2.9)
    v = ap.sim.vehicle
    assert v.vel_ned_m_s[1] > 0.9
    assert v.yaw_rad == pytest.approx(math.pi / 2, abs=0.05)  # nose into travel
    _run(ap, 1.5)
    assert np.linalg.norm(v.vel_ned_m_s) < 0.2
    _run(ap, 2.0)
    assert np.linalg.norm(v.vel_ned_m_s) < 0.02


def test_ardupilot_unsupported_frame_means_stop_and_yaw_rate_controls_heading():
    ap = _make("ardupilot")
    _airborne(ap)
    _run(ap, 1.5, every=lambda i: i % 10 == 0 and _vel_sp(ap, 1.0, 0, 0, mask=VEL_YAW_RATE,
                                                          yaw_rate=0.5))
    v = ap.sim.vehicle
    assert v.vel_ned_m_s[0] > 0.8 and v.yaw_rad == pytest.approx(0.75, abs=0.1)
    _vel_sp(ap, 1.0, 0, 0, frame=12)
    _run(ap, 2.0)
    assert np.linalg.norm(v.vel_ned_m_s) < 0.05
    assert ap.counters.bad_frame_setpoints == 1


def test_ardupilot_takeoff_only_in_guided_and_set_mode_acked_as_11():
    ap = _make("ardupilot")
    # disarmed, any mode; arming in GUIDED waits for the position estimate
    assert _ack(_cmd(ap, 176, 1, ardupilot.GUIDED)).result == 0
    assert _ack(_cmd(ap, 400, 1)).result == mavlink.MAV_RESULT_FAILED  # no EKF
    assert _ack(_cmd(ap, 176, 1, ardupilot.STABILIZE)).result == 0
    _run(ap, 0.6)
    assert _ack(_cmd(ap, 400, 1)).result == 0
    assert _ack(_cmd(ap, 22, 0, 0, 0, 0, 0, 0, 2.0)).result == mavlink.MAV_RESULT_FAILED
    replies = inbound.handle(ap, _msg(GCS.set_mode_encode(1, 1, ardupilot.GUIDED)), ap.sim.time_s)
    ack = _ack(replies)
    assert ack.command == 11 and ack.result == 0 and ap.mode == ardupilot.GUIDED
    assert _ack(_cmd(ap, 176, 1, 99)).result == mavlink.MAV_RESULT_UNSUPPORTED


def test_commands_for_other_systems_are_ignored_and_unknown_ones_unsupported():
    ap = _make("px4")
    assert _cmd(ap, 400, 1, target=7) == []
    assert ap.counters.foreign_target == 1
    assert _ack(_cmd(ap, 31337)).result == mavlink.MAV_RESULT_UNSUPPORTED
    rep = _cmd(ap, 520, 1)
    assert [r.msg.get_type() for r in rep] == ["COMMAND_ACK", "AUTOPILOT_VERSION"]
    assert rep[1].msg.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    rep = _cmd(ap, 512, 148)
    assert _ack(rep).result == 0
    assert [r.msg.get_type() for r in rep][1] == "AUTOPILOT_VERSION"
    assert _ack(_cmd(ap, 512, math.inf)).result == mavlink.MAV_RESULT_DENIED
    _run(ap, 0.6)
    rep = _cmd(ap, 512, 242)
    home = next(r.msg for r in rep if r.msg.get_type() == "HOME_POSITION")
    assert home.latitude == round(47.397742e7)


def test_px4_land_disarms_and_extended_sys_state():
    ap = _make("px4")
    _airborne(ap)
    assert telemetry.build(ap, 245, ap.sim.time_s).landed_state == mavlink.MAV_LANDED_STATE_IN_AIR
    assert _ack(_cmd(ap, 400, 0)).result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED  # in air
    assert _ack(_cmd(ap, 21)).result == 0 and ap.mode == px4.LAND
    _run(ap, 6.0)
    assert not ap.armed
    on_ground = mavlink.MAV_LANDED_STATE_ON_GROUND
    assert telemetry.build(ap, 245, ap.sim.time_s).landed_state == on_ground


def test_command_int_and_request_data_stream():
    ap = _make("ardupilot")
    _run(ap, 0.6)
    m = GCS.command_int_encode(1, 1, 0, 176, 0, 0, 1, 4, 0, 0, 0, 0, 0.0)
    assert _ack(inbound.handle(ap, _msg(m), ap.sim.time_s)).result == 0
    assert ap.mode == ardupilot.GUIDED
    position = GCS.request_data_stream_encode(1, 1, mavlink.MAV_DATA_STREAM_POSITION, 10, 1)
    inbound.handle(ap, _msg(position), ap.sim.time_s)
    assert ap.intervals_s[32] == pytest.approx(0.1) and ap.intervals_s[33] == pytest.approx(0.1)
    stop_all = GCS.request_data_stream_encode(1, 1, mavlink.MAV_DATA_STREAM_ALL, 0, 0)
    inbound.handle(ap, _msg(stop_all), ap.sim.time_s)
    assert 32 not in ap.intervals_s and 0 in ap.intervals_s


def test_px4_ignores_request_data_stream_and_honours_message_interval():
    ap = _make("px4")
    before = dict(ap.intervals_s)
    inbound.handle(ap, _msg(GCS.request_data_stream_encode(1, 1, 0, 0, 0)), ap.sim.time_s)
    assert ap.intervals_s == before
    assert _ack(_cmd(ap, 511, 331, -1)).result == 0 and 331 not in ap.intervals_s
    assert _ack(_cmd(ap, 511, 331, 0)).result == 0 and ap.intervals_s[331] == pytest.approx(1 / 30)
    assert _ack(_cmd(ap, 511, 27, 100000)).result == mavlink.MAV_RESULT_FAILED  # not simulated
    assert _ack(_cmd(ap, 511, 0, 100000)).result == mavlink.MAV_RESULT_FAILED  # HEARTBEAT


@pytest.mark.parametrize("kind, metres_per_mdeg", [("px4", 111.195), ("ardupilot", 111.319)])
def test_global_position_is_home_plus_local_offset(kind, metres_per_mdeg):
    # 0.001 deg of latitude on each firmware's sphere: PX4 6 371 000 m, ArduPilot 6 378 100 m
    ap = _make(kind)
    home = (ap.params.home_lat_deg, ap.params.home_lon_deg, ap.params.home_alt_amsl_m)
    lat, lon, alt_mm, rel_mm = telemetry.global_position(
        ap, np.array([metres_per_mdeg, 0.0, -2.0]))
    assert lat - round(home[0] * 1e7) == pytest.approx(10000, abs=1)
    assert lon == round(home[1] * 1e7) and rel_mm == 2000
    assert alt_mm == round((home[2] + 2.0) * 1000)


def test_pilot_throttle_up_takes_off_and_sticks_fly_in_alt_hold():
    ap = _make("ardupilot")
    _run(ap, 0.6)
    assert _ack(_cmd(ap, 176, 1, ardupilot.ALT_HOLD)).result == 0
    assert _ack(_cmd(ap, 400, 1)).result == 0

    def stick(x, z):
        inbound.handle(ap, _msg(GCS.manual_control_encode(1, x, 0, z, 0, 0)), ap.sim.time_s)

    _run(ap, 3.0, every=lambda i: i % 10 == 0 and stick(0, 1000))
    assert ap.sim.vehicle.alt_m > 0.9
    _run(ap, 1.5, every=lambda i: i % 10 == 0 and stick(1000, 500))
    assert ap.sim.vehicle.vel_ned_m_s[0] > 2.0  # full forward stick, facing north


def test_collision_crashes_and_disarms_with_statustext():
    world = World("one", np.array([[3.0, 0.0, 0.5]]), np.array([0.0, 0.0, 1.5]),
                  np.array([6.0, 0.0, 1.5]))
    sim = Simulation(world, SimParams(start_in_air=False), np.random.default_rng(0))
    ap = px4.Px4(px4.px4_params(boot_time_s=0.1), sim)
    _airborne(ap)
    ap.take_pending()
    _run(ap, 1.2, every=lambda i: i % 5 == 0 and _vel_sp(ap, 2.0, 0.0, 0.0))
    assert _ack(_cmd(ap, 176, 129, 6)).result == 0
    texts = []
    for _ in range(400):
        _vel_sp(ap, 2.0, 0.0, 0.0)
        ap.update(ap.sim.time_s)
        ap.sim.step(DT, *ap.control(ap.sim.time_s))
        texts += [r.msg.text for r in ap.take_pending() if r.msg.get_type() == "STATUSTEXT"]
    assert ap.sim.crashed and not ap.armed
    assert "Crash detected: collision" in texts
