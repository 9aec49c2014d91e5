"""Head motion from speech: MMSE, Viterbi, sampling, smoothing."""

import jax
import numpy as np
import pytest
from helpers.reference import random_params, sample

import hmjax
from hmjax.jdbn.synthesis import lowpass

pytestmark = pytest.mark.core  # strict dtype and rank promotion; rerun in float64


@pytest.fixture
def model(rng):
    truth = random_params(rng, num_states=3, speech_dim=6, head_dim=3, separation=2.0, sticky=0.8)
    _, speech, head = sample(rng, truth, [80, 120, 45])
    return hmjax.make_params(*truth), speech, head


def test_mmse_is_posterior_weighted_head_means(model):
    params, speech, _ = model
    heads = hmjax.synthesize(params, speech)
    for h, g in zip(heads, hmjax.posteriors(params, speech), strict=True):
        np.testing.assert_allclose(h, g @ np.asarray(params.head_means), rtol=1e-5, atol=1e-5)


def test_viterbi_follows_the_most_likely_states(model):
    params, speech, _ = model
    heads = hmjax.synthesize(params, speech, method="viterbi")
    for h, z in zip(heads, hmjax.most_likely_states(params, speech), strict=True):
        np.testing.assert_array_equal(h, np.asarray(params.head_means)[z])


def test_sampling_is_reproducible_and_centred_on_mmse(model):
    params, speech, _ = model
    key = jax.random.key(3)
    a = hmjax.synthesize(params, speech, method="sample", key=key)
    b = hmjax.synthesize(params, speech, method="sample", key=key)
    c = hmjax.synthesize(params, speech, method="sample", key=jax.random.key(4))
    np.testing.assert_array_equal(a[0], b[0])
    assert not np.allclose(a[0], c[0])
    draws = np.stack(
        [hmjax.synthesize(params, speech[:1], "sample", jax.random.key(i))[0] for i in range(200)]
    )
    mmse = hmjax.synthesize(params, speech[:1])[0]
    spread = np.sqrt(np.asarray(params.head_covs).diagonal(axis1=1, axis2=2).max())
    # The sample mean converges to E[h | speech]; 200 draws: standard error < spread / 14.
    assert np.abs(draws.mean(0) - mmse).mean() < spread / 5


def test_sample_needs_a_key_and_methods_are_checked(model):
    params, speech, _ = model
    with pytest.raises(ValueError, match="needs a PRNG key"):
        hmjax.synthesize(params, speech, method="sample")
    with pytest.raises(ValueError, match="unknown synthesis method 'mean'"):
        hmjax.synthesize(params, speech, method="mean")


def test_synthesis_improves_on_chance(model):
    """Each utterance's MMSE head motion is closer to its own true head than the constant
    mean pose is, and than the synthesis of a mismatched utterance (on shared frames)."""
    params, speech, head = model
    synth = hmjax.synthesize(params, speech)
    mean_pose = np.asarray(params.head_means).mean(0)
    for i, (s, h) in enumerate(zip(synth, head, strict=True)):
        err = np.mean((s - h) ** 2)
        assert err < np.mean((h - mean_pose) ** 2), f"utterance {i}: no better than the mean"
        for j, other in enumerate(synth):
            if j != i:
                n = min(len(other), len(h))
                mismatched = np.mean((other[:n] - h[:n]) ** 2)
                assert np.mean((s[:n] - h[:n]) ** 2) < mismatched, f"utterance {i} vs {j}"


def test_lowpass_is_zero_phase_and_removes_high_frequencies():
    fps, t = 120.0, np.arange(600) / 120.0
    slow = np.sin(2 * np.pi * 0.5 * t)
    fast = 0.5 * np.sin(2 * np.pi * 20 * t)
    out = lowpass(np.column_stack([slow + fast]), 3.0, fps)[:, 0]
    np.testing.assert_allclose(out[60:-60], slow[60:-60], atol=0.02)  # no lag, fast part gone
    lag = np.argmax(np.correlate(out, slow, "full")) - (len(t) - 1)
    assert lag == 0
    with pytest.raises(ValueError, match="cutoff 70"):
        lowpass(out[:, None], 70.0, fps)


def test_smoothing_option_reduces_jerk(model):
    params, speech, _ = model
    raw = hmjax.synthesize(params, speech, method="viterbi")
    smooth = hmjax.synthesize(params, speech, method="viterbi", smooth_hz=2.0)
    for r, s in zip(raw, smooth, strict=True):
        assert s.shape == r.shape
        assert np.abs(np.diff(s, axis=0)).max() < np.abs(np.diff(r, axis=0)).max() + 1e-9


# --- mmse_residual, neutral pose, gain -------------------------------------------------


def sticky_two_state():
    """Two states, 0.99 self-transitions (dwell ~0.8 s at 120 fps), overlapping speech so
    the posterior is often uncertain, correlated head covariances."""
    a = np.array([[0.99, 0.01], [0.02, 0.98]])
    head_covs = np.array([[[4.0, 1.2, 0.3], [1.2, 2.0, 0.0], [0.3, 0.0, 1.0]], np.eye(3) * 0.5])
    return hmjax.JDBNParams(
        np.array([0.5, 0.5]),
        a,
        np.array([[0.0] * 6, [0.4] * 6]),
        np.stack([np.eye(6)] * 2),
        np.array([[-4.0, 6.0, 1.0], [3.0, -2.0, 0.0]]),
        head_covs,
    )


def sample_speech(rng, truth, length):
    """One utterance ``([speech], [head])`` from numpy parameters ``truth`` (vectorised
    emissions; :func:`reference.sample` draws frame by frame)."""
    z = np.empty(length, np.int64)
    z[0] = rng.choice(2, p=truth.initial_probs)
    stay = rng.random((2, length)) < np.diag(truth.transition_matrix)[:, None]
    for t in range(1, length):  # two states: stay or switch
        z[t] = z[t - 1] if stay[z[t - 1], t] else 1 - z[t - 1]

    def draw(means, covs):
        noise = rng.normal(size=(length, means.shape[1]))
        return means[z] + np.einsum("tij,tj->ti", np.linalg.cholesky(covs)[z], noise)

    return [draw(truth.speech_means, truth.speech_covs)], [draw(truth.head_means, truth.head_covs)]


def test_head_posterior_moments_are_the_mixture_moments(model):
    params, speech, _ = model
    means, covs = hmjax.jdbn.synthesis.head_posterior_moments(params, speech)
    mu, sigma = np.asarray(params.head_means, np.float64), np.asarray(params.head_covs, np.float64)
    for m, v, g in zip(means, covs, hmjax.posteriors(params, speech), strict=True):
        g = np.asarray(g, np.float64)
        m_ref = g @ mu
        second = np.einsum("tk,kij->tij", g, sigma + mu[:, :, None] * mu[:, None, :])
        v_ref = second - m_ref[:, :, None] * m_ref[:, None, :]  # E[hh^T] - m m^T
        np.testing.assert_allclose(m, m_ref, rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(v, v_ref, rtol=1e-4, atol=1e-4)


def test_mmse_residual_is_reproducible_and_centred_on_mmse(model):
    params, speech, _ = model
    a = hmjax.synthesize(params, speech, "mmse_residual", jax.random.key(1))
    b = hmjax.synthesize(params, speech, "mmse_residual", jax.random.key(1))
    c = hmjax.synthesize(params, speech, "mmse_residual", jax.random.key(2))
    assert [x.shape for x in a] == [s.shape[:1] + (3,) for s in speech]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.allclose(a[0], c[0])
    n = 64
    draws = [hmjax.synthesize(params, speech, "mmse_residual", jax.random.key(i)) for i in range(n)]
    mmse = hmjax.synthesize(params, speech)
    _, covs = hmjax.jdbn.synthesis.head_posterior_moments(params, speech)
    for i, (m, v) in enumerate(zip(mmse, covs, strict=True)):
        mean = np.mean([d[i] for d in draws], axis=0)
        sd = np.sqrt(np.diagonal(v, axis1=1, axis2=2))
        # Each draw is m_t + L_t eps_t with eps_t of mean 0 and (on average over frames)
        # variance 1, so the mean of 64 draws deviates from m_t by about sd / 8 per frame:
        # |deviation| / sd averages sqrt(2/pi) / 8 = 0.1 (a shifted residual gives ~1).
        z = np.abs(mean - m) / sd
        assert z.mean() < 0.2, (i, z.mean())
        assert z.max() < 6 * np.sqrt(3) / 8, (i, z.max())


def test_mmse_residual_has_the_posterior_spread_of_a_one_state_model(rng):
    cov = np.array([[4.0, 1.5, -0.5], [1.5, 3.0, 0.4], [-0.5, 0.4, 1.0]])
    mu = np.array([2.0, -1.0, 0.5])
    params = hmjax.make_params([1.0], [[1.0]], [[0.0] * 6], [np.eye(6)], [mu], [cov])
    speech = [rng.normal(size=(24_000, 6))]
    h = hmjax.synthesize(params, speech, "mmse_residual", jax.random.key(0))[0]
    # One state: m_t = mu and V_t = Sigma, so the output is N(mu, Sigma) marginally.
    np.testing.assert_allclose(h.std(0), np.sqrt(np.diag(cov)), rtol=0.1)
    assert np.all(np.abs(h.mean(0) - mu) < 0.1 * np.sqrt(np.diag(cov)))
    # Whitening with Sigma's Cholesky factor gives back the unit-RMS smooth noise exactly.
    eps = np.linalg.solve(np.linalg.cholesky(cov), (h - mu).T).T
    np.testing.assert_allclose(np.sqrt(np.mean(eps**2, axis=0)), 1.0, rtol=1e-4)
    assert np.abs(np.corrcoef(eps.T) - np.eye(3)).max() < 0.15
    # Its spectrum sits below residual_hz: the power above 3 Hz is a tiny fraction.
    power = np.abs(np.fft.rfft(eps, axis=0)) ** 2
    freqs = np.fft.rfftfreq(len(eps), 1 / 120.0)
    assert power[freqs > 3.0].sum() < 1e-3 * power.sum()


def test_mmse_residual_spread_and_smoothness_on_a_sticky_two_state_model(rng):
    truth = sticky_two_state()
    params = hmjax.make_params(*truth)
    speech, _ = sample_speech(rng, truth, 12_000)
    key = jax.random.key(5)
    h = hmjax.synthesize(params, speech, "mmse_residual", key)[0]
    m = hmjax.jdbn.synthesis.head_posterior_moments(params, speech)[0][0]  # the MMSE mean
    # Oracle for V_t in numpy: with two states m_t = mu_0 + g_t (mu_1 - mu_0) gives the
    # posterior g_t = p(z_t = 1 | speech), hence the mixture covariance.
    mu, sigma = truth.head_means, truth.head_covs
    g = np.clip((m - mu[0]) @ (mu[1] - mu[0]) / np.sum((mu[1] - mu[0]) ** 2), 0, 1)
    gamma = np.column_stack([1 - g, g])
    within = np.einsum("tk,kd->td", gamma, np.diagonal(sigma, axis1=1, axis2=2))
    between = np.einsum("tk,tkd->td", gamma, (mu[None] - m[:, None]) ** 2)
    spread = np.sqrt((within + between).mean(0))
    # The posterior is often uncertain, so the between-state term matters (> 20 % of the
    # spread on some axis, twice the tolerance below).
    assert np.max(1 - np.sqrt(within.mean(0)) / spread) > 0.2
    # Residual h - m_t = L_t eps_t: pooled spread sqrt(mean_t diag V_t) (law of total variance).
    np.testing.assert_allclose((h - m).std(0), spread, rtol=0.1)
    # Smooth: far less jerk than sampling (white noise per frame), about MMSE's own.
    jerk = lambda x: np.abs(np.diff(x, 2, axis=0)).mean()
    sampled = hmjax.synthesize(params, speech, "sample", key)[0]
    assert jerk(h) < 0.1 * jerk(sampled)
    assert jerk(h) < 2 * jerk(m) + 0.01 * spread.max()


def test_mmse_residual_needs_a_key(model):
    params, speech, _ = model
    with pytest.raises(ValueError, match='"mmse_residual" needs a PRNG key'):
        hmjax.synthesize(params, speech, method="mmse_residual")
    from hmjax.protocol.config import ModelConfig

    assert ModelConfig(synthesis="mmse_residual").synthesis == "mmse_residual"


def test_neutral_pose_is_the_stationary_head_mean():
    a, b = 0.03, 0.01
    mu = np.array([[1.0, -2.0, 0.5], [-3.0, 4.0, 2.0]])
    params = hmjax.make_params(
        [0.9, 0.1],
        [[1 - a, a], [b, 1 - b]],
        np.zeros((2, 6)),
        np.stack([np.eye(6)] * 2),
        mu,
        np.stack([np.eye(3)] * 2),
    )
    pi = np.array([b, a]) / (a + b)  # closed form of the 2-state chain, not initial_probs
    np.testing.assert_allclose(hmjax.jdbn.synthesis.neutral_pose(params), pi @ mu, rtol=1e-5)
    # A reducible chain (identity) has no unique stationary distribution: it stays where
    # it starts, so the long-run mix is initial_probs.
    stuck = params._replace(transition_matrix=np.eye(2))
    np.testing.assert_allclose(hmjax.jdbn.synthesis.neutral_pose(stuck), [0.9, 0.1] @ mu, rtol=1e-5)
    # A periodic chain alternates: the long-run mix is uniform.
    flip = params._replace(transition_matrix=np.array([[0.0, 1.0], [1.0, 0.0]]))
    np.testing.assert_allclose(hmjax.jdbn.synthesis.neutral_pose(flip), mu.mean(0), rtol=1e-5)


@pytest.mark.parametrize("method", ["mmse", "mmse_residual"])
def test_gain_scales_about_the_neutral_pose(model, method):
    params, speech, _ = model
    key = jax.random.key(0)
    base = hmjax.synthesize(params, speech, method, key, smooth_hz=4.0)
    same = hmjax.synthesize(params, speech, method, key, smooth_hz=4.0, gain=1.0)
    for x, y in zip(base, same, strict=True):
        np.testing.assert_array_equal(x, y)  # gain 1: exactly the ungained output
    neutral = hmjax.jdbn.synthesis.neutral_pose(params)
    zero = hmjax.synthesize(params, speech, method, key, smooth_hz=4.0, gain=0.0)
    for x in zero:
        np.testing.assert_allclose(x, np.broadcast_to(neutral, x.shape), rtol=1e-6, atol=1e-6)
    pose, g = np.array([1.0, -2.0, 0.0]), np.array([2.0, 0.5, 1.0])
    scaled = hmjax.synthesize(params, speech, method, key, smooth_hz=4.0, gain=g, neutral=pose)
    for x, y in zip(base, scaled, strict=True):
        np.testing.assert_allclose(y, pose + g * (x - pose), rtol=1e-5, atol=1e-5)
        np.testing.assert_array_equal(y[:, 2], x[:, 2])
    with pytest.raises(ValueError, match="gain"):
        hmjax.synthesize(params, speech, gain=[1.0, 2.0])


def test_calibrated_gain_restores_the_original_amplitude(model):
    params, speech, head = model
    g = hmjax.jdbn.synthesis.calibrate_gain(params, speech, head)
    assert g.shape == (3,) and np.all(g > 1)  # MMSE shrinks the motion
    out = np.concatenate(hmjax.synthesize(params, speech, gain=g))
    np.testing.assert_allclose(out.std(0), np.concatenate(head).std(0), rtol=1e-6)
    key = jax.random.key(7)
    g = hmjax.jdbn.synthesis.calibrate_gain(
        params, speech, head, "mmse_residual", key, smooth_hz=5.0
    )
    out = hmjax.synthesize(params, speech, "mmse_residual", key, smooth_hz=5.0, gain=g)
    np.testing.assert_allclose(np.concatenate(out).std(0), np.concatenate(head).std(0), rtol=1e-5)
    # max_frames keeps whole leading utterances (lengths 80, 120, 45: 150 frames -> one).
    first = hmjax.jdbn.synthesis.calibrate_gain(params, speech[:1], head[:1])
    np.testing.assert_allclose(
        hmjax.jdbn.synthesis.calibrate_gain(params, speech, head, max_frames=150), first, rtol=1e-12
    )


def test_calibrated_gain_is_one_on_an_axis_the_synthesis_never_moves(rng):
    truth = sticky_two_state()
    truth.head_means[:, 1] = 2.5
    params = hmjax.make_params(*truth)
    speech, head = sample_speech(rng, truth, 400)
    g = hmjax.jdbn.synthesis.calibrate_gain(params, speech, head)
    assert g[1] == 1.0
    assert g[0] > 1 and g[2] > 1
