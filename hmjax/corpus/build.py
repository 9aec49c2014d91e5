"""Shared corpus-build step: check audio and motion of each candidate, align their lengths.

Readers list candidates (:class:`Candidate`); :func:`build_corpus` checks each one in
worker processes and returns a :class:`~hmjax.corpus.records.Corpus` with every failure in
its report. Nothing is dropped silently: each candidate ends up kept or excluded.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hmjax.corpus.records import Corpus, Exclusion, Utterance, Word, exclusion_from_error
from hmjax.features.audio import read_wav
from hmjax.features.errors import BadInputError
from hmjax.features.headmotion import HEAD_FPS, load_head
from hmjax.features.parallel import parallel_map
from hmjax.features.prosody import frame_count

__all__ = ["DEFAULT_MAX_LENGTH_MISMATCH_S", "Candidate", "build_corpus", "check_candidate"]

DEFAULT_MAX_LENGTH_MISMATCH_S = 0.1


@dataclass(frozen=True)
class Candidate:
    """An utterance before its files are checked (all fields of :class:`Utterance`)."""

    id: str
    speaker: str
    session: str
    gender: str | None
    emotion: str | None
    wav_path: Path
    transcript: str
    words: tuple[Word, ...]
    head_path: Path
    head_format: str
    head_options: Mapping[str, Any] = field(default_factory=dict)


def check_candidate(
    candidate: Candidate, max_length_mismatch_s: float = DEFAULT_MAX_LENGTH_MISMATCH_S
) -> tuple[np.ndarray, int]:
    """Read and check a candidate's audio and motion; return ``(head, num_frames)``.

    Audio and motion lengths may differ by up to ``max_length_mismatch_s``; both are then
    trimmed to the shorter (``head`` is already trimmed).

    Raises:
        BadInputError: bad audio, bad motion, or a length mismatch beyond the tolerance.
    """
    waveform, sample_rate = read_wav(candidate.wav_path)
    head = load_head(candidate.head_path, candidate.head_format, **candidate.head_options).angles
    audio_s = waveform.size / sample_rate
    motion_s = head.shape[0] / HEAD_FPS
    if abs(audio_s - motion_s) > max_length_mismatch_s + 1e-9:
        raise BadInputError(
            candidate.head_path,
            f"length mismatch: audio {audio_s:.3f} s, motion {motion_s:.3f} s "
            f"(limit {max_length_mismatch_s:g} s)",
        )
    num_frames = min(head.shape[0], frame_count(waveform.size, sample_rate, HEAD_FPS))
    return head[:num_frames], num_frames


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
        kept.append(
            Utterance(
                id=candidate.id,
                speaker=candidate.speaker,
                session=candidate.session,
                gender=candidate.gender,
                emotion=candidate.emotion,
                wav_path=candidate.wav_path,
                transcript=candidate.transcript,
                words=candidate.words,
                head_path=candidate.head_path,
                head_format=candidate.head_format,
                num_frames=num_frames,
                head_options=dict(candidate.head_options),
                _head=head if keep_head else None,
            )
        )
    return Corpus(kept, report, root=root, layout=layout)
