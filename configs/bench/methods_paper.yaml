# The paper's five rows of Table I on the paper's planner: the straight-line goal term
# sum_t dx'Q dx, raw (unprojected) samples, no stop sample and the full MPPI step; every other
# value is the default (companion/planner/params.py). configs/bench/methods.yaml runs the same
# rows on our defaults; docs/results.md compares the two.
#   scp-bench table --methods-file configs/bench/methods_paper.yaml
scp_mppi_k50:
  label: SCP-MPPI (K = 50)
  planner:
    kind: scp_svgd
    cost: {goal_metric: euclidean}
    mppi: {num_samples: 50, project_samples: false, brake_sample: false, update_rate: 1.0}
mppi_k50:
  label: MPPI (K = 50)
  planner:
    kind: mppi
    cost: {goal_metric: euclidean}
    mppi: {num_samples: 50, project_samples: false, brake_sample: false, update_rate: 1.0}
mppi_k1000:
  label: MPPI (K = 1000)
  planner:
    kind: mppi
    cost: {goal_metric: euclidean}
    mppi: {num_samples: 1000, project_samples: false, brake_sample: false, update_rate: 1.0}
scp_nosvgd_k50:
  label: SCP-MPPI w/o SVGD (K = 50)
  planner:
    kind: scp
    cost: {goal_metric: euclidean}
    mppi: {num_samples: 50, project_samples: false, brake_sample: false, update_rate: 1.0}
scp_nosvgd_k1000:
  label: SCP-MPPI w/o SVGD (K = 1000)
  planner:
    kind: scp
    cost: {goal_metric: euclidean}
    mppi: {num_samples: 1000, project_samples: false, brake_sample: false, update_rate: 1.0}
