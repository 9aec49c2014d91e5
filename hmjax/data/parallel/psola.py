"""Word-by-word PSOLA time alignment of synthetic speech onto natural timing (Sec. 4.1).

The paper builds a parallel corpus by re-speaking each natural sentence with TTS and
warping it so that every word, and every pause, spans the interval of the same word in
the natural recording; the warped speech is then aligned with the original head motion.
The warp keeps the synthetic F0: Praat's pitch-synchronous overlap-add (PSOLA) resynthesis
of a Manipulation whose DurationTier holds a constant ratio inside each word and pause.

The alignment is also *measured*: the output is aligned back to the input by dynamic time
warping of log-mel spectra, each synthetic word boundary is carried through that path, and
its distance to the target boundary is reported, with the F0 change in cents.
"""

from __future__ import annotations

import difflib
import re
from typing import NamedTuple

import numpy as np
import parselmouth
from parselmouth.praat import call
from scipy.signal import resample_poly

from hmjax.data.parallel.measure import _Segment, f0_change_cents, measure_boundaries

__all__ = [
    "AlignmentError",
    "AlignmentReport",
    "Word",
    "align",
    "normalise_word",
    "plan_segments",
    "resample",
]


Word = tuple[str, float, float]


class AlignmentError(ValueError):
    """The words cannot be aligned (bad times, no speech, mismatched transcripts)."""


class AlignmentReport(NamedTuple):
    """How well an aligned sentence matches its target timing.

    Attributes:
        boundary_errors_ms: |measured - target| per word boundary (starts and ends).
        median_error_ms: Median of ``boundary_errors_ms``.
        p90_error_ms: 90th percentile of ``boundary_errors_ms``.
        f0_change_cents: Median signed F0 change, output vs input, over frames voiced in
            both (the warp should leave it near zero).
        f0_abs_change_cents: Median absolute F0 change.
        duration_s: Output duration.
        target_duration_s: Requested duration.
        min_ratio: Smallest duration ratio (target / synthetic) of a word or pause.
        max_ratio: Largest duration ratio.
        inserted_pauses: Pauses present only in the natural speech (inserted as silence).
        removed_pauses: Pauses present only in the synthetic speech (removed).
        unmatched_words: Words of either transcript without a counterpart (merged into a
            neighbouring group and warped as one interval).
    """

    boundary_errors_ms: np.ndarray
    median_error_ms: float
    p90_error_ms: float
    f0_change_cents: float
    f0_abs_change_cents: float
    duration_s: float
    target_duration_s: float
    min_ratio: float
    max_ratio: float
    inserted_pauses: int
    removed_pauses: int
    unmatched_words: int


def resample(waveform: np.ndarray, sample_rate: int, target_rate: int) -> np.ndarray:
    """Polyphase resampling to ``target_rate`` (float32); a no-op at the same rate."""
    waveform = np.asarray(waveform, dtype=np.float32)
    if int(sample_rate) == int(target_rate):
        return waveform
    g = np.gcd(int(sample_rate), int(target_rate))
    return resample_poly(waveform, int(target_rate) // g, int(sample_rate) // g).astype(np.float32)


def normalise_word(word: str) -> str:
    """Lower-case letters/digits/apostrophes only; drops variant marks like ``WORD(2)``."""
    return re.sub(r"[^\w']", "", re.sub(r"\(\d+\)$", "", word)).lower()


def _check_words(words: list[Word], duration: float, what: str) -> list[Word]:
    out, previous = [], 0.0
    for item in words:
        if len(item) != 3:
            raise AlignmentError(f"{what}: expected (word, start_s, end_s), got {item!r}")
        word, start, end = str(item[0]), float(item[1]), float(item[2])
        if not (np.isfinite(start) and np.isfinite(end)) or end < start:
            raise AlignmentError(f"{what}: word {word!r} has bad times {start}..{end}")
        if start < previous - 1e-3 or end > duration + 0.02:
            raise AlignmentError(
                f"{what}: word {word!r} at {start:.3f}-{end:.3f} s is not in order or lies "
                f"outside the audio (0-{duration:.3f} s)"
            )
        start, end = max(start, previous), min(end, duration)
        out.append((word, start, max(end, start)))
        previous = max(end, start)
    if not out:
        raise AlignmentError(f"{what}: no words")
    return out


def _groups(src: list[Word], tgt: list[Word]) -> tuple[list[tuple[list, list]], int]:
    """Pair words of the two transcripts; unmatched words join a neighbouring group."""
    a = [normalise_word(w) for w, _, _ in src]
    b = [normalise_word(w) for w, _, _ in tgt]
    groups: list[tuple[list, list]] = []
    unmatched = 0
    matcher = difflib.SequenceMatcher(a=a, b=b, autojunk=False)
    for op, i1, i2, j1, j2 in matcher.get_opcodes():
        if op == "equal":
            groups.extend(([src[i]], [tgt[j1 + i - i1]]) for i in range(i1, i2))
            continue
        unmatched += max(i2 - i1, j2 - j1)
        if op == "replace":
            groups.append((list(src[i1:i2]), list(tgt[j1:j2])))
        elif groups:  # "delete"/"insert": merge into the previous group
            groups[-1][0].extend(src[i1:i2])
            groups[-1][1].extend(tgt[j1:j2])
        else:
            groups.append((list(src[i1:i2]), list(tgt[j1:j2])))
    # A group missing one side (leading insert/delete) joins the next one.
    merged: list[tuple[list, list]] = []
    carry: tuple[list, list] = ([], [])
    for s, t in groups:
        s, t = carry[0] + s, carry[1] + t
        if s and t and s[-1][2] > s[0][1] - 1.0 and t[-1][2] >= t[0][1]:
            merged.append((s, t))
            carry = ([], [])
        else:
            carry = (s, t)
    if carry[0] or carry[1]:
        if not merged:
            raise AlignmentError("the two transcripts have no words in common to align")
        merged[-1][0].extend(carry[0])
        merged[-1][1].extend(carry[1])
    # Zero-length groups (a token the engine did not voice, a zero-length corpus word)
    # join the previous group.
    final: list[tuple[list, list]] = []
    for s, t in merged:
        if final and (s[-1][2] - s[0][1] <= 0.0 or t[-1][2] - t[0][1] <= 0.0):
            final[-1][0].extend(s)
            final[-1][1].extend(t)
        else:
            final.append((s, t))
    return final, unmatched


def plan_segments(
    words: list[Word],
    target_words: list[Word],
    duration_s: float,
    target_duration_s: float,
    min_pause_s: float = 0.02,
) -> tuple[list[_Segment], int]:
    """Cut both timelines into matching word and pause segments covering them entirely.

    A pause shorter than ``min_pause_s`` counts as no pause; its time goes to the words on
    either side (the boundary sits at its middle).
    """
    src = _check_words(words, duration_s, "synthetic words")
    tgt = _check_words(target_words, target_duration_s, "target words")
    groups, unmatched = _groups(src, tgt)
    spans = [((s[0][1], max(w[2] for w in s)), (t[0][1], max(w[2] for w in t))) for s, t in groups]
    if spans[0][0][1] - spans[0][0][0] <= 0:
        raise AlignmentError("the synthetic speech has no voiced words")
    segments: list[_Segment] = []
    src_clock, tgt_clock = 0.0, 0.0
    bounds = spans + [((duration_s, duration_s), (target_duration_s, target_duration_s))]
    for index, ((s0, s1), (t0, t1)) in enumerate(bounds):
        src_gap, tgt_gap = s0 - src_clock, t0 - tgt_clock
        src_pause, tgt_pause = src_gap >= min_pause_s, tgt_gap >= min_pause_s
        word_s0, word_t0 = s0, t0  # where the next word starts on each timeline
        if src_pause and tgt_pause:
            segments.append(_Segment("pause", (src_clock, s0), (tgt_clock, t0)))
        elif src_pause:
            # Synthetic-only pause: removed; the target's sliver joins a neighbouring word.
            if segments:
                last = segments[-1]
                segments[-1] = last._replace(tgt=(last.tgt[0], t0))
            else:
                word_t0 = tgt_clock
            segments.append(_Segment("remove", (src_clock, s0), (word_t0, word_t0)))
        elif tgt_pause:
            # Natural-only pause: inserted as silence; the synthetic sliver joins a word.
            if segments:
                last = segments[-1]
                segments[-1] = last._replace(src=(last.src[0], s0))
            else:
                word_s0 = src_clock
            segments.append(_Segment("insert", (word_s0, word_s0), (tgt_clock, t0)))
        elif segments:  # neither: both slivers join the previous word
            last = segments[-1]
            segments[-1] = last._replace(src=(last.src[0], s0), tgt=(last.tgt[0], t0))
        else:  # slivers before the first word join it
            word_s0, word_t0 = src_clock, tgt_clock
        if index < len(spans):
            segments.append(_Segment("word", (word_s0, s1), (word_t0, t1)))
            src_clock, tgt_clock = s1, t1
    for seg in segments:
        if seg.kind == "word" and seg.tgt[1] - seg.tgt[0] <= 0:
            raise AlignmentError(
                f"target word interval {seg.tgt[0]:.3f}-{seg.tgt[1]:.3f} s has no duration"
            )
    return segments, unmatched


def _edit(waveform: np.ndarray, sr: int, segments: list[_Segment], ramp_s: float = 0.004):
    """Remove synthetic-only pauses, insert silence for natural-only ones.

    Speech next to an inserted silence gets a short ramp so the cut does not click.
    Returns the edited signal and each segment's [start, end] in edited time.
    """
    pieces: list[np.ndarray] = []
    edited: list[tuple[float, float]] = []
    clock = 0
    ramp = max(1, int(round(ramp_s * sr)))
    after_insert = False
    for seg in segments:
        if seg.kind == "remove":
            edited.append((clock / sr, clock / sr))
            continue
        if seg.kind == "insert":
            if pieces and pieces[-1].size:
                tail = pieces[-1][-ramp:]
                tail *= np.linspace(1.0, 0.0, tail.size, dtype=np.float32)
            piece = np.zeros(int(round((seg.tgt[1] - seg.tgt[0]) * sr)), np.float32)
        else:
            a, b = int(round(seg.src[0] * sr)), int(round(seg.src[1] * sr))
            piece = waveform[a:b].astype(np.float32).copy()
            if after_insert and piece.size:
                head = piece[:ramp]
                head *= np.linspace(0.0, 1.0, head.size, dtype=np.float32)
        after_insert = seg.kind == "insert"
        pieces.append(piece)
        edited.append((clock / sr, (clock + piece.size) / sr))
        clock += piece.size
    return (np.concatenate(pieces) if pieces else np.zeros(0, np.float32)), edited


def _duration_tier(segments, edited, total_s: float):
    tier = call("Create DurationTier", "warp", 0.0, total_s)
    ratios = []
    for seg, (a, b) in zip(segments, edited, strict=True):
        length = b - a
        if length <= 0:
            continue
        ratio = (seg.tgt[1] - seg.tgt[0]) / length
        ratios.append(ratio)
        # The tier interpolates linearly between points: two points just inside each edge
        # keep the ratio constant over the segment (Sec. 4.1: per-word warping).
        edge = min(0.0005, length / 4)
        call(tier, "Add point", a + edge, ratio)
        call(tier, "Add point", b - edge, ratio)
    return tier, ratios


def _warp(signal: np.ndarray, sr: int, tier, pitch_floor: float, pitch_ceiling: float):
    sound = parselmouth.Sound(signal.astype(np.float64), sampling_frequency=sr)
    manipulation = call(sound, "To Manipulation", 0.01, pitch_floor, pitch_ceiling)
    call([manipulation, tier], "Replace duration tier")
    out = call(manipulation, "Get resynthesis (overlap-add)")
    return np.asarray(out.values[0], dtype=np.float32)


def _measure(waveform, out, sr, segments, src_t, sides):
    """DTW boundary measurement on the parts of both signals that have a counterpart.

    An inserted pause (natural-only) has no counterpart in the synthetic speech, and a
    removed one (synthetic-only) none in the output: left in, DTW may match them to any
    quiet frame. Both are cut at their planned places before DTW and the times mapped
    back, so the measurement still sees a pause of the wrong length (it shifts every later
    word) while DTW compares only like with like.
    """
    src_keep = np.ones(waveform.size, bool)
    out_keep = np.ones(out.size, bool)
    src_knots, src_cut_knots, out_cuts, planned = [], [], [], []
    src_removed = out_removed = 0.0
    for seg in segments:
        s0, s1 = (int(round(t * sr)) for t in seg.src)
        o0, o1 = (int(round(t * sr)) for t in seg.tgt)
        if seg.kind == "insert":
            out_keep[o0:o1] = False
            out_cuts.append((o0 / sr - out_removed, (o1 - o0) / sr))
            out_removed += (o1 - o0) / sr
            continue
        if seg.kind == "remove":
            src_keep[s0:s1] = False
            src_knots += [s0 / sr, s1 / sr]
            src_cut_knots += [s0 / sr - src_removed] * 2
            src_removed += (s1 - s0) / sr
            continue
        src_knots += [s0 / sr, s1 / sr]
        src_cut_knots += [s0 / sr - src_removed, s1 / sr - src_removed]
        planned.append(
            (
                s0 / sr - src_removed,
                s1 / sr - src_removed,
                o0 / sr - out_removed,
                o1 / sr - out_removed,
            )
        )
    cut_t = np.interp(src_t, src_knots, src_cut_knots)
    found = measure_boundaries(waveform[src_keep], out[out_keep], sr, cut_t, sides, planned)
    result = found.copy()
    is_start = np.asarray(sides) == "start"
    for at, length in out_cuts:
        # A start at the cut lies after the inserted pause, an end before it.
        later = (found > at + 1e-6) | (np.abs(found - at) <= 1e-6) & is_start
        result = np.where(later, result + length, result)
    return result


def align(
    waveform: np.ndarray,
    sample_rate: int,
    words: list[Word],
    target_words: list[Word],
    target_duration_s: float,
    *,
    pitch_floor: float = 75.0,
    pitch_ceiling: float = 600.0,
    min_pause_s: float = 0.02,
    measure: bool = True,
) -> tuple[np.ndarray, AlignmentReport]:
    """Warp synthetic speech so each word and pause spans its natural interval (Sec. 4.1).

    Args:
        waveform: Synthetic speech (N,), mono. Resample it to the natural recording's rate
            first (`resample`) when the rates differ.
        sample_rate: Its sample rate; the output has the same rate.
        words: (word, start_s, end_s) of the synthetic speech (from `hmjax.data.tts`).
        target_words: (word, start_s, end_s) of the same sentence in the natural recording.
        target_duration_s: Duration of the natural recording.
        pitch_floor: Pitch floor for Praat's pulse analysis (Hz).
        pitch_ceiling: Pitch ceiling (Hz).
        min_pause_s: Gaps shorter than this are not pauses.
        measure: Measure boundary error by DTW and F0 change (costs ~2x the warp).

    Returns:
        (aligned waveform float32 of exactly round(target_duration_s * rate) samples,
        `AlignmentReport`).

    Raises:
        AlignmentError: bad or unordered times, empty words, no speech.
    """
    waveform = np.asarray(waveform, dtype=np.float32)
    if waveform.ndim != 1 or waveform.size == 0:
        raise AlignmentError(f"waveform must be mono and non-empty, got shape {waveform.shape}")
    if not np.isfinite(waveform).all():
        raise AlignmentError("waveform contains NaN or inf")
    if not target_duration_s > 0:
        raise AlignmentError(f"target duration must be positive, got {target_duration_s}")
    sr = int(sample_rate)
    duration = waveform.size / sr
    segments, unmatched = plan_segments(
        words, target_words, duration, float(target_duration_s), min_pause_s
    )
    edited, spans = _edit(waveform, sr, segments)
    tier, ratios = _duration_tier(segments, spans, edited.size / sr)
    out = _warp(edited, sr, tier, pitch_floor, pitch_ceiling)
    n = int(round(target_duration_s * sr))
    out = out[:n] if out.size >= n else np.pad(out, (0, n - out.size))

    errors = np.zeros(0)
    cents = np.zeros(0)
    if measure:
        src_t, tgt_t, sides = [], [], []
        for seg in segments:
            if seg.kind == "word":
                src_t += list(seg.src)
                tgt_t += list(seg.tgt)
                sides += ["start", "end"]
        found = _measure(waveform, out, sr, segments, np.asarray(src_t), sides)
        errors = np.abs(found - np.asarray(tgt_t)) * 1000.0
        cents = f0_change_cents(waveform, out, sr, segments, pitch_floor, pitch_ceiling)
    nan = float("nan")
    report = AlignmentReport(
        boundary_errors_ms=errors,
        median_error_ms=float(np.median(errors)) if errors.size else nan,
        p90_error_ms=float(np.percentile(errors, 90)) if errors.size else nan,
        f0_change_cents=float(np.median(cents)) if cents.size else nan,
        f0_abs_change_cents=float(np.median(np.abs(cents))) if cents.size else nan,
        duration_s=out.size / sr,
        target_duration_s=float(target_duration_s),
        min_ratio=float(min(ratios)),
        max_ratio=float(max(ratios)),
        inserted_pauses=sum(s.kind == "insert" for s in segments),
        removed_pauses=sum(s.kind == "remove" for s in segments),
        unmatched_words=unmatched,
    )
    return out, report
