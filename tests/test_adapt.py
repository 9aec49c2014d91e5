"""MAP adaptation (Sec. 4.3, eqs. 1-2): limits, a hand-computed example, the step's shape."""

import jax.numpy as jnp
import numpy as np
import pytest
from reference import random_params, sample

import hmjax
from hmjax.adapt import (
    GaussianPrior,
    MAPOptions,
    adapt,
    adapt_step,
    map_means,
    map_means_covs,
    map_update,
    prior_weights,
)
from hmjax.em import GaussianStats, StepInfo, SuffStats, e_step, m_step, step
from hmjax.emissions import featurize


def _data(rng, params, n=6):
    lengths = rng.integers(30, 60, size=n)
    _, speech, head = sample(rng, params, lengths)
    # "Synthetic speech": a fixed affine distortion of the natural speech.
    distort = np.array([[1.2, 0.3], [-0.1, 0.7]])
    synthetic = [s @ distort + np.array([0.5, -0.4]) for s in speech]
    return synthetic, head


def _setup(rng):
    raw = random_params(rng, num_states=3, speech_dim=2, head_dim=1)
    speech, head = _data(rng, raw)
    batch, _ = hmjax.pack(speech, head)
    features = featurize(batch)
    return hmjax.make_params(*raw), batch, features, raw


@pytest.mark.usefixtures("x64")
@pytest.mark.parametrize("form", ["paper", "normal_wishart"])
@pytest.mark.parametrize("update_covs", [False, True])
def test_prior_weight_one_reproduces_prior(rng, form, update_covs):
    params, batch, features, _ = _setup(rng)
    opts = MAPOptions(prior_weight=1.0, update_covs=update_covs, covariance_form=form)
    new, _ = adapt_step(params, batch, features, GaussianPrior.from_params(params), opts)
    for a, b in zip(new, params, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


@pytest.mark.usefixtures("x64")
def test_prior_weight_zero_is_ml_on_new_data(rng):
    params, batch, features, _ = _setup(rng)
    prior = GaussianPrior.from_params(params)
    ml = m_step(params, e_step(params, batch, features))
    nw = adapt_step(
        params,
        batch,
        features,
        prior,
        MAPOptions(0.0, update_covs=True, covariance_form="normal_wishart"),
    )[0]
    np.testing.assert_allclose(nw.speech_means, ml.speech_means, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(nw.speech_covs, ml.speech_covs, rtol=1e-9, atol=1e-10)
    # Only speech Gaussians change.
    for name in ("initial_probs", "transition_matrix", "head_means", "head_covs"):
        np.testing.assert_array_equal(getattr(nw, name), getattr(params, name))
    paper = adapt_step(params, batch, features, prior, MAPOptions(0.0))[0]
    np.testing.assert_allclose(paper.speech_means, ml.speech_means, rtol=1e-9, atol=1e-10)
    np.testing.assert_array_equal(paper.speech_covs, params.speech_covs)  # means only


def _hand_stats(frames, labels, k, center):
    """Hard-assignment statistics, by hand."""
    d = frames.shape[1]
    counts = np.array([np.sum(labels == i) for i in range(k)], float)
    sums = np.stack([(frames[labels == i] - center).sum(0) for i in range(k)])
    sq = np.zeros((k, d, d))
    for i in range(k):
        xc = frames[labels == i] - center
        sq[i] = xc.T @ xc
    stats = GaussianStats(jnp.asarray(center), jnp.asarray(sums), jnp.asarray(sq))
    zeros = jnp.zeros(k)
    return SuffStats(zeros, jnp.zeros((k, k)), jnp.asarray(counts), stats, None, jnp.zeros(()))


@pytest.mark.usefixtures("x64")
def test_hand_computed_example():
    # State 0 sees frames (1, 0) and (3, 2): n = 2, x̄ = (2, 1), scatter S = [[2, 2], [2, 2]].
    # State 1 sees no frame and keeps its Gaussian.
    frames = np.array([[1.0, 0.0], [3.0, 2.0]])
    labels = np.array([0, 0])
    stats = _hand_stats(frames, labels, 2, center=np.array([0.5, 0.5]))
    prior_means = np.array([[0.0, 0.0], [5.0, 5.0]])
    prior_covs = np.array([np.eye(2), 2 * np.eye(2)])
    params = hmjax.make_params(
        [0.5, 0.5],
        np.full((2, 2), 0.5),
        prior_means,
        prior_covs,
        [[0.0], [1.0]],
        [[[1.0]]] * 2,
        dtype=jnp.float64,
    )
    prior = GaussianPrior(jnp.asarray(prior_means), jnp.asarray(prior_covs))
    # Eq. 1 with w = 0.5: mu = (0 + 2 * ... ) -> 0.5 * (0, 0) + 0.5 * (2, 1) = (1, 0.5)
    opts = MAPOptions(0.5, update_covs=True, covariance_reg=0.0)
    new, w = map_update(params, stats, prior, opts)
    np.testing.assert_allclose(new.speech_means[0], [1.0, 0.5])
    np.testing.assert_allclose(new.speech_means[1], [5.0, 5.0])
    # Eq. 2: 0.5 * (I + d d^T) + 0.5 * e e^T with d = mu_p - mu = (-1, -0.5), e = x̄ - mu =
    # (1, 0.5): I/2 + [[1, .5], [.5, .25]]
    expected = 0.5 * np.eye(2) + np.array([[1.0, 0.5], [0.5, 0.25]])
    np.testing.assert_allclose(new.speech_covs[0], expected)
    np.testing.assert_allclose(new.speech_covs[1], prior_covs[1])
    # Normal-Wishart mode adds S / n / 2 = [[0.5, 0.5], [0.5, 0.5]].
    nw, _ = map_update(params, stats, prior, opts._replace(covariance_form="normal_wishart"))
    np.testing.assert_allclose(nw.speech_covs[0], expected + 0.5)
    # Relevance factor tau = 2 with n = 2: w = 0.5 again; tau = 6: w = 0.75.
    _, w2 = map_update(params, stats, prior, MAPOptions(relevance=2.0))
    np.testing.assert_allclose(w2, [0.5, 1.0])
    r6, w6 = map_update(params, stats, prior, MAPOptions(relevance=6.0))
    np.testing.assert_allclose(w6[0], 0.75)
    np.testing.assert_allclose(r6.speech_means[0], 0.25 * np.array([2.0, 1.0]))


def test_prior_weights_and_option_errors():
    np.testing.assert_allclose(prior_weights(jnp.array([0.0, 10.0]), MAPOptions(0.3)), [0.3, 0.3])
    with pytest.raises(ValueError, match="covariance_form"):
        MAPOptions(covariance_form="nope").check()
    with pytest.raises(ValueError, match="prior_weight"):
        MAPOptions(prior_weight=1.5).check()


def test_adapt_moves_toward_new_data_and_compiles_once(rng):
    params, _, _, raw = _setup(rng)
    speech, head = _data(rng, raw, n=8)
    before = hmjax.log_likelihood(params, speech, head)
    opts = MAPOptions(0.5, update_covs=False)
    adapted, info = adapt(params, speech, head, 4, opts, return_history=True)
    assert info.params_history.speech_means.shape == (4, 3, 2)
    np.testing.assert_allclose(info.params_history.speech_means[-1], adapted.speech_means)
    assert hmjax.log_likelihood(adapted, speech, head) > before
    np.testing.assert_array_equal(adapted.head_means, params.head_means)  # head kept
    step = hmjax.em._step  # the one jitted step of EM and MAP
    size = step._cache_size()
    adapt(params, speech, head, 3, opts)
    assert step._cache_size() == size
    # C3-2 (covariances too) shares C3-1's compilation: update_covs is traced.
    both, _ = adapt(params, speech, head, 2, opts._replace(update_covs=True))
    assert step._cache_size() == size
    assert not np.allclose(both.speech_covs, adapted.speech_covs)
    np.testing.assert_array_equal(adapted.speech_covs, params.speech_covs)  # C3-1: means only


@pytest.mark.usefixtures("x64")
def test_map_updates_drive_the_em_step(rng):
    """``map_means`` / ``map_means_covs`` in the shared step = ``adapt_step`` = ``map_update``
    of the E-step statistics; the StepInfo is the E-step's, under the entering model."""
    params, batch, features, _ = _setup(rng)
    prior = GaussianPrior.from_params(params)
    stats = e_step(params, batch, features)
    for make, update_covs in ((map_means, False), (map_means_covs, True)):
        opts = MAPOptions(0.3, update_covs=update_covs, covariance_form="normal_wishart")
        new, info = step(params, batch, features, make(prior, opts))
        via_adapt, adapt_info = adapt_step(params, batch, features, prior, opts)
        closed_form = map_update(params, stats, prior, opts).params
        assert isinstance(info, StepInfo)
        for name, a, b, c in zip(params._fields, new, via_adapt, closed_form, strict=True):
            np.testing.assert_array_equal(a, b, err_msg=name)
            np.testing.assert_allclose(a, c, rtol=1e-12, atol=1e-14, err_msg=name)
        np.testing.assert_allclose(info.marginal_loglik, stats.marginal_loglik, rtol=1e-12)
        np.testing.assert_allclose(info.state_counts, stats.state_counts, rtol=1e-12)
        np.testing.assert_array_equal(adapt_info.marginal_loglik, info.marginal_loglik)
        moved = not np.allclose(new.speech_covs, params.speech_covs)
        assert moved == update_covs


def test_adapt_step_needs_head(rng):
    params, batch, features, _ = _setup(rng)
    with pytest.raises(ValueError, match="head"):
        adapt_step(params, batch._replace(head=None), None, GaussianPrior.from_params(params))
