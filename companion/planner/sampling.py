"""Compiled (numba) sampling and velocity-model rollout for the MPPI loop.

- ``scaled_normal``: the K perturbations sigma * N(0, 1) drawn from the planner's
  ``np.random.Generator`` through numba's Generator support: the same ziggurat on the same bit
  generator, so the draws are those of ``rng.standard_normal((K, P, 3)) * sigma`` bit for bit
  and leave the generator in the same state, about 3x faster (numpy's fill costs ~10 ns a
  draw here: ~5 ms of vanilla MPPI's 450,000 per step).
- ``velocity_rollout``: x[t+1] = x[t] + u[t] dt for a batch, one pass instead of numpy's
  cumsum, scale and shift over (K, T+1, 3) temporaries, in the same operation order, so the
  positions equal ``PointMassDynamics.rollout``'s numpy form exactly.

numpy forms are the test oracles (tests/unit/planner/test_sampling.py). The generator is read
without numpy's lock (``nogil``): it must belong to the planner's thread, as it does.
Compiled on first use and cached on disk like ``kernels``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def scaled_normal(rng, K, sigma):
    """noise (K, P, D) = rng.standard_normal((K, P, D)) * sigma, sigma (P, D) C-contiguous."""
    P, D = sigma.shape
    out = np.empty((K, P, D))
    for k in range(K):
        for p in range(P):
            for j in range(D):
                out[k, p, j] = rng.standard_normal() * sigma[p, j]
    return out


@njit(cache=True, nogil=True)
def velocity_rollout(origin, ctrl, dt):
    """pos (K, T+1, 3) for origin (T+1, 3) and controls (K, T, 3): pos[:, 0] = origin[0],
    pos[:, t+1] = (u_0 + ... + u_t) dt + origin[t+1], summed in time order as np.cumsum."""
    K, T, D = ctrl.shape
    pos = np.empty((K, T + 1, D))
    for k in range(K):
        for j in range(D):
            pos[k, 0, j] = origin[0, j]
        for j in range(D):
            acc = 0.0
            for t in range(T):
                acc += ctrl[k, t, j]
                pos[k, t + 1, j] = acc * dt + origin[t + 1, j]
    return pos


def warm_up() -> None:
    """Compile (or load from the cache) both with the argument types the planner passes."""
    scaled_normal(np.random.default_rng(0), 1, np.ones((1, 3)))
    velocity_rollout(np.zeros((2, 3)), np.zeros((1, 1, 3)), 1.0)
