"""What ``hmjax corpus from-video`` reports: per utterance, per file and for the whole run;
the options and the job of one video; where its outputs go."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from hmjax.data.video.quality import QualityLimits

__all__ = ["FileReport", "UtteranceRecord", "VideoCorpusReport"]


TRACKS = "video-tracks"


REPORT = "video_report.json"


_VERSION = 1  # bump when the outputs of a video change for the same inputs and options


_UTTERANCE_SUFFIXES = (".wav", ".headpose.csv", ".TextGrid", ".txt")


@dataclass(frozen=True)
class UtteranceRecord:
    """One utterance written: where it is in its video and how it was transcribed."""

    name: str
    video: str
    start_s: float
    end_s: float
    transcript_source: str  # "file" or "asr"
    asr_confidence: float | None  # mean posterior of its words (ASR only)
    face_fraction: float  # of its frames
    num_words: int
    transcript: str


@dataclass(frozen=True)
class FileReport:
    """What one input video gave.

    Attributes:
        video: the input path.
        stem: its name stem (utterance names start with it).
        status: ``"built"``, ``"unchanged"`` (skipped: outputs complete, inputs and options
            the same) or ``"failed"`` (nothing usable; ``reason`` says why).
        reason: the one-line reason when nothing was kept.
        utterances: the utterances written.
        problems: report lines (quality control, transcript, segments left out).
        duration_s, face_fraction: of the video.
        transcript: the transcript file used, or ``"asr"``.
        seconds: processing time of this run (0 when unchanged).
    """

    video: str
    stem: str
    status: str
    reason: str | None = None
    utterances: tuple[UtteranceRecord, ...] = ()
    problems: tuple[str, ...] = ()
    duration_s: float = 0.0
    face_fraction: float = 0.0
    transcript: str | None = None
    seconds: float = 0.0
    speaker: str = ""

    def line(self) -> str:
        """One report line: kept utterances, or why none."""
        if self.utterances:
            kept = sum(u.end_s - u.start_s for u in self.utterances)
            text = (
                f"{self.stem}: {len(self.utterances)} utterance(s), {kept:.1f} of "
                f"{self.duration_s:.1f} s kept"
            )
            if self.status == "unchanged":
                text += " (unchanged, skipped)"
            if self.problems:
                text += f"; {len(self.problems)} problem(s): " + "; ".join(self.problems)
            return text
        suffix = " (unchanged, skipped)" if self.status == "unchanged" else ""
        return (
            f"{self.stem}: no utterance{suffix}: {self.reason or 'nothing usable'} [{self.video}]"
        )


@dataclass(frozen=True)
class VideoCorpusReport:
    """The result of :func:`build_corpus`: one :class:`FileReport` per input video."""

    out_dir: Path
    files: tuple[FileReport, ...]
    report_path: Path
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def utterances(self) -> tuple[UtteranceRecord, ...]:
        return tuple(u for f in self.files for u in f.utterances)

    def summary(self) -> str:
        """Report lines: a header, then one line per file."""
        built = sum(f.status == "built" for f in self.files)
        same = sum(f.status == "unchanged" for f in self.files)
        seconds = sum(u.end_s - u.start_s for u in self.utterances)
        head = (
            f"{self.out_dir}: {len(self.utterances)} utterance(s), {seconds:.1f} s, from "
            f"{len(self.files)} video(s): {built} built, {same} unchanged (skipped), "
            f"{len(self.files) - built - same} without utterances"
        )
        if self.files and same == len(self.files):
            head += "; nothing to do (use --force to rebuild)"
        return "\n".join([head] + ["  " + f.line() for f in self.files])


class _Options(NamedTuple):
    speaker: str | None
    segment: str
    min_s: float
    max_s: float
    smooth_hz: float | None
    limits: QualityLimits


class _Job(NamedTuple):
    video: str
    stem: str
    out_dir: str
    transcript: str | None
    options: _Options
    force: bool
    progress: bool
