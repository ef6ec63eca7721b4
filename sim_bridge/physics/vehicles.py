"""Vehicle parameter sets fitted to real firmware, one per autopilot personality.

Each was fitted by ``scp-sim calibrate`` to velocity step responses recorded on the SITL
firmware in ``../shared/sitl`` (LOCAL_POSITION_NED at 50 Hz, setpoints at 20 Hz); the
recordings, the fit and its residuals are in docs/vehicle-model.md and docs/vehicle/.

- ``PX4_SIH``: PX4 main (2025-02) SIH quadcopter, OFFBOARD velocity. No reference shaping: the
  setpoint meets PX4's PI velocity loop (fitted P 1.55, I 0.37: PX4's MPC_XY_VEL_P_ACC 1.8,
  _I_ACC 0.4) on an airframe with SIH's linear drag (0.87 /s; SIH_KDV / SIH_MASS = 1), so a
  step gets to ~75 % in 2 s and creeps on, and a stop leaves 0.1-0.2 m/s of drift for
  seconds. Its estimated position strays from its integrated velocity (Gauss-Markov drift,
  0.23 m/s, 4.4 s): a world anchored to the estimate sees the vehicle wander that much.
- ``ARDUCOPTER``: ArduCopter 4.7-dev SITL (+ frame), GUIDED velocity. Copter's position
  controller shapes the command (acceleration ~2.3 m/s^2, jerk ~20 m/s^3) and tracks it with
  feed-forward: an S-shaped step, 90 % after about 1.3 s, a few % overshoot.
- ``IDEAL``: the vehicle this simulator had before the fit (first-order lag tau 0.3 s and a
  3 m/s^2 limit, as a P loop with a fast airframe): for comparisons only.
"""

from __future__ import annotations

from sim_bridge.physics.vehicle import VehicleParams

PX4_SIH = VehicleParams(drift_m_s=0.229, drift_tau_s=4.36)
ARDUCOPTER = VehicleParams(
    delay_s=0.1, shape_tau_s=0.5715, shape_accel_m_s2=2.2779,
    shape_jerk_m_s3=21.9639, vel_p_1_s=4.3682, vel_i_1_s2=0.9288,
    accel_ff=0.4688, accel_tau_s=0.2102, accel_max_m_s2=5.0, drag_1_s=0.0,
    drift_m_s=0.022, drift_tau_s=3.03, yaw_unset="travel",
)
IDEAL = VehicleParams(delay_s=0.0, shape_tau_s=0.0, vel_p_1_s=1.0 / 0.3, vel_i_1_s2=0.0,
                      accel_tau_s=0.02, accel_max_m_s2=3.0, drag_1_s=0.0)
BY_NAME = {"px4": PX4_SIH, "ardupilot": ARDUCOPTER, "ideal": IDEAL}
