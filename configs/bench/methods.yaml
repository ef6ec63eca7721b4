# The rows of the paper's Table I (Miura et al., SCP-MPPI). Each method overrides only what the
# paper varies (planner kind and K); every other value is the planner's default
# (companion/planner/params.py), so the table measures our defaults. methods_paper.yaml runs the
# same rows on the paper's planner.
scp_mppi_k50:
  label: SCP-MPPI (K = 50)
  planner: {kind: scp_svgd, mppi: {num_samples: 50}}
mppi_k50:
  label: MPPI (K = 50)
  planner: {kind: mppi, mppi: {num_samples: 50}}
mppi_k1000:
  label: MPPI (K = 1000)
  planner: {kind: mppi, mppi: {num_samples: 1000}}
scp_nosvgd_k50:
  label: SCP-MPPI w/o SVGD (K = 50)
  planner: {kind: scp, mppi: {num_samples: 50}}
scp_nosvgd_k1000:
  label: SCP-MPPI w/o SVGD (K = 1000)
  planner: {kind: scp, mppi: {num_samples: 1000}}
