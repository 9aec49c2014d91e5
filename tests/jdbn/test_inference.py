"""Forward-backward, Viterbi and sampling against brute-force enumeration of K^T paths."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers.reference import brute_force

from hmjax.jdbn.inference import (
    hmm_expected_stats,
    hmm_filter,
    hmm_posterior_mode,
    hmm_posterior_sample,
    hmm_smoother,
)

pytestmark = pytest.mark.core  # strict dtype and rank promotion; rerun in float64


def tiny_hmm(rng, k=3, t=6):
    pi = rng.dirichlet(np.ones(k))
    a = rng.dirichlet(np.ones(k), k)
    ll = rng.normal(size=(t, k)) * 2.0
    return pi, a, ll


@pytest.mark.parametrize("k,t", [(2, 1), (2, 7), (3, 6), (4, 4)])
def test_smoother_matches_brute_force(x64, rng, k, t):
    pi, a, ll = tiny_hmm(rng, k, t)
    log_z, marginals, _, trans, _, _ = brute_force(pi, a, ll)
    post = hmm_smoother(jnp.asarray(pi), jnp.asarray(a), jnp.asarray(ll))
    np.testing.assert_allclose(post.marginal_loglik, log_z, rtol=1e-10)
    np.testing.assert_allclose(post.smoothed_probs, marginals, atol=1e-10)
    np.testing.assert_allclose(post.trans_counts, trans, atol=1e-10)
    np.testing.assert_allclose(post.initial_counts, marginals[0], atol=1e-10)
    np.testing.assert_allclose(post.log_normalizers.sum(), log_z, rtol=1e-10)
    filtered = hmm_filter(jnp.asarray(pi), jnp.asarray(a), jnp.asarray(ll))
    np.testing.assert_allclose(filtered.marginal_loglik, log_z, rtol=1e-10)
    # The last filtered distribution equals the last smoothed one.
    np.testing.assert_allclose(filtered.filtered_probs[-1], marginals[-1], atol=1e-10)


@pytest.mark.parametrize("k,t", [(2, 7), (3, 6), (4, 5)])
def test_viterbi_matches_brute_force(x64, rng, k, t):
    pi, a, ll = tiny_hmm(rng, k, t)
    _, _, best, _, _, _ = brute_force(pi, a, ll)
    states = hmm_posterior_mode(jnp.asarray(pi), jnp.asarray(a), jnp.asarray(ll))
    np.testing.assert_array_equal(states, best)


def test_lane_of_several_sequences_equals_separate_runs(x64, rng):
    """Sequences packed back to back in one lane, with padding, act as independent runs."""
    k = 3
    pi = rng.dirichlet(np.ones(k))
    a = rng.dirichlet(np.ones(k), k)
    lengths = [4, 1, 5]
    parts = [rng.normal(size=(n, k)) * 2 for n in lengths]
    pad = 3
    ll = np.concatenate(parts + [rng.normal(size=(pad, k)) * 50])  # padding garbage
    starts = np.zeros(len(ll), bool)
    starts[np.cumsum([0] + lengths[:-1])] = True
    mask = np.arange(len(ll)) < sum(lengths)
    post = hmm_smoother(pi, a, jnp.asarray(ll), jnp.asarray(starts), jnp.asarray(mask))
    states = hmm_posterior_mode(pi, a, jnp.asarray(ll), jnp.asarray(starts), jnp.asarray(mask))
    offset, total_z, total_trans = 0, 0.0, np.zeros((k, k))
    for n, part in zip(lengths, parts, strict=True):
        log_z, marginals, best, trans, _, _ = brute_force(pi, a, part)
        np.testing.assert_allclose(post.smoothed_probs[offset : offset + n], marginals, atol=1e-10)
        np.testing.assert_array_equal(states[offset : offset + n], best)
        np.testing.assert_allclose(post.log_normalizers[offset : offset + n].sum(), log_z)
        total_z += log_z
        total_trans += trans
        offset += n
    np.testing.assert_allclose(post.marginal_loglik, total_z, rtol=1e-10)
    np.testing.assert_allclose(post.trans_counts, total_trans, atol=1e-10)
    assert np.all(np.asarray(post.smoothed_probs)[~mask] == 0)
    assert np.all(np.asarray(post.log_normalizers)[~mask] == 0)


def test_time_major_lanes_equal_vmap_and_loop(x64, rng):
    """(T, B, K) lanes, vmap over sequences, and a Python loop all agree."""
    k, t, b = 4, 9, 5
    pi = jnp.asarray(rng.dirichlet(np.ones(k)))
    a = jnp.asarray(rng.dirichlet(np.ones(k), k))
    ll = jnp.asarray(rng.normal(size=(b, t, k)) * 2)
    loop = [hmm_smoother(pi, a, ll[i]) for i in range(b)]
    vmapped = jax.vmap(hmm_smoother, in_axes=(None, None, 0))(pi, a, ll)
    lanes = hmm_smoother(pi, a, jnp.swapaxes(ll, 0, 1))
    for i, single in enumerate(loop):
        np.testing.assert_allclose(vmapped.smoothed_probs[i], single.smoothed_probs, atol=1e-12)
        np.testing.assert_allclose(lanes.smoothed_probs[:, i], single.smoothed_probs, atol=1e-12)
        np.testing.assert_allclose(vmapped.trans_counts[i], single.trans_counts, atol=1e-12)
    np.testing.assert_allclose(lanes.trans_counts, sum(s.trans_counts for s in loop), rtol=1e-12)
    np.testing.assert_allclose(
        lanes.marginal_loglik, sum(float(s.marginal_loglik) for s in loop), rtol=1e-12
    )
    modes = hmm_posterior_mode(pi, a, jnp.swapaxes(ll, 0, 1))
    for i in range(b):
        np.testing.assert_array_equal(modes[:, i], hmm_posterior_mode(pi, a, ll[i]))


def test_posterior_samples_follow_the_path_posterior(x64, rng):
    k, t = 2, 4
    pi, a, ll = tiny_hmm(rng, k, t)
    _, _, _, _, paths, weights = brute_force(pi, a, ll)
    keys = jax.random.split(jax.random.key(0), 20000)
    draws = jax.vmap(hmm_posterior_sample, in_axes=(0, None, None, None))(
        keys, jnp.asarray(pi), jnp.asarray(a), jnp.asarray(ll)
    )
    codes = np.asarray(draws) @ (k ** np.arange(t)[::-1])
    freq = np.bincount(codes, minlength=k**t) / len(codes)
    expected = np.zeros(k**t)
    expected[paths @ (k ** np.arange(t)[::-1])] = weights
    # Binomial standard error is below 0.0036 for 20000 draws.
    np.testing.assert_allclose(freq, expected, atol=0.015)


def test_float32_long_sequence_stays_finite(rng):
    """Scaling keeps a 20,000-frame float32 sequence finite (log-space would be -1e5)."""
    k = 5
    pi = jnp.asarray(rng.dirichlet(np.ones(k)), jnp.float32)
    a = jnp.asarray(rng.dirichlet(np.ones(k), k), jnp.float32)
    ll = jnp.asarray(rng.normal(size=(20000, k)) * 3 - 10, jnp.float32)
    post = hmm_smoother(pi, a, ll)
    assert np.isfinite(post.marginal_loglik)
    np.testing.assert_allclose(np.asarray(post.smoothed_probs).sum(-1), 1.0, atol=1e-4)


def _oracle(pi, a, ll):
    """:func:`brute_force` in float64 with exact zeros allowed (log 0 = -inf)."""
    with np.errstate(divide="ignore"):
        return brute_force(np.asarray(pi, np.float64), np.asarray(a, np.float64), ll)


def test_zero_transitions_match_brute_force_when_representable(x64):
    """Exact zeros in pi and A, with unlikely but representable frames: the prediction
    floor changes nothing visible (float64 against float64 enumeration)."""
    pi = jnp.array([1.0, 0.0, 0.0])
    a = jnp.array([[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]])
    ll = np.array([[0.0, -3.0, -1.0], [-200.0, 0.0, -4.0], [-2.0, -250.0, 0.0], [-1.0, -2.0, 0.0]])
    log_z, marginals, best, trans, _, _ = _oracle(pi, a, ll)
    post = hmm_smoother(pi, a, jnp.asarray(ll))
    np.testing.assert_allclose(post.marginal_loglik, log_z, rtol=1e-12)
    np.testing.assert_allclose(post.smoothed_probs, marginals, atol=1e-12)
    np.testing.assert_allclose(post.trans_counts, trans, atol=1e-12)
    np.testing.assert_array_equal(hmm_posterior_mode(pi, a, jnp.asarray(ll)), best)


def test_floor_on_a_numerically_impossible_frame_in_float32():
    r"""The floor's exact effect when a frame is impossible in float32 (exact zeros in A).

    State 0 cannot leave itself, but frame 1 is e^-200 less likely under it than under
    state 1, and e^-200 is 0 in float32. The forward pass with the prediction floor
    ``tiny`` is the chain $(\pi + \text{tiny}, A + \text{tiny})$, so the log-likelihood
    and the filtered probabilities equal float64 enumeration of that chain (the path jumps
    to state 1 at cost $\log \text{tiny}$). The backward pass runs on the same chain, so
    the smoothed probabilities equal that enumeration on every frame (no NaN, no lost
    mass), while the forbidden transition's expected count stays zero.
    """
    f32 = jnp.float32
    tiny = float(jnp.finfo(f32).tiny)
    pi = jnp.array([1.0, 0.0], f32)
    a = jnp.array([[1.0, 0.0], [0.0, 1.0]], f32)
    ll = jnp.array([[0.0, -100.0], [-200.0, 0.0], [-200.0, 0.0]], f32)
    post = hmm_smoother(pi, a, ll)
    floored = (np.asarray(pi, np.float64) + tiny, np.asarray(a, np.float64) + tiny)
    log_z, marginals, _, _, _, _ = _oracle(*floored, np.asarray(ll, np.float64))
    assert post.marginal_loglik.dtype == f32
    np.testing.assert_allclose(post.marginal_loglik, np.log(tiny), rtol=1e-6)
    np.testing.assert_allclose(post.marginal_loglik, log_z, rtol=1e-6)
    for t in range(len(ll)):
        filtered = _oracle(*floored, np.asarray(ll[: t + 1], np.float64))[1][-1]
        np.testing.assert_allclose(post.filtered_probs[t], filtered, atol=1e-6)
    np.testing.assert_allclose(post.smoothed_probs, marginals, atol=1e-6)
    np.testing.assert_allclose(post.smoothed_probs.sum(-1), 1.0, rtol=1e-6)
    np.testing.assert_allclose(post.initial_counts, [1.0, 0.0], atol=1e-6)
    np.testing.assert_array_equal(post.trans_counts, [[0.0, 0.0], [0.0, 1.0]])


def test_fused_expected_stats_equal_smoother_statistics(x64, rng):
    """hmm_expected_stats (lanes-last, emissions from features) == hmm_smoother + sums."""
    k, f, t, b = 3, 4, 11, 3
    pi = jnp.asarray(rng.dirichlet(np.ones(k)))
    a = jnp.asarray(rng.dirichlet(np.ones(k), k))
    weights = jnp.asarray(rng.normal(size=(f, k)))
    phi = rng.normal(size=(t, b, f))
    mask = np.ones((t, b), bool)
    mask[8:, 1] = False  # lane 1 ends with padding
    starts = np.zeros((t, b), bool)
    starts[0] = True
    starts[5, 0] = True  # lane 0 holds two sequences
    phi[~mask] = 0.0
    post = hmm_smoother(pi, a, jnp.asarray(phi) @ weights, jnp.asarray(starts), jnp.asarray(mask))
    fused = hmm_expected_stats(
        pi, a, weights, jnp.asarray(np.swapaxes(phi, 1, 2)), jnp.asarray(starts), jnp.asarray(mask)
    )
    expected = np.einsum("tbk,tbf->kf", np.asarray(post.smoothed_probs), phi)
    np.testing.assert_allclose(fused.weighted_features, expected, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(fused.trans_counts, post.trans_counts, rtol=1e-10)
    np.testing.assert_allclose(fused.marginal_loglik, post.marginal_loglik, rtol=1e-12)


def test_extreme_float32_emissions_give_posteriors_not_nan():
    """Emissions tens of nats apart and a chain with forbidden transitions (as synthetic
    speech under a natural-speech model): in float32 the filter can lose a state the data
    later need, and a backward pass without rescaling overflowed to inf, so 0 x inf made
    NaN posteriors (9 of 200 such draws did). Posteriors stay finite and sum to one."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        k, t = 4, 300
        a = rng.dirichlet(np.ones(k) * 0.3, k) * 0.2 + 0.8 * np.eye(k)
        a[rng.random((k, k)) < 0.3] = 0.0
        np.fill_diagonal(a, np.maximum(np.diag(a), 0.5))
        a /= a.sum(1, keepdims=True)
        pi = rng.dirichlet(np.ones(k))
        ll = rng.normal(size=(t, k)) * rng.uniform(5, 80)
        args = [jnp.asarray(v, jnp.float32) for v in (pi, a, ll)]
        post = hmm_smoother(*args)
        assert np.isfinite(post.smoothed_probs).all() and np.isfinite(post.trans_counts).all()
        np.testing.assert_allclose(post.smoothed_probs.sum(-1), 1.0, rtol=1e-5)
        assert np.all(np.asarray(post.trans_counts)[a == 0] == 0)  # forbidden stays so
        filtered = hmm_filter(*args)
        np.testing.assert_allclose(post.marginal_loglik, filtered.marginal_loglik, rtol=1e-5)
