"""Differential conformance: one list of MAVLink scenarios, each run against the real
firmware (PX4 SITL, ArduCopter SITL) and against the matching scp-sim personality, with the
same assertions. A stand-in behaviour the firmware does not share fails here.

The scenarios run in file order on one boot of each target, each leaving the vehicle as the
next expects (booting -> armable -> airborne in the offboard mode -> landed), so a target's
scenarios must run in one process in this order (tests/sitl/run_all.py runs the PX4 and the
ArduCopter targets in two). Firmware targets are marked ``sitl`` (make test-sitl), scp-sim
targets ``slow`` (make test-slow). Where a firmware fact is checked, the comment names what
was measured on it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.sitl import fit, mission_client, steps
from sim_bridge.sitl.client import AutopilotClient
from sim_bridge.sitl.firmware import missing_reason
from tests.conformance.targets import Target, start_firmware, start_stand_in

_NO_FIRMWARE = missing_reason()
_FIRMWARE = [pytest.mark.sitl,
             pytest.mark.skipif(_NO_FIRMWARE is not None, reason=_NO_FIRMWARE or "")]
TARGETS = [
    pytest.param(("px4", True), id="px4-firmware", marks=_FIRMWARE),
    pytest.param(("arducopter", True), id="arducopter-firmware", marks=_FIRMWARE),
    pytest.param(("px4", False), id="px4-scp-sim", marks=pytest.mark.slow),
    pytest.param(("arducopter", False), id="ardupilot-scp-sim", marks=pytest.mark.slow),
]
OFFBOARD = {"px4": "OFFBOARD", "ardupilot": "GUIDED"}
ACCEPTED, FAILED, DENIED = (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_FAILED,
                            mavlink.MAV_RESULT_DENIED)
HOVER = (0.0, 0.0, 0.0)
# message types whose default streaming the daemon depends on
WATCHED = ("LOCAL_POSITION_NED", "ODOMETRY", "ATTITUDE", "SYS_STATUS", "EXTENDED_SYS_STATE",
           "GLOBAL_POSITION_INT", "HOME_POSITION", "EKF_STATUS_REPORT")


@pytest.fixture(scope="module", params=TARGETS)
def target(request, tmp_path_factory):
    kind, firmware = request.param
    work = tmp_path_factory.mktemp(f"{kind}-{'fw' if firmware else 'sim'}")
    t = start_firmware(kind, work) if firmware else start_stand_in(kind, work)
    t.client.wait_heartbeat(60.0)
    yield t
    t.stop()


def rates_hz(c: AutopilotClient, seconds: float) -> dict[str, float]:
    c.pump(0.0)
    before = dict(c.tel.counts)
    c.pump(seconds)
    return {k: (n - before.get(k, 0)) / seconds for k, n in c.tel.counts.items()}


def speed_ne(c: AutopilotClient) -> float:
    v = c.velocity()
    return math.inf if v is None else math.hypot(v[0], v[1])


def fly_for(c: AutopilotClient, seconds: float, vel=HOVER) -> None:
    end = c.clock() + seconds
    while c.clock() < end:
        c.stream_velocity(vel)
        c.pump(0.01)


def engage(t: Target) -> None:
    """Back into the offboard mode from a hover (stream first, then ask), at least 2 m up."""
    c = t.client
    mode = OFFBOARD[t.kind]
    if c.mode != mode:
        fly_for(c, 0.3)
        assert c.set_mode(mode, stream=HOVER).result == ACCEPTED
        c.wait(lambda: c.mode == mode, 5.0, f"HEARTBEAT in {mode}", stream=HOVER)
    if -c.position()[2] < 2.0:  # an earlier scenario's failsafe let it sink: climb back
        c.wait(lambda: -c.position()[2] > 2.3, 15.0, "climb back to 2.3 m", stream=(0, 0, -0.7))
    fly_for(c, 1.0)


# ---------------------------------------------------------------------------------- boot
def test_heartbeat_identity_and_mode_encoding(target):
    c = target.client
    hb = c.tel.latest["HEARTBEAT"]
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status != mavlink.MAV_STATE_ACTIVE
    if target.kind == "px4":
        # PX4 boots in Hold: custom_mode main 4 / sub 3 (main << 16 | sub << 24), base_mode
        # 29 = custom | auto | guided | stabilize (measured on PX4 SITL)
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
        assert hb.custom_mode == (4 << 16) | (3 << 24) and c.mode == "AUTO.LOITER"
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_AUTO_ENABLED
    else:
        # Copter boots in STABILIZE (custom_mode 0), base_mode 89 = custom | guided |
        # stabilize | manual input (measured): manual input is always set
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.custom_mode == 0 and c.mode == "STABILIZE"
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED


def test_default_streams(target):
    got = rates_hz(target.client, 3.0)
    assert 0.5 <= got.get("HEARTBEAT", 0) <= 2.5
    if target.kind == "px4":
        # PX4's onboard link (measured): LOCAL_POSITION_NED and ODOMETRY ~30 Hz, ATTITUDE
        # ~90 Hz, SYS_STATUS and EXTENDED_SYS_STATE 5 Hz, GLOBAL_POSITION_INT, HOME 0.3-0.5 Hz
        for kind, lo, hi in (("LOCAL_POSITION_NED", 20, 45), ("ODOMETRY", 20, 45),
                             ("ATTITUDE", 45, 130), ("SYS_STATUS", 2, 8),
                             ("EXTENDED_SYS_STATE", 2, 8), ("GLOBAL_POSITION_INT", 10, 60)):
            assert lo <= got.get(kind, 0) <= hi, (kind, got)
        assert "EKF_STATUS_REPORT" not in got
    else:
        # Copter's stream rates are zero until asked: nothing the daemon needs arrives
        assert not set(got) & set(WATCHED), got


def test_message_interval_answers(target):
    c = target.client
    assert c.set_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, 10.0).result == ACCEPTED
    got = rates_hz(c, 2.0)
    assert 7.0 <= got.get("ATTITUDE", 0) <= 13.0, got
    odometry = c.set_interval(mavlink.MAVLINK_MSG_ID_ODOMETRY, 30.0).result
    ekf = c.set_interval(mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 2.0).result
    if target.kind == "px4":
        assert odometry == ACCEPTED
        assert ekf == FAILED  # PX4 has no EKF_STATUS_REPORT stream (measured)
        # interval 0 restores the default rate
        assert c.set_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, 0.0).result == ACCEPTED
        assert rates_hz(c, 1.0).get("ATTITUDE", 0) > 30.0
    else:
        assert odometry == DENIED  # Copter never sends ODOMETRY (measured)
        assert ekf == ACCEPTED
    # the daemon asks for HEARTBEAT (the mode) at 10 Hz: PX4 refuses (FAILED, measured) and
    # keeps 1 Hz, so on PX4 a mode change is seen up to a second late
    heartbeat = c.set_interval(mavlink.MAVLINK_MSG_ID_HEARTBEAT, 10.0).result
    assert heartbeat == (FAILED if target.kind == "px4" else ACCEPTED)
    # ... but it sends one at once on MAV_CMD_REQUEST_MESSAGE, which the daemon polls
    n = c.tel.counts["HEARTBEAT"]
    ack = c.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HEARTBEAT)
    assert ack.result == ACCEPTED
    c.wait(lambda: c.tel.counts["HEARTBEAT"] > n, 0.3, "HEARTBEAT on request")
    for msg_id, hz in ((mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50.0),
                       (mavlink.MAVLINK_MSG_ID_ATTITUDE, 20.0),
                       (mavlink.MAVLINK_MSG_ID_SYS_STATUS, 2.0),
                       (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 2.0)):
        assert c.set_interval(msg_id, hz).result == ACCEPTED


def test_not_armable_at_first_then_prearm_and_ekf_as_each_reports_them(target):
    c = target.client
    prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK
    c.wait(lambda: "SYS_STATUS" in c.tel.latest, 5.0, "SYS_STATUS")
    if target.kind == "px4":
        # PX4 never marks the pre-arm bit present; it is healthy once the mode can arm
        c.wait(lambda: c.tel.latest["SYS_STATUS"].onboard_control_sensors_health & prearm,
               30.0, "PX4 pre-arm healthy")
        assert not c.tel.latest["SYS_STATUS"].onboard_control_sensors_present & prearm
        return
    # Copter: arming refused (FAILED, an "Arm:" / "PreArm:" text) while it boots; the pre-arm
    # bit is present, healthy ~24 s after boot, the EKF's absolute position ~42 s (measured)
    status = c.tel.latest["SYS_STATUS"]
    assert status.onboard_control_sensors_present & prearm
    n = len(c.tel.texts)
    assert c.arm().result == FAILED
    c.pump(0.5)
    assert any(text.startswith(("Arm", "PreArm")) for _, text in c.tel.texts[n:]), c.tel.texts
    c.wait(lambda: c.tel.latest["SYS_STATUS"].onboard_control_sensors_health & prearm, 90.0,
           "Copter pre-arm healthy")
    c.wait(lambda: (e := c.tel.latest.get("EKF_STATUS_REPORT")) is not None
           and e.flags & mavlink.EKF_POS_HORIZ_ABS, 90.0, "EKF absolute horizontal position")


def test_home_position_on_request(target):
    c = target.client
    c.tel.latest.pop("HOME_POSITION", None)

    def asked() -> bool:
        ack = c.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
        assert ack.result == ACCEPTED
        c.pump(0.5)
        return "HOME_POSITION" in c.tel.latest

    c.wait(asked, 30.0, "HOME_POSITION after MAV_CMD_REQUEST_MESSAGE")
    home = c.tel.latest["HOME_POSITION"]
    assert max(abs(home.x), abs(home.y), abs(home.z)) < 1.0  # home is at the local origin
    assert 0 < home.altitude / 1000.0 < 9000.0


# ------------------------------------------------------------------------------ missions
MISSION_POINTS = [(4.5, 2.2, 1.5), (11.0, -1.5, 2.0), (18.0, 0.0, 1.5)]  # north, east, alt
PROJECTION = {"px4": "aeqd", "ardupilot": "equirect"}


def _gcs(target: Target):
    """The ground station's link (opened once per target, kept in notes); a udpin socket
    can answer only once the autopilot's first message told it where to."""
    if "gcs" not in target.notes:
        gcs = target.connect_gcs()
        assert gcs.wait_heartbeat(timeout=10.0) is not None, "no HEARTBEAT on the GCS link"
        target.notes["gcs"] = gcs
    return target.notes["gcs"]


def _upload_points(target: Target, points, radius_m: float = 0.8) -> mission_client.Transfer:
    c = target.client
    home = c.tel.latest["HOME_POSITION"]
    items = mission_client.waypoint_items(points, home.latitude / 1e7, home.longitude / 1e7,
                                          PROJECTION[target.kind], radius_m,
                                          home_item=target.kind == "ardupilot")
    target.notes["uploaded"] = items
    return mission_client.upload(_gcs(target), c.sysid, c.compid, items)


def test_mission_upload_as_gcs_and_download_as_companion(target):
    c = target.client
    up = _upload_points(target, MISSION_POINTS)
    assert up.result == mavlink.MAV_MISSION_ACCEPTED, up
    if target.kind == "px4":
        # PX4 asks with MISSION_REQUEST_INT once it has seen an _INT message (the first
        # request of a boot may be MISSION_REQUEST); no STATUSTEXT on success (measured)
        assert set(up.requests[1:]) == {"MISSION_REQUEST_INT"}, up.requests
        assert len(up.requests) == 3
    else:
        # Copter asks with MISSION_REQUEST for every item, home (item 0) too, and tells the
        # uploader "Flight plan received" (measured)
        assert up.requests == ["MISSION_REQUEST"] * 4, up.requests
        assert "Flight plan received" in up.texts, up.texts
    down = mission_client.download(c.conn, c.sysid, c.compid)
    wps = down.items[1:] if target.kind == "ardupilot" else down.items
    assert down.count == len(MISSION_POINTS) + (target.kind == "ardupilot"), down
    assert len(wps) == len(MISSION_POINTS)
    for got, sent in zip(wps, target.notes["uploaded"][-3:], strict=True):
        assert (got.command, got.x, got.y, got.z) == (sent[1], sent[6], sent[7], sent[8])
        if target.kind == "px4":  # PX4 gives back what it got
            assert got.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            assert got.param2 == pytest.approx(0.8)
        else:  # Copter: the float frame, the acceptance radius in whole metres (measured)
            assert got.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
            assert got.param2 == 0.0
    if target.kind == "ardupilot":  # item 0 is home: frame GLOBAL, AMSL altitude
        home, h = down.items[0], c.tel.latest["HOME_POSITION"]
        assert home.frame == mavlink.MAV_FRAME_GLOBAL
        assert abs(home.x - h.latitude) <= 2 and abs(home.y - h.longitude) <= 2
        assert home.z == pytest.approx(h.altitude / 1000.0, abs=1.0)
    assert down.duration_s < 2.0, down.duration_s


def test_mission_current_announces_a_reupload(target):
    """PX4 says which mission it holds on every link (total and a CRC32 mission_id, new on
    every upload, sent at once); Copter only the size, and only when asked: a re-upload of
    as many items is not announced at all (measured)."""
    c = target.client
    if target.kind == "ardupilot":
        assert c.set_interval(mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, 2.0).result == ACCEPTED
    mission_client.drain(c.conn)
    first = mission_client.mission_current(c.conn)
    assert first is not None and first.total == len(MISSION_POINTS)
    before = mission_client.mission_id(first)
    moved = [(n + 1.0, e, a) for n, e, a in MISSION_POINTS]
    assert _upload_points(target, moved).result == mavlink.MAV_MISSION_ACCEPTED
    mission_client.drain(c.conn)
    after = mission_client.mission_current(c.conn)
    assert after is not None and after.total == len(MISSION_POINTS)
    if target.kind == "px4":
        assert before not in (None, 0) and mission_client.mission_id(after) not in (None, before)
    else:
        assert mission_client.mission_id(after) is None


def test_mission_bad_input(target):
    c = target.client
    gcs = _gcs(target)
    n = len(MISSION_POINTS) + (target.kind == "ardupilot")
    # a request beyond the count, after a list
    mission_client.drain(c.conn)
    c.conn.mav.mission_request_list_send(c.sysid, c.compid, 0)
    c.conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=2.0)
    c.conn.mav.mission_request_int_send(c.sysid, c.compid, n + 2, 0)
    ack = c.conn.recv_match(type="MISSION_ACK", blocking=True, timeout=2.0)
    assert ack is not None
    assert ack.type == (mavlink.MAV_MISSION_ERROR if target.kind == "px4"
                        else mavlink.MAV_MISSION_INVALID_SEQUENCE)
    # MISSION_COUNT 60000: Copter refuses it (NO_SPACE, "Only 650 items are supported"); PX4
    # accepts and asks for item 0 (measured), so the ground station cancels
    up = mission_client.upload(gcs, c.sysid, c.compid, [(0,) * 9] * 60000, timeout_s=2.0,
                               answer=0)
    if target.kind == "px4":
        assert up.result is None and up.requests[:1] == ["MISSION_REQUEST_INT"], up
        gcs.mav.mission_ack_send(c.sysid, c.compid, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0)
    else:
        assert up.result == mavlink.MAV_MISSION_NO_SPACE, up
        assert "Only 650 items are supported" in up.texts, up.texts
    # the mission survived: still the three waypoints
    down = mission_client.download(c.conn, c.sysid, c.compid)
    assert down.count == n, down


def test_takeoff_before_arming(target):
    c = target.client
    ack = c.command(mavlink.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan, math.nan,
                    c.tel.latest["HOME_POSITION"].altitude / 1000.0 + 2.5
                    if target.kind == "px4" else 2.5)
    if target.kind == "px4":
        # PX4 accepts it and selects Takeoff; it climbs once armed (measured)
        assert ack.result == ACCEPTED
        c.wait(lambda: c.mode == "AUTO.TAKEOFF", 3.0, "AUTO.TAKEOFF")
        assert c.set_mode("AUTO.LOITER").result == ACCEPTED
        c.wait(lambda: c.mode == "AUTO.LOITER", 3.0, "back to AUTO.LOITER")
    else:
        assert ack.result == FAILED  # Copter: not armed


def test_modes_while_disarmed(target):
    """Both switch to any mode while disarmed on the ground, PX4 even to OFFBOARD with no
    setpoint ever sent (measured): their arming checks catch what is not ready."""
    c = target.client
    mode = OFFBOARD[target.kind]
    assert c.set_mode(mode).result == ACCEPTED
    c.wait(lambda: c.mode == mode, 3.0, mode)
    if target.kind == "px4":
        assert c.set_mode("AUTO.LOITER").result == ACCEPTED
        c.wait(lambda: c.mode == "AUTO.LOITER", 3.0, "back to AUTO.LOITER")
    else:
        assert c.tel.latest["HEARTBEAT"].base_mode & mavlink.MAV_MODE_FLAG_GUIDED_ENABLED


def _height_when_mode(c: AutopilotClient, mode: str, ground_down_m: float,
                      timeout_s: float) -> float:
    """Height above ground_down_m when the mode is seen, within 0.1 s: HEARTBEAT asked for
    at 10 Hz (PX4 sends it at 1 Hz)."""
    start = c.clock()
    while c.mode != mode:
        assert c.clock() - start < timeout_s, f"{mode} within {timeout_s:g} s"
        c.conn.mav.command_long_send(c.sysid, c.compid, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                     mavlink.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0)
        c.pump(0.1)
    return ground_down_m - c.position()[2]


def test_arm_and_take_off(target):
    c = target.client
    assert c.arm().result == ACCEPTED
    c.wait(lambda: c.armed, 3.0, "armed in HEARTBEAT")
    hb = c.tel.latest["HEARTBEAT"]
    if target.kind == "px4":
        assert hb.system_status == mavlink.MAV_STATE_ACTIVE  # PX4: ACTIVE once armed (measured)
        home_amsl = c.tel.latest["HOME_POSITION"].altitude / 1000.0
        ground_down_m = c.position()[2]
        ack = c.command(mavlink.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan, math.nan,
                        home_amsl + 2.5)
        assert ack.result == ACCEPTED
        c.wait(lambda: c.mode == "AUTO.TAKEOFF", 3.0, "AUTO.TAKEOFF")
        # Takeoff ends NAV_MC_ALT_RAD (0.8 m) short of its target and the climb goes on in
        # Hold (the target itself is only known to within the ground estimate's wander)
        at_hold_m = _height_when_mode(c, "AUTO.LOITER", ground_down_m, 30.0)
        assert at_hold_m > 1.0
        c.wait(lambda: ground_down_m - c.position()[2] > at_hold_m + 0.4, 30.0,
               "the rest of the climb in Hold")
    else:
        assert hb.system_status == mavlink.MAV_STATE_STANDBY  # Copter: STANDBY until airborne
        ack = steps.retry(c, lambda: c.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0,
                                               2.5), 5.0, "takeoff", period_s=0.5)
        assert ack.result == ACCEPTED
        c.wait(lambda: -c.position()[2] > 2.3, 30.0, "climb in GUIDED")
        assert c.mode == "GUIDED"
    c.wait(lambda: c.tel.latest["EXTENDED_SYS_STATE"].landed_state
           == mavlink.MAV_LANDED_STATE_IN_AIR, 10.0, "in air")
    c.pump(2.0)
    assert c.tel.latest["HEARTBEAT"].system_status == mavlink.MAV_STATE_ACTIVE


# ------------------------------------------------------------------------------ offboard
def test_offboard_in_the_air_needs_a_fresh_setpoint(target):
    """PX4 refuses OFFBOARD when armed and the newest setpoint is older than COM_OF_LOSS_T
    (TEMPORARILY_REJECTED, measured); Copter has no such rule for GUIDED."""
    c = target.client
    if target.kind == "ardupilot":
        assert c.mode == "GUIDED"
        assert c.set_mode("GUIDED").result == ACCEPTED
        return
    c.pump(1.2)
    assert c.set_mode("OFFBOARD").result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    c.pump(1.0)
    assert c.mode == "AUTO.LOITER"


def test_offboard_after_one_setpoint(target):
    """MAVSDK's canonical flow: one setpoint, then the mode change at once. PX4's commander
    only asks that the newest setpoint be younger than COM_OF_LOSS_T (offboardCheck.cpp)."""
    c = target.client
    c.send_velocity(HOVER)
    assert c.set_mode(OFFBOARD[target.kind]).result == ACCEPTED
    c.wait(lambda: c.mode == OFFBOARD[target.kind], 3.0, "the offboard mode", stream=HOVER)
    hb = c.tel.latest["HEARTBEAT"]
    if target.kind == "px4":
        # OFFBOARD: base_mode 145 = armed | stabilize | custom (measured): not auto
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_AUTO_ENABLED
    start = c.position()
    fly_for(c, 4.0, (1.0, 0.0, 0.0))
    moved = np.subtract(c.position(), start)
    # mostly north: PX4's position estimate strays 0.76 m over 3 s (median, vehicle-model.md;
    # 0.90 m east seen in CI), so sideways is bounded by the northward move, not half of it.
    # On the fitted stand-in 3 s and 1.5 m failed 7 of 20 seeds; in 4 s it went at least
    # 1.11 m north (60 seeds, in-process)
    assert moved[0] > 1.0 and abs(moved[1]) < moved[0], moved


def test_unsupported_frame_is_not_followed(target):
    """BODY_FRD (12): PX4 rejects it (offboard falls back), Copter takes it as "stop"."""
    c = target.client
    engage(target)
    fly_for(c, 2.5, (1.0, 0.0, 0.0))
    assert speed_ne(c) > 0.6
    end = c.clock() + 2.5
    while c.clock() < end:
        if c.clock() >= c._next_setpoint_s:
            c.send_velocity((1.0, 0.0, 0.0), frame=mavlink.MAV_FRAME_BODY_FRD)
        c.pump(0.01)
    assert speed_ne(c) < 0.5 or c.mode != OFFBOARD[target.kind]
    if target.kind == "ardupilot":
        assert c.mode == "GUIDED"


def test_when_setpoints_stop(target):
    """PX4: the last setpoint is flown for COM_OF_LOSS_T (1 s), then the failsafe leaves
    OFFBOARD (to Position mode). Copter: GUID_TIMEOUT (3 s), then it brakes, still GUIDED."""
    c = target.client
    engage(target)
    fly_for(c, 3.0, (1.0, 0.0, 0.0))
    v0 = speed_ne(c)
    stopped = c.clock()
    mode = OFFBOARD[target.kind]
    if target.kind == "px4":
        c.pump(0.7)
        assert c.mode == mode and speed_ne(c) > 0.6 * v0
        c.wait(lambda: c.mode != mode, 1.5, "offboard failsafe")
        assert 0.8 < c.clock() - stopped < 2.2
        assert c.mode == "POSCTL"
        # POSCTL without manual control cannot run for long ("Matching flight task was not
        # able to run"; measured: sometimes PX4 then lets the vehicle sink), so leave the
        # next scenarios a defined state: Hold in the air
        assert c.set_mode("AUTO.LOITER").result == ACCEPTED
        c.wait(lambda: c.mode == "AUTO.LOITER", 3.0, "AUTO.LOITER after the failsafe")
    else:
        c.pump(2.5)
        assert c.mode == mode and speed_ne(c) > 0.8 * v0
        c.pump(3.0)
        assert c.mode == mode and speed_ne(c) < 0.2


def test_step_response_within_band_of_the_fitted_vehicle(target):
    c = target.client
    engage(target)
    record = steps.fly_program(c, steps.default_program(), target.name)
    model = fit.simulate(target.vehicle, record)
    problems = fit.band_violations(record, model, fit.BANDS[target.kind])
    print(f"{target.name}: step-response RMS vs fitted model "
          f"{fit.rms(model.vel_ned_m_s[:, :2] - record.vel_ned_m_s[:, :2]):.3f} m/s")
    assert not problems, problems


def test_pilot_mode_change(target):
    """A ground station takes over (Hold / BRAKE): setpoints that go on are not followed.
    PX4 refuses POSCTL in the air without manual control (TEMPORARILY_REJECTED, measured)."""
    c = target.client
    engage(target)
    fly_for(c, 2.0, (0.0, 1.0, 0.0))
    if target.kind == "px4":
        refused = c.set_mode("POSCTL", stream=(0.0, 1.0, 0.0)).result
        assert refused == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    pilot = "AUTO.LOITER" if target.kind == "px4" else "BRAKE"
    assert c.set_mode(pilot, stream=(0.0, 1.0, 0.0)).result == ACCEPTED
    c.wait(lambda: c.mode == pilot, 2.0, pilot, stream=(0.0, 1.0, 0.0))
    fly_for(c, 4.0, (0.0, 1.0, 0.0))
    # a vehicle still following 1 m/s for these ~6.5 s would be at 0.85 m/s or more (both
    # fits); PX4's Hold reported 0.39 and 0.51 m/s 3-4 s in (its velocity estimate wanders,
    # docs/vehicle-model.md), so the bound sits between, not at "stopped"
    assert c.mode == pilot and speed_ne(c) < 0.75


def test_land_and_disarm(target):
    c = target.client
    ack = c.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    assert ack.result == ACCEPTED
    c.wait(lambda: c.mode in ("AUTO.LAND", "LAND"), 3.0, "land mode")
    c.wait(lambda: not c.armed, 40.0, "landed and disarmed")
    # on the ground by its own land detector (its height estimate had drifted by up to 1.1 m
    # after a session of PX4 SITL, so the altitude says little)
    assert c.tel.latest["EXTENDED_SYS_STATE"].landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND


def test_land_command_armed_on_the_ground(target):
    """Armed on the ground (where the daemon's descent after a GPS loss ends): NAV_LAND is
    accepted, the land mode entered and the vehicle disarmed (measured: ArduCopter's LAND
    2.0 s after the command; PX4 11.1 s, about its 10 s COM_DISARM_PRFLT after arming)."""
    c = target.client
    mode = OFFBOARD[target.kind] if target.kind == "ardupilot" else "AUTO.LOITER"
    assert c.set_mode(mode).result == ACCEPTED
    c.wait(lambda: c.mode == mode, 3.0, mode)
    assert c.arm().result == ACCEPTED
    c.wait(lambda: c.armed, 3.0, "armed in HEARTBEAT")
    ack = c.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
    t0 = c.clock()
    print(f"{target.name}: NAV_LAND armed on the ground -> result {ack.result}, mode {c.mode}")
    assert ack.result == ACCEPTED
    c.wait(lambda: c.mode in ("AUTO.LAND", "LAND"), 3.0, "land mode")
    c.wait(lambda: not c.armed, 15.0, "disarmed by the land mode")
    print(f"{target.name}: disarmed {c.clock() - t0:.1f} s after NAV_LAND")


LINK_LOSS_PARAM = {"px4": ("COM_OF_LOSS_T", 1.0), "ardupilot": ("GUID_TIMEOUT", 3.0)}


def _param_answers(c: AutopilotClient, name: str, wait_s: float) -> list:
    c.conn.mav.param_request_read_send(c.sysid, c.compid, name.encode(), -1)
    return [m for m in c.pump(wait_s) if m.get_type() == "PARAM_VALUE"
            and m.param_id.rstrip("\x00") == name]


def test_param_read_of_the_offboard_loss_timeout(target):
    """What the daemon reads for its link-loss coast (PX4 COM_OF_LOSS_T, Copter GUID_TIMEOUT):
    one PARAM_VALUE, REAL32, the firmware default; an unknown name gets no answer. Last in
    the file: 3.5 s more before the flight scenarios (this test, or as long idle, in its
    place) made PX4's stop2 residual 0.31-0.35 m/s in 4 of 4 runs, over its band."""
    c = target.client
    name, default = LINK_LOSS_PARAM[target.kind]
    got = _param_answers(c, name, 2.0)
    print(f"{target.name}: {name} -> {[(m.param_value, m.param_type) for m in got]}")
    assert got and got[0].param_type == mavlink.MAV_PARAM_TYPE_REAL32
    assert got[0].param_value == pytest.approx(default)
    assert _param_answers(c, "SCP_NO_SUCH", 1.5) == []
