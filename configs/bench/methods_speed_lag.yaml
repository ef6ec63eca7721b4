# Issue 10's speed goal, second step (docs/results.md, "Speed"): at cost.speed_max_m_s 3.0 (hard
# clamp 3.5, as in methods_speed.yaml), one knob at a time of what the PX4-fitted vehicle's lag
# might need. Everything else is the planner's default. The first row is methods_speed.yaml's
# 3.0 row (the same flights), for paired runs with other seeds.
scp_mppi_k50_v3_0:
  label: SCP-MPPI (K = 50), u_max 3.0, clamp 3.5
  planner: {kind: scp_svgd, mppi: {num_samples: 50}, cost: {speed_max_m_s: 3.0}}
  limits: {speed_max_m_s: 3.5}
v3_0_wd4:
  label: u_max 3.0, obstacle_weight_m 4 (default 2)
  planner: {kind: scp_svgd, mppi: {num_samples: 50}, cost: {speed_max_m_s: 3.0, obstacle_weight_m: 4.0}}
  limits: {speed_max_m_s: 3.5}
v3_0_sigma1:
  label: u_max 3.0, noise_sigma_m_s (1.0, 1.0, 0.1) (default 0.5, 0.5, 0.1)
  planner: {kind: scp_svgd, mppi: {num_samples: 50, noise_sigma_m_s: [1.0, 1.0, 0.1]}, cost: {speed_max_m_s: 3.0}}
  limits: {speed_max_m_s: 3.5}
v3_0_h100:
  label: u_max 3.0, horizon_steps 100 = 5 s (default 150 = 7.5 s)
  planner: {kind: scp_svgd, mppi: {num_samples: 50}, dynamics: {horizon_steps: 100}, cost: {speed_max_m_s: 3.0}}
  limits: {speed_max_m_s: 3.5}
