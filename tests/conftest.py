"""Shared fixtures: float64 mode and a reproducible numpy generator."""

import zlib

import jax
import numpy as np
import pytest


@pytest.fixture
def x64():
    """Run the test body in float64 (JAX_ENABLE_X64 semantics, scoped to the test)."""
    with jax.enable_x64(True):
        yield


@pytest.fixture
def rng(request):
    """A numpy Generator seeded from the test's name (stable across runs and workers)."""
    return np.random.default_rng(zlib.crc32(request.node.name.encode()))
