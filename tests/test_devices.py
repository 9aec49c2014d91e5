"""Several host devices: the sharded E-step gives the single-device result."""

import json
import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

import hmjax

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import hmjax
    hmjax.set_host_device_count(2)
    import jax, numpy as np
    rng = np.random.default_rng(0)
    lengths = rng.integers(20, 200, 24)
    speech = [rng.normal(size=(n, 3)) for n in lengths]
    head = [s[:, :2] * 0.5 + rng.normal(size=(len(s), 2)) for s in speech]
    params = hmjax.init_lbg(jax.random.key(0), speech, head, 4)
    batch, _ = hmjax.pack(speech, head)
    _, info = hmjax.fit(params, speech, head, 5)
    json.dump({"devices": jax.local_device_count(),
               "shards": len(batch.speech.sharding.device_set),
               "loglik": info.log_likelihoods.tolist()}, sys.stdout)
    """
)


def test_two_host_devices_match_one():
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, check=True
    )
    sharded = json.loads(out.stdout)
    assert sharded["devices"] == 2 and sharded["shards"] == 2
    rng = np.random.default_rng(0)
    lengths = rng.integers(20, 200, 24)
    speech = [rng.normal(size=(n, 3)) for n in lengths]
    head = [s[:, :2] * 0.5 + rng.normal(size=(len(s), 2)) for s in speech]
    params = hmjax.init_lbg(jax.random.key(0), speech, head, 4)
    _, info = hmjax.fit(params, speech, head, 5)
    np.testing.assert_allclose(sharded["loglik"], info.log_likelihoods, rtol=1e-5)


def test_device_count_cannot_change_after_jax_started():
    jax.devices()  # the backend of this process has started
    before = os.environ.get("XLA_FLAGS")
    with pytest.raises(RuntimeError, match="already started with 1 CPU device"):
        hmjax.set_host_device_count(3)
    assert os.environ.get("XLA_FLAGS") == before
