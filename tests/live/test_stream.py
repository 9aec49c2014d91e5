"""``HeadMotionStream`` from audio: chunk-size invariance, frame count, the lag bound, the
offline limit, expressiveness, bad chunks; ``hmjax speak --stream`` and
``--expressiveness``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers.optional_tools import require_tts_wheels

require_tts_wheels()

from helpers.speak_fixtures import train_female_model  # noqa: E402

import hmjax  # noqa: E402
from hmjax.cli import main as hmjax_main  # noqa: E402
from hmjax.data.features import SpeechNormaliser, frame_count  # noqa: E402
from hmjax.data.features.streaming import StreamingProsody  # noqa: E402
from hmjax.data.tts.voices import resolve_voice  # noqa: E402
from hmjax.jdbn.synthesis import neutral_pose, synthesize  # noqa: E402
from hmjax.live.agent import speak  # noqa: E402
from hmjax.live.agent.model import load_speak_model  # noqa: E402
from hmjax.live.stream import HeadMotionStream, StreamError  # noqa: E402
from hmjax.live.stream.speak import spoken_audio  # noqa: E402

TEXT = "Well, I think we should go there tomorrow, if the weather holds."


@pytest.fixture(scope="module")
def female_model(tmp_path_factory):
    return train_female_model(tmp_path_factory.mktemp("model") / "female.npz")


@pytest.fixture(scope="module")
def audio():
    pcm, rate = spoken_audio(TEXT, resolve_voice("female"))
    return pcm, rate


def _run(model, pcm, rate, chunk_s, **options):
    s = HeadMotionStream(model, **options)
    step = max(1, int(round(chunk_s * rate)))
    out = [s.push(pcm[i : i + step], rate) for i in range(0, len(pcm), step)]
    return np.concatenate([*out, s.flush()]), s


def test_output_does_not_depend_on_the_chunk_size(female_model, audio):
    pcm, rate = audio
    whole, s = _run(female_model, pcm, rate, 100.0)
    assert whole.dtype == np.float32 and whole.shape == (frame_count(len(pcm), rate), 3)
    assert s.frames_out == len(whole) and s.closed
    for chunk_s in (0.01, 1.0, 0.0237):
        np.testing.assert_allclose(
            _run(female_model, pcm, rate, chunk_s)[0], whole, rtol=1e-6, atol=1e-5
        )


def test_frames_come_out_within_the_lag(female_model, audio):
    pcm, rate = audio
    for lag_s in (0.1, 0.15, 0.3):
        s = HeadMotionStream(female_model, lag_s=lag_s)
        step = int(0.02 * rate)
        pushed = got = 0
        first = None
        for i in range(0, len(pcm), step):
            got += len(s.push(pcm[i : i + step], rate))
            pushed += len(pcm[i : i + step])
            t = pushed / rate
            assert got >= math.floor((t - lag_s) * 120), (lag_s, t, got)
            assert got <= math.ceil(t * 120)  # never ahead of the audio
            if got and first is None:
                first = t
        assert first <= lag_s + 0.02
        assert s.latency_s <= lag_s + 1e-9
        assert s.lag_frames + s.filter_delay_frames == math.floor(
            (lag_s - s.feature_lookahead_s) * 120 + 1e-9
        )


def test_a_long_lag_is_the_offline_mmse_of_the_streamed_features(female_model, audio):
    """Oracle: offline MMSE (no smoothing, no gain) of the stream's own prosody."""
    pcm, rate = audio
    out, s = _run(female_model, pcm, rate, 0.02, lag_s=60.0, smooth_hz=None, calibration=None)
    params, meta = hmjax.load(female_model)
    group = meta["voice_group"]
    norm = SpeechNormaliser.from_dict(meta["normalization"])
    prosody = StreamingProsody(
        rate, s._prosody, 120.0, f0_placeholder=float(norm.offsets[group][0])
    )
    x = pcm.astype(np.float64) / 32768.0
    raw = np.concatenate([prosody.push(x), prosody.flush()])
    expected = synthesize(params, [norm.apply(raw, group)], "mmse")[0]
    np.testing.assert_allclose(out, expected, atol=2e-4)


def test_expressiveness_scales_about_the_neutral_pose(female_model, audio):
    pcm, rate = audio
    params, _ = hmjax.load(female_model)
    neutral = neutral_pose(params)
    still, _ = _run(female_model, pcm, rate, 0.05, expressiveness=0.0)
    np.testing.assert_allclose(still, np.broadcast_to(neutral, still.shape), atol=1e-5)
    one, s = _run(female_model, pcm, rate, 0.05)
    assert not s.calibrated and np.all(s.gain == 1)  # the fixture's corpus is not at hand
    two, _ = _run(female_model, pcm, rate, 0.05, expressiveness=2.0)
    np.testing.assert_allclose(two - neutral, 2 * (one - neutral), atol=1e-4)
    gained, _ = _run(female_model, pcm, rate, 0.05, calibration=[1.0, 0.5, 3.0])
    np.testing.assert_allclose(gained - neutral, [1.0, 0.5, 3.0] * (one - neutral), atol=1e-4)
    # Changed between pushes: frames after the change use the new value.
    s = HeadMotionStream(female_model)
    first = s.push(pcm[:rate], rate)
    s.expressiveness = 0.0
    rest = np.concatenate([s.push(pcm[rate:], rate), s.flush()])
    np.testing.assert_allclose(first, one[: len(first)], atol=1e-5)
    np.testing.assert_allclose(rest, np.broadcast_to(neutral, rest.shape), atol=1e-5)


BAD_CHUNKS = [
    (np.array([0.1, np.nan, 0.2]), "NaN or infinite"),
    (np.array([0.1, np.inf]), "NaN or infinite"),
    (np.zeros(0), "empty chunk"),
    (np.zeros((10, 2)), "1-D"),
    (np.array(["a", "b"]), "real numbers"),
    (np.ones(4, complex), "real numbers"),
    (np.ones(4, bool), "real numbers"),
    (np.full(4, 1e12), "not audio"),
    ([[1.0], [1.0, 2.0]], "not an array|1-D|real numbers"),
]


@pytest.mark.parametrize("chunk, message", BAD_CHUNKS)
def test_a_bad_chunk_is_refused_and_the_stream_goes_on(female_model, audio, chunk, message):
    pcm, rate = audio
    clean, _ = _run(female_model, pcm, rate, 0.5)
    s = HeadMotionStream(female_model)
    half = len(pcm) // 2
    out = [s.push(pcm[:half], rate)]
    with pytest.raises(StreamError, match=message):
        s.push(chunk, rate)
    out += [s.push(pcm[half:], rate), s.flush()]
    np.testing.assert_allclose(np.concatenate(out), clean, rtol=1e-6, atol=1e-5)


def test_rate_changes_closed_streams_and_bad_options_are_clear(female_model, audio):
    pcm, rate = audio
    s = HeadMotionStream(female_model)
    with pytest.raises(StreamError, match="below the 8000 Hz"):
        s.push(pcm[:800], 4000)
    with pytest.raises(StreamError, match="positive whole number"):
        s.push(pcm[:800], 16000.5)
    s.push(pcm[:4000], rate)
    with pytest.raises(StreamError, match=f"changed from {rate} to 16000 Hz"):
        s.push(pcm[4000:8000], 16000)
    s.push(pcm[4000:8000], rate)  # still usable at its own rate
    s.flush()
    with pytest.raises(StreamError, match="closed"):
        s.push(pcm[:800], rate)
    with pytest.raises(StreamError, match="closed"):
        s.flush()
    with pytest.raises(StreamError, match="prosody analysis looks ahead"):
        HeadMotionStream(female_model, lag_s=0.05)
    with pytest.raises(StreamError, match="expressiveness must be in"):
        HeadMotionStream(female_model, expressiveness=-1)
    with pytest.raises(StreamError, match="expressiveness must be a number"):
        HeadMotionStream(female_model).expressiveness = "loud"
    with pytest.raises(StreamError, match="no such file"):
        HeadMotionStream(female_model.with_name("missing.npz"))
    with pytest.raises(StreamError, match="adapted to voice espeak:en-us\\+f3, not espeak:en-us"):
        HeadMotionStream(female_model, voice="male")
    # An empty stream flushes to nothing; too little audio is Praat's clear error.
    assert HeadMotionStream(female_model).flush().shape == (0, 3)
    short = HeadMotionStream(female_model)
    short.push(pcm[:100], rate)
    with pytest.raises(ValueError, match="too short"):
        short.flush()


def test_a_bare_model_with_its_normaliser(female_model, audio):
    pcm, rate = audio
    m = load_speak_model(female_model)
    norm = SpeechNormaliser.from_dict(m.metadata["normalization"])
    reference, _ = _run(female_model, pcm, rate, 0.1)
    bare, _ = _run(m.params, pcm, rate, 0.1, normaliser=norm, voice_group=m.metadata["voice_group"])
    np.testing.assert_allclose(bare, reference, atol=1e-5)
    with pytest.raises(StreamError, match="needs normaliser"):
        HeadMotionStream(m.params)


def test_cli_speak_stream_prints_every_frame_as_json_lines(female_model, tmp_path, capsys):
    args = ["speak", TEXT, "--stream", "--no-pace", "--model", str(female_model)]
    assert hmjax_main([*args, "--out", str(tmp_path)]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    frames = np.concatenate([np.asarray(line["angles"]) for line in lines])
    assert all(line["fps"] == 120 for line in lines)
    t0 = [line["t0"] for line in lines]
    sizes = np.cumsum([0] + [len(line["angles"]) for line in lines[:-1]])
    np.testing.assert_allclose(t0, sizes / 120.0, atol=1e-6)
    import soundfile as sf

    pcm, rate = sf.read(tmp_path / "speech.wav", dtype="int16")
    assert len(frames) == frame_count(len(pcm), rate)
    with np.load(tmp_path / "head.npz") as data:
        np.testing.assert_allclose(data["angles"], frames, atol=1e-3)
    expected, _ = _run(female_model, pcm, rate, 0.02)
    np.testing.assert_allclose(frames, expected, atol=1e-3)


def test_cli_refuses_bad_stream_options(female_model, capsys):
    base = ["speak", TEXT, "--stream", "--no-pace", "--model", str(female_model)]
    assert hmjax_main([*base, "--lag", "0.01"]) == 2
    assert "looks ahead" in capsys.readouterr().err
    assert hmjax_main([*base, "--model", str(female_model)]) == 2
    assert "one --model" in capsys.readouterr().err
    assert hmjax_main(["speak", TEXT]) == 2
    assert "--out is required" in capsys.readouterr().err


def test_speak_expressiveness(female_model, audio, tmp_path, monkeypatch):
    import hmjax.live.agent.api

    pcm, rate = audio  # the same speech each time (espeak's output varies from call to call)
    monkeypatch.setattr(hmjax.live.agent.api, "_spoken", lambda text, voice: (pcm / 32768.0, rate))
    params, _ = hmjax.load(female_model)
    neutral = neutral_pose(params)
    runs = {}
    for e in (0.0, 1.0, 2.5):
        r = speak(TEXT, tmp_path / str(e), models=[female_model], video=False, expressiveness=e)
        with np.load(r.motion["test-C"]) as data:
            runs[e] = data["angles"]
            assert json.loads(str(data["metadata"]))["expressiveness"] == e
    np.testing.assert_allclose(runs[0.0], np.broadcast_to(neutral, runs[0.0].shape), atol=1e-4)
    np.testing.assert_allclose(runs[2.5] - neutral, 2.5 * (runs[1.0] - neutral), atol=1e-3)
    with pytest.raises(hmjax.live.agent.SpeakError, match="expressiveness"):
        speak(TEXT, tmp_path / "bad", models=[female_model], video=False, expressiveness=11)
