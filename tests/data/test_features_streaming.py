"""StreamingProsody: chunk invariance, look-ahead bound, the F0 bridge and derivatives
against hand-built oracles, agreement with the offline recipe, bounded memory, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.optional_tools import require_tts_wheels

from hmjax._util.errors import BadInputError
from hmjax.data.features.prosody import ProsodyConfig, frame_count, prosody
from hmjax.data.features.streaming import StreamingProsody
from hmjax.data.parallel.silence import fill_silence

SR = 16000
DT = 1.0 / 60.0


def _stream(x, sr, chunks, **options):
    """Push ``x`` in the given chunk sizes (cycled), checking the look-ahead bound."""
    sp = StreamingProsody(sr, **options)
    out, pos, i = [], 0, 0
    while pos < x.size:
        n = int(chunks[i % len(chunks)])
        out.append(sp.push(x[pos : pos + n]))
        pos, i = pos + n, i + 1
        due = min(
            frame_count(sp.samples_in, sr),
            math.floor((sp.samples_in / sr - sp.lookahead_s) * 120.0) + 1,
        )
        assert sp.frames_out >= due
        assert sp.frames_out == sum(len(o) for o in out)
    out.append(sp.flush())
    return np.concatenate(out)


def _tone(f0_hz, duration_s, sr=SR, amp=0.3):
    t = np.arange(int(duration_s * sr)) / sr
    return amp * sum(np.sin(2 * np.pi * h * f0_hz * t) / h for h in range(1, 6))


@pytest.fixture(scope="module")
def sentence():
    require_tts_wheels()
    from hmjax.data.tts import synthesize

    x, sr, _ = synthesize("Well, I think we should go there tomorrow.", "en-us+f3")
    return np.asarray(x, np.float64), sr


def test_chunk_invariance(sentence):
    x, sr = sentence
    whole = _stream(x, sr, [x.size])
    assert whole.shape == (frame_count(x.size, sr), 6)
    assert np.isfinite(whole).all()
    np.testing.assert_array_equal(_stream(x, sr, [int(0.01 * sr)]), whole)
    rng = np.random.default_rng(0)
    sizes = list(rng.integers(1, 4000, size=200)) + [1] * 3000 + list(rng.integers(1, 900, 500))
    np.testing.assert_array_equal(_stream(x, sr, sizes), whole)


def test_lookahead_is_tight():
    """One-sample pushes: the latest-released frame comes within 1 ms of the bound."""
    x = _tone(150.0, 0.6)
    sp = StreamingProsody(SR, f0_gap_frames=2)
    delay = []
    for i in range(x.size):
        first = sp.frames_out
        sp.push(x[i : i + 1])
        delay += [sp.samples_in / SR - t / 120.0 for t in range(first, sp.frames_out)]
    assert max(delay) <= sp.lookahead_s
    assert max(delay) > sp.lookahead_s - 0.001
    # Each gap frame adds one hop; ~0.09 s without.
    assert math.isclose(StreamingProsody(SR, f0_gap_frames=5).lookahead_s - sp.lookahead_s, 3 * DT)


class _Scripted(StreamingProsody):
    """Praat replaced by scripted raw F0 (NaN: unvoiced) and intensity per frame index."""

    raw: np.ndarray
    level: np.ndarray

    def _pitch_frame(self, j, hi):
        return float(self.raw[j])

    def _intensity_frame(self, j):
        return float(self.level[j])


def _scripted(raw, gap, placeholder=None, seconds=1.0):
    sp = _Scripted(SR, f0_gap_frames=gap, f0_placeholder=placeholder)
    sp.raw = np.asarray(raw, np.float64)
    sp.level = 60 + 5 * np.sin(np.arange(sp.raw.size) * 0.7)
    x = 0.1 * np.random.default_rng(1).standard_normal(int(seconds * SR))
    rows = [sp.push(x[i : i + 300]) for i in range(0, x.size, 300)]
    return np.concatenate([*rows, sp.flush()]), sp


def _oracle(values, tau0, n_out):
    """Offline semantics: np.gradient on the Praat grid, np.interp onto t / 120."""
    times = np.arange(n_out) / 120.0
    tau = tau0 + DT * np.arange(values.size)
    d1 = np.gradient(values, DT)
    d2 = np.gradient(d1, DT)
    return np.stack(
        [
            np.interp(times, tau, values),
            np.interp(times, tau, d1, left=0.0, right=0.0),
            np.interp(times, tau, d2, left=0.0, right=0.0),
        ],
        axis=1,
    )


def test_derivatives_and_long_reach_bridge_match_offline():
    nan = math.nan
    raw = np.full(100, 120.0) + np.arange(100)
    raw[[0, 1, 2, 10, 11, 12, 13, 14, 30, 31]] = nan
    out, sp = _scripted(raw, gap=8)
    n = sp._f0.total  # Praat frames that fit the audio
    voiced = ~np.isnan(raw[:n])
    tau = sp.tau0_p + DT * np.arange(n)
    expected = np.interp(tau, tau[voiced], raw[:n][voiced])  # offline gap fill
    np.testing.assert_allclose(out[:, [0, 2, 4]], _oracle(expected, sp.tau0_p, len(out)), atol=1e-7)
    level = sp.level[: sp._int.total]
    np.testing.assert_allclose(out[:, [1, 3, 5]], _oracle(level, sp.tau0_i, len(out)), atol=1e-7)


def test_short_reach_bridge_holds_then_ramps():
    nan = math.nan
    raw = np.full(100, 100.0)
    raw[:4] = nan  # leading gap longer than the reach: placeholder, then ramp
    raw[10:15] = nan  # 5-frame gap between 100 and 130
    raw[15:] = 130.0
    out, sp = _scripted(raw, gap=2, placeholder=90.0)
    n = sp._f0.total
    f = raw[:n].copy()
    f[0] = f[1] = 90.0  # frame 2 sees frame 4: ramp from (1, 90) to (4, 100)
    f[2], f[3] = 90 + 10 / 3, 90 + 20 / 3
    f[10:13] = 100.0  # held while frame 15 is out of reach
    f[13], f[14] = 110.0, 120.0  # ramp from (12, 100) to (15, 130)
    np.testing.assert_allclose(out[:, [0, 2, 4]], _oracle(f, sp.tau0_p, len(out)), atol=1e-7)
    held, _ = _scripted(raw, gap=0, placeholder=90.0)
    g = raw[:n].copy()
    g[:4], g[10:15] = 90.0, 100.0
    np.testing.assert_allclose(held[:, 0], _oracle(g, sp.tau0_p, len(out))[:, 0], atol=1e-9)


def test_harmonic_tone_gives_its_f0():
    x = np.concatenate([np.zeros(int(0.2 * SR)), _tone(150.0, 1.0), np.zeros(int(0.2 * SR))])
    on = _stream(x, SR, [320])
    off = prosody(fill_silence(x, SR, seed=0), SR)["speech"]
    inner = slice(int(0.3 * 120), int(1.1 * 120))
    np.testing.assert_allclose(on[inner, 0], 150.0, atol=0.2)
    np.testing.assert_allclose(off[inner, 0], 150.0, atol=0.2)
    # A steady tone: intensity agrees with offline to 0.05 dB whatever the grid offset.
    np.testing.assert_allclose(on[inner, 1], off[inner, 1], atol=0.05)
    semis = _stream(x, SR, [320], config=ProsodyConfig(f0_unit="semitones"))
    np.testing.assert_allclose(semis[inner, 0], 12 * np.log2(1.5), atol=0.01)


def _aligned(x, tau0):
    """x trimmed so offline Praat's first intensity frame is at ``tau0`` (the stream's)."""
    import parselmouth

    for n in range(x.size, x.size - 600, -1):
        sound = parselmouth.Sound(x[:n], sampling_frequency=SR)
        if abs(sound.to_intensity(minimum_pitch=80.0, time_step=DT).xs()[0] - tau0) < 0.5 / SR:
            return x[:n]
    raise AssertionError("no aligned length")


def test_agrees_with_offline_on_speech(sentence):
    x, sr = sentence
    from scipy.signal import resample_poly

    x = resample_poly(x, 320, 441)  # 22.05 -> 16 kHz so the grid alignment below is exact
    edge = 24
    # Intensity where both grids coincide: speech frames agree to 0.1 dB.
    xi = _aligned(x, StreamingProsody(SR).tau0_i)
    on, off = _stream(xi, SR, [320]), prosody(fill_silence(xi, SR, seed=0), SR)["speech"]
    loud = (off[:, 1] > 50)[edge:-edge]
    diff = np.abs(on[edge:-edge, 1] - off[edge:-edge, 1])[loud]
    assert np.median(diff) < 0.02 and np.max(diff) < 0.1  # measured: 0.009, <0.1
    # F0 and everything else on the unaligned grid: close, by measurement (see report).
    on, off = _stream(x, SR, [320]), prosody(fill_silence(x, SR, seed=0), SR)["speech"]
    a, b = on[edge:-edge], off[edge:-edge]
    corr = [np.corrcoef(a[:, f], b[:, f])[0, 1] for f in range(6)]
    # measured here: F0 0.99, intensity and its derivatives >= 0.998 (F0 slopes differ
    # most: gap bridging and voicing)
    assert corr[0] > 0.9 and min(corr[1], corr[3], corr[5]) > 0.99


def test_bounded_buffers_over_a_long_stream():
    rng = np.random.default_rng(0)
    piece = np.concatenate([_tone(140.0, 0.7), np.zeros(int(0.3 * SR))])
    sp = StreamingProsody(SR)
    sizes = []
    for _ in range(120):  # 120 s in 20 ms chunks
        for i in range(0, piece.size, 320):
            sp.push(piece[i : i + 320] + 1e-3 * rng.standard_normal(min(320, piece.size - i)))
            sizes.append(
                (
                    sp._buf.size,
                    len(sp._raw),
                    len(sp._f0.values),
                    len(sp._int.values),
                    len(sp._noise),
                )
            )
    sizes = np.asarray(sizes)
    assert sizes[:, 0].max() < 0.35 * SR
    assert sizes[:, 1:4].max() <= 12 and sizes[:, 4].max() <= 4
    assert sp.frames_out >= 120 * 120 - 120 * sp.lookahead_s - 1


def test_errors_and_silence():
    sp = StreamingProsody(SR)
    sp.push(np.zeros(100))
    with pytest.raises(BadInputError, match="too short"):
        sp.flush()
    with pytest.raises(RuntimeError):
        sp.flush()
    with pytest.raises(RuntimeError):
        sp.push(np.zeros(10))
    with pytest.raises(ValueError):
        StreamingProsody(SR).push(np.zeros((2, 2)))
    # No voiced frame at all: the placeholder F0, zero F0 derivatives.
    out = _stream(np.zeros(SR), SR, [777], f0_placeholder=123.0)
    assert out.shape == (120, 6)
    np.testing.assert_array_equal(out[:, [0, 2, 4]], np.tile([123.0, 0.0, 0.0], (120, 1)))
    assert np.isfinite(out).all() and (out[:, 1] > 20).all()  # noise-filled, not -300 dB
