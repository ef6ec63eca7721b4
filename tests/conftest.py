"""Shared fixtures: every test that needs randomness takes its generator from here."""

import numpy as np
import pytest


@pytest.fixture
def seed() -> int:
    return 12345


@pytest.fixture
def rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)
