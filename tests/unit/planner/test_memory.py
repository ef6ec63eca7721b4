"""The heap setting that stops large planner steps from page-faulting their temporaries."""

import resource
import sys

import numpy as np
import pytest

from companion.planner import PlannerConfig, PlannerState, ScanDistanceField, make_planner
from companion.planner.memory import keep_freed_memory


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt, Linux only")
def test_mppi_k1000_steps_reuse_their_memory():
    assert keep_freed_memory() is True
    config = PlannerConfig(kind="mppi").with_changes(mppi={"num_samples": 1000})
    planner = make_planner(config, np.random.default_rng(0))
    field = ScanDistanceField.from_points(np.array([[5.0, 1.0], [6.0, -2.0]]), np.zeros(2))
    state = PlannerState(np.array([0.0, 0.0, -2.0]), np.zeros(3))
    goal = np.array([20.0, 0.0, -2.0])
    for _ in range(3):  # warm up: the heap grows to one step's working set
        planner.plan(state, goal, field)
    before = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt
    for _ in range(5):
        planner.plan(state, goal, field)
    faults = (resource.getrusage(resource.RUSAGE_THREAD).ru_minflt - before) / 5
    # measured ~4500 minor faults per step with glibc's defaults (each multi-MB temporary
    # mapped afresh), ~0 with keep_freed_memory()
    assert faults < 200
