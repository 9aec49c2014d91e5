"""Shared fixtures: float64 mode, a reproducible numpy generator, and a guard against
``fork`` in a process that runs JAX."""

import os
import sys
import traceback
import zlib

import jax
import numpy as np
import pytest

_FORKS: list[str] = []


def _record_fork() -> None:
    # Runs before os.fork() and before a subprocess with a preexec_fn (both run Python in
    # a child of this multithreaded process); exec-only subprocesses never get here.
    if "jax" in sys.modules:
        _FORKS.append("".join(traceback.format_stack(limit=12)))


os.register_at_fork(before=_record_fork)


@pytest.fixture(autouse=True)
def no_fork_under_jax():
    """Fail a test that forks this JAX process (JAX is multithreaded: a fork can deadlock).
    Use exec-based subprocesses or a spawn/forkserver multiprocessing context."""
    before = len(_FORKS)
    yield
    if len(_FORKS) > before:
        pytest.fail("fork() in a process running JAX, from:\n" + _FORKS[before], pytrace=False)


@pytest.fixture
def x64():
    """Run the test body in float64 (JAX_ENABLE_X64 semantics, scoped to the test)."""
    with jax.enable_x64(True):
        yield


@pytest.fixture
def rng(request):
    """A numpy Generator seeded from the test's name (stable across runs and workers)."""
    return np.random.default_rng(zlib.crc32(request.node.name.encode()))
