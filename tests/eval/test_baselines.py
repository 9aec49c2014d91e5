"""Trivial head-motion generators: still, wobbler, shuffled, original."""

import numpy as np
import pytest

from hmjax.eval.baselines import (
    WobblerParams,
    original,
    shuffled,
    speech_gate,
    still,
    wobbler,
)

FPS = 120.0
NEUTRAL = np.array([-3.0, 10.0, 1.5])


def speech_with(intensity) -> np.ndarray:
    """``(T, 6)`` speech features with the given intensity column (others random)."""
    intensity = np.asarray(intensity, np.float64)
    x = np.random.default_rng(0).normal(size=(len(intensity), 6))
    x[:, 1] = intensity
    return x


def test_still_is_the_neutral_pose_for_every_length():
    out = still(NEUTRAL, [5, 1, 300])
    assert [o.shape for o in out] == [(5, 3), (1, 3), (300, 3)]
    for o in out:
        np.testing.assert_array_equal(o, np.broadcast_to(NEUTRAL, o.shape))
    np.testing.assert_array_equal(still(2.0, [4])[0], np.full((4, 3), 2.0))
    with pytest.raises(ValueError, match="neutral"):
        still([1.0, 2.0], [3])


def test_gate_follows_attack_and_release_time_constants():
    p = WobblerParams(gate_threshold=0.0, attack_s=0.15, release_s=0.4)
    on, off = 100, 400
    intensity = np.where((np.arange(800) >= on) & (np.arange(800) < off), 1.0, -1.0)
    gate = speech_gate(speech_with(intensity), p, FPS)
    assert gate.shape == (800,)
    np.testing.assert_array_equal(gate[:on], 0.0)
    n_attack = round(p.attack_s * FPS)  # 18 frames of speech from rest: 1 - 1/e
    np.testing.assert_allclose(gate[on + n_attack - 1], 1 - np.exp(-1), rtol=1e-12)
    assert gate[on + n_attack - 2] < 1 - np.exp(-1) < gate[on + n_attack]
    n_release = round(p.release_s * FPS)  # 48 frames of silence: falls by 1/e
    np.testing.assert_allclose(gate[off + n_release - 1], gate[off - 1] * np.exp(-1), rtol=1e-12)
    assert np.all(np.diff(gate[on:off]) > 0) and np.all(np.diff(gate[off:]) < 0)


def test_gate_matches_a_frame_by_frame_one_pole_filter(rng):
    p = WobblerParams(gate_threshold=0.3, attack_s=0.05, release_s=0.2)
    intensity = np.repeat(rng.normal(size=60), rng.integers(1, 30, 60))
    gate = speech_gate(speech_with(intensity), p, FPS)
    y, expected = 0.0, []
    for x in intensity:
        target = 1.0 if x > p.gate_threshold else 0.0
        tau = p.attack_s if target > y else p.release_s
        y += (1 - np.exp(-1 / (FPS * tau))) * (target - y)
        expected.append(y)
    np.testing.assert_allclose(gate, expected, rtol=1e-10, atol=1e-12)
    assert gate.min() >= 0 and gate.max() <= 1
    instant = speech_gate(speech_with(intensity), p._replace(attack_s=0, release_s=0), FPS)
    np.testing.assert_array_equal(instant, intensity > p.gate_threshold)


def test_wobbler_is_neutral_when_nobody_speaks(rng):
    speech = [speech_with(np.full(n, -2.0)) for n in (50, 7, 300)]
    out = wobbler(speech, NEUTRAL, rng)
    assert [o.shape for o in out] == [(50, 3), (7, 3), (300, 3)]
    for o in out:
        np.testing.assert_array_equal(o, np.broadcast_to(NEUTRAL, o.shape))


def test_wobbler_during_speech_is_one_sinusoid_per_axis():
    p = WobblerParams(attack_s=0.0)  # the gate is 1 from the first frame
    n = int(60 * FPS)
    speech = [speech_with(np.full(n, 1.0))]
    seed = 11
    out = wobbler(speech, NEUTRAL, np.random.default_rng(seed), p, FPS)[0]
    amp, f0 = np.array(p.amplitude), np.array(p.frequency_hz)
    # Amplitude: a sinusoid's standard deviation is amp / sqrt(2).
    np.testing.assert_allclose(out.std(0), amp / np.sqrt(2), rtol=0.02)
    np.testing.assert_allclose(out.mean(0), NEUTRAL, atol=0.05 * amp.max())
    # Frequency: the dominant FFT bin is within the jitter (plus one bin) of the nominal one.
    spectrum = np.abs(np.fft.rfft(out - out.mean(0), axis=0))
    freqs = np.fft.rfftfreq(n, 1 / FPS)
    peak = freqs[np.argmax(spectrum, axis=0)]
    assert np.all(np.abs(peak - f0) <= p.frequency_jitter * f0 + 1 / 60.0), peak
    # Exactly the documented formula, with the documented draws (phases, then jitters).
    draws = np.random.default_rng(seed)
    phase = draws.uniform(0, 2 * np.pi, 3)
    f = f0 * (1 + draws.uniform(-p.frequency_jitter, p.frequency_jitter, 3))
    t = np.arange(n)[:, None] / FPS
    np.testing.assert_allclose(out, NEUTRAL + amp * np.sin(2 * np.pi * f * t + phase), atol=1e-9)
    assert np.all(np.abs(peak - f) <= 1 / 60.0)


def test_wobbler_fades_with_the_gate(rng):
    intensity = np.r_[np.full(240, 1.0), np.full(480, -1.0)]
    speech = speech_with(intensity)
    out = wobbler([speech], NEUTRAL, rng)[0]
    gate = speech_gate(speech, WobblerParams(), FPS)
    amp = np.array(WobblerParams().amplitude)
    assert np.all(np.abs(out - NEUTRAL) <= gate[:, None] * amp + 1e-12)
    assert np.abs(out[-10:] - NEUTRAL).max() < 0.01 * amp.max()  # faded out after 3.9 s


def test_same_seed_same_output():
    speech = [speech_with(np.sin(np.arange(n) / 20.0)) for n in (200, 90)]
    heads = [np.random.default_rng(i).normal(size=(n, 3)) for i, n in enumerate((30, 40, 50))]
    for seed in (0, 1):
        a = wobbler(speech, NEUTRAL, np.random.default_rng(seed))
        b = wobbler(speech, NEUTRAL, np.random.default_rng(seed))
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
        for x, y in zip(
            shuffled(heads, np.random.default_rng(seed)),
            shuffled(heads, np.random.default_rng(seed)),
            strict=True,
        ):
            np.testing.assert_array_equal(x, y)
    a = wobbler(speech, NEUTRAL, np.random.default_rng(0))
    c = wobbler(speech, NEUTRAL, np.random.default_rng(1))
    assert not np.allclose(a[0], c[0])


def tagged_heads(lengths):
    """Head motion whose pitch encodes (source utterance, frame): ``1000 * i + t``."""
    return [
        np.column_stack([1000.0 * i + np.arange(n), np.full(n, float(i)), np.zeros(n)])
        for i, n in enumerate(lengths)
    ]


@pytest.mark.parametrize("seed", range(8))
def test_shuffled_uses_every_other_utterance_once_and_loops(seed):
    lengths = [30, 5, 12, 30, 1, 64]
    heads = tagged_heads(lengths)
    out = shuffled(heads, np.random.default_rng(seed))
    sources = []
    for i, (o, n) in enumerate(zip(out, lengths, strict=True)):
        assert o.shape == (n, 3)
        j = int(o[0, 1])
        assert j != i, "an utterance got its own motion"
        sources.append(j)
        # Frame t of the output is frame t mod T_j of the source (cut or looped).
        expected = heads[j][np.arange(n) % lengths[j]]
        np.testing.assert_array_equal(o, expected)
    assert sorted(sources) == list(range(len(lengths)))


def test_shuffled_loops_a_short_source_and_needs_two_utterances():
    short = np.arange(6.0).reshape(2, 3)
    long = np.zeros((5, 3))
    out = shuffled([long, short], np.random.default_rng(0))  # two items: a swap
    np.testing.assert_array_equal(out[0], np.vstack([short, short, short[:1]]))
    np.testing.assert_array_equal(out[1], long[:2])
    with pytest.raises(ValueError, match="at least 2"):
        shuffled([long], np.random.default_rng(0))


def test_original_returns_copies():
    heads = tagged_heads([4, 9])
    out = original(heads)
    for o, h in zip(out, heads, strict=True):
        np.testing.assert_array_equal(o, h)
        assert not np.shares_memory(o, h)
    out[0][:] = -1
    assert heads[0][0, 0] == 0
