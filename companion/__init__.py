"""scp-companion: reactive forest navigation for PX4 / ArduPilot with SCP-MPPI."""

import os

__version__ = "0.1.0"

# Thread pools of the numeric libraries. The planner's products are small (K x T x 3): a
# second OpenBLAS thread speeds none of them up and spins between them, 0.08 of a core on
# forest_b (docs/performance.md, "The daemon's own CPU"). One thread each unless the
# environment says otherwise; effective when companion is imported before numpy, as the
# console scripts do.
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")
for _name in THREAD_ENV:
    os.environ.setdefault(_name, "1")
