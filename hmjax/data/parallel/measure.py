"""How well a word-by-word warp landed, measured on the audio: where the warped word
boundaries fall against the target's (DTW of log-mel spectra, banded) and how much F0
changes across each boundary."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import parselmouth

__all__ = ["dtw_path", "dtw_path_banded", "f0_change_cents", "measure_boundaries"]


class _Segment(NamedTuple):
    kind: str  # "word", "pause", "insert" (natural-only pause), "remove" (synthetic-only)
    src: tuple[float, float]
    tgt: tuple[float, float]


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
