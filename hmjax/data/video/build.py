"""Talking-head videos into a folder corpus (``hmjax corpus from-video``).

Per video (in worker processes, :func:`hmjax._util.workers.parallel_map`):

1. decode its audio (16 kHz mono; a video without audio, with digital silence or with
   under 5 % voiced frames by Praat's pitch tracker has no speech and is reported) and
   track the head on every frame, at the frames' presentation times
   (:mod:`hmjax.data.features.video`, :mod:`hmjax.data.features.facetrack`);
2. quality control (:mod:`hmjax.data.video.quality`): faceless frames, implausible jumps, the
   speaker facing away for long, long gaps and shot cuts give the usable stretches;
3. words with times (:mod:`hmjax.data.video.transcribe`): subtitles or a transcript beside the
   video (or under ``transcripts``), else speech recognition;
4. ``segment="pauses"``: each stretch is cut into 1-15 s utterances at the pauses between
   words (:func:`hmjax.data.corpus.takes.split_take`), ``NAME_kkk`` in time order across the
   video; ``segment="none"``: the whole video is one utterance ``NAME`` (excluded when a
   problem of step 2 falls inside it);
5. per utterance ``NAME.wav``, ``NAME.headpose.csv`` (the video's own frame times, from the
   utterance start; ``face_found = 0`` rows in short gaps), ``NAME.TextGrid`` (tier
   ``words``), ``NAME.txt``; each checked by the corpus reader before it is kept.

Beside the corpus: ``video-tracks/STEM.track.csv`` (the raw track of the whole video,
never smoothed), ``video-tracks/STEM.state.json`` (what the file gave, and the key of its
inputs and options: a rerun skips a video whose key is unchanged and whose outputs are all
there), ``speakers.csv`` (speaker: ``speaker`` or the video stem; session: the video stem,
so a video is never split across folds) and ``video_report.json`` (every file and
utterance of the folder). Load the corpus with the same ``max_gap_s``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np
import soundfile as sf

from hmjax._util.errors import BadInputError
from hmjax._util.files import atomic_file, staged_folder
from hmjax._util.workers import parallel_map
from hmjax.data.corpus.build import DEFAULT_MAX_LENGTH_MISMATCH_S
from hmjax.data.corpus.records import Word
from hmjax.data.corpus.takes import SplitRule, split_take
from hmjax.data.features.prosody import prosody
from hmjax.data.formats.headpose_csv import read_headpose_csv, write_headpose_csv
from hmjax.data.formats.textgrid import write_word_tier
from hmjax.data.video.quality import QualityLimits, Stretch, assess_track
from hmjax.data.video.records import (
    REPORT,
    TRACKS,
    FileReport,
    UtteranceRecord,
    VideoCorpusReport,
    _Job,
    _Options,
)
from hmjax.data.video.smooth import lowpass_angles
from hmjax.data.video.state import (
    _complete,
    _input_key,
    _options_dict,
    _read_state,
    _remove_outputs,
    _report_from_state,
    _write_speakers_and_report,
    _write_state,
)
from hmjax.data.video.transcribe import TimedWord, find_transcript, transcribe

__all__ = ["VIDEO_SUFFIXES", "build_corpus", "find_videos"]


VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".webm", ".avi")


SAMPLE_RATE = 16000


#: A video whose audio has fewer voiced (pitched) frames than this holds no speech.
MIN_VOICED_FRACTION = 0.05


def find_videos(inputs: Iterable[str | Path]) -> list[Path]:
    """Video files named in ``inputs``, folders expanded (their files with a suffix of
    :data:`VIDEO_SUFFIXES`, any case, sorted; not recursive).

    Raises:
        FileNotFoundError: an input that does not exist.
    """
    out: list[Path] = []
    for item in inputs:
        path = Path(item)
        if path.is_dir():
            out += sorted(
                p for p in path.iterdir() if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES
            )
        elif path.is_file():
            out.append(path)
        else:
            raise FileNotFoundError(f"{path}: no such file or folder")
    return list(dict.fromkeys(out))


def build_corpus(
    inputs: Iterable[str | Path],
    out_dir: str | Path,
    *,
    transcripts: str | Path | None = None,
    speaker: str | None = None,
    segment: str = "pauses",
    min_s: float = 1.0,
    max_s: float = 15.0,
    smooth_hz: float | None = None,
    max_gap_s: float = 0.25,
    max_abs_yaw_deg: float = 45.0,
    max_speed_deg_s: float = 600.0,
    num_workers: int | None = None,
    progress: bool = True,
    force: bool = False,
) -> VideoCorpusReport:
    """Build a folder corpus from talking-head videos (see the module docstring).

    Args:
        inputs: video files or folders of them.
        out_dir: the corpus folder (created; other files in it are left alone, and so are
            the ``speakers.csv`` rows of utterances not made from video).
        transcripts: folder of ``STEM.srt|.vtt|.txt`` looked up before the video's own.
        speaker: speaker of every utterance (default: the video stem).
        segment: ``"pauses"`` (utterances of ``min_s``-``max_s`` s cut at pauses) or
            ``"none"`` (one utterance per video, named after its stem).
        min_s, max_s: utterance length limits for ``"pauses"``.
        smooth_hz: low-pass cutoff of the angles written (None: raw angles); see
            :mod:`hmjax.data.video.smooth`. The raw track is kept in ``video-tracks/``.
        max_gap_s: longest run of faceless frames left in an utterance (filled by the
            reader); longer runs split.
        max_abs_yaw_deg: ``|yaw|`` beyond this for more than 1 s is excluded.
        max_speed_deg_s: angular speed beyond which a frame is a tracking jump (missing).
        num_workers: processes (None: one per video up to the available cores).
        progress: progress bars.
        force: rebuild videos whose outputs are complete and unchanged.

    Returns:
        A :class:`VideoCorpusReport`; a bad video is a :class:`FileReport` with status
        ``"failed"`` and the reason, never an exception.

    Raises:
        FileNotFoundError: an input or ``transcripts`` folder that does not exist.
        ValueError: a bad option value, or no video among the inputs.
    """
    if segment not in ("pauses", "none"):
        raise ValueError(f"segment must be 'pauses' or 'none', got {segment!r}")
    SplitRule(min_s=min_s, max_s=max_s).check()
    for name, value in (
        ("max_gap_s", max_gap_s),
        ("max_abs_yaw_deg", max_abs_yaw_deg),
        ("max_speed_deg_s", max_speed_deg_s),
    ):
        if not (isinstance(value, int | float) and 0 < value < math.inf):
            raise ValueError(f"{name} must be a positive number, got {value!r}")
    if smooth_hz is not None and not (isinstance(smooth_hz, int | float) and smooth_hz > 0):
        raise ValueError(f"smooth_hz must be a positive number of Hz, got {smooth_hz!r}")
    if transcripts is not None and not Path(transcripts).is_dir():
        raise FileNotFoundError(f"{transcripts}: transcripts folder not found")
    if speaker is not None and (not speaker.strip() or any(c in speaker for c in ',\n"')):
        raise ValueError(f'speaker must be a non-empty name without , " or newline: {speaker!r}')
    videos = find_videos(inputs)
    if not videos:
        raise ValueError("no video file among the inputs (" + ", ".join(VIDEO_SUFFIXES) + ")")
    out = Path(out_dir)
    (out / TRACKS).mkdir(parents=True, exist_ok=True)
    options = _Options(
        speaker,
        segment,
        float(min_s),
        float(max_s),
        None if smooth_hz is None else float(smooth_hz),
        QualityLimits(float(max_gap_s), float(max_speed_deg_s), float(max_abs_yaw_deg)),
    )
    jobs: list[_Job] = []
    reports: dict[int, FileReport] = {}
    seen: dict[str, Path] = {}
    for video in videos:
        if video.stem in seen:
            reports[len(jobs)] = FileReport(
                str(video), video.stem, "failed",
                f"another input has the same name stem ({seen[video.stem]})",
            )  # fmt: skip
            jobs.append(None)  # type: ignore[arg-type]
            continue
        seen[video.stem] = video
        found = find_transcript(video, transcripts)
        jobs.append(
            _Job(
                str(video),
                video.stem,
                str(out),
                None if found is None else str(found),
                options,
                force,
                progress and num_workers == 1,
            )
        )
    for i, job in enumerate(jobs):
        if job is not None and (same := _unchanged(job)) is not None:
            reports[i] = same
    todo = [i for i, j in enumerate(jobs) if j is not None and i not in reports]
    for k, result in parallel_map(
        _build_video,
        [jobs[i] for i in todo],
        num_workers=num_workers,
        desc="videos",
        progress=progress,
        min_items_per_worker=1,
    ):
        reports[todo[k]] = result
    files = tuple(reports[i] for i in range(len(jobs)))
    _write_speakers_and_report(out, options)
    return VideoCorpusReport(out, files, out / REPORT, _options_dict(options))


def _unchanged(job: _Job) -> FileReport | None:
    """The previous report of a video whose inputs, options and outputs are unchanged."""
    out = Path(job.out_dir)
    old = _read_state(out / TRACKS / f"{job.stem}.state.json")
    if old is not None and not job.force and old.get("key") == _input_key(job):
        if _complete(out, old):
            return _report_from_state(old, status="unchanged")
    return None


def _build_video(job: _Job) -> FileReport:
    """Build one video's utterances; expected problems come back as a failed report."""
    started = time.perf_counter()
    out = Path(job.out_dir)
    state_path = out / TRACKS / f"{job.stem}.state.json"
    key = _input_key(job)
    old = _read_state(state_path)
    if old is not None:
        _remove_outputs(out, old)
        state_path.unlink(missing_ok=True)
    try:
        report = _process(job)
    except BadInputError as err:
        where = "" if err.path is None or str(err.path) == job.video else f" [{err.path}]"
        report = FileReport(job.video, job.stem, "failed", f"{err.reason}{where}")
    except ImportError:
        raise
    except Exception as err:  # noqa: BLE001 - an unforeseen problem of one file, not the run
        report = FileReport(
            job.video, job.stem, "failed", f"unexpected error: {type(err).__name__}: {err}"
        )
        return _replace_seconds(report, started)
    report = _replace_seconds(report, started)
    _write_state(state_path, key, report)
    return report


def _replace_seconds(report: FileReport, started: float) -> FileReport:
    values = asdict(report)
    values["utterances"] = report.utterances
    values["problems"] = report.problems
    values["seconds"] = round(time.perf_counter() - started, 3)
    return FileReport(**values)


def _process(job: _Job) -> FileReport:
    from hmjax.data.features.facetrack import track_head
    from hmjax.data.features.video import probe_video, read_video_audio

    opt = job.options
    video = Path(job.video)
    info = probe_video(video)
    if not info.has_video:
        raise BadInputError(video, "no video stream")
    if not info.has_audio:
        raise BadInputError(video, "no audio stream: audio without speech cannot make a corpus")
    waveform, sr = read_video_audio(video, SAMPLE_RATE)
    duration = len(waveform) / sr
    if duration < opt.min_s:
        raise BadInputError(video, f"audio of {duration:.2f} s, shorter than min_s {opt.min_s:g} s")
    if float(np.max(np.abs(waveform))) < 1e-4:
        raise BadInputError(video, "audio without speech (digital silence)")
    try:
        voiced = float(np.mean(prosody(waveform, sr, fps=100.0, source=video)["voiced"]))
    except BadInputError as err:
        raise BadInputError(video, f"audio without speech ({err.reason})") from err
    if voiced < MIN_VOICED_FRACTION:
        raise BadInputError(
            video,
            f"audio without speech ({100 * voiced:.1f}% voiced frames, need "
            f"{100 * MIN_VOICED_FRACTION:g}%)",
        )
    track = track_head(video, progress=job.progress)
    out = Path(job.out_dir)
    track.to_csv(out / TRACKS / f"{job.stem}.track.csv")
    t = np.asarray(track.time_s, float)
    angles = np.asarray(track.angles, float)
    quality = assess_track(t, angles, track.face_found, track.cut, opt.limits)
    base = {
        "video": job.video,
        "stem": job.stem,
        "duration_s": round(duration, 3),
        "face_fraction": round(quality.face_fraction, 4),
        "transcript": job.transcript or "asr",
        "speaker": opt.speaker or job.stem,
    }
    if not quality.stretches:
        return FileReport(status="failed", reason="; ".join(quality.problems), **base)
    written = lowpass_angles(t, angles, quality.usable, opt.smooth_hz) if opt.smooth_hz else angles
    text = transcribe(waveform, sr, job.transcript)
    problems = list(quality.problems) + list(text.problems)
    if not text.words:
        why = "audio without speech: " + (
            "no word recognised" if text.source == "asr" else "no subtitle cue aligned"
        )
        return FileReport(status="failed", reason=why, problems=tuple(problems), **base)
    # Spans without word times (unaligned cues) are never inside an utterance.
    stretches = _subtract(quality.stretches, text.unaligned)
    pieces = _segments(job, stretches, quality.stretches, text.words, duration, problems)
    utterances = []
    with staged_folder(out) as stage:
        for name, start, end, words in pieces:
            record = _write_utterance(
                stage, name, job, start, end, words, waveform, sr, t, written,
                quality.usable, text.source, problems,
            )  # fmt: skip
            if record is not None:
                utterances.append(record)
    if not utterances:
        return FileReport(
            status="failed",
            reason="no utterance passed the checks" + (": " + problems[-1] if problems else ""),
            problems=tuple(problems),
            **base,
        )
    return FileReport(
        status="built", utterances=tuple(utterances), problems=tuple(problems), **base
    )


def _subtract(stretches: Sequence[Stretch], holes: Sequence[tuple[float, float]]) -> list[Stretch]:
    """``stretches`` minus the ``holes`` intervals."""
    out = list(stretches)
    for a, b in holes:
        nxt = []
        for s in out:
            if b <= s.start_s or a >= s.end_s:
                nxt.append(s)
                continue
            if a > s.start_s:
                nxt.append(Stretch(s.start_s, a))
            if b < s.end_s:
                nxt.append(Stretch(b, s.end_s))
        out = nxt
    return out


def _segments(
    job: _Job,
    stretches: Sequence[Stretch],
    track_stretches: Sequence[Stretch],
    words: Sequence[TimedWord],
    duration: float,
    problems: list[str],
) -> list[tuple[str, float, float, tuple[TimedWord, ...]]]:
    """``(name, start_s, end_s, words)`` of the utterances to write (video seconds)."""
    opt = job.options
    if opt.segment == "none":
        tol = opt.limits.max_gap_s
        whole = (
            len(stretches) == 1
            and stretches[0].start_s <= tol
            and stretches[0].end_s >= duration - tol
        )
        if not whole:
            problems.append(
                "--segment none keeps a video only when all of it is usable; "
                f"usable: {', '.join(f'{s.start_s:.2f}-{s.end_s:.2f} s' for s in stretches)}"
            )
            return []
        return [(job.stem, 0.0, duration, tuple(words))]
    rule = SplitRule(min_s=opt.min_s, max_s=opt.max_s)
    pieces = []
    for s in stretches:
        end = min(s.end_s, duration)
        inside = [w for w in words if w.start_s >= s.start_s and w.end_s <= end]
        crossing = [w for w in words if w.start_s < end and w.end_s > s.start_s and w not in inside]
        if crossing:
            problems.append(
                f"word(s) across the edge of usable video {s.start_s:.2f}-{end:.2f} s left out: "
                + repr(" ".join(w.word for w in crossing))
            )
        if not inside or end - s.start_s < opt.min_s:
            if inside:
                problems.append(
                    f"usable video {s.start_s:.2f}-{end:.2f} s shorter than min_s {opt.min_s:g} s"
                )
            continue
        rel = [Word(w.word, w.start_s - s.start_s, w.end_s - s.start_s) for w in inside]
        split = split_take(rel, end - s.start_s, rule)
        for skipped in split.skipped:
            problems.append(
                f"{s.start_s + skipped.start_s:.2f}-{s.start_s + skipped.end_s:.2f} s: "
                f"{skipped.reason}: {' '.join(w.word for w in skipped.words)!r}"
            )
        for seg in split.segments:
            a, b = s.start_s + seg.start_s, s.start_s + seg.end_s
            seg_words = tuple(w for w in inside if w.start_s >= a - 1e-9 and w.end_s <= b + 1e-9)
            pieces.append((a, b, seg_words))
    pieces.sort(key=lambda p: p[0])
    return [(f"{job.stem}_{k:03d}", a, b, w) for k, (a, b, w) in enumerate(pieces)]


def _write_utterance(
    stage: Path,
    name: str,
    job: _Job,
    start: float,
    end: float,
    words: tuple[TimedWord, ...],
    waveform: np.ndarray,
    sr: int,
    t: np.ndarray,
    angles: np.ndarray,
    usable: np.ndarray,
    source: str,
    problems: list[str],
) -> UtteranceRecord | None:
    """Write one utterance's files into ``stage`` and check the motion as the reader
    will; None (and a problem line) when it fails the check."""
    a, b = int(round(start * sr)), int(round(end * sr))
    rows = np.flatnonzero((t >= start - 1e-9) & (t < end - 1e-9))
    if rows.size < 2:
        problems.append(f"{name}: fewer than 2 video frames in {start:.2f}-{end:.2f} s: left out")
        return None
    csv_path = stage / f"{name}.headpose.csv"
    write_headpose_csv(
        csv_path, angles[rows], times=t[rows] - start, face_found=usable[rows], decimals=4
    )
    try:
        motion = read_headpose_csv(csv_path, max_gap_s=job.options.limits.max_gap_s)
    except BadInputError as err:
        csv_path.unlink()
        problems.append(f"{name}: head motion rejected by the reader ({err.reason}): left out")
        return None
    motion_s, audio_s = len(motion.angles) / motion.fps, (b - a) / sr
    if abs(motion_s - audio_s) > DEFAULT_MAX_LENGTH_MISMATCH_S:
        csv_path.unlink()
        problems.append(
            f"{name}: video frames cover {motion_s:.2f} s of {audio_s:.2f} s of audio: left out"
        )
        return None
    sf.write(stage / f"{name}.wav", np.clip(waveform[a:b], -1, 1), sr, subtype="PCM_16")
    rel = [(w.word, w.start_s - start, w.end_s - start) for w in words]
    write_word_tier(stage / f"{name}.TextGrid", rel, (b - a) / sr)
    transcript = " ".join(w.word for w in words)
    with atomic_file(stage / f"{name}.txt", "w") as f:
        f.write(transcript + "\n")
    conf = [w.confidence for w in words if w.confidence is not None]
    return UtteranceRecord(
        name=name,
        video=job.video,
        start_s=round(start, 6),
        end_s=round(end, 6),
        transcript_source=source,
        asr_confidence=round(float(np.mean(conf)), 4) if conf else None,
        face_fraction=round(float(np.mean(usable[rows])), 4),
        num_words=len(words),
        transcript=transcript,
    )
