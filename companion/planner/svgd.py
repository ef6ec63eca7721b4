"""Stein variational gradient descent direction with the paper's RBF kernel and bandwidth.

phi(x_i) = 1/K sum_j [k(x_j, x_i) grad log p(x_j) + grad_{x_j} k(x_j, x_i)]   (Liu & Wang 2016)
k(a, b) = exp(-|a - b|^2 / sigma), sigma = median_k(|x_k|^2) / log K        (Miura et al.)

``svgd_direction`` is compiled (numba, cached like ``kernels``): K x K pairs of a few dozen
numbers are too small for numpy's per-call overhead; its numpy form is the test oracle
(tests/unit/planner/oracles.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

LIKELIHOOD_OFFSET = 1000.0  # p = 1 / ((S - min S) + 1000), the paper's optimality likelihood


def grad_log_likelihood(cost: np.ndarray, grad_cost: np.ndarray) -> np.ndarray:
    """grad log p for p = 1 / ((S - min S) + 1000), min S held fixed. cost (K,), grad (K, ...)."""
    scale = 1.0 / ((cost - cost.min()) + LIKELIHOOD_OFFSET)
    return -grad_cost * scale.reshape(-1, *([1] * (grad_cost.ndim - 1)))


@njit(cache=True, nogil=True)
def bandwidth(x):
    """sigma = median(|x_k|^2) / log K; x (K, D). log K is taken at K >= 2 and sigma > 0."""
    K = x.shape[0]
    sq = np.empty(K)
    for k in range(K):
        sq[k] = np.dot(x[k], x[k])
    sigma = np.median(sq) / math.log(max(K, 2))
    return sigma if sigma > 0 else 1.0


@njit(cache=True, nogil=True)
def svgd_direction(x, grad_logp):
    """phi (K, D) for particles x (K, D) and their grad log p (K, D), both C-contiguous."""
    K, D = x.shape
    sigma = bandwidth(x)
    phi = np.zeros((K, D))
    for i in range(K):
        ksum = 0.0
        for j in range(K):
            dist2 = 0.0
            for c in range(D):
                diff = x[i, c] - x[j, c]
                dist2 += diff * diff
            kern = math.exp(-dist2 / sigma)
            ksum += kern
            for c in range(D):
                # grad_{x_j} k(x_j, x_i) = 2 (x_i - x_j) / sigma * k_ij
                phi[i, c] += kern * (grad_logp[j, c] - (2.0 / sigma) * x[j, c])
        for c in range(D):
            phi[i, c] = (phi[i, c] + (2.0 / sigma) * ksum * x[i, c]) / K
    return phi
