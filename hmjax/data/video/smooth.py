r"""Optional low-pass of tracked head angles (``--smooth-hz``); the raw track is always kept.

Each run of usable frames is interpolated onto a uniform grid at the track's median frame
rate (video frame times need not be uniform), filtered forwards and backwards with a
second-order Butterworth low-pass of cutoff ``cutoff_hz`` (zero phase; the magnitude
response is that of the filter squared: $-6$ dB at the cutoff), and read back at the frame
times. Runs too short for the filter's padding, and a cutoff at or above the Nyquist rate,
leave the angles as they are.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfiltfilt

__all__ = ["lowpass_angles"]


def lowpass_angles(
    time_s: np.ndarray, angles: np.ndarray, usable: np.ndarray, cutoff_hz: float
) -> np.ndarray:
    """Zero-phase low-pass of the usable frames' angles (others untouched); (N, 3) out.

    Raises:
        ValueError: a cutoff that is not a positive number.
    """
    if not cutoff_hz > 0:
        raise ValueError(f"cutoff_hz must be > 0, got {cutoff_hz!r}")
    t = np.asarray(time_s, float)
    out = np.array(angles, float, copy=True)
    if len(t) < 2:
        return out
    fps = 1.0 / float(np.median(np.diff(t)))
    if cutoff_hz >= fps / 2:
        return out
    sos = butter(2, cutoff_hz / (fps / 2), output="sos")
    idx = np.flatnonzero(np.asarray(usable, bool))
    if idx.size == 0:
        return out
    breaks = np.flatnonzero(np.diff(idx) > 1)
    for run in np.split(idx, breaks + 1):
        grid = np.arange(t[run[0]], t[run[-1]] + 0.5 / fps, 1.0 / fps)
        if len(grid) <= 3 * (2 * len(sos) + 1):  # sosfiltfilt's default padding
            continue
        for axis in range(3):
            uniform = np.interp(grid, t[run], out[run, axis])
            out[run, axis] = np.interp(t[run], grid, sosfiltfilt(sos, uniform))
    return out
