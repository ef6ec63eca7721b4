"""The compiled sampler and velocity rollout against their numpy forms, bit for bit."""

import numpy as np
import pytest

from companion.planner import PlannerConfig, make_planner
from companion.planner.dynamics import PointMassDynamics
from companion.planner.params import DynamicsParams
from companion.planner.sampling import scaled_normal, velocity_rollout


@pytest.mark.parametrize("seed", [0, 1, 2, 12345])
@pytest.mark.parametrize("K, P", [(1000, 150), (50, 4), (1, 1)])
def test_scaled_normal_is_numpys_stream_times_sigma(seed, K, P):
    sigma = np.random.default_rng(99).uniform(0.1, 2.0, size=(P, 3))
    ours, numpy_rng = np.random.default_rng(seed), np.random.default_rng(seed)
    for _ in range(2):  # and the generator is left where numpy leaves it
        expected = numpy_rng.standard_normal((K, P, 3))
        expected *= sigma
        np.testing.assert_array_equal(scaled_normal(ours, K, sigma), expected)
    np.testing.assert_array_equal(ours.standard_normal(5), numpy_rng.standard_normal(5))


def _numpy_velocity_rollout(origin, ctrl, dt):
    """The rollout's numpy form before the kernel (the oracle)."""
    pos = np.empty((*ctrl.shape[:-2], ctrl.shape[-2] + 1, 3))
    pos[..., 0, :] = origin[0]
    np.cumsum(ctrl, axis=-2, out=pos[..., 1:, :])
    pos[..., 1:, :] *= dt
    pos[..., 1:, :] += origin[1:]
    return pos


def test_velocity_rollout_equals_numpy_cumsum(rng):
    origin = rng.normal(size=(151, 3))
    ctrl = rng.normal(size=(40, 150, 3))
    np.testing.assert_array_equal(velocity_rollout(origin, ctrl, 0.05),
                                  _numpy_velocity_rollout(origin, ctrl, 0.05))


@pytest.mark.parametrize("lead", [(), (7,), (2, 3)])
def test_dynamics_rollout_keeps_any_leading_shape(rng, lead):
    dyn = PointMassDynamics(DynamicsParams(model="velocity", horizon_steps=20))
    origin = dyn.origin(np.array([1.0, -2.0, -3.0]), np.array([0.5, 0.2, 0.0]))
    ctrl = rng.normal(size=(*lead, 20, 3))
    view = np.swapaxes(np.swapaxes(ctrl, -1, -2).copy(), -1, -2)  # not C-contiguous
    for c in (ctrl, view):
        np.testing.assert_array_equal(dyn.rollout(origin, c),
                                      _numpy_velocity_rollout(origin, ctrl, dyn.params.dt_s))


def _numpy_scaled_normal(rng, K, sigma):
    """The sampler's numpy form before the kernel (the oracle)."""
    noise = rng.standard_normal((K, *sigma.shape))
    noise *= sigma
    return noise


@pytest.mark.parametrize("kind, model", [("mppi", "velocity"), ("mppi", "loop"),
                                         ("scp_svgd", "loop")])
def test_plans_equal_those_of_the_numpy_forms(monkeypatch, seed, kind, model):
    """Seeded warm-started plans with the kernels are those with the numpy sampler and
    rollout, bit for bit."""
    from companion.planner import CylinderDistance, PlannerState, dynamics, mppi

    trees = CylinderDistance(np.array([[4.0, 0.3, 0.5], [6.0, -1.5, 0.5]]))
    config = PlannerConfig(kind=kind).with_changes(mppi={"num_samples": 64},
                                                   dynamics={"model": model})
    state = PlannerState(np.array([0.0, 0.0, -2.0]), np.array([0.4, 0.0, 0.0]))
    goal = np.array([12.0, 0.0, -2.0])

    def plans():
        planner = make_planner(config, np.random.default_rng(seed))
        out = []
        for _ in range(3):
            r = planner.plan(state, goal, trees)
            out.append((r.controls_ned_m_s, r.samples_path_ned_m, r.sample_costs))
            planner.shift(0.1)
        return out

    fast = plans()
    monkeypatch.setattr(mppi, "scaled_normal", _numpy_scaled_normal)
    monkeypatch.setattr(dynamics, "velocity_rollout",
                        lambda origin, ctrl, dt: _numpy_velocity_rollout(origin, ctrl, dt))
    for a, b in zip(fast, plans(), strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
