"""Several host devices: the sharding comes from an explicit mesh, never from the device count.

The subprocess starts JAX with 3 host devices; the parent runs on one. With a mesh
(:func:`hmjax._util.devices.lanes_mesh`) the lanes are split over the devices and the sharded
E-step gives the single-device result; without one, the 3-device process computes exactly
what a 1-device process does.
"""

import json
import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

import hmjax
from hmjax._util.devices import lanes_mesh

DEVICES = 3

SCRIPT = textwrap.dedent(
    f"""
    import json, sys
    import hmjax
    hmjax.set_host_device_count({DEVICES})
    import jax, numpy as np
    from hmjax._util.devices import lanes_mesh
    rng = np.random.default_rng(0)
    lengths = rng.integers(20, 200, 24)
    speech = [rng.normal(size=(n, 3)) for n in lengths]
    head = [s[:, :2] * 0.5 + rng.normal(size=(len(s), 2)) for s in speech]
    params = hmjax.init_lbg(jax.random.key(0), speech, head, 4)
    mesh = lanes_mesh()
    sharded, _ = hmjax.pack(speech, head, mesh=mesh)
    plain, _ = hmjax.pack(speech, head)
    _, info = hmjax.fit(params, speech, head, 5, mesh=mesh)
    _, plain_info = hmjax.fit(params, speech, head, 5)
    try:  # 8 lanes do not split over 3 devices
        hmjax.em_step(params, plain, mesh=mesh)
        refused = ""
    except ValueError as err:
        refused = str(err)
    json.dump({{"devices": jax.local_device_count(),
               "mesh_size": mesh.size,
               "single": lanes_mesh(jax.devices()[:1]) is None,
               "shards": len(sharded.speech.sharding.device_set),
               "plain_shards": len(plain.speech.sharding.device_set),
               "lanes": sharded.mask.shape[1], "plain_lanes": plain.mask.shape[1],
               "loglik": info.log_likelihoods.tolist(),
               "plain_loglik": plain_info.log_likelihoods.tolist(),
               "refused": refused}}, sys.stdout)
    """
)


def test_mesh_decides_the_sharding_and_matches_one_device():
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, check=True
    )
    got = json.loads(out.stdout)
    assert got["devices"] == DEVICES and got["mesh_size"] == DEVICES and got["single"]
    assert got["shards"] == DEVICES and got["lanes"] % (8 * DEVICES) == 0
    rng = np.random.default_rng(0)
    lengths = rng.integers(20, 200, 24)
    speech = [rng.normal(size=(n, 3)) for n in lengths]
    head = [s[:, :2] * 0.5 + rng.normal(size=(len(s), 2)) for s in speech]
    params = hmjax.init_lbg(jax.random.key(0), speech, head, 4)
    batch, _ = hmjax.pack(speech, head)
    _, info = hmjax.fit(params, speech, head, 5)
    # The sharded E-step sums the same statistics in another order.
    np.testing.assert_allclose(got["loglik"], info.log_likelihoods, rtol=1e-5)
    # Without a mesh the device count changes nothing: same shape, same numbers.
    assert got["plain_shards"] == 1 and got["plain_lanes"] == batch.mask.shape[1]
    np.testing.assert_array_equal(got["plain_loglik"], info.log_likelihoods)
    assert f"{batch.mask.shape[1]} lanes do not split over a mesh of 3 devices" in got["refused"]


def test_one_device_needs_no_mesh():
    assert lanes_mesh() is None  # this process has one device
    assert lanes_mesh(jax.devices()) is None
    with pytest.raises(ValueError, match="at least one device"):
        lanes_mesh([])


def test_device_count_cannot_change_after_jax_started():
    jax.devices()  # the backend of this process has started
    before = os.environ.get("XLA_FLAGS")
    with pytest.raises(RuntimeError, match="already started with 1 CPU device"):
        hmjax.set_host_device_count(3)
    assert os.environ.get("XLA_FLAGS") == before
