"""Motion metrics of the gesture literature (beats, Fréchet, histograms, jerk, amplitude,
diversity, every-pairing CCA baseline) against hand computations, scipy and brute force."""

import itertools

import numpy as np
import pytest
from scipy import linalg

from hmjax.eval.cca import cca_genea, first_cca, mismatched_cca
from hmjax.eval.motion import (
    ACCELERATION_BINS,
    VELOCITY_BINS,
    amplitude_ratio,
    beat_consistency,
    beat_consistency_of,
    diversity,
    fd_pose,
    fd_velocity,
    frechet_distance,
    hellinger,
    hellinger_acceleration,
    hellinger_velocity,
    mean_jerk,
    motion_beats,
    motion_histogram,
    speech_onsets,
    velocity_windows,
)

FPS = 120.0


def _heads(rng, n=4, lo=200, hi=400):
    """Random-walk head rotations (degrees) of ragged lengths."""
    return [rng.normal(scale=0.5, size=(int(rng.integers(lo, hi)), 3)).cumsum(0) for _ in range(n)]


def _steps_speech(times, n_frames, width=0.01):
    """``(T, 6)`` features whose intensity rises by a smooth unit step at each of ``times``."""
    t = np.arange(n_frames) / FPS
    speech = np.zeros((n_frames, 6))
    for s in times:
        speech[:, 1] += 1.0 / (1.0 + np.exp(-(t - s) / width))
    return speech


# ---- beats -------------------------------------------------------------------------------


def test_beat_consistency_hand_computed():
    onsets = [np.array([0.5, 1.0, 2.0]), np.array([0.3])]
    beats = [np.array([0.6, 1.9]), np.array([1.0, 0.2])]
    sigma = 0.3
    g = lambda d: np.exp(-(d**2) / (2 * sigma**2))
    first = (g(0.1) + g(0.4) + g(0.1)) / 3  # nearest beats 0.6, 0.6, 1.9
    second = g(0.1)  # nearest beat 0.2
    assert beat_consistency(onsets, beats, sigma) == pytest.approx((first + second) / 2)
    weighted = beat_consistency(onsets, beats, sigma, weights=[3.0, 1.0])
    assert weighted == pytest.approx((3 * first + second) / 4)
    # Averaged over onsets: adding far beats changes nothing, adding far onsets lowers it.
    more_beats = [np.append(beats[0], 9.0), beats[1]]
    assert beat_consistency(onsets, more_beats, sigma) == pytest.approx((first + second) / 2)
    more_onsets = [np.append(onsets[0], 9.0), onsets[1]]
    assert beat_consistency(more_onsets, beats, sigma) < (first + second) / 2


def test_beat_consistency_aligned_far_and_empty(rng):
    onsets = [np.sort(rng.uniform(0, 5, size=8)) for _ in range(3)]
    assert beat_consistency(onsets, onsets) == pytest.approx(1.0)
    assert beat_consistency(onsets, [o + 100.0 for o in onsets]) < 1e-12
    # No motion beat: 0 (as EMAGE); no onset: the utterance is skipped; none left: NaN.
    assert beat_consistency([onsets[0]], [np.zeros(0)]) == 0.0
    mixed = beat_consistency([onsets[0], np.zeros(0)], [onsets[0], onsets[1]])
    assert mixed == pytest.approx(1.0)
    assert np.isnan(beat_consistency([np.zeros(0)], [onsets[0]]))
    with pytest.raises(ValueError):
        beat_consistency(onsets, onsets[:2])


def test_motion_beats_sinusoid_speed_minima():
    f, n = 0.7, 600
    t = np.arange(n) / FPS
    s = np.sin(2 * np.pi * f * t)
    head = np.column_stack([10 * s + 3.0, -5 * s, np.full(n, 2.0)])
    beats = motion_beats(head, FPS)
    # Speed ~ |cos(2 pi f t)|: minima at (2k + 1) / (4 f), inside the sequence.
    expected = (2 * np.arange(10) + 1) / (4 * f)
    expected = expected[(expected > 1 / FPS) & (expected < (n - 2) / FPS)]
    assert len(beats) == len(expected)
    np.testing.assert_allclose(beats, expected, atol=1 / FPS)
    assert motion_beats(np.full((200, 3), 4.0), FPS).size == 0


def test_speech_onsets_at_intensity_steps():
    times = np.array([0.8, 2.0, 3.3, 4.1])
    speech = _steps_speech(times, 600)
    onsets = speech_onsets(speech, FPS)
    assert len(onsets) == len(times)
    np.testing.assert_allclose(onsets, times, atol=3 / FPS)
    # Normalisation of the features does not move the onsets.
    rescaled = speech * 7.0 - 3.0
    np.testing.assert_array_equal(speech_onsets(rescaled, FPS), onsets)
    assert speech_onsets(np.zeros((300, 6)), FPS).size == 0


def test_beat_consistency_of_aligned_beats_beat_shifted_ones():
    # Head nods whose stops fall at the speech onsets score higher than shifted nods.
    times = np.arange(0.5, 5.0, 0.6)
    n = 600
    speech = _steps_speech(times, n)
    t = np.arange(n) / FPS
    period = 0.6
    aligned = np.zeros((n, 3))
    aligned[:, 0] = 5 * np.cos(2 * np.pi * (t - 0.5) / (2 * period))  # speed 0 at the onsets
    shifted = np.zeros((n, 3))
    shifted[:, 0] = 5 * np.sin(2 * np.pi * (t - 0.5) / (2 * period))  # speed max there
    good = beat_consistency_of([speech], [aligned], FPS, sigma=0.1)
    bad = beat_consistency_of([speech], [shifted], FPS, sigma=0.1)
    assert good > 0.8
    assert bad < good - 0.3


# ---- Fréchet distances ---------------------------------------------------------------------


def _spd(rng, d):
    a = rng.normal(size=(d, d))
    return a @ a.T + 0.1 * np.eye(d)


def test_frechet_distance_closed_forms(rng):
    m, c = rng.normal(size=4), _spd(rng, 4)
    assert frechet_distance(m, c, m, c) == pytest.approx(0.0, abs=1e-9)
    # 1-d: (m1 - m2)^2 + (s1 - s2)^2.
    assert frechet_distance(1.5, 4.0, -0.5, 9.0) == pytest.approx(2.0**2 + (2.0 - 3.0) ** 2)
    for _ in range(3):
        m1, m2 = rng.normal(size=5), rng.normal(size=5)
        c1, c2 = _spd(rng, 5), _spd(rng, 5)
        root = linalg.sqrtm(c1 @ c2).real
        expected = np.sum((m1 - m2) ** 2) + np.trace(c1 + c2 - 2 * root)
        assert frechet_distance(m1, c1, m2, c2) == pytest.approx(expected, rel=1e-8)
    # Singular covariances stay finite and real.
    v = rng.normal(size=(3, 1))
    assert np.isfinite(frechet_distance(np.zeros(3), v @ v.T, np.zeros(3), np.zeros((3, 3))))


def test_fd_pose_and_velocity(rng):
    xs = _heads(rng)
    assert fd_pose(xs, xs) == pytest.approx(0.0, abs=1e-8)
    shifted = [x + np.array([3.0, 0.0, -4.0]) for x in xs]
    assert fd_pose(xs, shifted) == pytest.approx(25.0, rel=1e-6)  # ||m1 - m2||^2, same cov
    assert fd_velocity(xs, xs) == pytest.approx(0.0, abs=1e-6)
    assert fd_velocity(xs, shifted) == pytest.approx(0.0, abs=1e-6)  # velocity ignores offsets
    assert fd_velocity(xs, [2 * x for x in xs]) > 1.0
    assert np.isnan(fd_velocity(xs, [xs[0][:10]]))  # no window on one side


def test_velocity_windows_layout(rng):
    x = rng.normal(size=(121, 3)).cumsum(0)
    w = velocity_windows([x, x[:40]], FPS, window_s=0.5, stride_s=0.25, rate=30.0)
    v = np.diff(x[::4], axis=0) * 30.0  # 30 velocity frames at 30 fps
    starts = list(range(0, 30 - 15 + 1, 8))  # window 15, stride round(7.5) = 8
    assert w.shape == (len(starts), 45)  # x[:40] has 9 < 15 velocity frames: none
    for row, o in zip(w, starts, strict=True):
        np.testing.assert_allclose(row, v[o : o + 15].ravel())
    # Subsampled velocity is the block average of the full-rate one.
    full = np.diff(x, axis=0) * FPS
    np.testing.assert_allclose(v, full[:120].reshape(30, 4, 3).mean(axis=1))
    assert velocity_windows([x[:5]]).shape == (0, 45)
    with pytest.raises(ValueError, match="integer"):
        velocity_windows([x], FPS, rate=50.0)


# ---- histograms and jerk ---------------------------------------------------------------------


def test_hellinger_known_cases(rng):
    p = rng.uniform(size=10)
    assert hellinger(p, 3 * p) == pytest.approx(0.0, abs=1e-12)
    assert hellinger([1, 0, 0], [0, 2, 5]) == pytest.approx(1.0)
    # p = (1/2, 1/2), q = (1/4, 3/4): sqrt(1 - sqrt(1/8) - sqrt(3/8)).
    expected = np.sqrt(1 - np.sqrt(1 / 8) - np.sqrt(3 / 8))
    assert hellinger([1, 1], [1, 3]) == pytest.approx(expected)
    assert np.isnan(hellinger([0, 0], [1, 1]))
    with pytest.raises(ValueError):
        hellinger([1, 2], [1, 2, 3])


def test_motion_histogram_counts_and_overflow():
    # Pitch moves 1, 1, 1, 10 deg per frame: speeds 120, 120, 120, 1200 deg/s.
    x = np.zeros((5, 3))
    x[:, 0] = [0, 1, 2, 3, 13]
    h = motion_histogram([x], "velocity")
    assert h.shape == (len(VELOCITY_BINS) - 1,)
    assert h.sum() == pytest.approx(1.0)
    assert h[np.searchsorted(VELOCITY_BINS, 120.0, side="right") - 1] == pytest.approx(0.75)
    assert h[-1] == pytest.approx(0.25)  # above 300 deg/s: last bin
    a = motion_histogram([x], "acceleration")
    assert a.shape == (len(ACCELERATION_BINS) - 1,)
    # Second differences 0, 0, 9 deg: 0, 0, 129600 deg/s^2 (last bin).
    assert a[0] == pytest.approx(2 / 3) and a[-1] == pytest.approx(1 / 3)
    with pytest.raises(ValueError):
        motion_histogram([x], "jerk")


def test_hellinger_velocity_and_acceleration(rng):
    xs = _heads(rng)
    assert hellinger_velocity(xs, xs) == pytest.approx(0.0, abs=1e-12)
    assert hellinger_acceleration(xs, xs) == pytest.approx(0.0, abs=1e-12)
    still = [np.full_like(x, 2.0) for x in xs]
    # Random walk of 0.5 deg steps per axis: speeds around 100 deg/s, inside the bins.
    assert 50.0 < np.median(np.linalg.norm(np.diff(xs[0], axis=0), axis=1) * FPS) < 200.0
    assert hellinger_velocity(still, xs) > 0.5
    assert hellinger_acceleration(still, xs) > 0.5
    # Half the amplitude: a different, overlapping speed distribution.
    assert 0.05 < hellinger_velocity(xs, [0.5 * x for x in xs]) < hellinger_velocity(still, xs)


def test_mean_jerk_polynomials():
    t = np.arange(200) / FPS
    a = np.array([2.0, -1.0, 0.5])
    cubic = t[:, None] ** 3 * a + t[:, None] ** 2 * 4.0 - 7.0
    # Third difference of a t^3 sampled at 1/fps is 6 a / fps^3, exactly.
    assert mean_jerk([cubic, cubic[:50]], FPS) == pytest.approx(6 * np.linalg.norm(a), rel=1e-6)
    linear = t[:, None] * np.array([30.0, 5.0, -2.0]) + 1.0
    assert mean_jerk([linear], FPS) == pytest.approx(0.0, abs=1e-6)
    assert np.isnan(mean_jerk([cubic[:3]], FPS))  # shorter than 4 frames: nothing


# ---- amplitude, CCA, diversity ------------------------------------------------------------


def test_amplitude_ratio(rng):
    xs = _heads(rng)
    np.testing.assert_allclose(amplitude_ratio(xs, [2 * x + 5 for x in xs]), [2, 2, 2])
    np.testing.assert_allclose(amplitude_ratio(xs, [np.ones_like(x) for x in xs]), [0, 0, 0])
    ratio = amplitude_ratio([np.column_stack([x[:, :2], np.zeros(len(x))]) for x in xs], xs)
    assert np.all(np.isfinite(ratio[:2])) and np.isnan(ratio[2])


def test_cca_genea_matches_first_cca(rng):
    xs = _heads(rng)
    mix = rng.normal(size=(3, 3))
    ys = [x @ mix + rng.normal(scale=3.0, size=x.shape) for x in xs]
    expected = first_cca(np.concatenate(ys), np.concatenate(xs))
    assert 0.3 < expected < 0.999
    assert cca_genea(ys, xs) == pytest.approx(expected, abs=1e-4)
    assert np.isnan(cca_genea([np.ones_like(x) for x in xs], xs))
    # Subsampled: the same rng draws the same frames; the estimate stays close.
    n = sum(len(x) for x in xs)
    a = cca_genea(ys, xs, max_frames=n // 2, rng=np.random.default_rng(3))
    b = cca_genea(ys, xs, max_frames=n // 2, rng=np.random.default_rng(3))
    assert a == b and a == pytest.approx(expected, abs=0.1)


def test_diversity(rng):
    x = rng.normal(size=(50, 3))
    assert diversity([np.stack([x, x, x])]) == pytest.approx(0.0)
    v = np.array([1.0, -2.0, 2.0])
    assert diversity([np.stack([x, x + v])]) == pytest.approx(3.0)
    # Three draws 0, v, 2v: pair distances |v|, 2|v|, |v| -> mean 4/3 |v|; then mean over
    # utterances.
    three = np.stack([x, x + v, x + 2 * v])
    assert diversity([three, np.stack([x, x + v])]) == pytest.approx((4.0 + 3.0) / 2)
    assert np.isnan(diversity([x[None]]))


# ---- every-pairing chance baseline -----------------------------------------------------------


def _ragged_pairs(rng, n):
    xs = [rng.normal(size=(int(rng.integers(40, 120)), 4)).cumsum(0) for _ in range(n)]
    ys = [rng.normal(size=(int(rng.integers(40, 120)), 3)).cumsum(0) for _ in range(n)]
    return xs, ys


def test_mismatched_cca_equals_brute_force(rng):
    xs, ys = _ragged_pairs(rng, 6)
    turn, glob = mismatched_cca(xs, ys, np.random.default_rng(0), max_pairs=10_000)
    values, cut_x, cut_y = [], [], []
    for i, j in itertools.permutations(range(6), 2):
        t = min(len(xs[i]), len(ys[j]))
        values.append(first_cca(xs[i][:t], ys[j][:t]))
        cut_x.append(xs[i][:t])
        cut_y.append(ys[j][:t])
    assert len(values) == 30
    assert turn == pytest.approx(np.nanmean(values), abs=1e-9)
    assert glob == pytest.approx(first_cca(np.concatenate(cut_x), np.concatenate(cut_y)))


def test_mismatched_cca_sampled_pairs(rng):
    xs, ys = _ragged_pairs(rng, 14)  # 182 ordered pairs
    full, _ = mismatched_cca(xs, ys, np.random.default_rng(0), max_pairs=10_000)
    a = mismatched_cca(xs, ys, np.random.default_rng(5), max_pairs=60)
    b = mismatched_cca(xs, ys, np.random.default_rng(5), max_pairs=60)
    assert a == b
    assert a[0] == pytest.approx(full, abs=0.06)  # ~5 standard errors of a 60-pair mean
    others = {mismatched_cca(xs, ys, np.random.default_rng(s), max_pairs=60)[0] for s in range(4)}
    assert len(others) > 1  # the sample depends on the rng
    with pytest.raises(ValueError):
        mismatched_cca(xs[:1], ys[:1], rng)
