"""Folder reader (synthetic folder and ../shared/data/real-clips), manifest, CLI."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import soundfile
from helpers.corpus_fixtures import harmonic, head_curves, write_bvh, write_headpose_csv, write_wav

from hmjax.cli import main as hmjax_main
from hmjax.data.corpus import Corpus, load_folder
from hmjax.data.features import extract_corpus

REAL_CLIPS = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real-clips"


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
    assert hmjax_main(["corpus", "info", str(folder), "--num-workers", "1"]) == 0
    assert capsys.readouterr().out.startswith(f"{folder} (folder layout)\nkept 2 utterances")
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


# ---- bad input -------------------------------------------------------------------------
# One folder holding one bad utterance per case: each is excluded with a reason naming the
# problem and the file, the good one is kept, and nothing is lost (kept + excluded = all).

_CHANNELS = ["Zrotation", "Xrotation", "Yrotation"]


def _good(root: Path, name: str, duration: float = 1.0) -> None:
    write_wav(root / f"{name}.wav", harmonic(150.0, duration)[0])
    write_headpose_csv(root / f"{name}.headpose.csv", head_curves(int(duration * 25), 25.0))


def _set_cell(path: Path, row: int, column: int, value: str) -> None:
    lines = path.read_text().splitlines()
    cells = lines[row + 1].split(",")
    cells[column] = value
    lines[row + 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


def _random(n: int) -> bytes:
    return bytes(np.random.default_rng(n).integers(0, 256, n, dtype=np.uint8))


# name -> (how to spoil the good utterance, what the reason says, the file it names)
_BAD = {
    "abc": (
        lambda r: _set_cell(r / "abc.headpose.csv", 4, 3, "abc"),
        "non-numeric value 'abc' in column 'pitch_deg', row 5",
        "abc.headpose.csv",
    ),
    "huge_angle": (
        lambda r: _set_cell(r / "huge_angle.headpose.csv", 4, 4, "1e300"),
        "implausible head angle 1e+300 deg",
        "huge_angle.headpose.csv",
    ),
    "flip": (
        lambda r: _set_cell(r / "flip.headpose.csv", 4, 5, "179"),
        "implausible head rotation: roll 179.0 deg",
        "flip.headpose.csv",
    ),
    "one_sample": (
        lambda r: (
            write_wav(r / "one_sample.wav", np.array([0.1])),
            write_headpose_csv(r / "one_sample.headpose.csv", head_curves(2, 25.0)),
        ),
        "audio too short for Praat (0.000 s < 0.080 s)",
        "one_sample.wav",
    ),
    "low_rate": (
        lambda r: write_wav(r / "low_rate.wav", harmonic(150.0, 1.0, sr=4000)[0], 4000),
        "sample rate 4000 Hz is below the 8000 Hz",
        "low_rate.wav",
    ),
    "loud": (
        lambda r: soundfile.write(
            str(r / "loud.wav"), harmonic(150.0, 1.0)[0] * 1e30, 16000, subtype="FLOAT"
        ),
        "not audio",
        "loud.wav",
    ),
    "truncated_wav": (
        lambda r: (r / "truncated_wav.wav").write_bytes(
            (r / "truncated_wav.wav").read_bytes()[:5000]
        ),
        "truncated audio",
        "truncated_wav.wav",
    ),
    "random_wav": (
        lambda r: (r / "random_wav.wav").write_bytes(_random(4000)),
        "unreadable audio",
        "random_wav.wav",
    ),
    "silent": (lambda r: write_wav(r / "silent.wav", np.zeros(16000)), "all zeros", "silent.wav"),
    "random_csv": (
        lambda r: (r / "random_csv.headpose.csv").write_bytes(_random(3000)),
        "unreadable CSV",
        "random_csv.headpose.csv",
    ),
    "empty_csv": (
        lambda r: (r / "empty_csv.headpose.csv").write_text(""),
        "empty CSV",
        "empty_csv.headpose.csv",
    ),
    "sparse_csv": (
        lambda r: (r / "sparse_csv.headpose.csv").write_text(
            "time_s,face_found,pitch_deg,yaw_deg,roll_deg\n0,1,0,0,0\n1e6,1,0,0,0\n"
        ),
        "motion gap too long: rows every 1e+06 s",
        "sparse_csv.headpose.csv",
    ),
    "long_head": (
        lambda r: write_headpose_csv(r / "long_head.headpose.csv", head_curves(50, 25.0)),
        "length mismatch: audio 1.000 s, motion 2.000 s",
        "long_head.headpose.csv",
    ),
    "bvh_frame_time": (
        lambda r: (
            (r / "bvh_frame_time.headpose.csv").unlink(),
            write_bvh(r / "bvh_frame_time.bvh", {"Head": _CHANNELS}, np.zeros((120, 9)), 1e30),
        ),
        "no valid 'Frame Time:'",
        "bvh_frame_time.bvh",
    ),
    "random_textgrid": (
        lambda r: (r / "random_textgrid.TextGrid").write_bytes(_random(300)),
        "unreadable TextGrid",
        "random_textgrid.TextGrid",
    ),
    "late_words": (
        lambda r: _write_textgrid(
            r / "late_words.TextGrid", [(0.1, 0.4, "early"), (3.0, 4.0, "late")], 4.0
        ),
        "word 'late' at 3.000-4.000 s is not inside the audio (0-1.000 s)",
        "late_words.TextGrid",
    ),
    "bad_transcript": (
        lambda r: (r / "bad_transcript.txt").mkdir(),
        "unreadable transcript",
        "bad_transcript.txt",
    ),
}


@pytest.fixture(scope="module")
def bad_folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad_folder")
    _good(root, "good")
    for name, (spoil, _, _) in _BAD.items():
        _good(root, name)
        spoil(root)
    return root


@pytest.fixture(scope="module")
def bad_corpus(bad_folder):
    return load_folder(bad_folder, progress=False)


def test_only_the_good_item_is_kept_and_nothing_is_lost(bad_corpus):
    assert bad_corpus.ids == ("good",)
    assert sorted(item for item, _ in bad_corpus.excluded) == sorted(_BAD)


@pytest.mark.parametrize("name", list(_BAD))
def test_bad_item_is_excluded_with_reason_and_file(bad_corpus, name):
    _, why, file = _BAD[name]
    reason = dict(bad_corpus.excluded)[name]
    assert why in reason and file in reason and "unexpected error" not in reason


def test_reading_and_extraction_share_the_minimum_length(tmp_path):
    # Issue: a 1-sample wav was kept by `hmjax corpus info` and only dropped at feature
    # extraction. Now both apply hmjax.data.features.prosody.check_audio, with the same reason.
    _good(tmp_path, "good")
    _BAD["one_sample"][0](tmp_path)
    corpus = load_folder(tmp_path, progress=False)
    assert corpus.ids == ("good",)
    at_reading = dict(corpus.excluded)["one_sample"]
    forced = Corpus(
        [
            dataclasses.replace(
                corpus["good"], id="one_sample", wav_path=tmp_path / "one_sample.wav", num_frames=1
            )
        ]
    )
    at_extraction = dict(extract_corpus(forced, num_workers=1, progress=False).excluded)
    assert at_extraction["one_sample"] == at_reading


def test_cli_reports_bad_items_and_bad_options(bad_folder, tmp_path, capsys):
    rc = hmjax_main(["corpus", "info", str(bad_folder), "--num-workers", "1"])
    out = capsys.readouterr().out
    assert rc == 0 and "kept 1 utterances" in out and f"excluded {len(_BAD)}" in out
    assert "one_sample: audio too short for Praat" in out
    assert "unexpected error" not in out
    for option in ("--max-gap-s", "--max-length-mismatch-s"):
        for value in ("-1", "nan"):
            assert hmjax_main(["corpus", "info", str(bad_folder), option, value]) == 2
            assert option.lstrip("-").replace("-", "_") in capsys.readouterr().err
    (tmp_path / "a_file").write_text("")
    blocked = tmp_path / "a_file" / "m.parquet"  # its folder cannot be made
    assert hmjax_main(["corpus", "info", str(bad_folder), "--manifest", str(blocked)]) == 2
    assert "cannot write the manifest" in capsys.readouterr().err
    only_bad = tmp_path / "only_bad"
    only_bad.mkdir()
    _good(only_bad, "x")
    write_wav(only_bad / "x.wav", np.zeros(16000))
    assert hmjax_main(["corpus", "info", str(only_bad), "--num-workers", "1"]) == 1


@pytest.mark.parametrize("option", ["max_gap_s", "max_length_mismatch_s"])
@pytest.mark.parametrize("value", [-0.1, float("nan"), float("inf"), "1"])
def test_bad_tolerances_fail_before_reading(tmp_path, option, value):
    with pytest.raises(ValueError, match=option):
        load_folder(tmp_path, progress=False, **{option: value})
