r"""The synthesis low-pass as a causal filter, with its delay known so the stream can
compensate it.

Offline synthesis smooths with a zero-phase Butterworth (:func:`hmjax.jdbn.synthesis.lowpass`,
``filtfilt``), which needs the future. The stream runs the same design (order 2 at the
same cutoff) forwards only, which delays slow motion by the filter's group delay at
0 Hz, $\tau = \sum_k k\,b_k / \sum_k b_k - \sum_k k\,a_k / \sum_k a_k$ frames (about
$\sqrt 2 / (2\pi f_c)$ seconds: 56 ms at 4 Hz). The stream emits output frame $t + d$
as frame $t$, so the motion stays in time with the speech, and counts $d$ frames in its
lag.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, lfilter, lfilter_zi

__all__ = ["CausalLowpass", "dc_group_delay"]


def dc_group_delay(b: np.ndarray, a: np.ndarray) -> float:
    r"""Group delay at 0 Hz of the filter ``b / a``, in samples."""
    k_b, k_a = np.arange(len(b)), np.arange(len(a))
    return float((k_b @ b) / b.sum() - (k_a @ a) / a.sum())


class CausalLowpass:
    r"""Butterworth low-pass run forwards over frames pushed in any pieces.

    The filter starts in its steady state for the first frame (as if the motion had
    rested there), so there is no start-up transient; pieces of any size give the same
    output as one call.

    Args:
        cutoff_hz: cutoff, in (0, fps / 2).
        fps: frame rate.
        order: Butterworth order (2, like :func:`hmjax.jdbn.synthesis.lowpass`).

    Attributes:
        delay_frames: the group delay at 0 Hz rounded to whole frames.
    """

    def __init__(self, cutoff_hz: float, fps: float = 120.0, order: int = 2):
        if not 0 < cutoff_hz < fps / 2:
            raise ValueError(f"cutoff {cutoff_hz} Hz must lie in (0, {fps / 2}) Hz at {fps} fps")
        self.cutoff_hz = float(cutoff_hz)
        self.b, self.a = butter(order, cutoff_hz / (fps / 2))
        self.delay_frames = int(round(dc_group_delay(self.b, self.a)))
        self._zi: np.ndarray | None = None

    def push(self, x: np.ndarray) -> np.ndarray:
        """Filter ``(n, D)`` frames; returns ``(n, D)`` float64."""
        x = np.asarray(x, np.float64)
        if len(x) == 0:
            return x.copy()
        if self._zi is None:
            self._zi = lfilter_zi(self.b, self.a)[:, None] * x[0][None, :]
        y, self._zi = lfilter(self.b, self.a, x, axis=0, zi=self._zi)
        return y
