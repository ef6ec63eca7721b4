"""Bad parameters and inputs raise a clear ValueError naming the parameter."""

import numpy as np
import pytest

from companion.planner import (
    CylinderDistance,
    MppiParams,
    PlannerConfig,
    PlannerState,
    ScpParams,
    make_planner,
)
from companion.planner.params import CostParams, DynamicsParams, SvgdParams


@pytest.mark.parametrize(
    "build, name",
    [
        (lambda: MppiParams(num_samples=0), "num_samples"),
        (lambda: MppiParams(num_samples=2.5), "num_samples"),
        (lambda: MppiParams(temperature=float("nan")), "temperature"),
        (lambda: MppiParams(noise_sigma_m_s=(1.0, 1.0)), "noise_sigma_m_s"),
        (lambda: ScpParams(num_control_points=1), "num_control_points"),
        (lambda: ScpParams(spline_bc="periodic"), "spline_bc"),
        (lambda: CostParams(obstacle_weight_m=-1.0), "obstacle_weight_m"),
        (lambda: CostParams(goal_weight=(1.0, -1.0, 1.0)), r"goal_weight\[1\]"),
        (lambda: CostParams(speed_max_m_s=0.0), "speed_max_m_s"),
        (lambda: DynamicsParams(dt_s=-0.1), "dt_s"),
        # sizes that would exhaust memory at the first plan() are refused at load time
        (lambda: DynamicsParams(horizon_steps=2_000_000), "horizon_steps"),
        (lambda: MppiParams(num_samples=10**7), "num_samples"),
        (lambda: DynamicsParams(model="bicycle"), "model"),
        (lambda: SvgdParams(iterations=-1), "iterations"),
        (lambda: SvgdParams(gradient="magic"), "gradient"),
        (lambda: PlannerConfig(kind="rrt"), "kind"),
    ],
)
def test_bad_parameter_names_itself(build, name):
    with pytest.raises(ValueError, match=name):
        build()


def test_from_dict_builds_nested_config():
    cfg = PlannerConfig.from_dict(
        {"kind": "scp", "mppi": {"num_samples": 80, "noise_sigma_m_s": [1, 1, 0.2]}}
    )
    assert cfg.kind == "scp" and cfg.mppi.num_samples == 80
    assert cfg.mppi.noise_sigma_m_s == (1.0, 1.0, 0.2)
    assert cfg.scp == ScpParams()


@pytest.mark.parametrize(
    "data, key",
    [
        ({"bogus": 1}, "planner.bogus"),
        ({"mppi": {"samples": 50}}, "planner.mppi.samples"),
        ({"mppi": {"num_samples": 0}}, "planner.mppi.num_samples"),
        ({"svgd": "three"}, "planner.svgd"),
        ({"kind": "fast"}, "planner.kind"),
    ],
)
def test_from_dict_names_bad_key(data, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        PlannerConfig.from_dict(data)


def test_bad_state_goal_and_elapsed(rng):
    planner = make_planner(PlannerConfig(kind="scp"), rng)
    with pytest.raises(ValueError, match="pos_ned_m"):
        PlannerState(np.array([0.0, np.nan, 0.0]), np.zeros(3))
    with pytest.raises(ValueError, match="vel_ned_m_s"):
        PlannerState(np.zeros(3), np.zeros(2))
    state = PlannerState(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="goal_ned_m"):
        planner.plan(state, np.array([1.0, 2.0]), CylinderDistance(np.zeros((0, 3))))
    with pytest.raises(ValueError, match="distances"):
        planner.plan(state, np.ones(3), object())
    with pytest.raises(ValueError, match="elapsed_s"):
        planner.shift(-1.0)
    with pytest.raises(ValueError, match="rng"):
        make_planner(PlannerConfig(), 42)
