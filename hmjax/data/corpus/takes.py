"""Long takes into utterances: cut at the pauses of the transcript, then list the candidates.

Full-body corpora (BEAT, BEAT2, GENEA, ZEGGS) record takes of one to ten minutes; the
model, like the paper's IEMOCAP protocol, wants utterances of a few seconds. A take's
word intervals (seconds from the start of its audio) say where the speaker pauses.
:func:`split_take` cuts there:

1. every pause of at least ``pause_s`` ends an utterance;
2. a piece longer than ``max_s`` is cut again at its longest pause of at least
   ``min_pause_s`` (then the longest of each half, ...);
3. a piece shorter than ``min_s`` is joined to the neighbour across the shorter pause,
   if that pause is below ``join_pause_s`` and the joined piece fits in ``max_s``;
   what still cannot stand alone (an isolated "okay" between long silences) is reported.

A segment runs from ``margin_s`` before its first word to ``margin_s`` after its last one,
but never past the middle of the pause to the next word, so neighbouring segments never
overlap and every cut lies inside a pause. Every word ends up in exactly one segment or in
one :class:`SkippedWords` with the reason; nothing is lost silently.

:func:`take_candidates` turns one take's segments into
:class:`~hmjax.data.corpus.build.Candidate` utterances ``<take stem>_<k:03d>`` (``[start_s,
end_s)`` of the take's audio and motion, words relative to ``start_s``) for
:func:`~hmjax.data.corpus.build.build_corpus`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from hmjax._util.errors import BadInputError, Exclusion, exclusion_from_error
from hmjax.data.corpus.build import Candidate, build_corpus
from hmjax.data.corpus.records import Corpus, Word
from hmjax.data.features.audio import audio_info
from hmjax.data.features.headmotion import HEAD_FPS

__all__ = [
    "build_takes",
    "DEFAULT_SPLIT",
    "Segment",
    "SkippedWords",
    "SplitRule",
    "Take",
    "TakeSplit",
    "split_take",
    "take_candidates",
]


class SplitRule(NamedTuple):
    """How :func:`split_take` cuts a take (seconds).

    Attributes:
        min_s, max_s: shortest and longest segment, margins included (1-15 s).
        pause_s: a pause at least this long always ends an utterance.
        min_pause_s: the shortest pause a too-long piece may be cut at.
        join_pause_s: a too-short piece is never joined across a pause this long or longer.
        margin_s: silence kept before the first and after the last word (at most half the
            pause to the neighbouring word).
    """

    min_s: float = 1.0
    max_s: float = 15.0
    pause_s: float = 0.5
    min_pause_s: float = 0.15
    join_pause_s: float = 1.0
    margin_s: float = 0.2

    def check(self) -> SplitRule:
        """Raise ``ValueError`` for an inconsistent rule (a caller's mistake); return self."""
        for name, value in self._asdict().items():
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise ValueError(f"{name} must be a number of seconds, got {value!r}")
            if not 0 <= value < math.inf:
                raise ValueError(f"{name} must be a finite number of seconds >= 0, got {value!r}")
        if not 0 < self.min_s < self.max_s:
            raise ValueError(f"need 0 < min_s < max_s, got {self.min_s!r} and {self.max_s!r}")
        if not 0 < self.min_pause_s <= self.pause_s <= self.join_pause_s:
            raise ValueError(
                "need 0 < min_pause_s <= pause_s <= join_pause_s, got "
                f"{self.min_pause_s!r}, {self.pause_s!r}, {self.join_pause_s!r}"
            )
        return self


DEFAULT_SPLIT = SplitRule()


class Segment(NamedTuple):
    """One utterance of a take: ``[start_s, end_s)`` seconds of the take, its words
    relative to ``start_s``."""

    start_s: float
    end_s: float
    words: tuple[Word, ...]

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


class SkippedWords(NamedTuple):
    """Words of a take that no segment holds: where (seconds of the take), which, and why."""

    start_s: float
    end_s: float
    words: tuple[Word, ...]
    reason: str


class TakeSplit(NamedTuple):
    """What :func:`split_take` made of a take: segments in time order, and what was left."""

    segments: tuple[Segment, ...]
    skipped: tuple[SkippedWords, ...]


def split_take(
    words: Iterable[Word | tuple[str, float, float]],
    duration_s: float,
    rule: SplitRule = DEFAULT_SPLIT,
    **overrides: float,
) -> TakeSplit:
    """Cut a take into segments at the pauses between its words (see the module docstring).

    Args:
        words: ``(word, start_s, end_s)`` intervals, seconds from the start of the take
            (any order; sorted by start here).
        duration_s: length of the take (its audio).
        rule: the cutting rule; keyword ``overrides`` replace its fields
            (``split_take(words, 60.0, max_s=8.0)``).

    Returns:
        A :class:`TakeSplit`: every word is in exactly one segment or one skipped group.
        Words without duration or outside ``[0, duration_s]`` are skipped with that reason.

    Raises:
        ValueError: an inconsistent rule or a negative/NaN duration.
    """
    rule = rule._replace(**overrides).check() if overrides else rule.check()
    if not isinstance(duration_s, int | float) or not 0 <= duration_s < math.inf:
        raise ValueError(f"duration_s must be a finite number of seconds >= 0, got {duration_s!r}")
    skipped: list[SkippedWords] = []
    usable: list[Word] = []
    for w in sorted((Word(str(w[0]), float(w[1]), float(w[2])) for w in words), key=_start):
        if not w.end_s > w.start_s:
            skipped.append(SkippedWords(w.start_s, w.end_s, (w,), "word without duration"))
        elif w.start_s < 0 or w.end_s > duration_s + 1e-9:
            reason = f"word outside the take (0-{duration_s:.3f} s)"
            skipped.append(SkippedWords(w.start_s, w.end_s, (w,), reason))
        else:
            usable.append(w)
    if not usable:
        return TakeSplit((), tuple(skipped))
    # Runs of words with no cuttable pause inside; ``gaps[i]`` is the pause before run i+1.
    runs: list[list[Word]] = [[usable[0]]]
    ends = [usable[0].end_s]
    gaps: list[float] = []
    for w in usable[1:]:
        gap = w.start_s - ends[-1]
        if gap >= rule.min_pause_s:
            runs.append([w])
            gaps.append(gap)
            ends.append(w.end_s)
        else:
            runs[-1].append(w)
            ends[-1] = max(ends[-1], w.end_s)
    bounds = _segment_bounds(runs, ends, duration_s, rule.margin_s)

    def span(first: int, last: int) -> float:
        return bounds[last][1] - bounds[first][0]

    # Step 1: utterances end at every pause >= pause_s.
    pieces: list[tuple[int, int]] = []
    first = 0
    for i, gap in enumerate(gaps):
        if gap >= rule.pause_s:
            pieces.append((first, i))
            first = i + 1
    pieces.append((first, len(runs) - 1))
    # Step 2: too long -> cut at the longest inner pause, recursively.
    cut: list[tuple[int, int]] = []
    too_long: set[tuple[int, int]] = set()
    stack = list(reversed(pieces))
    while stack:
        a, b = stack.pop()
        if span(a, b) <= rule.max_s + 1e-9:
            cut.append((a, b))
        elif a == b:
            cut.append((a, b))
            too_long.add((a, b))
        else:
            k = max(range(a, b), key=lambda i: (gaps[i], -abs((i + 0.5) - (a + b) / 2)))
            stack += [(k + 1, b), (a, k)]
    # Step 3: too short -> join across the shorter (joinable) pause while it fits.
    merged = True
    while merged:
        merged = False
        for j, (a, b) in enumerate(cut):
            if (a, b) in too_long or span(a, b) >= rule.min_s - 1e-9:
                continue
            options = []
            if j > 0 and cut[j - 1] not in too_long:
                options.append((gaps[a - 1], j - 1))
            if j + 1 < len(cut) and cut[j + 1] not in too_long:
                options.append((gaps[b], j))
            for gap, left in sorted(options):
                joined = (cut[left][0], cut[left + 1][1])
                if gap < rule.join_pause_s and span(*joined) <= rule.max_s + 1e-9:
                    cut[left : left + 2] = [joined]
                    merged = True
                    break
            if merged:
                break
    segments = []
    for a, b in cut:
        words_ab = tuple(w for run in runs[a : b + 1] for w in run)
        start, end = bounds[a][0], bounds[b][1]
        if (a, b) in too_long:
            reason = (
                f"continuous speech of {end - start:.2f} s, longer than max_s "
                f"{rule.max_s:g} s, with no pause of {rule.min_pause_s:g} s or more to cut at"
            )
            skipped.append(SkippedWords(start, end, words_ab, reason))
        elif end - start < rule.min_s - 1e-9:
            reason = (
                f"too short for an utterance ({end - start:.2f} s < min_s {rule.min_s:g} s) "
                f"and no neighbour to join across a pause under {rule.join_pause_s:g} s "
                f"within max_s {rule.max_s:g} s"
            )
            skipped.append(SkippedWords(start, end, words_ab, reason))
        else:
            relative = tuple(Word(w.word, w.start_s - start, w.end_s - start) for w in words_ab)
            segments.append(Segment(start, end, relative))
    return TakeSplit(tuple(segments), tuple(sorted(skipped, key=lambda s: s.start_s)))


def _start(w: Word) -> tuple[float, float]:
    return (w.start_s, w.end_s)


def _segment_bounds(
    runs: Sequence[Sequence[Word]], ends: Sequence[float], duration_s: float, margin_s: float
) -> list[tuple[float, float]]:
    """``(start, end)`` of each run with its margins, capped at the middle of the pauses."""
    bounds = []
    for i, run in enumerate(runs):
        first = run[0].start_s
        left = 0.0 if i == 0 else (ends[i - 1] + first) / 2
        right = duration_s if i == len(runs) - 1 else (ends[i] + runs[i + 1][0].start_s) / 2
        bounds.append((max(first - margin_s, left), min(ends[i] + margin_s, right)))
    return bounds


@dataclass(frozen=True)
class Take:
    """A long recording and what all of its utterances share.

    Attributes:
        stem: the take's file stem; utterances are ``<stem>_<k:03d>``.
        speaker, session, gender, emotion: as in :class:`~hmjax.data.corpus.records.UtteranceInfo`.
        wav_path, head_path, head_format, head_options: the take's audio and motion files.
        words: the take's word intervals, seconds from the start of its audio.
        words_path: the file the words come from (named in errors).
    """

    stem: str
    speaker: str
    session: str
    gender: str | None
    emotion: str | None
    wav_path: Path
    head_path: Path
    head_format: str
    words: tuple[Word, ...]
    words_path: Path | None = None
    head_options: Mapping[str, Any] = field(default_factory=dict)


def take_candidates(
    take: Take, rule: SplitRule = DEFAULT_SPLIT
) -> tuple[list[Candidate], list[Exclusion]]:
    """Split a take (its length from the audio header) into utterance candidates.

    Segment bounds are moved to the nearest frame of the 120 fps grid (by at most 1/240 s,
    still inside the pause), so the utterance's audio and motion start together; its words
    are relative to that start.

    Returns:
        ``(candidates, exclusions)``: one :class:`~hmjax.data.corpus.build.Candidate` per
        segment, id ``<stem>_<k:03d>`` (k from 0, in time order), and one exclusion per
        group of skipped words (item ``"<stem> <start>-<end> s"``) or, when the audio
        header cannot be read, one for the whole take.
    """
    try:
        num_samples, rate = audio_info(take.wav_path)
    except BadInputError as err:
        return [], [exclusion_from_error(take.stem, err)]
    split = split_take(take.words, num_samples / rate, rule)
    excluded = [
        Exclusion(
            f"{take.stem} {s.start_s:.2f}-{s.end_s:.2f} s",
            f"{s.reason}: {' '.join(w.word for w in s.words)!r}"
            + (f" [{take.words_path}]" if take.words_path else ""),
        )
        for s in split.skipped
    ]
    candidates = []
    for k, seg in enumerate(split.segments):
        start = round(seg.start_s * HEAD_FPS) / HEAD_FPS
        end = round(seg.end_s * HEAD_FPS) / HEAD_FPS
        shift = start - seg.start_s
        words = tuple(Word(w.word, w.start_s - shift, w.end_s - shift) for w in seg.words)
        candidates.append(
            Candidate(
                id=f"{take.stem}_{k:03d}",
                speaker=take.speaker,
                session=take.session,
                gender=take.gender,
                emotion=take.emotion,
                wav_path=take.wav_path,
                transcript=" ".join(w.word for w in words),
                words=words,
                head_path=take.head_path,
                head_format=take.head_format,
                head_options=dict(take.head_options),
                words_path=take.words_path,
                start_s=start,
                end_s=end,
            )
        )
    return candidates, excluded


def build_takes(
    takes: Iterable[Take],
    excluded: Iterable[Exclusion],
    rule: SplitRule = DEFAULT_SPLIT,
    *,
    root: Path,
    layout: str,
    **options: Any,
) -> Corpus:
    """The corpus of a release's takes: each split by :func:`take_candidates`, then read
    and checked by :func:`~hmjax.data.corpus.build.build_corpus` (``options``: its tolerance,
    workers, progress, ``keep_head``); ``excluded``: what the reader already left out."""
    candidates, report = [], list(excluded)
    for take in takes:
        found, skipped = take_candidates(take, rule)
        candidates += found
        report += skipped
    return build_corpus(candidates, report, root=root, layout=layout, **options)
