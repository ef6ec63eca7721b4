"""The autopilot-loop prediction model: against the stand-in's vehicle (the same structure,
integrated in small steps), against the first-order model it generalises, the observer,
the brake, and the parameters."""

import dataclasses

import numpy as np
import pytest

from companion.errors import PlannerError
from companion.planner.loop import LOOP_PRESETS, LoopModel, LoopObserver, LoopParams, LoopState
from companion.planner.params import DynamicsParams, PlannerConfig
from sim_bridge.physics import vehicles
from sim_bridge.physics.vehicle import Vehicle

DT = 0.05


def _unlimited(name):
    """The stand-in's fitted vehicle with its limits out of reach (the model is linear)
    and no estimate drift (the model predicts what the velocity integrates to)."""
    return dataclasses.replace(vehicles.BY_NAME[name], accel_max_m_s2=50.0, speed_max_m_s=50.0,
                               drift_m_s=0.0,
                               shape_accel_m_s2=50.0, shape_jerk_m_s3=1e4)


def _fly(vehicle, controls):
    pos = [vehicle.pos_ned_m.copy()]
    for u in controls:
        vehicle.step(DT, u)
        pos.append(vehicle.pos_ned_m.copy())
    return np.array(pos)


@pytest.mark.parametrize("name", ["px4", "ardupilot"])
def test_prediction_matches_the_stand_in_vehicle(name, rng):
    model = LoopModel(LOOP_PRESETS[name], DT)
    controls = np.repeat(rng.normal(0.0, 0.6, (10, 3)), 10, axis=0)
    controls[:, 2] = 0.0
    start = np.array([0.0, 0.0, -2.0])
    flown = _fly(Vehicle(_unlimited(name), start), controls)
    predicted = start + model.free_response(100, np.zeros(3), None) + (
        model.control_matrix(100) @ controls)
    np.testing.assert_allclose(predicted[:, :2], flown[:, :2], atol=0.03)  # of ~1 m


def test_a_p_loop_is_the_first_order_model():
    # P only, no delay, an instant airframe: v' = k_p (u - v), the acceleration model's tau
    model = LoopModel(LoopParams(delay_s=0.0, vel_p_1_s=1 / 0.3, vel_i_1_s2=0.0,
                                 accel_tau_s=1e-4, drag_1_s=0.0), DT)
    from companion.planner.dynamics import PointMassDynamics

    first = PointMassDynamics(DynamicsParams(model="acceleration", horizon_steps=40))
    u = np.ones((40, 1))
    # (the acceleration model integrates position with v[t+1], this one exactly)
    np.testing.assert_allclose(model.control_matrix(40) @ u,
                               first.control_matrix @ u, atol=0.03)  # half a step of travel


@pytest.mark.parametrize("name", ["px4", "ardupilot"])
@pytest.mark.parametrize("setpoint_hz", [20.0, 50.0])
def test_the_observer_knows_what_the_wound_up_loop_will_do(name, setpoint_hz, rng):
    model = LoopModel(LOOP_PRESETS[name], DT)
    controls = np.repeat(rng.normal(0.0, 0.8, (10, 3)), 10, axis=0)
    controls[:, 2] = 0.0
    vehicle = Vehicle(_unlimited(name), np.array([0.0, 0.0, -2.0]))
    observer = LoopObserver(LOOP_PRESETS[name])
    h = 1.0 / setpoint_hz  # the daemon's setpoint rate, whatever the planner's dt
    for i in range(round(2.0 / h)):  # 2 s of the first 40 planner steps
        u = controls[int(i * h / DT + 1e-9)]
        observer.sent(u, i * h)
        vehicle.step(h, u)
        observer.measured(vehicle.vel_ned_m_s)
    vel, state = observer.state_for(model, 2.0)
    flown = _fly(vehicle, controls[40:])
    rest = model.control_matrix(60) @ controls[40:]
    tracked = flown[0] + model.free_response(60, vel, state) + rest
    naive = flown[0] + model.free_response(60, vel, None) + rest
    err_tracked = np.abs(tracked - flown)[:, :2].max()
    err_naive = np.abs(naive - flown)[:, :2].max()
    assert err_tracked < 0.03 and err_tracked < 0.5 * err_naive


def test_the_brake_counter_steers_px4_and_leaves_ardupilot_alone():
    vel = np.array([1.2, 0.3, 0.0])
    px4 = LoopModel(LOOP_PRESETS["px4"], DT)
    state = px4.steady(vel)
    brake = px4.brake_controls(150, vel, state)
    coast = px4.free_response(150, vel, state)[-1]
    stop = coast + (px4.control_matrix(150) @ brake)[-1]
    assert coast[0] > 1.8 and stop[0] < 0.7  # zero setpoints drift on; the brake stops
    assert brake[0, 0] < -0.3 and abs(brake[-1, 0]) < 0.2 * abs(brake[0, 0])  # fading out
    ardu = LoopModel(LOOP_PRESETS["ardupilot"], DT)
    np.testing.assert_array_equal(ardu.brake_controls(150, vel, ardu.steady(vel)), 0.0)
    np.testing.assert_array_equal(ardu.compensated(vel, ardu.steady(vel)), vel)


def test_loop_parameters_and_where_they_come_from():
    d = DynamicsParams()
    assert d.model == "loop" and d.loop_params("ardupilot") == LOOP_PRESETS["ardupilot"]
    assert d.loop_params(None) == LOOP_PRESETS["px4"]  # until the autopilot is known
    custom = PlannerConfig.from_dict({"dynamics": {"loop": {"vel_p_1_s": 2.0}}})
    assert custom.dynamics.loop_params("ardupilot").vel_p_1_s == 2.0
    with pytest.raises(PlannerError, match=r"dynamics\.loop\.vel_p"):
        PlannerConfig.from_dict({"dynamics": {"loop": {"vel_p": 2.0}}})
    with pytest.raises(PlannerError, match=r"dynamics\.loop\.delay_s must be <= 1"):
        LoopParams(delay_s=2.0)
    with pytest.raises(PlannerError, match=r"dynamics\.loop must be one of"):
        DynamicsParams(loop="crazyflie")


def test_the_observer_measures_the_estimate_drift_and_the_model_predicts_it():
    # PX4 SIH's position strays from its integrated velocity: a steady stray of 0.2 m/s east
    params = LOOP_PRESETS["px4"]
    model = LoopModel(params, DT)
    observer = LoopObserver(params)
    drift = np.array([0.0, 0.2, 0.0])
    pos, vel = np.zeros(3), np.array([0.5, 0.0, 0.0])
    for i in range(40):
        observer.measured(vel, pos, i * DT)
        pos = pos + (vel + drift) * DT
    _, state = observer.state_for(model, 40 * DT)
    np.testing.assert_allclose(state.drift, drift, atol=1e-9)
    still = LoopState(state.internal, state.pending)  # the same, without the drift
    free = model.free_response(20, vel, state) - model.free_response(20, vel, still)
    tau = params.drift_tau_s
    np.testing.assert_allclose(free[-1], drift * tau * (1 - np.exp(-20 * DT / tau)), atol=1e-9)
