"""PSOLA word alignment and silence fill: oracles on tone bursts and real TTS pairs."""

from __future__ import annotations

import numpy as np
import parselmouth
import pytest
from helpers.optional_tools import require_tts_wheels

from hmjax.data.parallel import AlignmentError, align, fill_silence, resample
from hmjax.data.parallel.forced import force_align
from hmjax.data.parallel.measure import dtw_path
from hmjax.data.parallel.psola import plan_segments
from hmjax.data.parallel.silence import zero_runs
from hmjax.data.tts import synthesize

# The default engine and the aligner are PyPI wheels (the ``tts`` extra); CI must have them.
require_tts_wheels()


SR = 16000


def bursts(spans, duration, f0s, sr=SR):
    """Harmonic tone bursts (five harmonics) over ``spans``, digital silence elsewhere."""
    t = np.arange(int(round(duration * sr))) / sr
    x = np.zeros_like(t)
    for (a, b), f0 in zip(spans, f0s, strict=True):
        inside = (t >= a) & (t < b)
        x[inside] = 0.3 * sum(np.sin(2 * np.pi * h * f0 * t[inside]) / h for h in range(1, 6))
    return x.astype(np.float32)


def edges(x, sr=SR, window_s=0.005, threshold=1e-3):
    """Times where the short-time energy crosses ``threshold`` (burst on/offsets)."""
    n = int(window_s * sr)
    on = np.convolve(x.astype(float) ** 2, np.ones(n) / n, "same") > threshold
    return np.flatnonzero(np.diff(on.astype(int))) / sr


def f0_at(x, times, sr=SR):
    pitch = parselmouth.Sound(x.astype(float), sr).to_pitch_ac(time_step=0.005)
    return np.array([pitch.get_value_at_time(t) for t in times])


def cents(a, b):
    return 1200 * np.log2(np.asarray(a) / np.asarray(b))


# Synthetic "words": w1 follows w0 with no pause, a pause precedes w2.
SRC = [("w0", 0.10, 0.40), ("w1", 0.40, 0.70), ("w2", 0.90, 1.30)]
F0S = [150.0, 170.0, 190.0]


@pytest.mark.parametrize(
    "target, duration",
    [
        # Stretch and squeeze with pauses kept.
        ([("w0", 0.05, 0.50), ("w1", 0.50, 0.65), ("w2", 1.00, 1.80)], 2.0),
        # A pause only in the target (inserted), one only in the source (removed).
        ([("w0", 0.20, 0.35), ("w1", 0.50, 1.10), ("w2", 1.10, 1.50)], 1.8),
    ],
)
def test_tone_bursts_land_on_target_boundaries(target, duration):
    x = bursts([(a, b) for _, a, b in SRC], 1.5, F0S)
    y, report = align(x, SR, SRC, target, duration)
    assert y.dtype == np.float32 and y.size == round(duration * SR)
    # Oracle independent of the report: energy edges of the output.
    expected = []
    for k, (_, a, b) in enumerate(target):
        if k == 0 or target[k - 1][2] < a:
            expected.append(a)
        if k == len(target) - 1 or target[k + 1][1] > b:
            expected.append(b)
    found = edges(y)
    assert len(found) == len(expected), (found, expected)
    assert np.abs(found - expected).max() < 0.010, (found, expected)
    # Each burst keeps its F0 (within 20 cents) and sits where its target word is.
    middles = [(a + b) / 2 for _, a, b in target]
    assert np.abs(cents(f0_at(y, middles), F0S)).max() < 20
    # The report measures the same thing.
    assert report.median_error_ms <= 10 and abs(report.f0_change_cents) < 20
    assert report.duration_s == pytest.approx(duration, abs=1 / SR)


def test_real_tts_pair_aligned_to_other_timing():
    """Fast male espeak warped onto the word timing of slow female espeak."""
    text = "I really don't know what you mean by that, to be honest."
    fast, sr, fast_words = synthesize(text, "en-us", rate=210)
    slow, sr2, slow_words = synthesize(text, "en-us+f3", rate=130)
    fast = resample(fast, sr, SR)
    slow = resample(slow, sr2, SR)
    y, report = align(fast, SR, fast_words, slow_words, slow.size / SR)
    assert y.size == slow.size
    assert report.median_error_ms <= 10, report
    assert report.p90_error_ms <= 25, report
    assert report.f0_abs_change_cents <= 20, report
    assert report.max_ratio > 1.2  # it really was stretched
    # Independent oracle: pocketsphinx on the output agrees with the target timing.
    aligned = force_align(y, SR, text)
    reference = force_align(slow, SR, text)
    ours = np.array([(s, e) for _, s, e in aligned]).ravel()
    theirs = np.array([(s, e) for _, s, e in reference]).ravel()
    assert np.median(np.abs(ours - theirs)) < 0.03
    # ... and the male F0 is kept, not the female target's.
    f0 = parselmouth.Sound(y.astype(float), SR).to_pitch_ac().selected_array["frequency"]
    f0_src = parselmouth.Sound(fast.astype(float), SR).to_pitch_ac().selected_array["frequency"]
    assert abs(cents(np.median(f0[f0 > 0]), np.median(f0_src[f0_src > 0]))) < 20


def test_report_catches_a_wrong_warp():
    """The DTW measurement is not a restatement of the plan: a bad output is flagged."""
    from hmjax.data.parallel.measure import measure_boundaries

    x = bursts([(a, b) for _, a, b in SRC], 1.5, F0S)
    shifted = np.concatenate([np.zeros(int(0.05 * SR), np.float32), x])[: x.size]
    times = np.array([0.1, 0.4, 0.7, 0.9, 1.3])
    sides = ["start", "start", "end", "start", "end"]
    found = measure_boundaries(x, shifted, SR, times, sides)
    np.testing.assert_allclose(found, times + 0.05, atol=0.006)


def test_dtw_path_is_optimal_on_small_grid():
    rng = np.random.default_rng(0)
    cost = rng.random((5, 6))
    path = dtw_path(cost)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (4, 5)
    assert (np.diff(path, axis=0) >= 0).all() and (np.abs(np.diff(path, axis=0)).sum(1) >= 1).all()

    def brute(i, j):  # minimal cost from (0,0) to (i,j) by recursion
        if i == 0 and j == 0:
            return cost[0, 0]
        best = min(
            brute(i - 1, j - 1) if i and j else np.inf,
            brute(i - 1, j) if i else np.inf,
            brute(i, j - 1) if j else np.inf,
        )
        return cost[i, j] + best

    assert cost[path[:, 0], path[:, 1]].sum() == pytest.approx(brute(4, 5))


def test_mismatched_transcripts_are_grouped_not_lost():
    # Synthetic "forty two" vs natural "42": warped as one interval.
    src = [("it", 0.1, 0.3), ("forty", 0.3, 0.6), ("two", 0.6, 0.9), ("ok", 1.0, 1.3)]
    tgt = [("it", 0.2, 0.4), ("42", 0.4, 1.2), ("ok", 1.3, 1.6)]
    segments, unmatched = plan_segments(src, tgt, 1.4, 1.7)
    words = [s for s in segments if s.kind == "word"]
    assert unmatched == 2
    assert [(w.src, w.tgt) for w in words] == [
        ((0.1, 0.3), (0.2, 0.4)),
        ((0.3, 0.9), (0.4, 1.2)),
        ((1.0, 1.3), (1.3, 1.6)),
    ]
    assert [s.kind for s in segments] == ["pause", "word", "word", "pause", "word", "pause"]
    # The segments tile both timelines with no gap or overlap.
    for a, b in zip(segments, segments[1:], strict=False):
        assert a.src[1] == pytest.approx(b.src[0]) and a.tgt[1] == pytest.approx(b.tgt[0])
    assert segments[0].src[0] == 0 and segments[-1].src[1] == 1.4 and segments[-1].tgt[1] == 1.7


@pytest.mark.parametrize(
    "words, message",
    [
        ([("a", 0.5, 0.2)], "bad times"),
        ([("a", 0.1, 0.5), ("b", 0.3, 0.6)], "not in order"),
        ([("a", 0.1, 9.0)], "outside the audio"),
        ([], "no words"),
        ([("a", 0.1)], "expected"),
    ],
)
def test_bad_word_times_are_clear_errors(words, message):
    x = bursts([(0.1, 0.5)], 1.0, [150.0])
    with pytest.raises(AlignmentError, match=message):
        align(x, SR, words, [("a", 0.2, 0.6)], 1.0)


def test_bad_waveform_and_duration():
    with pytest.raises(AlignmentError, match="NaN"):
        align(np.full(1000, np.nan, np.float32), SR, [("a", 0, 0.05)], [("a", 0, 0.05)], 0.1)
    with pytest.raises(AlignmentError, match="target duration must be positive"):
        align(np.ones(1000, np.float32), SR, [("a", 0, 0.05)], [("a", 0, 0.05)], 0.0)


# --- silence fill ---------------------------------------------------------------------


def room_noise(seconds, sr=SR, seed=3):
    """Low-passed noise at about -50 dBFS: the quiet frames of a 'natural recording'."""
    rng = np.random.default_rng(seed)
    white = rng.standard_normal(int(seconds * sr))
    from scipy.signal import butter, lfilter

    b, a = butter(2, 1000 / (sr / 2))
    noise = lfilter(b, a, white)
    return (noise / np.sqrt((noise**2).mean()) * 10 ** (-50 / 20)).astype(np.float32)


def voiced_frames(x, sr=SR):
    pitch = parselmouth.Sound(x.astype(float), sr).to_pitch_ac(time_step=0.01)
    return pitch.xs(), pitch.selected_array["frequency"] > 0


def test_fill_silence_removes_zero_runs_without_voicing():
    text = "Hello there, how are you today?"
    tts, sr, _ = synthesize(text)
    tts = resample(tts, sr, SR)
    tts[int(0.5 * SR) : int(0.6 * SR)] = 0.0  # a PSOLA-like digital gap inside speech
    runs = zero_runs(tts, SR)
    assert len(runs) >= 2
    reference = np.concatenate([room_noise(0.5), 0.2 * bursts([(0, 1.0)], 1.0, [120.0])])
    out = fill_silence(tts, SR, reference)
    assert out.shape == tts.shape and out.dtype == np.float32
    assert zero_runs(out, SR) == []
    # Speech outside the runs is untouched.
    outside = np.ones(tts.size, bool)
    for a, b in runs:
        outside[a:b] = False
    np.testing.assert_array_equal(out[outside], tts[outside])
    # No voiced frame appears inside a filled run.
    times, before = voiced_frames(tts)
    _, after = voiced_frames(out)
    in_runs = np.zeros(times.size, bool)
    for a, b in runs:
        in_runs |= (times > a / SR + 0.02) & (times < b / SR - 0.02)
    assert not after[in_runs].any()
    assert after.sum() <= before.sum() + 1
    # The fill has the level and spectral tilt of the reference's quiet frames.
    a, b = max(runs, key=lambda r: r[1] - r[0])
    filled = out[a + 200 : b - 200].astype(float)
    level = 20 * np.log10(np.sqrt((filled**2).mean()))
    assert -56 < level < -44
    spectrum = np.abs(np.fft.rfft(filled)) ** 2
    freqs = np.fft.rfftfreq(filled.size, 1 / SR)
    assert spectrum[freqs < 1000].mean() > 10 * spectrum[freqs > 3000].mean()


def test_fill_silence_without_reference_and_with_other_rate():
    x = np.zeros(SR, np.float32)
    x[4000:8000] = bursts([(0, 0.25)], 0.25, [200.0])
    out = fill_silence(x, SR)
    assert zero_runs(out, SR) == []
    level = 20 * np.log10(np.sqrt((out[:3000].astype(float) ** 2).mean()))
    assert -63 < level < -57  # the documented -60 dBFS default
    out44 = fill_silence(x, SR, (resample(room_noise(1.0), SR, 44100), 44100))
    assert zero_runs(out44, SR) == []
    with pytest.raises(ValueError, match="no non-silent frames"):
        fill_silence(x, SR, np.zeros(SR, np.float32))


def test_banded_dtw_equals_dense_when_the_band_is_everything():
    from hmjax.data.parallel.measure import dtw_path_banded

    rng = np.random.default_rng(1)
    a, b = rng.standard_normal((30, 4)), rng.standard_normal((41, 4))
    cost = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1))
    full = dtw_path_banded(a, b, np.zeros(30), np.full(30, 40))
    dense = dtw_path(cost)
    assert cost[full[:, 0], full[:, 1]].sum() == pytest.approx(cost[dense[:, 0], dense[:, 1]].sum())
    # A narrow band around the diagonal gives a path inside the band, costing no less.
    diag = np.arange(30) * 40 / 29
    narrow = dtw_path_banded(a, b, diag - 3, diag + 3)
    assert (np.abs(narrow[:, 1] - narrow[:, 0] * 40 / 29) <= 4.5).all()
    assert cost[narrow[:, 0], narrow[:, 1]].sum() >= cost[full[:, 0], full[:, 1]].sum() - 1e-9


@pytest.mark.parametrize(
    "src, tgt",
    [
        # leading synthetic pause vs a sliver of natural lead-in (pause removed)
        ([("a", 0.30, 0.50), ("b", 0.50, 0.80)], [("a", 0.01, 0.40), ("b", 0.40, 0.70)]),
        # leading natural pause vs a synthetic sliver (pause inserted)
        ([("a", 0.01, 0.50), ("b", 0.50, 0.80)], [("a", 0.40, 0.60), ("b", 0.60, 0.90)]),
        # slivers on both sides and pauses only at the end of one timeline
        ([("a", 0.005, 0.50), ("b", 0.51, 0.99)], [("a", 0.0, 0.30), ("b", 0.30, 0.60)]),
        # a zero-length corpus word joins its neighbour
        ([("a", 0.1, 0.4), ("b", 0.4, 0.6)], [("a", 0.2, 0.5), ("b", 0.5, 0.5)]),
    ],
)
def test_segments_tile_both_timelines(src, tgt):
    duration, target = 1.0, 1.1
    segments, _ = plan_segments(src, tgt, duration, target)
    assert segments[0].src[0] == 0 and segments[0].tgt[0] == 0
    assert segments[-1].src[1] == pytest.approx(duration)
    assert segments[-1].tgt[1] == pytest.approx(target)
    for a, b in zip(segments, segments[1:], strict=False):
        assert a.src[1] == pytest.approx(b.src[0]) and a.tgt[1] == pytest.approx(b.tgt[0])
    for seg in segments:
        assert seg.src[1] >= seg.src[0] and seg.tgt[1] >= seg.tgt[0]
        assert (seg.kind == "insert") == (seg.src[1] == seg.src[0])
        assert (seg.kind == "remove") == (seg.tgt[1] == seg.tgt[0])
    x = bursts([(a, b) for _, a, b in src], duration, [150.0 + 20 * k for k in range(len(src))])
    y, report = align(x, SR, src, tgt, target)
    assert y.size == round(target * SR)
