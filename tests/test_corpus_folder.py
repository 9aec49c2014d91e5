"""Folder reader (synthetic folder and ../shared/data/real-clips), manifest, CLI."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import soundfile
from corpus_fixtures import harmonic, head_curves, write_bvh, write_headpose_csv, write_wav

from hmjax.cli import main as hmjax_main
from hmjax.corpus import Corpus, load_folder
from hmjax.features import extract_corpus

REAL_CLIPS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real-clips"


def _write_textgrid(path: Path, words, duration: float, tiers=("words",)) -> Path:
    from praatio import textgrid
    from praatio.data_classes.interval_tier import IntervalTier

    grid = textgrid.Textgrid()
    for tier in tiers:
        grid.addTier(IntervalTier(tier, words, 0.0, duration))
    grid.save(str(path), format="long_textgrid", includeBlankSpaces=True)
    return path


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("folder")
    # a: wav + 25 fps CSV + TextGrid + transcript
    write_wav(root / "a.wav", harmonic(140.0, 1.0)[0])
    write_headpose_csv(root / "a.headpose.csv", head_curves(25, fps=25.0), fps=25.0)
    _write_textgrid(root / "a.TextGrid", [(0.1, 0.4, "hello"), (0.5, 0.9, "there")], 1.0)
    (root / "a.txt").write_text("Hello there.\n")
    # b: wav + BVH (Neck, Head) at 120 fps
    n = 96
    rot = np.zeros((n, 6))
    rot[:, 4] = np.linspace(0, 10, n)  # Head Xrotation (Neck Z X Y, Head Z X Y): pitch ramp
    data = np.concatenate([np.zeros((n, 6)), rot], axis=1)
    chans = ["Zrotation", "Xrotation", "Yrotation"]
    write_wav(root / "b.wav", harmonic(200.0, 0.8)[0])
    write_bvh(root / "b.bvh", {"Neck": chans, "Head": chans}, data, 1 / 120)
    # bad ones
    write_wav(root / "c.wav", harmonic(150.0, 0.5)[0])  # no motion
    write_headpose_csv(root / "d.headpose.csv", head_curves(20, fps=25.0))  # no audio
    write_wav(root / "e.wav", np.zeros(0))  # empty audio
    write_headpose_csv(root / "e.headpose.csv", head_curves(20, fps=25.0))
    write_wav(root / "f.wav", harmonic(150.0, 0.8)[0])  # BVH without the Head joint
    write_bvh(root / "f.bvh", {"Neck": chans}, np.zeros((96, 9)), 1 / 120)
    write_wav(root / "g.wav", harmonic(150.0, 0.8)[0])  # TextGrid without a word tier
    write_headpose_csv(root / "g.headpose.csv", head_curves(20, fps=25.0))
    _write_textgrid(root / "g.TextGrid", [(0.1, 0.3, "x")], 0.8, tiers=("phones", "syllables"))
    pd.DataFrame(
        {
            "name": ["a", "b"],
            "speaker": ["spk1", "spk1"],
            "session": ["S1", "S1"],
            "gender": ["F", "F"],
        }
    ).to_csv(root / "speakers.csv", index=False)
    return root


def test_folder_reader_keeps_good_and_reports_bad(folder):
    corpus = load_folder(folder, progress=False)
    assert corpus.ids == ("a", "b")
    a, b = corpus["a"], corpus["b"]
    assert (a.speaker, a.session, a.gender) == ("spk1", "S1", "F")
    assert a.transcript == "Hello there."
    assert [(w.word, w.start_s, w.end_s) for w in a.words] == [
        ("hello", 0.1, 0.4),
        ("there", 0.5, 0.9),
    ]
    assert a.head_format == "csv" and a.head.shape == (120, 3)
    # Output frame 24k is source frame 5k (same instant at 120 and 25 fps).
    np.testing.assert_allclose(a.head[::24], head_curves(25, fps=25.0)[::5], atol=1e-5)
    assert b.head_format == "bvh" and b.num_frames == 96
    np.testing.assert_allclose(b.head[:, 0], np.linspace(0, 10, 96), atol=1e-4)
    reasons = dict(corpus.excluded)
    assert "no head-motion file" in reasons["c"]
    assert "head motion without audio" in reasons["d"]
    assert "empty audio" in reasons["e"] and "e.wav" in reasons["e"]
    assert "no joint named 'Head'" in reasons["f"] and "f.bvh" in reasons["f"]
    assert "no word tier 'words'" in reasons["g"] and "g.TextGrid" in reasons["g"]
    assert len(corpus.excluded) == 5


def test_unlisted_names_are_their_own_speakers_and_bvh_joint_option(folder, tmp_path):
    corpus = load_folder(folder, speakers={}, bvh_joint="Neck", progress=False)
    assert corpus["a"].speaker == "a" and corpus["a"].gender is None
    assert "f" in corpus  # f.bvh has a Neck joint
    np.testing.assert_allclose(corpus["b"].head, 0.0, atol=1e-9)  # the neck does not move


def test_require_words(folder):
    corpus = load_folder(folder, require_words=True, progress=False)
    assert corpus.ids == ("a",)
    assert "missing file" in dict(corpus.excluded)["b"]


def test_length_mismatch_is_excluded_and_small_one_trimmed(tmp_path):
    write_wav(tmp_path / "long.wav", harmonic(150.0, 1.3)[0])  # motion is 1.0 s
    write_headpose_csv(tmp_path / "long.headpose.csv", head_curves(25, fps=25.0))
    write_wav(tmp_path / "ok.wav", harmonic(150.0, 0.95)[0])  # 0.05 s shorter than motion
    write_headpose_csv(tmp_path / "ok.headpose.csv", head_curves(25, fps=25.0))
    corpus = load_folder(tmp_path, progress=False)
    assert corpus.ids == ("ok",) and corpus["ok"].num_frames == 114
    assert "length mismatch: audio 1.300 s, motion 1.000 s" in dict(corpus.excluded)["long"]


def test_manifest_round_trip_and_cli(folder, tmp_path, capsys):
    corpus = load_folder(folder, progress=False)
    back = Corpus.from_parquet(corpus.to_parquet(tmp_path / "m.parquet"))
    assert back.ids == corpus.ids and back.excluded == corpus.excluded
    assert back["a"].words == corpus["a"].words
    np.testing.assert_array_equal(back["b"].head, corpus["b"].head)
    rc = hmjax_main(
        [
            "corpus",
            "info",
            str(folder),
            "--layout",
            "folder",
            "--manifest",
            str(tmp_path / "cli.parquet"),
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert "kept 2 utterances" in out and "excluded 5" in out
    assert "f: no joint named 'Head'" in out
    assert Corpus.from_parquet(tmp_path / "cli.parquet").ids == ("a", "b")
    assert hmjax_main(["corpus", "info", str(tmp_path / "absent")]) == 2


@pytest.fixture(scope="module")
def real_clips():
    if not REAL_CLIPS.is_dir():
        pytest.skip(f"real clips not found at {REAL_CLIPS} (a fresh clone has no ../shared)")
    return load_folder(REAL_CLIPS, progress=False)


def test_real_clips_load_aligned(real_clips):
    wavs = sorted(REAL_CLIPS.glob("*.wav"))
    assert len(real_clips) == len(wavs) == 14 and real_clips.excluded == []
    for utt in real_clips:
        info = soundfile.info(str(utt.wav_path))
        rows = len(pd.read_csv(utt.head_path))
        audio_frames = math.ceil(info.frames * 120 / info.samplerate - 1e-9)
        assert utt.num_frames == min(audio_frames, round(rows * 120 / 25))
        assert 4.0 <= utt.duration_s <= 14.0
        assert utt.head.shape == (utt.num_frames, 3) and np.isfinite(utt.head).all()
    # pcavs-00002 has 8 frames without a face (longest run 0.2 s): filled, not excluded.
    assert np.isfinite(real_clips["pcavs-00002"].head).all()


def test_real_clips_prosody(real_clips):
    feats = extract_corpus(real_clips, num_workers=1, progress=False)
    assert len(feats) == 14 and feats.excluded == []
    for u in feats:
        assert u.speech.shape == (u.head.shape[0], 6) and np.isfinite(u.speech).all()
        voiced = u.f0_hz[u.voiced]
        assert 0.2 < u.voiced.mean() < 0.95  # real speech has pauses and unvoiced sounds
        assert 70.0 < np.median(voiced) < 300.0
        assert u.intensity_db.max() - u.intensity_db.min() > 8.0  # measured 15-50 dB
