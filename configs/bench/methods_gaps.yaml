# Narrow gaps (issue 10, docs/results.md "Crash cost, lattice rows that must be crossed, and a
# soft margin"): SCP-MPPI K=50 at our defaults against profiles with a smaller hard collision
# distance (cost.safety_margin_m 0.05: 0.3 + 0.05 + PX4's drift margin 0.10 = 0.45 m) that
# price clearance instead, with a doubled w_d / d and/or the soft margin up to 0.6 m.
scp_mppi_k50:
  label: SCP-MPPI (K = 50), collision distance 0.6 m (default)
  planner: {kind: scp_svgd, mppi: {num_samples: 50}}
safety005_wd4:
  label: SCP-MPPI (K = 50), safety 0.05, w_d 4
  planner: {kind: scp_svgd, mppi: {num_samples: 50},
            cost: {safety_margin_m: 0.05, obstacle_weight_m: 4.0}}
safety005_wd4_soft100:
  label: SCP-MPPI (K = 50), safety 0.05, w_d 4, soft margin 0.15 m x 100
  planner: {kind: scp_svgd, mppi: {num_samples: 50},
            cost: {safety_margin_m: 0.05, obstacle_weight_m: 4.0, soft_margin_m: 0.15,
                   soft_margin_weight: 100.0}}
