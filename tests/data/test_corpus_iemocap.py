"""IEMOCAP reader on a tiny release written in the official formats."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers.corpus_fixtures import (
    EXPECTED_WORDS,
    IEMOCAP_UTTERANCES,
    OVERLAPPED,
    head_curves,
    write_iemocap,
    write_wdseg,
)

from hmjax.data.corpus import Corpus, detect_layout, load_corpus, load_iemocap, read_wdseg
from hmjax.data.corpus.iemocap import read_emotions, read_transcriptions
from hmjax.data.features import BadInputError


@pytest.fixture(scope="module")
def iemocap_root(tmp_path_factory):
    return write_iemocap(tmp_path_factory.mktemp("iemocap"))


@pytest.fixture(scope="module")
def corpus(iemocap_root):
    return load_iemocap(iemocap_root, exclude=OVERLAPPED, progress=False)


def test_kept_utterances_and_their_records(corpus):
    expected = [u for _, _, u, _, e in IEMOCAP_UTTERANCES if e.startswith("kept")]
    assert list(corpus.ids) == expected
    assert len(corpus) == 5
    assert corpus.speakers == ("Ses01F", "Ses01M", "Ses02F")  # both genders, two sessions
    assert corpus.sessions == ("Session1", "Session2")
    utt = corpus["Ses01M_script01_1_M000"]
    assert (utt.speaker, utt.session, utt.gender, utt.emotion) == ("Ses01M", "Session1", "M", "ang")
    assert utt.transcript == "Excuse me."
    assert [(w.word, round(w.start_s, 6), round(w.end_s, 6)) for w in utt.words] == EXPECTED_WORDS
    assert corpus["Ses01F_impro01_F000"].emotion == "neu"
    assert corpus["Ses01F_impro01_F001"].emotion is None  # no EmoEvaluation entry
    assert utt.wav_path.name == "Ses01M_script01_1_M000.wav"
    assert utt.head_path.parts[-3:] == ("MOCAP_head", "Ses01M_script01_1", utt.id + ".txt")


def test_heads_are_120fps_pitch_yaw_roll_aligned_to_audio(corpus):
    for utt in corpus:
        duration = next(d for _, _, u, d, _ in IEMOCAP_UTTERANCES if u == utt.id)
        assert utt.head.shape == (utt.num_frames, 3)
        assert not np.isnan(utt.head).any()
        assert utt.num_frames == round(duration * 120)
    # The marker gap (6 NaN rows + 6 missing rows) is filled; elsewhere values are exact.
    utt = corpus["Ses01F_impro01_F001"]
    truth = head_curves(utt.num_frames)
    outside = np.r_[0:40, 52 : utt.num_frames]
    np.testing.assert_allclose(utt.head[outside], truth[outside], atol=1e-5)
    for k in range(3):
        np.testing.assert_allclose(
            utt.head[40:52, k],
            np.interp(np.arange(40, 52), [39, 52], truth[[39, 52], k]),
            atol=1e-5,
        )
    # Motion 0.05 s longer than the audio: both trimmed to the shorter.
    trimmed = corpus["Ses01M_script01_1_M006"]
    assert trimmed.num_frames == round(0.7 * 120)


def test_every_other_utterance_is_reported_with_reason(corpus):
    reasons = dict(corpus.excluded)
    expected = {u: e for _, _, u, _, e in IEMOCAP_UTTERANCES if not e.startswith("kept")}
    assert set(expected) <= set(reasons)
    for utt, why in expected.items():
        assert why in reasons[utt], (utt, reasons[utt])
    # Marker-wearer rule: Ses01F_impro01 keeps F000, drops M000.
    assert "Ses01F_impro01_F000" in corpus and "Ses01F_impro01_M000" not in corpus
    assert "female wears the markers" in reasons["Ses01F_impro01_M000"]
    assert "male wears the markers" in reasons["Ses01M_script01_1_F000"]
    # Lines name the file and the problem.
    assert "motion gap too long: 0.500 s" in reasons["Ses01F_impro01_F002"]
    assert "Ses01F_impro01_F002.txt" in reasons["Ses01F_impro01_F002"]
    assert "Ses01M_script01_1_M001.wdseg" in reasons["Ses01M_script01_1_M001"]
    assert "Ses01M_script01_1_M002.wav" in reasons["Ses01M_script01_1_M002"]
    assert "audio 0.700 s, motion 1.000 s" in reasons["Ses01M_script01_1_M005"]
    # The orphan wav is reported by path; nothing is silently dropped.
    orphans = [item for item, why in corpus.excluded if "not in any dialog transcription" in why]
    assert len(orphans) == 1 and orphans[0].endswith("Ses02F_impro02_F099.wav")
    assert len(corpus) + len(corpus.excluded) == len(IEMOCAP_UTTERANCES) + 1
    summary = corpus.summary()
    assert summary.startswith("kept 5 utterances")
    assert "excluded 12" in summary
    assert "2  not the marker wearer" in summary


def test_select_a_fold(corpus):
    fold = corpus.select(lambda u: u.session == "Session1")
    assert fold.speakers == ("Ses01F", "Ses01M") and len(fold) == 4
    assert corpus.select(["Ses02F_impro02_F000"]).ids == ("Ses02F_impro02_F000",)
    with pytest.raises(KeyError, match="unknown"):
        corpus.select(["nope"])


def test_sessions_filter_and_exclusion_file(iemocap_root, tmp_path):
    only2 = load_iemocap(iemocap_root, sessions=[2], progress=False)
    assert only2.ids == ("Ses02F_impro02_F000",)
    listing = tmp_path / "overlap.txt"
    listing.write_text("# overlapped speech\nSes02F_impro02_F000  # crosstalk\n")
    none = load_iemocap(iemocap_root, sessions=["Session2"], exclude=listing, progress=False)
    assert len(none) == 0
    assert ("Ses02F_impro02_F000", "on the exclusion list (overlapped speech)") in none.excluded
    missing = load_iemocap(iemocap_root, sessions=[1, 7], progress=False)
    assert any(
        "Session7" in item and why == "missing session directory" for item, why in missing.excluded
    )
    assert "Ses01F_impro01_F003" in missing  # not excluded without the list


def test_layout_is_detected_and_read_like_load_iemocap(iemocap_root, corpus, tmp_path):
    assert detect_layout(iemocap_root) == "iemocap"
    auto = load_corpus(iemocap_root, exclude=OVERLAPPED, progress=False)
    assert auto.layout == "iemocap" and auto.ids == corpus.ids and auto.excluded == corpus.excluded
    assert load_corpus(iemocap_root, "iemocap", sessions=[2], progress=False).ids == (
        "Ses02F_impro02_F000",
    )
    # Read as a folder, the release holds no NAME.wav at its root: nothing, and no error.
    assert len(load_corpus(iemocap_root, "folder", progress=False)) == 0
    with pytest.raises(ValueError, match="unknown corpus layout 'kaldi'"):
        load_corpus(iemocap_root, "kaldi")


def test_cli_info_detects_the_layout(iemocap_root, capsys):
    from hmjax.cli import main

    assert main(["corpus", "info", str(iemocap_root), "--sessions", "2", "--num-workers", "1"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{iemocap_root} (iemocap layout)\nkept 1 utterances")


def test_keep_without_words_and_looser_limits(iemocap_root):
    corpus = load_iemocap(
        iemocap_root,
        sessions=[1],
        require_words=False,
        max_gap_s=0.6,
        max_length_mismatch_s=0.5,
        progress=False,
    )
    assert corpus["Ses01M_script01_1_M001"].words == ()
    assert "Ses01F_impro01_F002" in corpus and "Ses01M_script01_1_M005" in corpus


def test_lazy_heads_equal_loaded_heads(iemocap_root, corpus):
    lazy = load_iemocap(iemocap_root, exclude=OVERLAPPED, progress=False, keep_head=False)
    for a, b in zip(corpus, lazy, strict=True):
        assert b._head is None
        np.testing.assert_array_equal(a.head, b.head)


@pytest.mark.slow
def test_parallel_load_equals_serial(iemocap_root, corpus):
    par = load_iemocap(iemocap_root, exclude=OVERLAPPED, progress=False, num_workers=2)
    assert par.ids == corpus.ids and par.excluded == corpus.excluded
    for a, b in zip(corpus, par, strict=True):
        np.testing.assert_array_equal(a.head, b.head)


def test_manifest_round_trip(corpus, tmp_path):
    path = corpus.to_parquet(tmp_path / "manifest.parquet")
    back = Corpus.from_parquet(path)
    assert back.ids == corpus.ids and back.excluded == corpus.excluded
    assert back.layout == "iemocap" and back.root == corpus.root
    for a, b in zip(corpus, back, strict=True):
        assert (a.speaker, a.session, a.gender, a.emotion, a.transcript, a.words) == (
            b.speaker,
            b.session,
            b.gender,
            b.emotion,
            b.transcript,
            b.words,
        )
        assert (a.wav_path, a.head_path, a.num_frames) == (b.wav_path, b.head_path, b.num_frames)
        np.testing.assert_array_equal(a.head, b.head)  # reloaded from the MOCAP file


def test_wdseg_transcription_and_emotion_parsers(tmp_path):
    path = write_wdseg(tmp_path / "a.wdseg", [("<s>", 0, 5), ("HELLO", 6, 20), ("</s>", 21, 30)])
    assert read_wdseg(path)[0] == ("HELLO", 0.06, 0.21)
    empty = write_wdseg(tmp_path / "b.wdseg", [("<s>", 0, 5), ("<sil>", 6, 9), ("</s>", 10, 30)])
    with pytest.raises(BadInputError, match="no words") as err:
        read_wdseg(empty)
    assert "b.wdseg" in str(err.value)
    (tmp_path / "t.txt").write_text(
        "Ses01F_impro01_F000 [006.2901-008.2357]: Excuse me.\n"
        "Ses01F_impro01_M000 [007.5712-010.4750]: Do you have your forms?\n"
        "M: [BREATHING]\n"
    )
    assert read_transcriptions(tmp_path / "t.txt") == {
        "Ses01F_impro01_F000": "Excuse me.",
        "Ses01F_impro01_M000": "Do you have your forms?",
    }
    (tmp_path / "e.txt").write_text(
        "% [START_TIME - END_TIME] TURN_NAME EMOTION [V, A, D]\n\n"
        "[6.2901 - 8.2357]\tSes01F_impro01_F000\tneu\t[2.5000, 2.5000, 2.5000]\n"
        "C-E2:\tNeutral;\t()\n"
    )
    assert read_emotions(tmp_path / "e.txt") == {"Ses01F_impro01_F000": "neu"}


def test_missing_root_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_iemocap(tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match="SessionN"):
        load_iemocap(tmp_path)


# ---- bad input -------------------------------------------------------------------------


def _sentences(root, utt_id):
    dialog = utt_id.rsplit("_", 1)[0]
    base = root / f"Session{int(utt_id[3:5])}" / "sentences"
    return (
        base / "wav" / dialog / f"{utt_id}.wav",
        base / "MOCAP_head" / dialog / f"{utt_id}.txt",
        base / "ForcedAlignment" / dialog / f"{utt_id}.wdseg",
    )


def test_bad_files_of_kept_utterances_are_reported_and_nothing_is_lost(tmp_path):
    root = write_iemocap(tmp_path)
    good = load_iemocap(root, exclude=OVERLAPPED, progress=False)
    wav, mocap, wdseg = _sentences(root, "Ses01F_impro01_F000")
    lines = mocap.read_text().splitlines()
    lines[10] = lines[10].replace(lines[10].split()[2], "abc", 1)
    mocap.write_text("\n".join(lines) + "\n")
    wav, mocap, wdseg = _sentences(root, "Ses01M_script01_1_M000")
    write_wdseg(wdseg, [("HELLO", 10, 30), ("LATE", 500, 600)])  # words past the 0.8 s audio
    wav, mocap, wdseg = _sentences(root, "Ses01M_script01_1_M005")
    write_wdseg(wdseg, [("BACKWARDS", 30, 10)])
    wav, mocap, wdseg = _sentences(root, "Ses01M_script01_1_M006")
    wav.write_bytes(wav.read_bytes()[:3000])
    # An unreadable label file: reported, its utterances kept without labels.
    emo = root / "Session1" / "dialog" / "EmoEvaluation" / "Ses01F_impro01.txt"
    emo.unlink()
    emo.mkdir()
    # An unreadable transcription: reported; its wavs are reported as unreferenced.
    trans = root / "Session2" / "dialog" / "transcriptions" / "Ses02F_impro02.txt"
    trans.unlink()
    trans.mkdir()

    corpus = load_iemocap(root, exclude=OVERLAPPED, progress=False)
    reasons = dict(corpus.excluded)
    assert corpus.ids == ("Ses01F_impro01_F001",)
    assert "non-numeric value 'abc' in column 'pitch', row 9" in reasons["Ses01F_impro01_F000"]
    assert "Ses01F_impro01_F000.txt" in reasons["Ses01F_impro01_F000"]
    late = reasons["Ses01M_script01_1_M000"]
    assert "word 'LATE' at 5.000-6.010 s is not inside the audio (0-0.800 s)" in late
    assert "Ses01M_script01_1_M000.wdseg" in late
    assert "word 'BACKWARDS' ends before it starts (line 2)" in reasons["Ses01M_script01_1_M005"]
    assert "truncated audio" in reasons["Ses01M_script01_1_M006"]
    assert "Ses01M_script01_1_M006.wav" in reasons["Ses01M_script01_1_M006"]
    assert "unreadable file" in reasons[str(emo)] and "unreadable file" in reasons[str(trans)]
    unreferenced = [i for i, why in corpus.excluded if "not in any dialog transcription" in why]
    assert sorted(Path(i).stem for i in unreferenced) == [
        "Ses02F_impro02_F000",
        "Ses02F_impro02_F099",
    ]
    assert corpus["Ses01F_impro01_F001"].emotion is None
    # Nothing lost: every item of the clean load is still kept or reported (the utterance of
    # the unreadable transcription by its wav).
    before = set(good.ids) | {item for item, _ in good.excluded}
    after = set(corpus.ids) | set(reasons)
    assert before - after == {"Ses02F_impro02_F000"}
    assert str(_sentences(root, "Ses02F_impro02_F000")[0]) in after


@pytest.mark.parametrize("value", [-1.0, float("nan")])
def test_bad_tolerances(iemocap_root, value):
    with pytest.raises(ValueError, match="max_gap_s"):
        load_iemocap(iemocap_root, max_gap_s=value, progress=False)
    with pytest.raises(ValueError, match="max_length_mismatch_s"):
        load_iemocap(iemocap_root, max_length_mismatch_s=value, progress=False)
