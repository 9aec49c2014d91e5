"""MAP adaptation (Sec. 4.3, eqs. 1-2): limits, a hand-computed example, the step's shape."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers.reference import random_params, sample
from jax.sharding import Mesh

import hmjax
from hmjax._util.devices import LANES
from hmjax.jdbn.adapt import (
    GaussianPrior,
    MAPOptions,
    adapt,
    adapt_step,
    map_means,
    map_means_covs,
    map_update,
    prior_weights,
)
from hmjax.jdbn.em import (
    GaussianStats,
    MaximumLikelihood,
    StepInfo,
    SuffStats,
    e_step,
    m_step,
    step,
)
from hmjax.jdbn.emissions import featurize

pytestmark = pytest.mark.core  # strict dtype and rank promotion; rerun in float64

# The E-step jitted (eager, it dispatches op by op and takes seconds).
_e_step = jax.jit(e_step, static_argnames=("mesh", "head_in_posterior"))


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
    ml = m_step(params, _e_step(params, batch, features))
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
    step = hmjax.jdbn.em._step  # the one jitted step of EM and MAP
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
    stats = _e_step(params, batch, features)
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


# The two variants Sec. 4.3 leaves open: a speech-only E-step and adapted head means.


def _variant_setup():
    """A jDBN whose head means separate the states much better than its speech means do,
    so the joint and speech-only posteriors differ; sequences, batch and features. One
    fixed data set (one batch shape) for all variant tests, so they share compilations."""
    rng = np.random.default_rng(2016)
    raw = random_params(rng, num_states=3, speech_dim=2, head_dim=1, separation=1.0)
    raw = raw._replace(
        head_means=np.array([[-4.0], [0.0], [4.0]]), head_covs=np.full((3, 1, 1), 0.5)
    )
    speech, head = _data(rng, raw, n=4)
    batch, _ = hmjax.pack(speech, head)
    return hmjax.make_params(*raw), speech, head, batch, featurize(batch)


def _weighted_means(gammas, frames):
    r"""$\sum_t \gamma_{ti} x_t / \sum_t \gamma_{ti}$ over all sequences, by hand."""
    g = np.concatenate(gammas)
    x = np.concatenate(frames)
    return (g.T @ x) / g.sum(0)[:, None]


@pytest.mark.usefixtures("x64")
def test_speech_estep_statistics_are_those_of_speech_only_posteriors():
    params, speech, head, batch, features = _variant_setup()
    stats = _e_step(params, batch, features, head_in_posterior=False)
    gammas = hmjax.posteriors(params, speech)  # speech-only forward-backward (head=None)
    g, s, h = (np.concatenate(a) for a in (gammas, speech, head))
    np.testing.assert_allclose(stats.state_counts, g.sum(0), rtol=1e-9)
    np.testing.assert_allclose(
        stats.initial_counts, sum(gm[0] for gm in gammas), rtol=1e-9, atol=1e-12
    )
    c_s, c_h = np.asarray(features.speech_center), np.asarray(features.head_center)
    np.testing.assert_allclose(stats.speech.sum, g.T @ (s - c_s), rtol=1e-9, atol=1e-10)
    # Head moments accumulated by hand under the speech-only posteriors.
    np.testing.assert_allclose(stats.head.center, c_h)
    np.testing.assert_allclose(stats.head.sum, g.T @ (h - c_h), rtol=1e-9, atol=1e-10)
    hc = h - c_h
    sumsq = np.einsum("tk,td,te->kde", g, hc, hc)
    np.testing.assert_allclose(stats.head.sumsq, sumsq, rtol=1e-9, atol=1e-10)
    # Chain statistics and log p(s) equal those of the E-step on the speech alone.
    alone = _e_step(params, batch._replace(head=None))
    np.testing.assert_allclose(stats.trans_counts, alone.trans_counts, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(stats.marginal_loglik, alone.marginal_loglik, rtol=1e-12)
    # The joint E-step is the jDBN's and differs here: the head is informative.
    joint = _e_step(params, batch, features)
    joint_gammas = np.concatenate(hmjax.posteriors(params, speech, head))
    np.testing.assert_allclose(joint.state_counts, joint_gammas.sum(0), rtol=1e-9)
    assert np.abs(joint_gammas - g).max() > 0.5
    assert np.abs(np.asarray(joint.state_counts) - g.sum(0)).max() > 1.0
    # The same through the sharded path (a one-device mesh runs the shard_map code).
    mesh = Mesh(np.array(jax.devices()[:1]), (LANES,))
    sharded = _e_step(params, batch, features, mesh=mesh, head_in_posterior=False)
    leaves = jax.tree.leaves(stats)
    assert len(jax.tree.leaves(sharded)) == len(leaves)
    for i, (a, b) in enumerate(zip(jax.tree.leaves(sharded), leaves, strict=True)):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12, err_msg=f"leaf {i}")


@pytest.mark.usefixtures("x64")
def test_speech_estep_prior_weight_zero_gives_speech_posterior_means():
    params, speech, head, batch, features = _variant_setup()
    prior = GaussianPrior.from_params(params)
    opts = MAPOptions(0.0, estep="speech")
    new, info = adapt_step(params, batch, features, prior, opts)
    oracle = _weighted_means(hmjax.posteriors(params, speech), speech)
    np.testing.assert_allclose(new.speech_means, oracle, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(info.marginal_loglik, hmjax.log_likelihood(params, speech))
    joint = _weighted_means(hmjax.posteriors(params, speech, head), speech)
    assert np.abs(joint - oracle).max() > 0.1  # the E-step choice matters on this data
    np.testing.assert_array_equal(new.speech_covs, params.speech_covs)  # means only
    for name in ("initial_probs", "transition_matrix", "head_means", "head_covs"):
        np.testing.assert_array_equal(getattr(new, name), getattr(params, name))
    # The MAP update's estep reaches the shared step without being passed again.
    via_step, _ = step(params, batch, features, map_means(prior, opts))
    np.testing.assert_array_equal(via_step.speech_means, new.speech_means)


@pytest.mark.usefixtures("x64")
@pytest.mark.parametrize("estep", ["joint", "speech"])
def test_adapt_head_means(estep):
    params, speech, head, batch, features = _variant_setup()
    gammas = hmjax.posteriors(params, speech, head if estep == "joint" else None)
    oracle = _weighted_means(gammas, head)
    # A prior whose head means differ from the current model's: Eq. 1 uses the prior's.
    prior_head = np.asarray(params.head_means) + np.array([[0.7], [-0.3], [1.1]])
    prior = GaussianPrior.from_params(params)._replace(head_means=jnp.asarray(prior_head))
    # The jitted step once; the option sweep on the same statistics with map_update.
    ml, _ = adapt_step(
        params, batch, features, prior, MAPOptions(0.0, estep=estep, adapt_head=True)
    )
    np.testing.assert_allclose(ml.head_means, oracle, rtol=1e-9, atol=1e-10)
    stats = _e_step(params, batch, features, head_in_posterior=estep == "joint")
    run = lambda **kw: map_update(params, stats, prior, MAPOptions(estep=estep, **kw)).params
    np.testing.assert_allclose(run(prior_weight=0.0, adapt_head=True).head_means, ml.head_means)
    kept = run(prior_weight=1.0, adapt_head=True)
    np.testing.assert_allclose(kept.head_means, prior_head, rtol=1e-12, atol=1e-12)
    half = run(prior_weight=0.3, adapt_head=True, update_covs=True)
    np.testing.assert_allclose(half.head_means, 0.3 * prior_head + 0.7 * oracle, rtol=1e-9)
    # Relevance factor: the speech states' w_i = tau / (tau + n_i) weigh the head too.
    w = (5.0 / (5.0 + np.concatenate(gammas).sum(0)))[:, None]
    tau = run(relevance=5.0, adapt_head=True)
    np.testing.assert_allclose(tau.head_means, w * prior_head + (1 - w) * oracle, rtol=1e-9)
    for new in (ml, kept, half, tau):
        np.testing.assert_array_equal(new.head_covs, params.head_covs)  # covariances kept
    off = run(prior_weight=0.0, adapt_head=False)
    np.testing.assert_array_equal(off.head_means, params.head_means)  # the paper's: unchanged
    np.testing.assert_allclose(off.speech_means, ml.speech_means, rtol=1e-12)


def test_adapt_head_needs_prior_head_means_and_head_stats():
    params, _, _, batch, features = _variant_setup()
    prior = GaussianPrior(params.speech_means, params.speech_covs)  # the old two-field form
    assert prior.head_means is None
    stats = _e_step(params, batch, features)
    kept = map_update(params, stats, prior, MAPOptions()).params
    np.testing.assert_array_equal(kept.head_means, params.head_means)
    with pytest.raises(ValueError, match="head_means"):
        map_update(params, stats, prior, MAPOptions(adapt_head=True))
    no_head = stats._replace(head=None)
    with pytest.raises(ValueError, match="head statistics"):
        map_update(params, no_head, GaussianPrior.from_params(params), MAPOptions(adapt_head=True))


def test_variant_option_errors():
    with pytest.raises(ValueError, match=r"estep .*'joint', 'speech'"):
        MAPOptions(estep="head").check()
    with pytest.raises(ValueError, match="adapt_head"):
        MAPOptions(adapt_head="yes").check()
    # New fields come last: positional construction of the old six fields is unchanged.
    opts = MAPOptions(0.2, None, True, "normal_wishart", 1e-2, 1e-4)
    assert (opts.estep, opts.adapt_head) == ("joint", False)
    assert MAPOptions(estep="speech", adapt_head=True).check().estep == "speech"


@pytest.mark.parametrize("estep", ["joint", "speech"])
@pytest.mark.parametrize("adapt_head", [False, True])
def test_variants_are_finite_and_c31_c32_share_a_compilation(estep, adapt_head):
    params, speech, head, _, _ = _variant_setup()
    opts = MAPOptions(0.5, estep=estep, adapt_head=adapt_head)
    jitted = hmjax.jdbn.em._step  # the one jitted step of EM and MAP
    c31, info = adapt(params, speech, head, 4, opts)
    size = jitted._cache_size()
    c32, info2 = adapt(params, speech, head, 2, opts._replace(update_covs=True))
    assert jitted._cache_size() == size  # update_covs is traced, the variant options static
    for p in (c31, c32):
        for name, x in zip(p._fields, p, strict=True):
            assert np.all(np.isfinite(x)), name
    assert np.all(np.isfinite(info.log_likelihoods)) and np.all(np.isfinite(info2.log_likelihoods))
    assert (not np.allclose(c31.head_means, params.head_means)) == adapt_head
    assert not np.allclose(c32.speech_covs, params.speech_covs)
    np.testing.assert_array_equal(c32.head_covs, params.head_covs)


def test_em_step_default_e_step_is_joint_and_compiles_as_before():
    params, _, _, batch, features = _variant_setup()
    jitted = hmjax.jdbn.em._step
    new, info = hmjax.em_step(params, batch, features)
    size = jitted._cache_size()
    same, same_info = step(params, batch, features, MaximumLikelihood(), head_in_posterior=True)
    assert jitted._cache_size() == size  # the default is the joint E-step, one compilation
    np.testing.assert_array_equal(info.marginal_loglik, same_info.marginal_loglik)
    np.testing.assert_array_equal(new.head_means, same.head_means)
    joint = _e_step(params, batch, features).marginal_loglik
    np.testing.assert_allclose(info.marginal_loglik, joint, rtol=1e-6)
