# The retreat sample (issue 10, docs/results.md "The retreat sample"): sample K - 2 is the stop
# plus a constant move away from the nearest sensed hit, so a way out exists whenever backing
# off is one. At our defaults and at u_max 3.0 (clamp 3.5), against the same rows without it.
scp_mppi_k50:
  label: SCP-MPPI (K = 50), defaults
  planner: {kind: scp_svgd, mppi: {num_samples: 50}}
retreat:
  label: SCP-MPPI (K = 50), retreat sample 0.5 m/s
  planner: {kind: scp_svgd, mppi: {num_samples: 50, retreat_sample: true}}
scp_mppi_k50_v3_0:
  label: SCP-MPPI (K = 50), u_max 3.0, clamp 3.5
  planner: {kind: scp_svgd, mppi: {num_samples: 50}, cost: {speed_max_m_s: 3.0}}
  limits: {speed_max_m_s: 3.5}
v3_0_retreat:
  label: u_max 3.0, clamp 3.5, retreat sample 0.5 m/s
  planner: {kind: scp_svgd, mppi: {num_samples: 50, retreat_sample: true}, cost: {speed_max_m_s: 3.0}}
  limits: {speed_max_m_s: 3.5}
v3_0_retreat1:
  label: u_max 3.0, clamp 3.5, retreat sample 1.0 m/s
  planner: {kind: scp_svgd, mppi: {num_samples: 50, retreat_sample: true, retreat_speed_m_s: 1.0}, cost: {speed_max_m_s: 3.0}}
  limits: {speed_max_m_s: 3.5}
