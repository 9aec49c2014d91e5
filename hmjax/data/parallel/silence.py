"""Fill digital silence with natural-sounding background noise (Sec. 4.1).

TTS output and PSOLA-inserted pauses contain stretches of (near-)digital zeros that the
natural recordings never have; they break Praat's F0 and intensity (log of zero) and give
the models a feature value no natural sentence shows. Each such run is filled with noise
whose spectrum and level match the quiet frames of the natural recording (LPC-shaped
white noise), faded in and out so no click or voicing appears.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_toeplitz
from scipy.signal import lfilter

from hmjax.data.parallel.psola import resample

DEFAULT_NOISE_RMS = 10 ** (-60 / 20)  # -60 dBFS when there is no reference recording


def zero_runs(
    waveform: np.ndarray, sample_rate: int, threshold: float = 1e-4, min_run_s: float = 0.010
) -> list[tuple[int, int]]:
    """[start, end) sample ranges where |x| < threshold for at least ``min_run_s``."""
    quiet = np.abs(np.asarray(waveform)) < threshold
    edges = np.diff(np.concatenate([[0], quiet.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    min_len = int(round(min_run_s * sample_rate))
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True) if b - a >= min_len]


def _frames(x: np.ndarray, size: int, hop: int) -> np.ndarray:
    count = 1 + max(0, (x.size - size) // hop)
    return x[np.arange(size)[None, :] + hop * np.arange(count)[:, None]]


def noise_model(
    reference: np.ndarray, sample_rate: int, order: int = 12, quantile: float = 0.1
) -> tuple[np.ndarray, float]:
    """LPC polynomial and RMS of the quietest frames of a natural recording.

    Frames of digital zero are skipped; the LPC poles are pulled inwards (bandwidth
    expansion) so a hum in the background cannot become a periodic, voiced-looking tone.

    Returns:
        (a, rms): denominator polynomial ``a`` (a[0] == 1) and the target RMS.
    """
    x = np.asarray(reference, dtype=np.float64)
    size, hop = int(0.025 * sample_rate), int(0.010 * sample_rate)
    if x.size < size:
        raise ValueError(f"reference recording too short ({x.size} samples) for a noise model")
    frames = _frames(x, size, hop)
    rms = np.sqrt((frames**2).mean(axis=1))
    live = rms > 1e-5  # not digital silence
    if live.sum() < 3:
        raise ValueError("reference recording has no non-silent frames to model noise from")
    cutoff = np.quantile(rms[live], quantile)
    quiet = frames[live & (rms <= cutoff)] * np.hanning(size)
    r = np.array([(quiet[:, : size - k] * quiet[:, k:]).sum() for k in range(order + 1)])
    r[0] *= 1.0 + 1e-6  # white-noise floor keeps the system well conditioned
    coeffs = solve_toeplitz(r[:-1], -r[1:])
    a = np.concatenate([[1.0], coeffs * 0.94 ** np.arange(1, order + 1)])
    return a, float(np.median(rms[live & (rms <= cutoff)]))


def fill_silence(
    waveform: np.ndarray,
    sample_rate: int,
    reference: np.ndarray | tuple[np.ndarray, int] | None = None,
    *,
    threshold: float = 1e-4,
    min_run_s: float = 0.010,
    ramp_s: float = 0.002,
    seed: int = 0,
) -> np.ndarray:
    """Replace runs of near-digital zeros by noise shaped like the reference's quiet frames.

    Args:
        waveform: Speech (N,), e.g. aligned TTS output.
        sample_rate: Its rate.
        reference: The natural recording of the same sentence (same rate, or a
            ``(waveform, rate)`` pair, resampled), or a recording of room silence. ``None``:
            flat-spectrum noise at -60 dBFS.
        threshold: |x| below this counts as silence.
        min_run_s: Shortest run that is filled (10 ms).
        ramp_s: Raised-cosine fade at each end of a filled run.
        seed: Seed of the noise (host-side numpy; the result is reproducible).

    Returns:
        float32 waveform of the same length with no zero run of ``min_run_s`` or longer.
    """
    x = np.asarray(waveform, dtype=np.float32).copy()
    if x.ndim != 1:
        raise ValueError(f"waveform must be mono, got shape {x.shape}")
    runs = zero_runs(x, sample_rate, threshold, min_run_s)
    if not runs:
        return x
    if reference is None:
        a, rms = np.array([1.0]), DEFAULT_NOISE_RMS
    else:
        ref, ref_rate = reference if isinstance(reference, tuple) else (reference, sample_rate)
        ref = resample(np.asarray(ref, dtype=np.float32), ref_rate, sample_rate)
        a, rms = noise_model(ref, sample_rate)
    # The fill must be audible above the threshold everywhere but stay background-level.
    rms = max(rms, 4 * threshold)
    rng = np.random.default_rng(seed)
    total = sum(b - a_ for a_, b in runs)
    warm = 512  # let the all-pole filter settle before the samples we use
    noise = lfilter([1.0], a, rng.standard_normal(total + warm))[warm:]
    noise *= rms / (np.sqrt((noise**2).mean()) + 1e-20)
    ramp = max(1, int(round(ramp_s * sample_rate)))
    used = 0
    for start, end in runs:
        n = end - start
        piece = noise[used : used + n].copy()
        used += n
        r = min(ramp, n // 4)
        if r > 0:
            fade = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, r))
            # Ramps only where the run touches speech, not at the file edges.
            if start > 0:
                piece[:r] *= fade
            if end < x.size:
                piece[-r:] *= fade[::-1]
        x[start:end] += piece.astype(np.float32)
    return x
