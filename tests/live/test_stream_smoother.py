"""Fixed-lag smoothing, the causal low-pass and the motion pipeline of the stream, against
offline oracles: the smoother on truncated sequences, ``lfilter``, the offline MMSE."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from helpers.reference import random_params, sample
from scipy.signal import butter, group_delay, lfilter, lfilter_zi

import hmjax
from hmjax.jdbn.emissions import emission_log_probs
from hmjax.jdbn.inference import hmm_filter
from hmjax.jdbn.synthesis import synthesize
from hmjax.live.stream import CausalLowpass, FixedLagSmoother, MotionPipeline, fixed_lag_mmse
from hmjax.live.stream.api import stream_gain


@pytest.fixture(scope="module")
def model():
    rng = np.random.default_rng(3)
    params = random_params(rng, num_states=5, speech_dim=3, head_dim=2, separation=1.0)
    _, speech, _ = sample(rng, params, [90])
    return hmjax.JDBNParams(*(np.asarray(x, np.float32) for x in params)), speech[0]


def _chunked(smoother, x, sizes):
    out, start = [], 0
    for n in sizes:
        out.append(smoother.push(x[start : start + n]))
        start += n
    out.append(smoother.push(x[start:]))
    out.append(smoother.flush())
    return np.concatenate(out)


def test_each_frame_is_the_offline_posterior_mean_given_speech_up_to_the_lag(model):
    """Oracle: frame t of a lag-L stream is frame t of the offline MMSE of x[: t + L + 1]."""
    params, x = model
    for lag in (0, 1, 7, 30):
        online = fixed_lag_mmse(params, [x], lag)[0]
        assert online.shape == (len(x), 2)
        oracle = np.stack([synthesize(params, [x[: t + lag + 1]])[0][t] for t in range(len(x))])
        np.testing.assert_allclose(online, oracle, atol=2e-4, rtol=1e-4)


def test_lag_zero_is_the_forward_filter(model):
    params, x = model
    log_likelihoods = emission_log_probs(params, x)
    filtered = hmm_filter(params.initial_probs, params.transition_matrix, log_likelihoods)
    np.testing.assert_allclose(
        fixed_lag_mmse(params, [x], 0)[0], filtered.filtered_probs @ params.head_means, atol=2e-4
    )


def test_a_lag_beyond_the_sequence_is_the_offline_mmse(model):
    params, x = model
    np.testing.assert_allclose(
        fixed_lag_mmse(params, [x], 200)[0], synthesize(params, [x])[0], atol=2e-5, rtol=1e-5
    )


def test_output_does_not_depend_on_how_frames_are_cut(model):
    params, x = model
    whole = fixed_lag_mmse(params, [x], 12)[0]
    rng = np.random.default_rng(0)
    for sizes in ([1] * 89, [40, 3, 17], list(rng.integers(0, 9, 20))):
        np.testing.assert_array_equal(_chunked(FixedLagSmoother(params, 12), x, sizes), whole)


def test_frames_come_out_once_their_lookahead_is_in(model):
    params, x = model
    s = FixedLagSmoother(params, 10)
    assert len(s.push(x[:10])) == 0  # frame 0 waits for frame 10
    assert len(s.push(x[10:11])) == 1
    assert len(s.push(x[11:50])) == 39
    assert len(s.flush()) == 10 and s.frames_out == 50
    with pytest.raises(RuntimeError, match="flushed"):
        s.push(x[:1])


def test_a_stream_shorter_than_the_lag_flushes_every_frame(model):
    params, x = model
    s = FixedLagSmoother(params, 40)
    assert len(s.push(x[:5])) == 0
    np.testing.assert_allclose(s.flush(), synthesize(params, [x[:5]])[0], atol=2e-5)
    assert len(FixedLagSmoother(params, 4).flush()) == 0


def test_causal_lowpass_is_lfilter_from_rest_in_any_pieces():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(300, 3)).cumsum(0)
    f = CausalLowpass(4.0, 120.0)
    pieces = [f.push(x[a:b]) for a, b in [(0, 1), (1, 57), (57, 58), (58, 300)]]
    b, a = butter(2, 4.0 / 60.0)
    oracle, _ = lfilter(b, a, x, axis=0, zi=lfilter_zi(b, a)[:, None] * x[0])
    np.testing.assert_allclose(np.concatenate(pieces), oracle, rtol=1e-12, atol=1e-12)
    # A constant input stays constant (steady start, no transient).
    np.testing.assert_allclose(CausalLowpass(4.0).push(np.full((50, 1), 3.0)), 3.0)


@pytest.mark.parametrize("cutoff", [2.0, 4.0, 8.0])
def test_filter_delay_is_the_group_delay_at_low_frequency(cutoff):
    f = CausalLowpass(cutoff, 120.0)
    _, delay = group_delay((f.b, f.a), w=[1e-4])
    assert f.delay_frames == round(float(delay[0]))
    assert abs(f.delay_frames - np.sqrt(2) / (2 * np.pi * cutoff) * 120.0) < 1.0


def test_pipeline_shifts_the_filter_output_back_by_its_delay(model):
    params, x = model
    p = MotionPipeline(params, lag_frames=5, smooth_hz=4.0)
    out = np.concatenate([p.push(x[:33]), p.push(x[33:]), p.flush()])
    assert out.shape == (len(x), 2)
    mmse = fixed_lag_mmse(params, [x], 5)[0].astype(np.float64)
    padded = np.concatenate([mmse, np.repeat(mmse[-1:], p.delay_frames, 0)])
    y = CausalLowpass(4.0).push(padded)
    np.testing.assert_allclose(out, y[p.delay_frames :], rtol=1e-6, atol=1e-6)
    # Frame t is out once speech frame t + lag + delay is in.
    q = MotionPipeline(params, lag_frames=5, smooth_hz=4.0)
    assert len(q.push(x[: 5 + q.delay_frames + 1])) == 1
    # Without a filter the pipeline is the smoother; a partial delay is capped.
    np.testing.assert_allclose(MotionPipeline(params, 5, None).push(x)[:80], mmse[:80], atol=1e-6)
    assert MotionPipeline(params, 5, 4.0, delay_frames=2).delay_frames == 2


def test_stream_gain_restores_the_recorded_amplitude_on_held_out_sequences():
    """Calibrate on training sequences of a fitted model; held-out output std within 10 %."""
    rng = np.random.default_rng(5)
    truth = random_params(rng, num_states=4, speech_dim=3, head_dim=3, separation=1.2, sticky=0.9)
    _, speech, head = sample(rng, truth, [200] * 60)
    train_s, train_h, test_s = speech[:30], head[:30], speech[30:]
    params = hmjax.init_lbg(jax.random.key(0), train_s, train_h, num_states=4)
    params, _ = hmjax.fit(params, train_s, train_h, 5)
    gain = stream_gain(params, train_s, train_h, lag_frames=6)
    assert np.all(gain > 1.05)  # MMSE shrinks the motion, the gain undoes it
    outputs = []
    for x in test_s:
        p = MotionPipeline(params, 6)
        outputs.append(np.concatenate([p.push(x), p.flush()]))
    out = np.concatenate(outputs)
    mean = out.mean(0)
    scaled = mean + gain * (out - mean)
    ratio = scaled.std(0) / np.concatenate(train_h).std(0)
    assert np.all(np.abs(ratio - 1) < 0.10), ratio


def test_compiled_once_per_lag_not_per_push(model):
    from hmjax.live.stream.smoother import lag_step

    params, x = model
    s = FixedLagSmoother(params, 17)  # a lag no other test here uses
    fresh = lag_step._cache_size()
    s.compile()
    before = lag_step._cache_size()
    assert before == fresh + 1
    for start in range(0, 90, 7):
        s.push(x[start : start + 7])
    s.flush()
    assert lag_step._cache_size() == before
