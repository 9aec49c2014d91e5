"""Praat prosody on the 120 fps grid: F0 oracles, frame alignment, gaps, bad input, speed."""

from __future__ import annotations

import re

import numpy as np
import parselmouth
import pytest
from helpers.corpus_fixtures import SR, harmonic, vibrato

from hmjax.data.features import BadInputError, ProsodyConfig, frame_count, prosody
from hmjax.data.features.prosody import MIN_SAMPLE_RATE, check_audio, min_duration_s


def _interior(times, duration, margin=0.05):
    return (times > margin) & (times < duration - margin)


@pytest.mark.parametrize("f0", [110.0, 150.0, 220.0])
def test_f0_of_harmonic_signal_with_vibrato_within_one_percent(f0):
    duration = 1.5
    x, f0_fn = harmonic(vibrato(f0, depth=0.02, rate_hz=5.0), duration)
    out = prosody(x, SR)
    times = out["times"]
    inside = _interior(times, duration)
    rel = np.abs(out["f0_hz"][inside] / f0_fn(times[inside]) - 1.0)
    assert rel.max() < 0.01
    assert out["voiced"][inside].all()
    # The speech vector's F0 column is the same contour (Hz by default).
    np.testing.assert_allclose(out["speech"][:, 0], out["f0_hz"])
    assert out["speech"].shape == (frame_count(x.size, SR), 6)
    assert np.isfinite(out["speech"]).all()


def test_frames_are_the_120fps_grid_and_f0_glide_is_not_shifted():
    # Linear glide of 200 Hz/s: a one-frame (8.3 ms) shift would be a 1.7 Hz error.
    duration = 1.2
    x, f0_fn = harmonic(lambda t: 120.0 + 200.0 * t, duration)
    out = prosody(x, SR)
    np.testing.assert_array_equal(out["times"], np.arange(len(out["times"])) / 120.0)
    inside = _interior(out["times"], duration)
    err = out["f0_hz"][inside] - f0_fn(out["times"][inside])
    assert np.abs(err).max() < 0.2  # measured 0.02 Hz


def test_resampling_uses_each_praat_objects_own_frame_times():
    duration = 1.0
    x, _ = harmonic(lambda t: 130.0 + 80.0 * t + 10 * np.sin(2 * np.pi * 3 * t), duration)
    x *= np.linspace(0.2, 1.0, x.size)  # changing loudness, so intensity varies
    out = prosody(x, SR)
    sound = parselmouth.Sound(x, sampling_frequency=SR)
    pitch = sound.to_pitch_ac(time_step=1 / 60, pitch_floor=75.0, pitch_ceiling=500.0)
    intensity = sound.to_intensity(minimum_pitch=80.0, time_step=1 / 60)
    assert pitch.xs()[0] != intensity.xs()[0]  # the two grids do start at different times
    checked = 0
    for t, time_s in enumerate(out["times"]):
        inside_pitch = pitch.xs()[0] <= time_s <= pitch.xs()[-1]
        if inside_pitch:
            expected = pitch.get_value_at_time(time_s)  # Praat's own linear interpolation
            if np.isfinite(expected):
                assert out["f0_hz"][t] == pytest.approx(expected, rel=1e-9)
                checked += 1
        if intensity.xs()[0] <= time_s <= intensity.xs()[-1]:
            expected = intensity.get_value(time_s, parselmouth.ValueInterpolation.LINEAR)
            assert out["intensity_db"][t] == pytest.approx(expected, rel=1e-9)
    assert checked > 100


def test_unvoiced_gap_is_interpolated_linearly_edges_held_and_flagged():
    a, _ = harmonic(150.0, 0.5, seed=1)
    b, _ = harmonic(200.0, 0.5, seed=2)
    rng = np.random.default_rng(3)
    lead = rng.normal(0, 1e-4, int(0.3 * SR))
    gap = rng.normal(0, 1e-4, int(0.3 * SR))
    x = np.concatenate([lead, a, gap, b])
    out = prosody(x, SR)
    t, f0, voiced = out["times"], out["f0_hz"], out["voiced"]
    in_gap = (t > 0.85) & (t < 1.05)
    assert not voiced[in_gap].any()
    assert voiced[(t > 0.4) & (t < 0.75)].all() and voiced[(t > 1.15) & (t < 1.5)].all()
    # Linear across the gap: constant slope, between the two voiced values.
    assert np.all((f0[in_gap] > 150.0 * 0.99) & (f0[in_gap] < 200.0 * 1.01))
    np.testing.assert_allclose(np.diff(f0[in_gap], 2), 0.0, atol=1e-6)
    assert np.all(np.diff(f0[in_gap]) > 0)
    # Leading unvoiced frames hold the first voiced value; its derivatives are zero there.
    lead_frames = t < 0.25
    np.testing.assert_allclose(f0[lead_frames], f0[lead_frames][0])
    assert f0[lead_frames][0] == pytest.approx(150.0, rel=0.01)
    np.testing.assert_allclose(out["speech"][lead_frames, 2], 0.0, atol=1e-9)
    np.testing.assert_allclose(out["speech"][lead_frames, 4], 0.0, atol=1e-9)


def test_derivatives_of_a_sinusoidal_contour():
    # f(t) = 150 + 20 sin(2 pi 2 t): f' = 80 pi cos, f'' = -320 pi^2 sin.
    duration = 1.5
    x, _ = harmonic(lambda t: 150.0 + 20.0 * np.sin(4 * np.pi * t), duration)
    out = prosody(x, SR)
    t = out["times"]
    inside = _interior(t, duration, margin=0.1)
    d1 = 80 * np.pi * np.cos(4 * np.pi * t[inside])
    d2 = -320 * np.pi**2 * np.sin(4 * np.pi * t[inside])
    np.testing.assert_allclose(out["speech"][inside, 2], d1, atol=0.03 * np.abs(d1).max())
    np.testing.assert_allclose(out["speech"][inside, 4], d2, atol=0.06 * np.abs(d2).max())


def test_intensity_derivative_of_an_exponential_envelope():
    # Amplitude e^{a t} gives intensity slope 20 a / ln(10) dB/s and zero curvature.
    duration, a = 1.2, 2.0
    x, _ = harmonic(150.0, duration)
    t_samples = np.arange(x.size) / SR
    x = x * 0.05 * np.exp(a * t_samples)
    out = prosody(x, SR)
    inside = _interior(out["times"], duration, margin=0.1)
    slope = 20 * a / np.log(10)
    np.testing.assert_allclose(out["speech"][inside, 3], slope, rtol=0.03)
    assert np.abs(out["speech"][inside, 5]).max() < 0.05 * slope * 60


def test_semitones_option():
    x, _ = harmonic(vibrato(180.0, 0.05, 4.0), 1.0)
    hz = prosody(x, SR)
    st = prosody(x, SR, f0_unit="semitones", semitone_reference_hz=100.0)
    np.testing.assert_array_equal(st["f0_hz"], hz["f0_hz"])
    np.testing.assert_allclose(st["speech"][:, 0], 12 * np.log2(hz["f0_hz"] / 100.0), atol=0.01)
    np.testing.assert_array_equal(st["speech"][:, 1], hz["speech"][:, 1])


def test_num_frames_pads_by_holding_and_truncates():
    x, _ = harmonic(150.0, 0.6)
    full = prosody(x, SR)
    assert len(full["times"]) == int(np.ceil(x.size * 120 / SR))
    short = prosody(x, SR, num_frames=40)
    np.testing.assert_array_equal(short["speech"], full["speech"][:40])
    long = prosody(x, SR, num_frames=len(full["times"]) + 10)
    np.testing.assert_array_equal(long["speech"][: len(full["times"])], full["speech"])
    np.testing.assert_allclose(long["speech"][-10:, :2], np.tile(full["speech"][-1, :2], (10, 1)))
    np.testing.assert_array_equal(long["speech"][-10:, 2:], 0.0)


def test_integer_pcm_matches_float():
    x, _ = harmonic(150.0, 0.6)
    pcm = np.round(x * 32767).astype(np.int16)
    a = prosody(pcm, SR)
    b = prosody(pcm.astype(np.float64) / 32768.0, SR)
    np.testing.assert_array_equal(a["speech"], b["speech"])


def test_pitch_ceiling_is_used():
    x, _ = harmonic(300.0, 0.8)
    assert np.median(prosody(x, SR)["f0_hz"]) == pytest.approx(300.0, rel=0.01)
    # With the ceiling under the true F0, Praat cannot report 300 Hz any more.
    low = prosody(x, SR, pitch_ceiling=250.0)["f0_hz"]
    assert np.all(low < 260.0)


@pytest.mark.parametrize(
    "waveform, message",
    [
        (np.zeros(SR), "all zeros"),
        (np.zeros(0), "empty audio"),
        (np.full(SR, np.nan), "NaN"),
        (harmonic(150.0, 0.02)[0], "too short"),
    ],
)
def test_bad_waveforms_raise_clear_errors(waveform, message):
    with pytest.raises(BadInputError, match=message):
        prosody(waveform, SR)


def test_bad_options_and_shapes():
    x, _ = harmonic(150.0, 0.5)
    with pytest.raises(ValueError, match="1-D"):
        prosody(np.stack([x, x]), SR)
    with pytest.raises(TypeError):
        prosody(x, SR, no_such_option=1)
    with pytest.raises(ValueError, match="f0_unit"):
        prosody(x, SR, f0_unit="mel")


def test_no_voiced_frame_is_reported():
    noise = np.random.default_rng(0).normal(0, 0.001, SR)
    # Very strict voicing threshold: Praat finds no voiced frame in noise.
    with pytest.raises(BadInputError, match="no voiced frame"):
        prosody(noise, SR, voicing_threshold=0.99)


# ---- bad input -------------------------------------------------------------------------
# Every refusal is a BadInputError (a ValueError) that names the argument and, when given,
# the source; the documented finite results are checked as such.


@pytest.mark.parametrize(
    "sample_rate, message",
    [
        (0, "sample_rate must be a positive whole number, got 0"),
        (float("nan"), "sample_rate must be a positive whole number, got nan"),
        (-16000, "sample_rate must be a positive whole number"),
        (float("inf"), "sample_rate must be a positive whole number"),
        (16000.5, "sample_rate must be a positive whole number"),
        ("16000", "sample_rate must be a positive whole number, got '16000'"),
        (None, "sample_rate must be a positive whole number, got None"),
        (True, "sample_rate must be a positive whole number, got True"),
        (1, "sample rate 1 Hz is below the 8000 Hz"),
        (4000, "sample rate 4000 Hz is below the 8000 Hz"),
        (1e30, "audio too short for Praat"),
    ],
)
def test_bad_sample_rate_is_named(sample_rate, message):
    x, _ = harmonic(150.0, 0.5)
    with pytest.raises(BadInputError, match=re.escape(message)) as err:
        prosody(x, sample_rate, source="clip.wav")
    assert isinstance(err.value, ValueError) and str(err.value).startswith("clip.wav: ")


def test_sample_rate_limits_follow_the_pitch_ceiling():
    assert MIN_SAMPLE_RATE == 8000
    x8k, _ = harmonic(150.0, 0.5, sr=8000)
    assert np.isfinite(prosody(x8k, 8000)["speech"]).all()
    assert np.isfinite(prosody(x8k, 8000.0)["speech"]).all()  # integer-valued float
    with pytest.raises(BadInputError, match=r"below the 10000 Hz .*\(pitch ceiling 5000 Hz\)"):
        prosody(x8k, 8000, pitch_ceiling=5000.0)


@pytest.mark.parametrize(
    "fps", [0, -1, float("nan"), float("inf"), 1e6, "120", None, True], ids=repr
)
def test_bad_fps_is_named(fps):
    x, _ = harmonic(150.0, 0.5)
    with pytest.raises(BadInputError, match=r"fps must be in \(0, 1000\]"):
        prosody(x, SR, fps=fps)


@pytest.mark.parametrize(
    "num_frames, message",
    [
        (0, "num_frames must be a positive whole number"),
        (-1, "num_frames must be a positive whole number"),
        (1.5, "num_frames must be a positive whole number"),
        (float("nan"), "num_frames must be a positive whole number"),
        ("5", "num_frames must be a positive whole number"),
        (True, "num_frames must be a positive whole number"),
        (10**9, "runs more than 1 s past the audio (60 frames at 120 fps)"),
        (60 + 121, "runs more than 1 s past the audio"),
    ],
)
def test_bad_num_frames_is_named(num_frames, message):
    x, _ = harmonic(150.0, 0.5)  # 60 frames
    with pytest.raises(BadInputError, match=re.escape(message)):
        prosody(x, SR, num_frames)


def test_num_frames_may_pad_one_second_and_float_counts_are_whole():
    x, _ = harmonic(150.0, 0.5)
    assert prosody(x, SR, 60 + 120)["speech"].shape == (180, 6)
    assert prosody(x, SR, 40.0)["speech"].shape == (40, 6)


def _ragged():
    return [[0.1, 0.2], [0.3]]


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda x: np.array(["a"] * x.size), "must hold real numbers, got dtype <U1"),
        (lambda x: np.array([object()] * 10), "must hold real numbers, got dtype object"),
        (lambda x: x > 0, "must hold real numbers, got dtype bool"),
        (lambda x: x.astype(complex), "must hold real numbers, got dtype complex128"),
        (lambda x: np.float64(0.5), r"must be 1-D \(mono\), got shape \(\)"),
        (lambda x: x[:, None], r"must be 1-D \(mono\), got shape \(8000, 1\)"),
        (lambda x: np.stack([x, x], axis=1), "must be 1-D"),
        (lambda x: _ragged(), "waveform"),
        (lambda x: x * 1e30, r"samples up to 4\.\d+e\+29: not audio"),
        (lambda x: x * 1e300, "not audio"),
        (lambda x: np.r_[x, np.inf], "NaN or infinite"),
        (lambda x: np.r_[x, np.nan], "NaN or infinite"),
        (lambda x: np.zeros_like(x), "all zeros"),
        (lambda x: np.zeros(SR, dtype=np.int16), "all zeros"),
        (lambda x: np.full(SR, 128, dtype=np.uint8), "all zeros"),  # unsigned PCM midpoint
        (lambda x: x[:0], "empty audio"),
        (lambda x: x[:1], r"too short for Praat \(0\.000 s < 0\.080 s\)"),
        (lambda x: x[:800], r"too short for Praat \(0\.050 s"),
        (lambda x: np.full(x.size, 0.5), "no voiced frame"),  # DC: no periodicity
        (lambda x: x * 1e-300, "no voiced frame"),  # below Praat's silence threshold
    ],
)
def test_bad_waveforms_name_the_source(make, message):
    x, _ = harmonic(150.0, 0.5)
    with pytest.raises(BadInputError, match=message) as err:
        prosody(make(x), SR, source="clip.wav")
    assert str(err.value).startswith("clip.wav: ")


def test_finite_results_for_other_numeric_waveforms():
    x, _ = harmonic(150.0, 0.5)
    reference = prosody(x, SR)["speech"]
    np.testing.assert_allclose(prosody(list(x), SR)["speech"], reference)
    assert np.isfinite(prosody(x.astype(np.float32), SR)["speech"]).all()
    # Unsigned 8-bit PCM is centred on 128 and scaled like the float signal it encodes.
    pcm = np.clip(np.round(x * 128 + 128), 0, 255).astype(np.uint8)
    np.testing.assert_array_equal(
        prosody(pcm, SR)["speech"], prosody((pcm.astype(np.float64) - 128) / 128, SR)["speech"]
    )
    # Float samples beyond [-1, 1] (e.g. unscaled 16-bit PCM) are still audio: finite.
    assert np.isfinite(prosody(x * 32768.0, SR)["speech"]).all()


def test_check_audio_is_the_one_length_and_rate_rule():
    x, _ = harmonic(150.0, 0.5)
    out, rate = check_audio(np.round(x * 32767).astype(np.int16), 16000.0)
    assert out.dtype == np.float64 and rate == 16000 and isinstance(rate, int)
    assert min_duration_s() == pytest.approx(max(3 / 75 + 1 / 60, 6.4 / 80), abs=2e-6)
    shortest = int(np.ceil(min_duration_s() * SR))
    check_audio(x[:shortest], SR)
    with pytest.raises(BadInputError, match="too short") as err:
        check_audio(x[: shortest - 1], SR, source="a.wav")
    assert err.value.path.name == "a.wav"
    # A lower pitch floor means a longer window: the limit follows the config.
    with pytest.raises(BadInputError, match="too short"):
        check_audio(x[:shortest], SR, ProsodyConfig(pitch_floor=30.0))
    # Audio long enough for the pitch window but not the intensity one is refused too, not
    # left to Praat's intensity error.
    pitch_only = int(np.ceil((3 / 75 + 1 / 60) * SR))
    with pytest.raises(BadInputError, match="too short"):
        prosody(x[:pitch_only], SR)
    assert prosody(x[:shortest], SR)["speech"].shape[1] == 6


@pytest.mark.parametrize(
    "option", [{"time_step": 0.0}, {"time_step": float("nan")}, {"pitch_ceiling": float("inf")}]
)
def test_bad_praat_options(option):
    x, _ = harmonic(150.0, 0.5)
    with pytest.raises(ValueError):
        prosody(x, SR, **option)
