"""Corpora from talking-head video (hmjax.data.video): quality control, smoothing, and the
end-to-end build on a folder of one good video, one without audio, one without a face, one
with noise for audio and one truncated file (cut from ../shared/data/real-pool)."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import soundfile as sf
from helpers.optional_tools import missing, video_missing

from hmjax.data.video import QualityLimits, assess_track, build_corpus, lowpass_angles

REAL_POOL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real-pool"
SOURCE = REAL_POOL / "EDTalk-uncrop_Obama.mp4"  # 25 fps, 450x450, one face, English speech
FPS = 25.0


# --------------------------------------------------------------------------------------
# Quality control and smoothing on synthetic tracks (no video needed).


def _track(seconds=4.0):
    t = np.arange(int(seconds * FPS)) / FPS
    angles = np.stack([np.sin(t), 2 * np.cos(t), 0.5 * t], axis=1)
    return t, angles, np.ones(len(t), bool), np.zeros(len(t), bool)


def test_clean_track_is_one_stretch():
    t, a, found, cut = _track()
    q = assess_track(t, a, found, cut)
    assert q.stretches == ((0.0, pytest.approx(4.0)),) and q.problems == ()
    assert q.face_fraction == 1.0 and q.usable.all()


def test_short_gap_stays_long_gap_splits():
    t, a, found, cut = _track()
    found[10:15] = False  # 0.2 s: inside max_gap_s 0.25
    found[50:60] = False  # 0.4 s: splits
    q = assess_track(t, a, found, cut, QualityLimits(max_gap_s=0.25))
    assert [(s.start_s, s.end_s) for s in q.stretches] == [
        (0.0, pytest.approx(50 / FPS)),
        (pytest.approx(60 / FPS), pytest.approx(4.0)),
    ]
    assert len(q.problems) == 1 and "0.40 s" in q.problems[0] and "split" in q.problems[0]
    assert q.face_fraction == pytest.approx(1 - 15 / 100)


def test_cut_splits_and_spike_is_missing():
    t, a, found, cut = _track()
    cut[40] = True
    a[70] += 30.0  # 30 deg in one 40 ms frame: 750 deg/s
    q = assess_track(t, a, found, cut, QualityLimits(max_speed_deg_s=600.0))
    assert q.jump_frames == 1 and not q.usable[70] and q.usable[71]
    assert [round(s.start_s, 3) for s in q.stretches] == [0.0, 1.6]
    assert any("shot cut at 1.60 s" in p for p in q.problems)
    # A cut is not a jump: the new shot's first frame is not compared with the old shot.
    a2 = a.copy()
    a2[40:] += 50.0
    assert assess_track(t, a2, found, cut).jump_frames == 1


def test_facing_away_for_long_is_excluded_briefly_is_kept():
    t, a, found, cut = _track(6.0)
    a[:, 1] = 0.0
    a[25:35, 1] = 60.0  # 0.4 s turned away: kept
    a[75:125, 1] = 60.0  # 2 s turned away: excluded
    q = assess_track(t, a, found, cut, QualityLimits(max_speed_deg_s=1e9))
    assert q.usable[25:35].all() and not q.usable[75:125].any()
    assert [round(s.end_s, 3) for s in q.stretches] == [3.0, 6.0]
    assert any("not facing the camera" in p for p in q.problems)


def test_no_face_at_all():
    t, a, found, cut = _track()
    q = assess_track(t, a * np.nan, ~found, cut)
    assert q.stretches == () and q.problems == ("no face found in any frame",)


def test_lowpass_keeps_slow_motion_and_removes_jitter():
    t = np.arange(250) / FPS
    slow = 5 * np.sin(2 * np.pi * 0.5 * t)
    jitter = 2 * np.sin(2 * np.pi * 10.0 * t)
    angles = np.stack([slow + jitter, slow, np.full_like(t, 3.0)], axis=1)
    usable = np.ones(len(t), bool)
    out = lowpass_angles(t, angles, usable, 3.0)
    inner = slice(25, -25)  # away from the edges of the forward-backward filter
    # Second-order Butterworth, applied twice: 10 Hz at cutoff 3 Hz is down > 40 dB.
    assert np.max(np.abs(out[inner, 0] - slow[inner])) < 0.1
    assert np.max(np.abs(out[inner, 1] - slow[inner])) < 0.05
    np.testing.assert_allclose(out[:, 2], 3.0, atol=1e-9)
    usable[100:110] = False  # untouched frames stay raw
    np.testing.assert_array_equal(lowpass_angles(t, angles, usable, 3.0)[100:110], angles[100:110])


# --------------------------------------------------------------------------------------
# End to end on real video.


def _require_video_tools():
    missing(video_missing())
    for module in ("pocketsphinx", "espeakng_loader"):
        if importlib.util.find_spec(module) is None:
            missing(f"{module} is not installed (pip install 'hmjax[tts]')")
    if not SOURCE.is_file():
        pytest.skip(f"real videos not found at {REAL_POOL} (a fresh clone has no ../shared)")


def _ffmpeg(*args):
    from hmjax.data.features.video import ffmpeg_exe

    subprocess.run([ffmpeg_exe(), "-loglevel", "error", "-y", *args], check=True)


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    _require_video_tools()
    folder = tmp_path_factory.mktemp("videos")
    _ffmpeg("-i", str(SOURCE), "-t", "7", "-c", "copy", str(folder / "good.mp4"))
    _ffmpeg("-i", str(folder / "good.mp4"), "-an", "-c", "copy", str(folder / "silent.mp4"))
    _ffmpeg(
        "-f", "lavfi", "-i", "testsrc=size=160x120:rate=25:duration=3",
        "-f", "lavfi", "-i", "sine=frequency=440:duration=3",
        "-pix_fmt", "yuv420p", "-shortest", str(folder / "noface.mp4"),
    )  # fmt: skip
    _ffmpeg(
        "-i", str(folder / "good.mp4"), "-f", "lavfi", "-i", "anoisesrc=d=7:a=0.3",
        "-map", "0:v", "-map", "1:a", "-c:v", "copy", "-shortest", str(folder / "noise.mp4"),
    )  # fmt: skip
    (folder / "truncated.mp4").write_bytes((folder / "good.mp4").read_bytes()[:30000])
    return folder


@pytest.fixture(scope="module")
def built(videos, tmp_path_factory):
    out = tmp_path_factory.mktemp("corpus")
    return build_corpus([videos], out, num_workers=1, progress=False)


def test_four_files_one_utterance_set_three_report_lines(built, videos):
    by_stem = {f.stem: f for f in built.files}
    assert sorted(by_stem) == ["good", "noface", "noise", "silent", "truncated"]
    good = by_stem["good"]
    assert good.status == "built" and len(good.utterances) >= 1
    assert good.face_fraction > 0.95  # the real clip has a face on (nearly) every frame
    failed = {s: f.reason for s, f in by_stem.items() if s != "good"}
    assert all(by_stem[s].status == "failed" and not by_stem[s].utterances for s in failed)
    assert "no audio stream" in failed["silent"]
    assert "no face" in failed["noface"]
    assert "audio without speech" in failed["noise"]
    assert "unreadable video" in failed["truncated"] or "truncated" in failed["truncated"]
    lines = built.summary().splitlines()
    assert len(lines) == 6 and sum("no utterance" in line for line in lines) == 4
    for u in good.utterances:
        assert u.transcript_source == "asr" and 0 <= u.asr_confidence <= 1
        assert 1.0 <= u.end_s - u.start_s <= 15.0 and u.num_words > 0
    report = json.loads(built.report_path.read_text())
    assert [u["name"] for u in report["utterances"]] == [u.name for u in good.utterances]
    assert {f["stem"]: f["reason"] for f in report["files"] if f["reason"]} == failed


def test_load_folder_reads_the_output(built):
    from hmjax.data.corpus import load_folder

    corpus = load_folder(built.out_dir, progress=False)
    assert sorted(u.id for u in corpus) == sorted(u.name for u in built.utterances)
    assert not corpus.excluded
    for u in corpus:
        assert u.speaker == "good" and u.session == "good" and u.words
        record = next(r for r in built.utterances if r.name == u.id)
        assert abs(u.num_frames / u.fps - (record.end_s - record.start_s)) < 0.1


def test_outputs_match_the_video(built, videos):
    """Oracles: the wav is the video's audio at the utterance's times, the head-pose rows
    are the raw track's frames at their own times (minus the start)."""
    from hmjax.data.features.video import read_video_audio

    audio, sr = read_video_audio(videos / "good.mp4", 16000)
    track = pd.read_csv(built.out_dir / "video-tracks" / "good.track.csv")
    for u in built.utterances:
        wav, rate = sf.read(built.out_dir / f"{u.name}.wav")
        a = int(round(u.start_s * sr))
        assert rate == sr and abs(len(wav) - (u.end_s - u.start_s) * sr) <= 1
        np.testing.assert_allclose(wav, audio[a : a + len(wav)], atol=1 / 32767 + 1e-6)
        rows = pd.read_csv(built.out_dir / f"{u.name}.headpose.csv")
        raw = track[(track.time_s >= u.start_s - 1e-6) & (track.time_s < u.end_s - 1e-6)]
        np.testing.assert_allclose(rows.time_s, raw.time_s - u.start_s, atol=2e-6)
        ok = rows.face_found.to_numpy() == 1
        np.testing.assert_allclose(rows.yaw_deg[ok], raw.yaw_deg.to_numpy()[ok], atol=1e-3)


def test_rerun_does_nothing_and_says_so(built, videos, capsys):
    from hmjax.cli import main

    stamps = {p.name: p.stat().st_mtime_ns for p in built.out_dir.iterdir() if p.is_file()}
    again = build_corpus([videos], built.out_dir, num_workers=1, progress=False)
    assert {f.status for f in again.files} == {"unchanged"}
    assert [u.name for u in again.utterances] == [u.name for u in built.utterances]
    assert "nothing to do" in again.summary()
    code = main(["corpus", "from-video", str(videos), "--out", str(built.out_dir), "--quiet"])
    assert code == 0 and "nothing to do" in capsys.readouterr().out
    for name, stamp in stamps.items():
        if name not in ("speakers.csv", "video_report.json"):
            assert (built.out_dir / name).stat().st_mtime_ns == stamp, name


def test_segment_none_and_srt_beside_the_video_beat_asr(videos, tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(videos / "good.mp4", folder / "good.mp4")
    (folder / "good.srt").write_text(
        "1\n00:00:00,100 --> 00:00:03,000\nI would like to talk to <i>you</i>\nabout the battle\n\n"
        "2\n00:00:03,300 --> 00:00:06,000\nthat is assaulting our shores\n"
    )
    report = build_corpus([folder / "good.mp4"], tmp_path / "out", segment="none",
                          smooth_hz=4.0, num_workers=1, progress=False)  # fmt: skip
    (u,) = report.utterances
    assert u.name == "good" and u.start_s == 0.0 and u.end_s == pytest.approx(7.0, abs=0.05)
    assert u.transcript_source == "file" and u.asr_confidence is None
    assert u.transcript.split() == (
        "I would like to talk to you about the battle that is assaulting our shores".split()
    )
    assert (tmp_path / "out" / "good.wav").is_file()
    grid = (tmp_path / "out" / "good.TextGrid").read_text()
    assert '"assaulting"' in grid
    # --smooth-hz: the corpus has low-passed angles, the raw track is kept beside it.
    rows = pd.read_csv(tmp_path / "out" / "good.headpose.csv")
    raw = pd.read_csv(tmp_path / "out" / "video-tracks" / "good.track.csv")
    ok = rows.face_found.to_numpy() == 1
    smooth, jittery = rows.yaw_deg.to_numpy()[ok], raw.yaw_deg.to_numpy()[: len(rows)][ok]
    assert 0 < np.max(np.abs(smooth - jittery)) < 5.0
    assert np.sum(np.diff(smooth, 2) ** 2) < 0.5 * np.sum(np.diff(jittery, 2) ** 2)


def test_cli_exit_status(videos, tmp_path, capsys):
    from hmjax.cli import main

    assert main(["corpus", "from-video", str(tmp_path / "none"), "--out", str(tmp_path)]) == 2
    assert "no such file" in capsys.readouterr().err
    bad = ["corpus", "from-video", str(videos / "truncated.mp4"), "--out", str(tmp_path / "o")]
    assert main([*bad, "--quiet"]) == 1
    assert "truncated: no utterance: unreadable video" in capsys.readouterr().out
    assert main([*bad, "--quiet"]) == 1
    assert "no utterance (unchanged, skipped): unreadable" in capsys.readouterr().out
    assert main([*bad, "--quiet", "--force"]) == 1
    assert "(unchanged, skipped)" not in capsys.readouterr().out
    assert main([*bad, "--segment", "none", "--smooth-hz", "-1", "--quiet"]) == 2


def test_faceless_second_splits_the_take(videos, tmp_path):
    """A black frame over 3.0-4.0 s of the good video: no utterance spans it, the report says so."""
    folder = tmp_path / "in"
    folder.mkdir()
    _ffmpeg(
        "-i", str(videos / "good.mp4"),
        "-vf", "drawbox=x=0:y=0:w=iw:h=ih:color=black:t=fill:enable='between(t,3,4)'",
        "-c:a", "copy", str(folder / "covered.mp4"),
    )  # fmt: skip
    report = build_corpus([folder], tmp_path / "out", num_workers=1, progress=False)
    (f,) = report.files
    assert 0.8 < f.face_fraction < 0.9  # 25 of 175 frames covered
    assert any("no usable face" in p and "split" in p for p in f.problems), f.problems
    for u in f.utterances:
        assert u.end_s <= 3.0 + 1e-6 or u.start_s >= 4.0 - 1e-6, u
        assert u.face_fraction == 1.0


def test_long_audio_is_recognised_in_chunks_cut_at_pauses():
    from hmjax.data.video.transcribe import chunk_bounds

    sr = 1000
    x = np.random.default_rng(0).normal(0, 0.1, 70 * sr)
    for pause in (20, 35, 50):  # 0.5 s of silence around each
        x[int((pause - 0.25) * sr) : int((pause + 0.25) * sr)] = 0.0
    bounds = chunk_bounds(x, sr, max_s=30.0)
    assert [(round(a / sr, 1), round(b / sr, 1)) for a, b in bounds] == [
        (0.0, 20.0),
        (20.0, 50.0),
        (50.0, 70.0),
    ]
    no_pause = np.ones(65 * sr)
    assert chunk_bounds(no_pause, sr, 30.0) == [
        (0, 30 * sr),
        (30 * sr, 60 * sr),
        (60 * sr, 65 * sr),
    ]
    assert chunk_bounds(x[: 10 * sr], sr, 30.0) == [(0, 10 * sr)]


def test_transcript_lookup_order(tmp_path):
    from hmjax.data.video.transcribe import find_transcript

    video = tmp_path / "v" / "clip.mp4"
    video.parent.mkdir()
    video.write_bytes(b"")
    other = tmp_path / "t"
    other.mkdir()
    assert find_transcript(video, other) is None
    (video.parent / "clip.txt").write_text("hi")
    assert find_transcript(video) == video.parent / "clip.txt"
    (video.parent / "clip.vtt").write_text("WEBVTT")
    assert find_transcript(video) == video.parent / "clip.vtt"  # subtitles before plain text
    (other / "clip.txt").write_text("hi")
    assert find_transcript(video, other) == other / "clip.txt"  # --transcripts first


@pytest.mark.slow
def test_spawned_workers_give_the_same_corpus(built, videos, tmp_path):
    """Two worker processes ('spawn') build what one process built, file for file."""
    report = build_corpus([videos], tmp_path / "out", num_workers=2, progress=False)
    assert [(f.stem, f.status, f.reason) for f in report.files] == [
        (f.stem, f.status, f.reason) for f in built.files
    ]
    for u in built.utterances:
        for suffix in (".headpose.csv", ".TextGrid", ".txt"):
            a = (built.out_dir / f"{u.name}{suffix}").read_text()
            assert (tmp_path / "out" / f"{u.name}{suffix}").read_text() == a, (u.name, suffix)
    assert (tmp_path / "out" / "speakers.csv").read_text() == (
        built.out_dir / "speakers.csv"
    ).read_text()


def test_cli_transcripts_folder_and_speaker(videos, tmp_path, capsys):
    from hmjax.cli import main
    from hmjax.data.formats.speakers_csv import read_speakers

    texts = tmp_path / "texts"
    texts.mkdir()
    spoken = "I would like to talk to you about the battle that is assaulting our shores"
    (texts / "good.txt").write_text(spoken + "\n")
    args = ["corpus", "from-video", str(videos / "good.mp4"), "--out", str(tmp_path / "o")]
    assert main([*args, "--transcripts", str(texts), "--speaker", "obama", "--quiet"]) == 0
    assert "good: " in capsys.readouterr().out
    report = json.loads((tmp_path / "o" / "video_report.json").read_text())
    assert {u["transcript_source"] for u in report["utterances"]} == {"file"}
    assert " ".join(u["transcript"] for u in report["utterances"]).split() == spoken.split()
    table = read_speakers(tmp_path / "o" / "speakers.csv")
    assert {v["speaker"] for v in table.values()} == {"obama"}
    assert {v["session"] for v in table.values()} == {"good"}
