"""The parallel-corpus builder on a small folder corpus of synthetic 'natural' speech."""

from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf
from helpers.optional_tools import require_tts_wheels

from hmjax.data.corpus import load_folder
from hmjax.data.parallel.builder import build_parallel_corpus
from hmjax.data.parallel.silence import zero_runs
from hmjax.data.tts import synthesize

# The default engine and the aligner are PyPI wheels (the ``tts`` extra); CI must have them.
require_tts_wheels()


SR = 16000
TEXTS = {
    "utt_a": "The quick brown fox jumps over the lazy dog.",
    "utt_b": "I would rather stay at home tonight, thank you.",  # no TextGrid: pocketsphinx
    "utt_c": "",  # no transcript: must be reported, not built
}


def _natural_corpus(root):
    """'Natural' recordings: slow female espeak plus room noise, head motion at 25 fps."""
    from praatio import textgrid

    from hmjax.data.parallel.psola import resample

    root.mkdir()
    rng = np.random.default_rng(0)
    lines = ["name,speaker,session,gender,emotion"]
    for k, (name, text) in enumerate(TEXTS.items()):
        speech, sr, words = synthesize(text or "Nothing to see here.", "en-us+f3", rate=130)
        speech = resample(speech, sr, SR)
        speech = np.concatenate([np.zeros(int(0.3 * SR), np.float32), speech])
        words = [(w, s + 0.3, e + 0.3) for w, s, e in words]
        speech = speech + 0.002 * rng.standard_normal(speech.size).astype(np.float32)
        sf.write(root / f"{name}.wav", speech, SR, subtype="PCM_16")
        duration = speech.size / SR
        t = np.arange(0, duration, 1 / 25)
        angles = np.stack([np.sin(t + k), np.cos(2 * t), 0.5 * t], axis=1) * 5
        with open(root / f"{name}.headpose.csv", "w") as f:
            f.write("time_s,pitch_deg,yaw_deg,roll_deg,face_found\n")
            for ti, (p, y, r) in zip(t, angles, strict=True):
                f.write(f"{ti:.4f},{p:.4f},{y:.4f},{r:.4f},1\n")
        if text:
            (root / f"{name}.txt").write_text(text)
        if name == "utt_a":
            grid = textgrid.Textgrid()
            grid.addTier(
                textgrid.IntervalTier("words", [(s, e, w) for w, s, e in words], 0, duration)
            )
            grid.save(str(root / f"{name}.TextGrid"), "long_textgrid", True)
        lines.append(f"{name},spk{k % 2},Session1,F,neu")
    (root / "speakers.csv").write_text("\n".join(lines) + "\n")
    return load_folder(root, progress=False)


@pytest.mark.slow
def test_build_parallel_corpus(tmp_path, capsys):
    corpus = _natural_corpus(tmp_path / "nat")
    assert len(corpus) == 3
    built = build_parallel_corpus(corpus, num_workers=1, progress=False)
    assert built.root == tmp_path / "nat-parallel"  # next to the original
    assert [v.voice for v in built.voices] == ["espeak-en-us", "espeak-en-us+f3"]
    for v in built.voices:
        assert v.built == ["utt_a", "utt_b"]
        assert [i for i, _ in v.failed] == ["utt_c"] and "no transcript" in v.failed[0][1]
        out = load_folder(v.folder, progress=False)
        assert sorted(out.ids) == ["utt_a", "utt_b"]
        for utt in out:
            natural = corpus[utt.id]
            x, sr = sf.read(utt.wav_path, dtype="float32")
            y, _ = sf.read(natural.wav_path, dtype="float32")
            assert sr == SR and x.size == y.size  # same duration: aligned with the motion
            assert zero_runs(x, sr) == []
            assert utt.speaker == v.voice and utt.session == "Session1"
            np.testing.assert_allclose(utt.head, natural.head, atol=1e-3)
            report = v.reports[utt.id]
            assert report["median_error_ms"] <= 10, report
            assert report["f0_abs_change_cents"] <= 20, report
        assert v.reports["utt_b"]["word_times_from"] == "pocketsphinx"
        assert v.reports["utt_a"]["word_times_from"] == "corpus"
        assert len(built.features[v.voice]) == 2
    # Synthetic-voice normalisation: one group per voice, zero mean after it.
    norm = built.normaliser
    assert set(norm.groups) == {"espeak-en-us", "espeak-en-us+f3"}
    feats = built.features["espeak-en-us"]
    z = np.concatenate([norm.apply(s, "espeak-en-us") for s in feats.speech])
    np.testing.assert_allclose(z.mean(axis=0), 0, atol=1e-6)
    report = built.report()
    assert "utt_c: no transcript" in report and "word-boundary error median" in report
    assert (built.root / "synthetic_normaliser.json").is_file()

    # Second run: everything comes from the cache; --force rebuilds.
    again = build_parallel_corpus(corpus, num_workers=1, progress=False, features=False)
    assert all(sorted(v.reused) == ["utt_a", "utt_b"] for v in again.voices)
    forced = build_parallel_corpus(
        corpus, voices=["en-us"], num_workers=1, progress=False, features=False, force=True
    )
    assert forced.voices[0].reused == []


@pytest.mark.slow
def test_cli_and_worker_processes(tmp_path, capsys):
    from hmjax.cli import main

    _natural_corpus(tmp_path / "nat")
    out = tmp_path / "out"
    args = ["corpus", "parallel", str(tmp_path / "nat"), "--out", str(out), "--quiet"]
    code = main(args + ["--voices", "en-us", "--num-workers", "2", "--no-features"])
    printed = capsys.readouterr().out
    assert code == 1  # one utterance failed (and was reported)
    assert "espeak-en-us: 2 built (0 cached), 1 failed" in printed
    assert "utt_c: no transcript" in printed
    assert (out / "espeak-en-us" / "utt_a.wav").is_file()
    assert main(["corpus", "parallel", str(tmp_path / "missing")]) == 2


def test_engine_failure_is_reported_per_utterance(tmp_path):
    corpus = _natural_corpus(tmp_path / "nat")
    built = build_parallel_corpus(
        corpus,
        voices=["en-us"],
        backend="marytts",
        backend_options={"base_url": "http://127.0.0.1:9"},
        features=False,
        num_workers=1,
        progress=False,
    )
    (voice,) = built.voices
    assert voice.built == []
    reasons = dict(voice.failed)
    assert sorted(reasons) == ["utt_a", "utt_b", "utt_c"]  # nothing silently dropped
    assert "cannot reach server at 'http://127.0.0.1:9'" in reasons["utt_a"]
    assert "no transcript" in reasons["utt_c"]
    assert "marytts-en-us: 0 built (0 cached), 3 failed" in built.report()


def test_speakable_drops_non_speech_tags():
    from hmjax.data.parallel.builder import speakable

    assert speakable("Well [LAUGHTER] I  <noise> think {sic} so.") == "Well I think so."
