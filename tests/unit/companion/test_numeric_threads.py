"""companion keeps numpy's BLAS to one thread: the planner's products are small, and a second
OpenBLAS thread only spins (0.08 of a core on forest_b, docs/performance.md)."""

import os
import subprocess
import sys

import pytest

from companion import THREAD_ENV

PROBE = ("import companion, os, numpy as np; a = np.ones((400, 400)); a @ a; "
         "print(os.environ['OPENBLAS_NUM_THREADS'], len(os.listdir('/proc/self/task')))")


def _probe(env_extra: dict[str, str]) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_ENV} | env_extra
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                         text=True, timeout=60, check=True)
    return out.stdout.split()


@pytest.mark.skipif(not os.path.isdir("/proc/self/task") or (os.cpu_count() or 1) < 2,
                    reason="counts threads in /proc/self/task; needs 2+ CPUs to mean anything")
def test_one_blas_thread_unless_the_environment_says_otherwise():
    assert _probe({}) == ["1", "1"]  # the process's only thread: no BLAS pool
    setting, threads = _probe({"OPENBLAS_NUM_THREADS": "2"})
    assert setting == "2" and int(threads) == 2
