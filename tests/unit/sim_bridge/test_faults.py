"""Fault injection decisions: validation, windows, loss rate, freeze and NaN bursts."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim_bridge.physics.faults import FaultConfigError, FaultParams, Faults

MAV = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)


def test_validation_names_the_parameter():
    with pytest.raises(ValueError, match="loss_pct"):
        FaultParams(loss_pct=120)
    with pytest.raises(ValueError, match="latency_ms"):
        FaultParams(latency_ms=-1)
    with pytest.raises(FaultConfigError, match="unknown key 'los_pct'"):
        FaultParams.from_dict({"los_pct": 5}, "f.yaml")


def test_from_yaml(tmp_path):
    f = tmp_path / "faults.yaml"
    f.write_text("loss_pct: 10\nlink_drop_at_s: 3\nlink_drop_s: 2\n")
    p = FaultParams.from_yaml(f)
    assert p.loss_pct == 10 and p.link_drop_s == 2
    f.write_text("loss_pct: [1\n")
    with pytest.raises(FaultConfigError, match=r"faults\.yaml"):
        FaultParams.from_yaml(f)


def test_link_drop_window_and_loss_rate(rng):
    fx = Faults(FaultParams(link_drop_at_s=2.0, link_drop_s=1.0), rng)
    assert fx.outgoing_delay_s(1.99) == 0.0
    assert fx.outgoing_delay_s(2.0) is None and fx.drop_incoming(2.5)
    assert fx.outgoing_delay_s(3.0) == 0.0
    lossy = Faults(FaultParams(loss_pct=30.0, latency_ms=50), rng)
    out = [lossy.outgoing_delay_s(0.0) for _ in range(4000)]
    share = sum(o is None for o in out) / len(out)
    assert 0.27 < share < 0.33
    assert {o for o in out if o is not None} == {0.05}


def test_odometry_freeze_repeats_the_first_message_and_nan_burst(rng):
    fx = Faults(FaultParams(odom_freeze_at_s=1.0, odom_freeze_s=1.0, nan_at_s=3.0, nan_s=0.5),
                rng)
    a = MAV.local_position_ned_encode(1000, 1.0, 2.0, -1.0, 0, 0, 0)
    b = MAV.local_position_ned_encode(1500, 5.0, 2.0, -1.0, 0, 0, 0)
    assert fx.odometry(a, 0.5) is a
    assert fx.odometry(a, 1.0) is a and fx.odometry(b, 1.5) is a   # frozen
    assert fx.odometry(b, 2.0) is b
    c = fx.odometry(MAV.local_position_ned_encode(3100, 5.0, 2.0, -1.0, 0, 0, 0), 3.1)
    assert math.isnan(c.x) and math.isnan(c.vz)
    hb = MAV.heartbeat_encode(2, 12, 0, 0, 0)
    assert fx.odometry(hb, 3.1) is hb


def test_lidar_dropout_probability():
    fx = Faults(FaultParams(lidar_dropout_prob=0.5), np.random.default_rng(1))
    drops = sum(fx.drop_scan() for _ in range(2000))
    assert 900 < drops < 1100
    assert not Faults(FaultParams(), np.random.default_rng(1)).drop_scan()


def test_position_jump_steps_north_and_counts_a_reset(rng):
    fx = Faults(FaultParams(pos_jump_at_s=2.0, pos_jump_m=2.0), rng)

    def lpn():
        return MAV.local_position_ned_encode(0, 1.0, 2.0, -1.5, 0.0, 0.0, 0.0)

    def odom():
        nan21 = [math.nan] * 21
        return MAV.odometry_encode(0, 1, 12, 1.0, 2.0, -1.5, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0,
                                   0.0, 0.0, 0.0, 0.0, nan21, nan21, 0, 0, 100)

    assert fx.odometry(lpn(), 1.9).x == 1.0 and fx.odometry(odom(), 1.9).reset_counter == 0
    moved = fx.odometry(lpn(), 2.0)
    assert (moved.x, moved.y, moved.z) == (3.0, 2.0, -1.5)
    o = fx.odometry(odom(), 5.0)
    assert o.x == 3.0 and o.reset_counter == 1


def sys_status(present: int, health: int):
    return MAV.sys_status_encode(present, present, health, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)


def test_gps_loss_says_so_as_each_firmware_does(rng):
    f = Faults(FaultParams(gps_loss_at_s=10.0, gps_loss_s=10.0), rng)
    gps, allbits = mavlink.MAV_SYS_STATUS_SENSOR_GPS, 0xFFFF
    lpos = MAV.local_position_ned_encode(0, 1.0, 2.0, -1.5, 0.0, 0.0, 0.0)
    before = f.gps(MAV.gps_raw_int_encode(0, 6, 0, 0, 0, 80, 120, 0, 0, 10), 9.9, True)
    assert before.fix_type == 6  # outside the window: untouched
    fix = f.gps(MAV.gps_raw_int_encode(0, 6, 0, 0, 0, 80, 120, 0, 0, 10), 10.0, True)
    assert (fix.fix_type, fix.satellites_visible) == (1, 3)
    px4 = f.gps(sys_status(allbits, allbits), 10.0, ardupilot=False)
    assert px4.onboard_control_sensors_present & gps
    assert not px4.onboard_control_sensors_health & gps
    ap = f.gps(sys_status(allbits, allbits), 10.0, ardupilot=True)
    assert ap.onboard_control_sensors_health & gps  # ArduCopter SITL: still healthy
    # the EKF: flags 831 -> 39 7.2 s in, as ArduCopter SITL reported them
    assert f.gps(MAV.ekf_status_report_encode(831, 0, 0, 0, 0, 0), 17.1, True).flags == 831
    assert f.gps(MAV.ekf_status_report_encode(831, 0, 0, 0, 0, 0), 17.2, True).flags == 39
    # PX4 stops LOCAL_POSITION_NED once the position is invalid (EKF2_NOAID_TOUT in)
    assert f.gps(lpos, 14.9, ardupilot=False) is lpos
    assert f.gps(lpos, 15.0, ardupilot=False) is None
    assert f.gps(lpos, 15.0, ardupilot=True) is lpos
    assert f.gps(lpos, 20.0, ardupilot=False) is lpos  # the GPS is back
