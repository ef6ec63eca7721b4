"""Vehicle response against closed forms (P loop = first-order lag, drag steady state),
the fitted PI loop's creep and wind-up, delay, shaping, limits, takeoff, land, yaw."""

import math

import numpy as np
import pytest

from sim_bridge.physics.vehicle import Vehicle, VehicleParams, VehicleState, wrap_pi

DT = 0.02


def fly(v, seconds, sp=None, yaw_rate=None):
    for _ in range(round(seconds / DT)):
        v.step(DT, None if sp is None else np.array(sp, dtype=float), yaw_rate)


def airborne(**kw):
    return Vehicle(VehicleParams(**kw), np.array([0.0, 0.0, -1.5]))


def p_loop(**kw):
    """A P-only velocity loop with a near-instant airframe: first order, tau = 1 / P."""
    base = dict(delay_s=0.0, vel_p_1_s=1 / 0.3, vel_i_1_s2=0.0, accel_tau_s=0.001,
                drag_1_s=0.0, accel_max_m_s2=50.0)
    return Vehicle(VehicleParams(**{**base, **kw}), np.array([0.0, 0.0, -1.5]))


def test_p_loop_is_a_first_order_lag():
    v = p_loop()
    fly(v, 0.3, [0.5, 0.0, 0.0])
    assert v.vel_ned_m_s[0] == pytest.approx(0.5 * (1 - math.exp(-1.0)), rel=0.01)
    fly(v, 1.2, [0.5, 0.0, 0.0])
    assert v.vel_ned_m_s[0] == pytest.approx(0.5 * (1 - math.exp(-5.0)), rel=0.01)


def test_p_loop_with_drag_settles_short_of_the_setpoint():
    # dv/dt = P (sp - v) - c v: the steady state is sp P / (P + c)
    v = p_loop(vel_p_1_s=2.0, drag_1_s=1.0)
    fly(v, 15.0, [1.5, 0.0, 0.0])
    assert v.vel_ned_m_s[0] == pytest.approx(1.5 * 2.0 / 3.0, rel=1e-3)


def test_integrator_removes_the_drag_error_and_winds_up():
    # PX4's SIH fit: fast to ~80 %, then the integrator creeps to the setpoint
    v = airborne()
    fly(v, 2.0, [1.5, 0.0, 0.0])
    assert 1.0 < v.vel_ned_m_s[0] < 1.35
    fly(v, 40.0, [1.5, 0.0, 0.0])
    assert v.vel_ned_m_s[0] == pytest.approx(1.5, abs=0.01)
    # ... and after a stop the wound-up integrator keeps it drifting forward
    fly(v, 2.0, [0.0, 0.0, 0.0])
    assert v.vel_ned_m_s[0] > 0.1


def test_delay_before_any_response():
    v = airborne(delay_s=0.2)
    fly(v, 0.18, [1.0, 0.0, 0.0])
    assert v.vel_ned_m_s[0] == 0.0
    fly(v, 0.1, [1.0, 0.0, 0.0])
    assert v.vel_ned_m_s[0] > 0.0


def test_acceleration_limit_caps_a_large_step():
    v = p_loop(accel_max_m_s2=3.0)
    fly(v, 0.5, [5.0, 0.0, 0.0])
    assert v.vel_ned_m_s[0] == pytest.approx(1.5, rel=0.02)  # 3 m/s^2 * 0.5 s


def test_shaped_reference_limits_acceleration_and_jerk():
    # ArduCopter-like: the reference's acceleration <= 2 m/s^2, reached no faster than the
    # jerk limit allows, then tracked closely
    v = p_loop(shape_tau_s=0.5, shape_accel_m_s2=2.0, shape_jerk_m_s3=10.0, vel_p_1_s=8.0,
               accel_ff=1.0)
    speeds = []
    for _ in range(150):
        v.step(DT, np.array([1.5, 0.0, 0.0]))
        speeds.append(v.vel_ned_m_s[0])
    acc = np.diff(speeds) / DT
    assert acc.max() < 2.2
    assert acc[:5].max() < 10.0 * 5 * DT + 0.3  # jerk-limited start
    assert speeds[-1] == pytest.approx(1.5, abs=0.02)


def test_point_mass_model_is_wrong_after_a_turn():
    """A 90-degree setpoint change is not followed at once (the planner's model assumes it)."""
    v = airborne()
    fly(v, 3.0, [3.0, 0.0, 0.0])
    fly(v, 0.2, [0.0, 3.0, 0.0])
    assert v.vel_ned_m_s[0] > 1.5 and v.vel_ned_m_s[1] < 1.0


def test_speed_and_climb_limits_and_none_brakes():
    v = p_loop()
    fly(v, 6.0, [8.0, 6.0, -5.0])
    assert math.hypot(*v.vel_ned_m_s[:2]) == pytest.approx(5.0, rel=1e-3)
    assert v.vel_ned_m_s[2] == pytest.approx(-1.5, rel=1e-3)
    np.testing.assert_allclose(v.vel_ned_m_s[:2] / 5.0, [0.8, 0.6], rtol=1e-3)
    fly(v, 4.0, None)  # the autopilot holds: brake, then hold where it came to rest
    held = v.pos_ned_m.copy()
    fly(v, 4.0, None)
    np.testing.assert_allclose(v.vel_ned_m_s, 0.0, atol=0.01)
    np.testing.assert_allclose(v.pos_ned_m[:2], held[:2], atol=0.05)


def test_hold_stops_the_wound_up_drift():
    # a zero setpoint leaves PX4's PI loop drifting; the autopilot's own hold does not
    drift, hold = airborne(), airborne()
    for v in (drift, hold):
        fly(v, 8.0, [1.5, 0.0, 0.0])
    fly(drift, 3.0, [0.0, 0.0, 0.0])
    fly(hold, 3.0, None)
    assert drift.vel_ned_m_s[0] > 0.08
    assert abs(hold.vel_ned_m_s[0]) < 0.05


def test_takeoff_climbs_at_the_climb_rate_and_ignores_setpoints():
    v = Vehicle(VehicleParams(), np.array([2.0, 3.0, -9.0]), in_air=False)
    assert v.state is VehicleState.LANDED and v.pos_ned_m[2] == 0.0 and v.on_ground
    fly(v, 1.0, [1.0, 0.0, 0.0])
    assert v.state is VehicleState.LANDED and v.pos_ned_m[0] == 2.0
    v.takeoff(2.0)
    vz = []
    for _ in range(400):
        v.step(DT, np.array([3.0, 0.0, 0.0]))
        vz.append(v.vel_ned_m_s[2])
        if v.state is VehicleState.FLYING:
            break
    assert v.state is VehicleState.FLYING
    assert v.alt_m == pytest.approx(2.0, abs=0.05)
    assert min(vz) >= -1.0 - 1e-9  # never faster than climb_rate_m_s
    np.testing.assert_allclose(v.pos_ned_m[:2], [2.0, 3.0])


def test_land_descends_and_detects_landing():
    v = airborne()
    v.land()
    assert v.state is VehicleState.LANDING
    fly(v, 1.0)
    assert 0.0 < v.alt_m < 1.5
    fly(v, 4.0)
    assert v.state is VehicleState.LANDED
    assert v.pos_ned_m[2] == 0.0
    np.testing.assert_array_equal(v.vel_ned_m_s, 0.0)


def test_flying_into_the_ground_lands():
    v = airborne()
    fly(v, 5.0, [0.0, 0.0, 1.0])
    assert v.state is VehicleState.LANDED and v.pos_ned_m[2] == 0.0


def test_yaw_rate_setpoint_limit_and_wrap():
    v = airborne()
    fly(v, 2.0, [0.0, 0.0, 0.0], yaw_rate=0.5)
    assert v.yaw_rad == pytest.approx(1.0)
    assert v.yaw_rate_rad_s == pytest.approx(0.5)
    fly(v, 1.0, [0.0, 0.0, 0.0], yaw_rate=10.0)  # clamped to 2 rad/s
    assert v.yaw_rad == pytest.approx(wrap_pi(3.0))
    assert -math.pi < v.yaw_rad <= math.pi
    fly(v, 1.0, [0.0, 0.0, 0.0])  # hold mode: no setpoint, heading held
    assert v.yaw_rad == pytest.approx(wrap_pi(3.0))


def test_travel_mode_faces_direction_of_travel():
    v = airborne(yaw_unset="travel")
    fly(v, 4.0, [0.0, -2.0, 0.0])
    assert v.yaw_rad == pytest.approx(-math.pi / 2, abs=1e-3)


def test_crash_stops_and_ignores_setpoints():
    v = airborne()
    fly(v, 1.0, [2.0, 0.0, 0.0])
    v.crash()
    pos = v.pos_ned_m.copy()
    fly(v, 1.0, [2.0, 0.0, 0.0])
    np.testing.assert_array_equal(v.pos_ned_m, pos)
    with pytest.raises(ValueError, match="crashed"):
        v.takeoff(2.0)


def test_large_dt_is_stable_and_matches_small_steps():
    big, small = airborne(), airborne()
    for _ in range(40):
        big.step(1.0, np.array([2.0, 0.0, 0.0]))
    for _ in range(4000):
        small.step(0.01, np.array([2.0, 0.0, 0.0]))
    assert big.vel_ned_m_s[0] == pytest.approx(2.0, abs=0.01)
    np.testing.assert_allclose(big.pos_ned_m, small.pos_ned_m, rtol=1e-9)


@pytest.mark.parametrize(
    "kwargs", [{"accel_tau_s": 0.0}, {"accel_max_m_s2": -1.0}, {"radius_m": math.nan},
               {"yaw_unset": "spin"}, {"speed_max_m_s": True}, {"drag_1_s": -0.1},
               {"delay_s": 2.0}, {"vel_p_1_s": 0.0}],
)
def test_bad_params(kwargs):
    with pytest.raises(ValueError):
        VehicleParams(**kwargs)


def test_bad_inputs():
    v = airborne()
    with pytest.raises(ValueError, match="vel_sp"):
        v.step(DT, np.array([math.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="dt_s"):
        v.step(0.0, None)
    with pytest.raises(ValueError, match="yaw_rate"):
        v.step(DT, None, math.nan)
    with pytest.raises(ValueError, match="altitude"):
        Vehicle(VehicleParams(), np.array([0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="takeoff"):
        v.takeoff(-1.0)
