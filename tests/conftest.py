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


@pytest.fixture
def tiny_config():
    """``make(app="reproduce", *overrides)``: the app's Hydra config composed from ``conf/``
    with the seconds-scale experiment ``conf/experiment/tiny.yaml``, then ``overrides``."""
    from hydra import compose, initialize_config_dir

    from hmjax.protocol.apps import CONFIG_DIR

    def make(app: str = "reproduce", *overrides: str):
        with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
            return compose(app, overrides=["experiment=tiny", *overrides])

    return make


@pytest.fixture(autouse=True)
def strict_promotion(request):
    """Tests marked ``core`` (the JAX core's) run with strict dtype promotion and rank
    promotion that raises, as equinox's tests do: an implicit cast or broadcast in the core
    fails the test. ``make test`` reruns them in float64 (``-m core``)."""
    if request.node.get_closest_marker("core") is None:
        yield
        return
    with jax.numpy_dtype_promotion("strict"), jax.numpy_rank_promotion("raise"):
        yield
