# Fast flight (issue 10, docs/results.md "Speed, third round"): SCP-MPPI K=50 with the speed
# limit raised to 4-5 m/s and the two knobs the PX4-fitted loop's lag needed at 3 m/s scaled
# with it: the horizontal sampling noise at u_max / 3 (the default 0.5 is 1.5 / 3) and a 5 s
# horizon (default 7.5 s); the hard clamp (limits:, the mission's supervisor.limits) 0.5 m/s
# above u_max, as the defaults have it.
v4_0_s133_h100:
  label: SCP-MPPI (K = 50), u_max 4.0 (clamp 4.5), sigma 1.33, horizon 5 s
  planner: {kind: scp_svgd, mppi: {num_samples: 50, noise_sigma_m_s: [1.33, 1.33, 0.1]},
            dynamics: {horizon_steps: 100}, cost: {speed_max_m_s: 4.0}}
  limits: {speed_max_m_s: 4.5}
v4_0_s133_h80:
  label: SCP-MPPI (K = 50), u_max 4.0 (clamp 4.5), sigma 1.33, horizon 4 s
  planner: {kind: scp_svgd, mppi: {num_samples: 50, noise_sigma_m_s: [1.33, 1.33, 0.1]},
            dynamics: {horizon_steps: 80}, cost: {speed_max_m_s: 4.0}}
  limits: {speed_max_m_s: 4.5}
v5_0_s167_h100:
  label: SCP-MPPI (K = 50), u_max 5.0 (clamp 5.5), sigma 1.67, horizon 5 s
  planner: {kind: scp_svgd, mppi: {num_samples: 50, noise_sigma_m_s: [1.67, 1.67, 0.1]},
            dynamics: {horizon_steps: 100}, cost: {speed_max_m_s: 5.0}}
  limits: {speed_max_m_s: 5.5}
