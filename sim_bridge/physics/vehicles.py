"""Vehicle parameter sets fitted to real firmware, one per autopilot personality.

Each was fitted by ``scp-sim calibrate`` to velocity step responses recorded on the SITL
firmware in ``../shared/sitl`` (LOCAL_POSITION_NED at 50 Hz, setpoints at 20 Hz); the
recordings, the fit and its residuals are in docs/vehicle-model.md and docs/vehicle/.

- ``PX4_SIH``: PX4 main (2025-02) SIH quadcopter, OFFBOARD velocity. No reference shaping: the
  setpoint meets PX4's PI velocity loop (fitted P 1.6, I 0.39: PX4's MPC_XY_VEL_P_ACC 1.8,
  _I_ACC 0.4) on an airframe with SIH's linear drag (~1 /s, SIH_KDV / SIH_MASS), so a step
  gets to ~80 % in 2 s and creeps on, and a stop leaves 0.1-0.3 m/s of drift for seconds.
- ``ARDUCOPTER``: ArduCopter 4.7-dev SITL (+ frame), GUIDED velocity. Copter's position
  controller shapes the command (acceleration ~2.3 m/s^2, jerk ~20 m/s^3) and tracks it with
  feed-forward: an S-shaped step, 90 % after about 1.3 s, a few % overshoot.
- ``IDEAL``: the vehicle this simulator had before the fit (first-order lag tau 0.3 s and a
  3 m/s^2 limit, as a P loop with a fast airframe): for comparisons only.
"""

from __future__ import annotations

from sim_bridge.physics.vehicle import VehicleParams

PX4_SIH = VehicleParams()
ARDUCOPTER = VehicleParams(
    delay_s=0.1, shape_tau_s=0.572, shape_accel_m_s2=2.289, shape_jerk_m_s3=21.965,
    vel_p_1_s=4.355, vel_i_1_s2=0.958, accel_ff=0.488, accel_tau_s=0.208, accel_max_m_s2=5.0,
    drag_1_s=0.0, yaw_unset="travel",
)
IDEAL = VehicleParams(delay_s=0.0, shape_tau_s=0.0, vel_p_1_s=1.0 / 0.3, vel_i_1_s2=0.0,
                      accel_tau_s=0.02, accel_max_m_s2=3.0, drag_1_s=0.0)
BY_NAME = {"px4": PX4_SIH, "ardupilot": ARDUCOPTER, "ideal": IDEAL}
