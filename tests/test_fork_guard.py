"""The suite's fork guard (conftest.py) catches what JAX's fork warning is about."""

import os
import subprocess
import sys

import conftest
import pytest


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # forks on purpose
def test_guard_sees_a_bare_fork_and_a_preexec_subprocess_but_not_exec():
    import jax.numpy as jnp

    jnp.ones(2).block_until_ready()
    before = len(conftest._FORKS)
    subprocess.run([sys.executable, "-c", "pass"], check=True)  # fork+exec in C: fine
    assert len(conftest._FORKS) == before
    subprocess.run([sys.executable, "-c", "pass"], check=True, preexec_fn=os.getpid)
    assert len(conftest._FORKS) == before + 1
    del conftest._FORKS[before:]  # this test forked on purpose
