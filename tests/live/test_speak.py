"""``hmjax speak``: outputs against a recomputed pipeline, the cached default model, bad input."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from helpers.bad_model_files import BAD_MODEL_FILES, bad_model_file
from helpers.optional_tools import require_tts_wheels
from helpers.reference import random_params

require_tts_wheels()

from helpers.speak_fixtures import train_female_model  # noqa: E402
from helpers.speak_fixtures import tts_features as _features  # noqa: E402

import hmjax  # noqa: E402
from hmjax.cli import main as hmjax_main  # noqa: E402
from hmjax.data.features import frame_count  # noqa: E402
from hmjax.data.tts.voices import resolve_voice  # noqa: E402
from hmjax.live.agent import MODEL_KIND, SpeakError, speak  # noqa: E402
from hmjax.live.agent import cache as speak_cache  # noqa: E402
from hmjax.live.agent import defaults as speak_defaults  # noqa: E402
from hmjax.render import RenderError, read_bvh  # noqa: E402

FFPROBE = shutil.which("ffprobe")
TEXT = "Well, I think we should go there tomorrow."


@pytest.fixture(scope="module")
def female_model(tmp_path_factory) -> Path:
    """A small speak model of espeak:en-us+f3 trained on a few TTS sentences (not SIMULATED
    corpus data: a pipeline fixture), head motion a smoothed function of the prosody."""
    return train_female_model(tmp_path_factory.mktemp("model") / "female.npz")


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
    from hmjax.data.features import SpeechNormaliser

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


@pytest.mark.parametrize("first", ["hmjax", "hmjax.live.agent.api"])
def test_hmjax_speak_is_the_function_whichever_import_came_first(first):
    """``hmjax.speak`` and ``hmjax.live.agent.speak`` are one function, whichever module was
    imported first."""
    code = (
        f"import {first}\n"
        "import hmjax, hmjax.live.agent, inspect\n"
        "from hmjax import speak\n"
        "assert inspect.isfunction(speak), type(speak)\n"
        "assert speak is hmjax.speak is hmjax.live.agent.speak\n"
        "assert hmjax.live.agent.api.speak is speak\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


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
def test_default_model_is_trained_once_and_cached(tmp_path, monkeypatch, capsys):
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
    # A damaged cached model (a truncated write) is reported and trained again.
    model.write_bytes(model.read_bytes()[:1000])
    capsys.readouterr()
    third = speak(TEXT, tmp_path / "three", minutes=0.2, video=False, progress=False, log=None)
    assert capsys.readouterr().err.startswith(f"hmjax speak: cached model {model} is unreadable")
    assert third.models == {"C3-1": model} and hmjax.load(model)[1]["condition"] == "C3-1"


# --- bad input: checked before any work; no partial output set


@pytest.fixture
def tts_calls(monkeypatch) -> list:
    """Every TTS call speak makes in the test (the real engine still speaks)."""
    import hmjax.live.agent.api

    calls, real = [], hmjax.live.agent.api.synthesize

    def recording(*args, **kwargs):
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(hmjax.live.agent.api, "synthesize", recording)
    return calls


def _files(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder``, hidden ones included, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize("case", sorted(BAD_MODEL_FILES))
def test_cli_says_what_is_wrong_with_a_broken_model_in_one_line(tmp_path, case, tts_calls, capsys):
    params = hmjax.make_params(*random_params(np.random.default_rng(0), 4, 6, 3))
    path = bad_model_file(case, tmp_path, params)
    out = tmp_path / "out"
    code = hmjax_main(["speak", TEXT, "--model", str(path), "--out", str(out), "--no-video"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith(f"hmjax speak: error: --model {path}: ") and err.count("\n") == 1, err
    assert re.search(BAD_MODEL_FILES[case][1], err) and "Traceback" not in err
    assert tts_calls == [] and not out.exists()


BAD_OPTIONS = [  # (speak keyword arguments, what the error says)
    ({"size": 0}, r"size \(--size\) must be even pixels in 16\.\.4096, got 0"),
    ({"size": -2}, r"size .* got -2"),
    ({"size": 15}, r"size .* got 15"),
    ({"size": 481}, r"size .* got 481"),
    ({"size": 10**6}, r"size .* got 1000000"),
    ({"size": 480.0}, r"size \(--size\) must be a whole number, got 480\.0"),
    ({"size": "480"}, r"size \(--size\) must be a whole number, got '480'"),
    ({"size": True}, r"size \(--size\) must be a whole number, got True"),
    ({"size": math.nan}, r"size \(--size\) must be a whole number, got nan"),
    ({"video_fps": 0}, r"video_fps \(--fps\) must be in \(0, 120\] .* got 0"),
    ({"video_fps": -30.0}, r"video_fps .* got -30"),
    ({"video_fps": math.nan}, r"video_fps .* got nan"),
    ({"video_fps": math.inf}, r"video_fps .* got inf"),
    ({"video_fps": 1e6}, r"video_fps .* got 1000000"),
    ({"video_fps": "30"}, r"video_fps \(--fps\) must be a number, got '30'"),
    ({"video_fps": None}, r"video_fps \(--fps\) must be a number, got None"),
    ({"smooth_hz": -1.0}, r"smooth_hz \(--smooth-hz\) must be 0 \(none\) or in \(0, 60\) Hz"),
    ({"smooth_hz": math.nan}, r"smooth_hz .* got nan"),
    ({"smooth_hz": math.inf}, r"smooth_hz .* got inf"),
    ({"smooth_hz": 60.0}, r"smooth_hz .* got 60"),
    ({"smooth_hz": 1e9}, r"smooth_hz .* got 1000000000"),
    ({"smooth_hz": "4"}, r"smooth_hz \(--smooth-hz\) must be a number, got '4'"),
    ({"minutes": 0.0}, r"minutes \(--minutes\) must be in \(0, 1440\], got 0"),
    ({"minutes": -5.0}, r"minutes .* got -5"),
    ({"minutes": math.nan}, r"minutes .* got nan"),
    ({"minutes": 1e9}, r"minutes .* got 1000000000"),
    ({"minutes": "5"}, r"minutes \(--minutes\) must be a number, got '5'"),
    ({"text": 5}, r"text: sentence must be a string, got int"),
    ({"text": " "}, r"text: empty sentence"),
    ({"voice": 5}, r"voice must be a name, got 5"),
    ({"voice": "robot"}, r"unknown voice 'robot'"),
    ({"models": [], "conditions": "C1"}, r"conditions must be a list, got 'C1'"),
    ({"models": [], "conditions": ["C9"]}, r"unknown condition\(s\) \['C9'\]"),
    ({"conditions": ["C1"]}, r"give --model files or --condition names, not both"),
    ({"models": "model.npz"}, r"models must be a list, got 'model\.npz'"),
    ({"out_dir": 5}, r"the output folder must be a path, got 5"),
]


@pytest.mark.parametrize("options, message", BAD_OPTIONS, ids=[repr(o) for o, _ in BAD_OPTIONS])
def test_bad_options_are_refused_before_any_work(
    tmp_path, female_model, tts_calls, monkeypatch, options, message
):
    monkeypatch.setenv("HMJAX_CACHE_DIR", str(tmp_path / "cache"))
    arguments = {"text": TEXT, "out_dir": tmp_path / "out", "models": [female_model]}
    arguments.update(options)
    with pytest.raises(SpeakError, match=message):
        speak(arguments.pop("text"), arguments.pop("out_dir"), **arguments)
    assert tts_calls == [] and list(tmp_path.iterdir()) == []  # no out, no cache


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--size", "0"], "size (--size) must be even pixels"),
        (["--size", "99999"], "size (--size) must be even pixels"),
        (["--fps", "nan"], "video_fps (--fps) must be in"),
        (["--fps", "-1"], "video_fps (--fps) must be in"),
        (["--smooth-hz", "-1"], "smooth_hz (--smooth-hz) must be 0"),
        (["--smooth-hz", "inf"], "smooth_hz (--smooth-hz) must be 0"),
        (["--minutes", "0"], "minutes (--minutes) must be in"),
    ],
)
def test_cli_refuses_bad_options_before_any_work(
    tmp_path, female_model, tts_calls, capsys, flags, message
):
    out = tmp_path / "out"
    argv = ["speak", TEXT, "--model", str(female_model), "--out", str(out), *flags]
    assert hmjax_main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"hmjax speak: error: {message}") and err.count("\n") == 1
    assert tts_calls == [] and not out.exists()


def test_zero_smoothing_means_raw_output(tmp_path, female_model):
    result = speak(TEXT, tmp_path, models=[female_model], smooth_hz=0, video=False)
    with np.load(result.motion["test-C"], allow_pickle=False) as data:
        angles, meta = data["angles"], json.loads(str(data["metadata"]))
    assert meta["smooth_hz"] is None
    params, model_meta = hmjax.load(female_model)
    from hmjax.data.features import SpeechNormaliser

    z = SpeechNormaliser.from_dict(model_meta["normalization"]).apply(
        _features(result.wav), "espeak-en-us+f3"
    )
    np.testing.assert_allclose(angles, hmjax.synthesize(params, [z])[0], atol=1e-3)


def _earlier_run(out: Path, female_model) -> dict[str, bytes]:
    """An output folder holding another file and an earlier run's set; its snapshot."""
    out.mkdir()
    (out / "notes.txt").write_text("not hmjax's")
    speak("An earlier sentence, somewhat longer.", out, models=[female_model], video=False)
    return _files(out)


def _fails_after_the_first_files(monkeypatch, name, error):
    """Make ``hmjax.render.<name>`` raise ``error`` once speech and motion are written."""
    import hmjax.render

    def failing(path, *args, **kwargs):
        written = {p.name for p in Path(path).parent.iterdir()}
        assert {"speech.wav", "head.npz"} <= written  # the run is part-way
        raise error

    monkeypatch.setattr(hmjax.render, name, failing)


def test_a_failure_part_way_leaves_none_of_the_run(tmp_path, female_model, monkeypatch):
    out = tmp_path / "out"
    before = _earlier_run(out, female_model)
    _fails_after_the_first_files(monkeypatch, "write_bvh", OSError("disk full"))
    with pytest.raises(OSError, match="disk full"):
        speak(TEXT, out, models=[female_model], video=False)
    assert _files(out) == before  # the earlier set intact, nothing new, no hidden files
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


def test_cli_render_failure_leaves_none_of_the_run(tmp_path, female_model, monkeypatch, capsys):
    out = tmp_path / "out"
    before = _earlier_run(out, female_model)
    _fails_after_the_first_files(monkeypatch, "render_video", RenderError("ffmpeg failed"))
    argv = ["speak", TEXT, "--model", str(female_model), "--out", str(out), "--size", "64"]
    assert hmjax_main(argv) == 2
    assert capsys.readouterr().err == "hmjax speak: error: ffmpeg failed\n"
    assert _files(out) == before


@pytest.mark.slow
@pytest.mark.parametrize("first", ["speech.wav", "head.bvh"])
def test_sigterm_part_way_leaves_no_output(tmp_path, female_model, first):
    """A real ``hmjax speak`` process, terminated once its first file (or the BVH, while
    the video renders) exists: it exits 143 and the output folder stays empty."""
    out = tmp_path / "out"
    command = [sys.executable, "-m", "hmjax.cli", "speak", TEXT, "--model", str(female_model)]
    process = subprocess.Popen(
        [*command, "--out", str(out), "--size", "480", "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not any(p.name == first for p in out.rglob("*")):
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "no output appeared"
            time.sleep(0.005)
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 128 + signal.SIGTERM, err
    assert err.strip().endswith("hmjax speak: terminated by SIGTERM") and "Traceback" not in err
    assert list(out.iterdir()) == []


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # on purpose
def test_sigterm_swallowed_by_a_gc_callback_still_leaves_no_output(tmp_path, monkeypatch, capsys):
    """A SIGTERM whose exception Python ignores (it landed in a ``__del__`` or a gc callback,
    as JAX's are) lets the run finish; the command still undoes it and exits 143."""
    import hmjax.cli.speak as cli_speak
    from hmjax.live.agent import SpeakResult

    out = tmp_path / "out"

    class RaisesInDel:
        def __del__(self):
            # The handler, as when the signal lands in here: its raise is ignored.
            signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None)

    def finishing_speak(text, out_dir, **options):
        folder = Path(out_dir) / "female"
        folder.mkdir(parents=True)
        files = {name: folder / name for name in ("speech.wav", "C1.npz", "C1.bvh")}
        for path in files.values():
            path.write_bytes(b"x")
        RaisesInDel()  # dropped at once: __del__ runs inside this call
        return SpeakResult(
            files["speech.wav"], {"C1": files["C1.npz"]}, {"C1": files["C1.bvh"]}, {}, "v", {}
        )

    monkeypatch.setattr(cli_speak, "speak", finishing_speak)
    reported = []  # what Python would print as "Exception ignored in ..." with a traceback
    monkeypatch.setattr(sys, "unraisablehook", reported.append)
    assert hmjax_main(["speak", TEXT, "--out", str(out), "--quiet"]) == 128 + signal.SIGTERM
    assert capsys.readouterr().err.strip().endswith("hmjax speak: terminated by SIGTERM")
    assert reported == [] and sys.unraisablehook == reported.append  # restored after
    assert list(out.iterdir()) == []
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


# --- the cached default model


@pytest.mark.parametrize("damage", ["empty", "truncated", "flipped-data-byte", "header-json-list"])
def test_unreadable_cached_default_model_is_rebuilt(
    tmp_path, female_model, monkeypatch, capsys, damage
):
    """A damaged cached default model is reported and rebuilt; a damaged --model is an
    error. Training is replaced by copying the test model (the slow test trains for real)."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("HMJAX_CACHE_DIR", str(cache))
    trained = []

    def train(voice, root, *, minutes, seed, progress):
        trained.append(voice.label)
        for condition in speak_cache.CONDITIONS:
            path = speak_cache.model_path(voice, condition, minutes, seed, Path(root))
            shutil.copy(female_model, path)

    monkeypatch.setattr(speak_defaults, "train_voice_models", train)
    cached = speak_cache.model_path(
        resolve_voice("female"), "C3-1", speak_cache.DEFAULT_MINUTES, 0, cache
    )
    cached.parent.mkdir(parents=True)
    BAD_MODEL_FILES[damage][0](female_model, cached)
    argv = ["speak", TEXT, "--out", str(tmp_path / "out"), "--no-video", "--quiet"]
    assert hmjax_main(argv) == 0
    err = capsys.readouterr().err
    assert re.fullmatch(
        re.escape(f"hmjax speak: cached model {cached} is unreadable (")
        + f".*{BAD_MODEL_FILES[damage][1]}.*"
        + re.escape("); rebuilding\n"),
        err,
    ), err
    assert trained == ["espeak:en-us+f3"]
    assert (tmp_path / "out" / "head.npz").is_file()
    hmjax.load(cached)  # readable again
    assert hmjax_main(argv) == 0 and capsys.readouterr().err == ""
    assert trained == ["espeak:en-us+f3"]  # reused
    BAD_MODEL_FILES[damage][0](female_model, cached)
    with pytest.raises(SpeakError, match=re.escape(f"--model {cached}: ")):
        speak(TEXT, tmp_path / "o", models=[cached])
    assert trained == ["espeak:en-us+f3"]  # a given --model is never rebuilt
