"""Stein variational gradient descent direction with the paper's RBF kernel and bandwidth.

phi(x_i) = 1/K sum_j [k(x_j, x_i) grad log p(x_j) + grad_{x_j} k(x_j, x_i)]   (Liu & Wang 2016)
k(a, b) = exp(-|a - b|^2 / sigma), sigma = median_k(|x_k|^2) / log K        (Miura et al.)
"""

from __future__ import annotations

import numpy as np

LIKELIHOOD_OFFSET = 1000.0  # p = 1 / ((S - min S) + 1000), the paper's optimality likelihood


def grad_log_likelihood(cost: np.ndarray, grad_cost: np.ndarray) -> np.ndarray:
    """grad log p for p = 1 / ((S - min S) + 1000), min S held fixed. cost (K,), grad (K, ...)."""
    scale = 1.0 / ((cost - cost.min()) + LIKELIHOOD_OFFSET)
    return -grad_cost * scale.reshape(-1, *([1] * (grad_cost.ndim - 1)))


def bandwidth(x: np.ndarray) -> float:
    """sigma = median(|x_k|^2) / log K; x (K, D). log K is taken at K >= 2 and sigma > 0."""
    K = x.shape[0]
    sigma = float(np.median(np.einsum("kd,kd->k", x, x))) / np.log(max(K, 2))
    return sigma if sigma > 0 else 1.0


def svgd_direction(x: np.ndarray, grad_logp: np.ndarray) -> np.ndarray:
    """phi (K, D) for particles x (K, D) and their grad log p (K, D)."""
    K = x.shape[0]
    sigma = bandwidth(x)
    sq = np.einsum("kd,kd->k", x, x)
    dist2 = np.maximum(sq[:, None] + sq[None, :] - 2.0 * x @ x.T, 0.0)  # (K, K)
    kern = np.exp(-dist2 / sigma)
    # grad_{x_j} k(x_j, x_i) = 2 (x_i - x_j) / sigma * k_ij, summed over j
    repulsion = (2.0 / sigma) * (kern.sum(axis=1)[:, None] * x - kern @ x)
    return (kern @ grad_logp + repulsion) / K
