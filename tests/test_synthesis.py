"""Head motion from speech: MMSE, Viterbi, sampling, smoothing."""

import jax
import numpy as np
import pytest
from reference import random_params, sample

import hmjax
from hmjax.synthesis import lowpass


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
