"""``hmjax speak``: outputs against a recomputed pipeline, the cached default model, bad input."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from tts_wheels import require_tts_wheels

require_tts_wheels()

import hmjax  # noqa: E402
from hmjax.cli import main as hmjax_main  # noqa: E402
from hmjax.features import (  # noqa: E402
    FeatureConfig,
    fit_speaker_normaliser,
    fit_synthetic_normaliser,
    frame_count,
    prosody,
    read_wav,
)
from hmjax.modelcache import MODEL_KIND, speak_metadata  # noqa: E402
from hmjax.parallel.silence import fill_silence  # noqa: E402
from hmjax.render import RenderError, read_bvh  # noqa: E402
from hmjax.speaking import SpeakError, speak  # noqa: E402
from hmjax.tts import synthesize as tts  # noqa: E402
from hmjax.tts.voices import resolve_voice  # noqa: E402

FFPROBE = shutil.which("ffprobe")
TEXT = "Well, I think we should go there tomorrow."
TRAINING = [
    "Hello there, how are you doing today?",
    "I really do not know what you mean by that.",
    "She sold the old house near the river last summer.",
    "Could you please tell me where the station is?",
]


def _features(text: str | Path, voice=None):
    """Prosody of a sentence spoken by ``voice``, or of a wav file, as speak measures it."""
    if isinstance(text, Path):
        waveform, sr = read_wav(text)
    else:
        waveform, sr, _ = tts(text, voice.name, voice.backend)
    filled = fill_silence(waveform, sr, seed=0)
    return prosody(filled, sr, None, 120.0, **FeatureConfig().prosody_options())["speech"]


@pytest.fixture(scope="module")
def female_model(tmp_path_factory) -> Path:
    """A small speak model of espeak:en-us+f3 trained on a few TTS sentences (not SIMULATED
    corpus data: a pipeline fixture), head motion a smoothed function of the prosody."""
    from scipy.ndimage import uniform_filter1d

    voice = resolve_voice("female")
    raw = [_features(t, voice) for t in TRAINING]
    natural = fit_speaker_normaliser(raw, ["spk"] * len(raw))
    synthetic = fit_synthetic_normaliser(raw, [voice.folder] * len(raw), natural, raw, ["spk"] * 4)
    speech = [synthetic.apply(x, voice.folder) for x in raw]
    head = [
        uniform_filter1d(np.stack([6 * x[:, 1], 4 * x[:, 0], 2 * x[:, 2]], 1), 24, 0)
        for x in speech
    ]
    import jax

    params = hmjax.init_lbg(jax.random.key(0), speech, head, num_states=4)
    params, _ = hmjax.fit(params, speech, head, 2)
    meta = speak_metadata(voice, "test-C", synthetic, FeatureConfig(), {"corpus": "test"})
    return hmjax.save(tmp_path_factory.mktemp("model") / "female.npz", params, meta)


def test_speak_writes_what_the_pipeline_computes(tmp_path, female_model):
    result = speak(TEXT, tmp_path / "out", models=[female_model], size=96)
    assert result.voice == "espeak:en-us+f3"
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["head.bvh", "head.npz", "speech.wav", "video.mp4"]
    waveform, sr = sf.read(result.wav)
    with np.load(result.motion["test-C"], allow_pickle=False) as data:
        angles, fps = data["angles"], float(data["fps"])
        meta = json.loads(str(data["metadata"]))
    assert fps == 120.0 and meta["text"] == TEXT and meta["condition"] == "test-C"
    assert meta["smooth_hz"] == 4.0
    assert angles.shape == (frame_count(len(waveform), sr), 3)
    # Oracle: the same steps by hand on the written speech (silence fill, prosody, the
    # model's voice statistics); speak analyses exactly the audio it writes.
    params, model_meta = hmjax.load(female_model)
    from hmjax.features import SpeechNormaliser

    norm = SpeechNormaliser.from_dict(model_meta["normalization"])
    z = norm.apply(_features(result.wav), "espeak-en-us+f3")
    expected = hmjax.synthesize(params, [z], smooth_hz=4.0)[0]
    np.testing.assert_allclose(angles, expected, atol=1e-3)
    assert np.ptp(angles, axis=0).max() > 0.5  # the head moves
    back = read_bvh(result.bvh["test-C"]).angles
    np.testing.assert_allclose(back, angles, atol=0.01)
    if FFPROBE:
        probe = subprocess.run(
            [FFPROBE, "-v", "error", "-show_streams", "-of", "json", str(result.video["test-C"])],
            check=True,
            capture_output=True,
            text=True,
        )
        streams = {s["codec_type"]: s for s in json.loads(probe.stdout)["streams"]}
        assert streams["video"]["codec_name"] == "h264" and streams["audio"]["codec_name"] == "aac"
        assert abs(float(streams["video"]["duration"]) - len(waveform) / sr) <= 1 / 30


def test_cli_speak_with_a_model(tmp_path, female_model, capsys):
    code = hmjax_main(
        ["speak", TEXT, "--model", str(female_model), "--out", str(tmp_path), "--no-video"]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "head.bvh" in out and "speech.wav" in out
    assert not (tmp_path / "video.mp4").exists()


@pytest.mark.parametrize(
    "text, message",
    [("", "empty sentence"), ("   ", "empty sentence"), ("... !? --", "no words")],
)
def test_text_without_words_is_refused(tmp_path, female_model, text, message):
    with pytest.raises(SpeakError, match=message):
        speak(text, tmp_path, models=[female_model])


def test_unknown_voices_are_refused_before_any_training(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("HMJAX_CACHE_DIR", str(tmp_path / "cache"))
    with pytest.raises(SpeakError, match="unknown voice 'robot'"):
        speak(TEXT, tmp_path / "a", voice="robot")
    with pytest.raises(SpeakError, match="unknown TTS backend 'klingon'"):
        speak(TEXT, tmp_path / "b", voice="klingon:tlh")
    with pytest.raises(SpeakError, match="espeak: unknown voice 'xx-nonsense'"):
        speak(TEXT, tmp_path / "c", voice="espeak:xx-nonsense")
    assert hmjax_main(["speak", TEXT, "--voice", "robot", "--out", str(tmp_path / "d")]) == 2
    assert "unknown voice 'robot'" in capsys.readouterr().err
    assert not (tmp_path / "cache").exists()  # nothing was trained


def test_wrong_model_files_are_refused(tmp_path, female_model):
    wav = tmp_path / "speech.wav"
    sf.write(wav, np.zeros(1600), 16000)
    with pytest.raises(SpeakError, match=r"speech\.wav: not an hmjax model file"):
        speak(TEXT, tmp_path / "o", models=[wav])
    params, _ = hmjax.load(female_model)
    plain = hmjax.save(tmp_path / "plain.npz", params, {"corpus": "x"})
    with pytest.raises(SpeakError, match=r"plain\.npz: an hmjax model, but not one for"):
        speak(TEXT, tmp_path / "o", models=[plain])
    motion = speak(TEXT, tmp_path / "first", models=[female_model], video=False).motion
    with pytest.raises(SpeakError, match=r"head\.npz: not an hmjax model file"):
        speak(TEXT, tmp_path / "o", models=list(motion.values()))
    with pytest.raises(SpeakError, match=r"adapted to voice espeak:en-us\+f3, not espeak:en-us"):
        speak(TEXT, tmp_path / "o", models=[female_model], voice="male")
    with pytest.raises(SpeakError, match="no such file"):
        speak(TEXT, tmp_path / "o", models=[tmp_path / "absent.npz"])


def test_missing_ffmpeg_is_a_clear_error(tmp_path, female_model, monkeypatch, capsys):
    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", str(tmp_path / "no-ffmpeg"))
    with pytest.raises(RenderError, match="no-ffmpeg"):
        speak(TEXT, tmp_path / "o", models=[female_model])
    argv = ["speak", TEXT, "--model", str(female_model), "--out", str(tmp_path / "o")]
    assert hmjax_main(argv) == 2
    assert "ffmpeg executable" in capsys.readouterr().err


def test_unwritable_output_folder_is_a_clear_error(tmp_path, female_model):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with pytest.raises(SpeakError, match=r"cannot write to the output folder .*a-file/out"):
        speak(TEXT, blocker / "out", models=[female_model])


def test_read_only_output_folder_is_a_clear_error(tmp_path, female_model):
    folder = tmp_path / "read-only"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        if os.access(folder, os.W_OK):  # root writes anyway: this check cannot happen here
            pytest.skip("running as a user who can write to a read-only folder (root)")
        with pytest.raises(SpeakError, match="cannot write to the output folder"):
            speak(TEXT, folder, models=[female_model])
    finally:
        folder.chmod(0o700)


@pytest.mark.slow
def test_default_model_is_trained_once_and_cached(tmp_path, monkeypatch):
    """No --model: a (tiny) SIMULATED corpus, the parallel corpus, M1 + MAP; then reuse."""
    monkeypatch.setenv("HMJAX_CACHE_DIR", str(tmp_path / "cache"))
    messages: list[str] = []
    first = speak(
        TEXT, tmp_path / "one", conditions=["C1", "C3-1"], minutes=0.2, size=64,
        progress=False, log=messages.append,
    )  # fmt: skip
    assert len(messages) == 1 and str(tmp_path / "cache") in messages[0]
    assert "SIMULATED" in messages[0]
    model = first.models["C3-1"]
    assert model.is_relative_to(tmp_path / "cache")
    params, meta = hmjax.load(model)
    assert meta["kind"] == MODEL_KIND and meta["condition"] == "C3-1"
    assert meta["voice"] == "espeak:en-us+f3" and meta["corpus"] == "simulated"
    assert "espeak-en-us+f3" in meta["normalization"]["offsets"]
    assert meta["training"]["map_iterations"] == 4 and not meta["training"]["map_update_covs"]
    c1, _ = hmjax.load(first.models["C1"])
    # C3-1 adapts only the speech means of C1 (M1): head Gaussians and chain are M1's.
    np.testing.assert_array_equal(params.head_means, c1.head_means)
    np.testing.assert_array_equal(params.speech_covs, c1.speech_covs)
    assert np.abs(params.speech_means - c1.speech_means).max() > 1e-3
    assert sorted(first.motion) == ["C1", "C3-1"] and list(first.video) == ["side-by-side"]
    messages.clear()
    stamp = model.stat().st_mtime_ns
    again = speak(TEXT, tmp_path / "two", minutes=0.2, video=False, log=messages.append)
    assert messages == [] and again.models == {"C3-1": model}  # C3-1 is the default
    assert model.stat().st_mtime_ns == stamp  # reused, not retrained
