"""LBG codebooks and the initial parameters they imply."""

import jax
import numpy as np
import pytest
from helpers.reference import random_params, sample
from sklearn.cluster import KMeans

import hmjax
from hmjax.jdbn.vq import lbg

pytestmark = pytest.mark.core  # strict dtype and rank promotion; rerun in float64


@pytest.mark.parametrize("k", [16, 18, 5])
def test_lbg_gives_k_distinct_nonempty_codewords(rng, k):
    frames = np.concatenate(
        [rng.normal(loc=rng.normal(size=4) * 3, size=(300, 4)) for _ in range(6)]
    )
    codewords, labels, distortion = lbg(
        jax.random.key(0), frames, k, rel_tol=1e-12, max_lloyd_iters=500
    )
    assert codewords.shape == (k, 4)
    assert len(np.unique(codewords.round(8), axis=0)) == k
    assert np.bincount(labels, minlength=k).min() > 0
    # Lloyd optimality: each codeword is the centroid of its cell, labels are nearest.
    for i in range(k):
        np.testing.assert_allclose(codewords[i], frames[labels == i].mean(0), atol=1e-3)
    d = ((frames[:, None] - codewords[None]) ** 2).sum(-1)
    np.testing.assert_allclose(distortion, d.min(1).mean(), rtol=1e-3)


def test_lbg_distortion_is_close_to_kmeans(rng):
    frames = rng.normal(size=(3000, 5)) @ rng.normal(size=(5, 5))
    _, _, distortion = lbg(jax.random.key(0), frames, 18)
    km = KMeans(18, n_init=5, random_state=0).fit(frames)
    assert distortion <= 1.1 * km.inertia_ / len(frames)


def test_lbg_distortion_falls_with_codebook_size(rng):
    frames = rng.normal(size=(2000, 3))
    d = [lbg(jax.random.key(0), frames, k)[2] for k in (2, 4, 7, 12)]
    assert all(a > b for a, b in zip(d, d[1:], strict=False))


def test_lbg_refuses_too_few_distinct_frames(rng):
    frames = np.repeat(rng.normal(size=(3, 2)), 10, axis=0)
    with pytest.raises(ValueError, match="fewer than 5 distinct frames"):
        lbg(jax.random.key(0), frames, 5)


def test_init_lbg_gives_a_valid_model_close_to_its_cells(rng):
    truth = random_params(rng, num_states=4, speech_dim=6, head_dim=3, separation=5.0)
    _, speech, head = sample(rng, truth, rng.integers(30, 90, 10))
    params = hmjax.init_lbg(jax.random.key(0), speech, head, 4)
    hmjax.check_params(params)
    assert params.speech_covs.shape == (4, 6, 6) and params.head_covs.shape == (4, 3, 3)
    assert np.asarray(params.transition_matrix).min() > 0  # smoothed: no zero entries
    assert np.asarray(params.initial_probs).min() > 0
    # Well-separated clusters: every true mean is matched by an initial mean.
    dist = np.linalg.norm(
        np.asarray(params.speech_means)[:, None] - truth.speech_means[None], axis=-1
    )
    assert np.all(dist.min(0) < 1.0)


def test_init_lbg_handles_a_constant_dimension(rng):
    speech = [np.column_stack([rng.normal(size=50), np.full(50, 3.0)]) for _ in range(3)]
    head = [rng.normal(size=(50, 1)) for _ in range(3)]
    params = hmjax.init_lbg(jax.random.key(0), speech, head, 4)
    hmjax.check_params(params)
    _, info = hmjax.fit(params, speech, head, 3)
    assert np.all(np.isfinite(info.log_likelihoods))
