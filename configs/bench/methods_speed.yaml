# The speed sweep of issue 10 (docs/results.md, "Speed"): SCP-MPPI K=50 at our defaults with
# the planner's speed limit cost.speed_max_m_s (|u_max|) raised, and the hard clamp (limits:
# the mission's supervisor.limits; the bench applies speed_max_m_s, vertical_speed_max_m_s and
# the altitude band) 0.5 m/s above it, as the defaults have it (planner 1.5, supervisor 2.0):
# the spline between the control points may overshoot u_max a little (C(u) prices it), and a
# clamp at u_max would cut the plan the planner chose. The 1.5 row is the default row.
scp_mppi_k50_v1_5:
  label: SCP-MPPI (K = 50), u_max 1.5, clamp 2.0
  planner: {kind: scp_svgd, mppi: {num_samples: 50}, cost: {speed_max_m_s: 1.5}}
  limits: {speed_max_m_s: 2.0}
scp_mppi_k50_v2_0:
  label: SCP-MPPI (K = 50), u_max 2.0, clamp 2.5
  planner: {kind: scp_svgd, mppi: {num_samples: 50}, cost: {speed_max_m_s: 2.0}}
  limits: {speed_max_m_s: 2.5}
scp_mppi_k50_v2_5:
  label: SCP-MPPI (K = 50), u_max 2.5, clamp 3.0
  planner: {kind: scp_svgd, mppi: {num_samples: 50}, cost: {speed_max_m_s: 2.5}}
  limits: {speed_max_m_s: 3.0}
scp_mppi_k50_v3_0:
  label: SCP-MPPI (K = 50), u_max 3.0, clamp 3.5
  planner: {kind: scp_svgd, mppi: {num_samples: 50}, cost: {speed_max_m_s: 3.0}}
  limits: {speed_max_m_s: 3.5}
