"""SCP-MPPI and baselines: pure numpy/scipy, no MAVLink, no simulator."""
