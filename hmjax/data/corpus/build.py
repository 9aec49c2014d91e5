"""Shared corpus-build step: check audio and motion of each candidate, align their lengths.

Readers list candidates (:class:`Candidate`); :func:`build_corpus` checks each one in
worker processes and returns a :class:`~hmjax.data.corpus.records.Corpus` with every failure in
its report. Nothing is dropped silently: each candidate ends up kept or excluded.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hmjax._util.errors import BadInputError, Exclusion, exclusion_from_error
from hmjax._util.workers import parallel_map
from hmjax.data.corpus.records import Corpus, Utterance, UtteranceInfo, Word
from hmjax.data.features.audio import read_wav
from hmjax.data.features.headmotion import HEAD_FPS, load_head
from hmjax.data.features.prosody import check_audio, frame_count

__all__ = [
    "DEFAULT_MAX_LENGTH_MISMATCH_S",
    "Candidate",
    "build_corpus",
    "check_candidate",
    "check_seconds",
]

DEFAULT_MAX_LENGTH_MISMATCH_S = 0.1


@dataclass(frozen=True)
class Candidate(UtteranceInfo):
    """An utterance before its files are checked: the :class:`UtteranceInfo` fields (with
    ``start_s``/``end_s`` for a segment of a long take), the head-motion reader's options,
    and the word alignment file ``words_path`` that errors about ``words`` name."""

    head_options: Mapping[str, Any] = field(default_factory=dict)
    words_path: Path | None = None

    def checked(self, num_frames: int, head: np.ndarray | None = None) -> Utterance:
        """The :class:`Utterance` once its files passed: ``num_frames`` and, to keep it in
        memory, the (num_frames, 3) ``head``."""
        return Utterance(
            **self.info(),
            num_frames=num_frames,
            head_options=dict(self.head_options),
            _head=head,
        )


def check_seconds(**tolerances: float) -> None:
    """Refuse a negative, NaN or infinite tolerance (ValueError) before reading any file."""
    for name, value in tolerances.items():
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
        if not ok or not 0 <= value < math.inf:
            raise ValueError(f"{name} must be a finite number of seconds >= 0, got {value!r}")


def check_candidate(
    candidate: Candidate, max_length_mismatch_s: float = DEFAULT_MAX_LENGTH_MISMATCH_S
) -> tuple[np.ndarray, int]:
    """Read and check a candidate's audio and motion; return ``(head, num_frames)``.

    The audio must pass :func:`hmjax.data.features.prosody.check_audio` (the check feature
    extraction makes, with the default Praat settings), so an utterance too short or at too
    low a sample rate for F0 analysis is excluded here. Audio and motion lengths may differ
    by up to ``max_length_mismatch_s``; both are then trimmed to the shorter (``head`` is
    already trimmed). Words must lie inside the audio, within the same tolerance.

    Raises:
        BadInputError: bad audio, bad motion, words outside the audio, or a length mismatch
            beyond the tolerance.
    """
    segment = {"start_s": candidate.start_s, "end_s": candidate.end_s}
    waveform, sample_rate = check_audio(
        *read_wav(candidate.wav_path, **segment), source=candidate.wav_path
    )
    audio_s = waveform.size / sample_rate
    for word in candidate.words:
        if not 0 <= word.start_s < word.end_s <= audio_s + max_length_mismatch_s + 1e-9:
            raise BadInputError(
                candidate.words_path or candidate.wav_path,
                f"word {word.word!r} at {word.start_s:.3f}-{word.end_s:.3f} s is not inside "
                f"the audio (0-{audio_s:.3f} s)",
            )
    head = load_head(
        candidate.head_path, candidate.head_format, **segment, **candidate.head_options
    ).angles
    motion_s = head.shape[0] / HEAD_FPS
    if abs(audio_s - motion_s) > max_length_mismatch_s + 1e-9:
        raise BadInputError(
            candidate.head_path,
            f"length mismatch: audio {audio_s:.3f} s, motion {motion_s:.3f} s "
            f"(limit {max_length_mismatch_s:g} s)",
        )
    num_frames = min(head.shape[0], frame_count(waveform.size, sample_rate, HEAD_FPS))
    return head[:num_frames], num_frames


def _on_grid(candidate: Candidate) -> Candidate:
    """A segment starting on the 120 fps grid, so its audio and motion start together (its
    words, relative to the start, move with it)."""
    start = round(candidate.start_s * HEAD_FPS) / HEAD_FPS
    shift = start - candidate.start_s
    if not shift:
        return candidate
    words = tuple(
        Word(w.word, max(0.0, w.start_s - shift), max(0.0, w.end_s - shift))
        for w in candidate.words
    )
    return dataclasses.replace(candidate, start_s=start, words=words)


def _check(job: tuple[Candidate, float]) -> tuple[np.ndarray, int] | Exclusion:
    candidate, tolerance = job
    try:
        return check_candidate(candidate, tolerance)
    except Exception as err:  # the build goes on; the report names the file and reason
        return exclusion_from_error(candidate.id, err)


def build_corpus(
    candidates: Sequence[Candidate],
    excluded: Sequence[Exclusion],
    *,
    root: Path,
    layout: str,
    max_length_mismatch_s: float = DEFAULT_MAX_LENGTH_MISMATCH_S,
    num_workers: int | None = 1,
    progress: bool = True,
    keep_head: bool = True,
) -> Corpus:
    """Check every candidate; keep the good ones (in order), report the others."""
    check_seconds(max_length_mismatch_s=max_length_mismatch_s)
    candidates = [_on_grid(c) for c in candidates]
    results: list[Any] = [None] * len(candidates)
    jobs = [(c, max_length_mismatch_s) for c in candidates]
    for i, result in parallel_map(
        _check, jobs, num_workers=num_workers, desc=f"reading {layout} corpus", progress=progress
    ):
        results[i] = result
    kept, report = [], list(excluded)
    for candidate, result in zip(candidates, results, strict=True):
        if isinstance(result, Exclusion):
            report.append(result)
            continue
        head, num_frames = result
        kept.append(candidate.checked(num_frames, head if keep_head else None))
    return Corpus(kept, report, root=root, layout=layout)
