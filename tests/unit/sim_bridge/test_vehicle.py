"""Vehicle response against closed forms: lag, acceleration limit, limits, takeoff, land, yaw."""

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


def test_first_order_lag_time_constant():
    v = airborne()
    fly(v, 0.3, [0.5, 0.0, 0.0])  # small step: the acceleration limit is not reached
    assert v.vel_ned_m_s[0] == pytest.approx(0.5 * (1 - math.exp(-1.0)), rel=1e-9)
    fly(v, 1.2, [0.5, 0.0, 0.0])
    assert v.vel_ned_m_s[0] == pytest.approx(0.5 * (1 - math.exp(-5.0)), rel=1e-9)
    # trapezoidal position of the exponential approach
    t = 1.5
    x_exact = 0.5 * (t - 0.3 * (1 - math.exp(-t / 0.3)))
    assert v.pos_ned_m[0] == pytest.approx(x_exact, abs=2e-4)


def test_acceleration_limit_caps_a_large_step():
    v = airborne()
    fly(v, 0.5, [5.0, 0.0, 0.0])
    assert v.vel_ned_m_s[0] == pytest.approx(1.5)  # 3 m/s^2 * 0.5 s
    assert v.pos_ned_m[0] == pytest.approx(0.5 * 3.0 * 0.5**2)


def test_point_mass_model_is_wrong_after_a_turn():
    """A 90-degree setpoint change is not followed at once (the planner's model assumes it)."""
    v = airborne()
    fly(v, 3.0, [3.0, 0.0, 0.0])
    fly(v, 0.2, [0.0, 3.0, 0.0])
    assert v.vel_ned_m_s[0] > 2.0 and v.vel_ned_m_s[1] < 1.0


def test_speed_and_climb_limits_and_none_brakes():
    v = airborne()
    fly(v, 6.0, [8.0, 6.0, -5.0])
    assert math.hypot(*v.vel_ned_m_s[:2]) == pytest.approx(5.0, rel=1e-3)
    assert v.vel_ned_m_s[2] == pytest.approx(-1.5, rel=1e-3)
    np.testing.assert_allclose(v.vel_ned_m_s[:2] / 5.0, [0.8, 0.6], rtol=1e-3)
    fly(v, 4.0, None)
    np.testing.assert_allclose(v.vel_ned_m_s, 0.0, atol=1e-3)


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


def test_large_dt_is_stable():
    v = airborne()
    for _ in range(20):
        v.step(1.0, np.array([2.0, 0.0, 0.0]))
    assert v.vel_ned_m_s[0] == pytest.approx(2.0)


@pytest.mark.parametrize(
    "kwargs", [{"tau_s": 0.0}, {"accel_max_m_s2": -1.0}, {"radius_m": math.nan},
               {"yaw_unset": "spin"}, {"speed_max_m_s": True}],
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
