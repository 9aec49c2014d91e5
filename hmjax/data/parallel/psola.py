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


class _Segment(NamedTuple):
    kind: str  # "word", "pause", "insert" (natural-only pause), "remove" (synthetic-only)
    src: tuple[float, float]
    tgt: tuple[float, float]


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


def _mel_filters(sr: int, n_fft: int, n_mels: int) -> np.ndarray:
    mel = lambda f: 2595.0 * np.log10(1.0 + f / 700.0)
    edges = 700.0 * (10 ** (np.linspace(mel(60.0), mel(sr / 2 * 0.95), n_mels + 2) / 2595.0) - 1)
    freqs = np.fft.rfftfreq(n_fft, 1.0 / sr)
    lo, mid, hi = edges[:-2, None], edges[1:-1, None], edges[2:, None]
    return np.maximum(0.0, np.minimum((freqs - lo) / (mid - lo), (hi - freqs) / (hi - mid)))


def _logmel(x: np.ndarray, sr: int, hop: int, n_mels: int = 60) -> np.ndarray:
    """Log-mel spectrum (frames, n_mels), 40 ms Hann frames centred every ``hop`` samples."""
    n_fft = 1 << int(np.ceil(np.log2(0.04 * sr)))
    padded = np.pad(x.astype(np.float64), n_fft // 2)
    count = 1 + (padded.size - n_fft) // hop
    index = np.arange(n_fft)[None, :] + hop * np.arange(count)[:, None]
    power = np.abs(np.fft.rfft(padded[index] * np.hanning(n_fft), axis=1)) ** 2
    mel = power @ _mel_filters(sr, n_fft, n_mels).T
    # Floor 60 dB below the loudest frame: silence of any kind looks the same.
    return np.log(np.maximum(mel, mel.max() * 1e-6 + 1e-20))


def dtw_path(cost: np.ndarray) -> np.ndarray:
    """Minimal-cost monotone path through ``cost`` (steps (1,1), (1,0), (0,1)).

    Cells set to ``inf`` are forbidden (a band). Vectorised over anti-diagonals.
    Returns the path as an (L, 2) array of (i, j) from (0, 0) to the last cell.
    """
    n, m = cost.shape
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for d in range(2, n + m + 1):  # i + j == d over the 1-based padded grid
        i = np.arange(max(1, d - m), min(n, d - 1) + 1)
        j = d - i
        best = np.minimum(np.minimum(acc[i - 1, j - 1], acc[i - 1, j]), acc[i, j - 1])
        acc[i, j] = cost[i - 1, j - 1] + best
    if not np.isfinite(acc[n, m]):
        raise ValueError("no monotone path inside the allowed cells")
    path = [(n, m)]
    i, j = n, m
    while i > 1 or j > 1:
        steps = [(i - 1, j - 1), (i - 1, j), (i, j - 1)]
        i, j = min((step for step in steps if step[0] >= 1 and step[1] >= 1), key=lambda c: acc[c])
        path.append((i, j))
    return np.asarray(path[::-1]) - 1


def dtw_path_banded(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """`dtw_path` of the Euclidean cost between frames of ``a`` and ``b``, inside a band.

    Row ``i`` may use columns ``lo[i]..hi[i]`` (inclusive, made non-decreasing). Only the
    band is computed, so memory grows with the utterance's length, not its square. Each
    row is one vectorised min-plus scan: with ``C`` the running sum of the row's costs and
    ``d`` the best of the cells above and above-left,
    ``acc[j] = C[j] + min_{k<=j}(d[k] - C[k-1])``.
    """
    n, m = len(a), len(b)
    lo = np.maximum.accumulate(np.clip(np.asarray(lo).astype(int), 0, m - 1))
    hi = np.maximum.accumulate(np.clip(np.asarray(hi).astype(int), 0, m - 1))
    lo[0], hi[-1] = 0, m - 1
    hi = np.maximum(hi, lo)
    hi[:-1] = np.maximum(hi[:-1], lo[1:] - 1)  # consecutive rows must touch
    rows: list[np.ndarray] = []
    b2 = (b**2).sum(1)
    for i in range(n):
        cols = np.arange(lo[i], hi[i] + 1)
        c = np.sqrt(np.maximum((a[i] ** 2).sum() + b2[cols] - 2 * (b[cols] @ a[i]), 0.0))
        if i == 0:
            d = np.full(cols.size, np.inf)
            d[0] = 0.0
        else:
            prev, plo = rows[-1], lo[i - 1]
            k = cols - plo
            up = np.where((k >= 0) & (k < prev.size), prev[np.clip(k, 0, prev.size - 1)], np.inf)
            k = k - 1
            diag = np.where((k >= 0) & (k < prev.size), prev[np.clip(k, 0, prev.size - 1)], np.inf)
            d = np.minimum(up, diag)
        csum = np.cumsum(c)
        before = np.concatenate([[0.0], csum[:-1]])
        rows.append(csum + np.minimum.accumulate(d - before))

    def acc(i: int, j: int) -> float:
        k = j - lo[i]
        return rows[i][k] if 0 <= k < rows[i].size else np.inf

    if not np.isfinite(acc(n - 1, m - 1)):
        raise ValueError("no monotone path inside the band")
    path = [(n - 1, m - 1)]
    i, j = n - 1, m - 1
    while i > 0 or j > 0:
        steps = [(i - 1, j - 1), (i - 1, j), (i, j - 1)]
        i, j = min((st for st in steps if st[0] >= 0 and st[1] >= 0), key=lambda st: acc(*st))
        path.append((i, j))
    return np.asarray(path[::-1])


def measure_boundaries(
    source: np.ndarray,
    output: np.ndarray,
    sr: int,
    source_times: np.ndarray,
    sides: list[str],
    planned: list[tuple[float, float, float, float]] | None = None,
    hop_s: float = 0.005,
    band_s: float = 0.1,
) -> np.ndarray:
    """Where the source instants ``source_times`` ended up in ``output``, found by DTW.

    Both signals are compared as log-mel spectra at a ``hop_s`` hop and aligned by dynamic
    time warping; each source instant is carried through the path. A word start takes the
    last output frame matched to its source frame, a word end the first one (a pause
    inserted right there is a vertical run of the path and belongs to neither word).

    Args:
        source: The signal before warping.
        output: The warped signal (same rate).
        sr: Sample rate.
        source_times: Instants of ``source`` (s).
        sides: ``"start"`` or ``"end"`` per instant.
        planned: (src_start, src_end, out_start, out_end) pieces of the intended warp; the
            path is kept within ``band_s`` of it (unconstrained DTW can swap look-alike
            pauses); an error at the band edge reads as about ``band_s``.
        hop_s: Frame hop.
        band_s: Half-width of the band (s).

    Returns:
        The output instant (s) of each source instant.
    """
    hop = max(1, int(round(hop_s * sr)))
    a, b = _logmel(source, sr, hop), _logmel(output, sr, hop)
    a = (a - a.mean()) / (a.std() + 1e-8)
    b = (b - b.mean()) / (b.std() + 1e-8)
    if planned:
        lo = np.full(len(a), np.inf)
        hi = np.full(len(a), -np.inf)
        for s0, s1, o0, o1 in planned:
            count = int(max(abs(s1 - s0), abs(o1 - o0)) / hop_s * 2) + 2
            rows = np.clip(np.round(np.linspace(s0, s1, count) / hop_s).astype(int), 0, len(a) - 1)
            cols = np.linspace(o0, o1, count) / hop_s
            np.minimum.at(lo, rows, cols)
            np.maximum.at(hi, rows, cols)
        seen = np.isfinite(lo)  # rows the plan skipped take their neighbours' range
        index = np.arange(len(a))
        lo = np.interp(index, index[seen], lo[seen])
        hi = np.interp(index, index[seen], hi[seen])
        band = band_s / hop_s
        path = dtw_path_banded(a, b, np.floor(lo - band), np.ceil(hi + band))
    else:
        path = dtw_path_banded(a, b, np.zeros(len(a)), np.full(len(a), len(b) - 1))
    out = np.empty(len(source_times))
    for k, (t, side) in enumerate(zip(source_times, sides, strict=True)):
        frame = min(int(round(t / hop_s)), len(a) - 1)
        matched = path[path[:, 0] == frame, 1]
        out[k] = (matched.max() if side == "start" else matched.min()) * hop_s
    return out


def _f0(x: np.ndarray, sr: int, floor: float, ceiling: float):
    pitch = parselmouth.Sound(x.astype(np.float64), sampling_frequency=sr).to_pitch_ac(
        time_step=0.01, pitch_floor=floor, pitch_ceiling=ceiling
    )
    return pitch.xs(), pitch.selected_array["frequency"]


def f0_change_cents(
    source: np.ndarray,
    output: np.ndarray,
    sr: int,
    segments: list[_Segment],
    pitch_floor: float = 75.0,
    pitch_ceiling: float = 600.0,
) -> np.ndarray:
    """F0 change (cents) of ``output`` vs ``source`` on frames voiced in both.

    Output frame times are mapped back to source time through the planned warp.
    """
    t_out, f_out = _f0(output, sr, pitch_floor, pitch_ceiling)
    t_src, f_src = _f0(source, sr, pitch_floor, pitch_ceiling)
    keep = [s for s in segments if s.kind in ("word", "pause")]
    knots_t = np.array([s.tgt[0] for s in keep] + [keep[-1].tgt[1]])
    knots_s = np.array([s.src[0] for s in keep] + [keep[-1].src[1]])
    mapped = np.interp(t_out, knots_t, knots_s)
    nearest = np.clip(np.round((mapped - t_src[0]) / 0.01).astype(int), 0, len(t_src) - 1)
    ref = f_src[nearest]
    both = (f_out > 0) & (ref > 0)
    return 1200.0 * np.log2(f_out[both] / ref[both])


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
