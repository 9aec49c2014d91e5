"""Ragged sequences as float64 frames, the shape every metric works on."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["as_frames", "pool_frames"]


def as_frames(x) -> np.ndarray:
    """One ``(T, D)`` float64 sequence (a 1-d array is one column)."""
    x = np.asarray(x, np.float64)
    return x[:, None] if x.ndim == 1 else x.reshape(len(x), -1)


def pool_frames(seqs: Sequence) -> np.ndarray:
    """The frames of every sequence, concatenated: ``(sum T_i, D)`` float64."""
    return np.concatenate([np.asarray(s, np.float64).reshape(len(s), -1) for s in seqs])
