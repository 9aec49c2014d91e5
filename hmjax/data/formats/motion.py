"""Head-motion arrays every reader returns: (pitch, yaw, roll) degrees on the 120 fps grid.

Angles are always ``(pitch, yaw, roll)`` in degrees: rotations about the x (left-right),
y (vertical) and z (front-back) axes (the rotation convention is in :mod:`hmjax.data.formats.bvh`).
Frame ``t`` is the instant ``t / 120`` s after the start of the recording, the grid that
:func:`hmjax.data.features.prosody` uses. Motion capture drops markers: NaN gaps up to
``max_gap_s`` (0.25 s) are interpolated linearly (:func:`fill_gaps`); a longer gap, or no
valid frame at all, raises :class:`~hmjax._util.errors.BadInputError` naming the file, the gap
length and where it is.

Implausible angles are refused, never wrapped into range: a value in the file beyond
+-:data:`MAX_ABS_ANGLE_DEG` (360 degrees: trackers write (-180, 180] or [0, 360); ``1e300``
modulo 360 is noise), or a rotation more than :data:`MAX_EXCURSION_DEG` (120 degrees) from
the utterance's median pose after unwrapping (the neck turns about +-80 degrees, nods about
+-65 and tilts about +-45: a larger excursion is a tracking flip, not a head). Non-numeric
cells are refused with the file, row, column and value.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from hmjax._util.errors import BadInputError

__all__ = [
    "DEFAULT_MAX_GAP_S",
    "HEAD_ANGLES",
    "HEAD_FPS",
    "MAX_ABS_ANGLE_DEG",
    "MAX_EXCURSION_DEG",
    "HeadMotion",
    "angle_values",
    "check_angles",
    "check_excursion",
    "fill_gaps",
    "numeric_columns",
    "resample_angles",
]

#: Column order of every head array.
HEAD_ANGLES: tuple[str, str, str] = ("pitch", "yaw", "roll")
HEAD_FPS = 120.0
DEFAULT_MAX_GAP_S = 0.25
#: Largest angle magnitude (degrees) accepted in a file.
MAX_ABS_ANGLE_DEG = 360.0
#: Largest distance (degrees) of any unwrapped angle from the utterance's median pose.
MAX_EXCURSION_DEG = 120.0


class HeadMotion(NamedTuple):
    """Head rotation on the ``fps`` grid.

    Attributes:
        angles: (T, 3) degrees, (pitch, yaw, roll); no NaN.
        fps: frame rate of ``angles`` (120).
        source_fps: frame rate found in the file.
        filled_frames: number of output frames that lay in interpolated gaps.
        gaps: (T,) bool, those frames (``None``: not known).
    """

    angles: np.ndarray
    fps: float
    source_fps: float
    filled_frames: int
    gaps: np.ndarray | None = None


def fill_gaps(
    angles: np.ndarray,
    fps: float,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    path: str | Path | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate NaN runs of at most ``max_gap_s`` seconds; longer runs are an error.

    A frame is missing when any of its angles is NaN (a dropped marker spoils the whole
    rotation). Leading and trailing runs are held at the nearest valid frame.

    Args:
        angles: (N, 3) degrees at ``fps`` with NaN for missing frames.
        fps: frame rate of ``angles``.
        max_gap_s: longest run of missing frames (in seconds of missing frames) to fill.
        path: file named in the error.

    Returns:
        ``(filled, missing)``: the (N, 3) array without NaN and the (N,) bool mask of filled
        frames.

    Raises:
        BadInputError: no valid frame, or a run longer than ``max_gap_s``.
        ValueError: ``max_gap_s`` is negative or NaN.
    """
    if not max_gap_s >= 0:
        raise ValueError(f"max_gap_s must be >= 0 seconds, got {max_gap_s}")
    angles = np.asarray(angles, dtype=np.float64)
    missing = ~np.all(np.isfinite(angles), axis=1)
    if missing.all():
        raise BadInputError(path, "no valid head-motion frame (all NaN)")
    if not missing.any():
        return angles.copy(), missing
    starts, lengths = _runs(missing)
    longest = int(np.argmax(lengths))
    gap_s = lengths[longest] / fps
    if gap_s > max_gap_s + 1e-9:
        raise BadInputError(
            path,
            f"motion gap too long: {gap_s:.3f} s of missing frames at "
            f"{starts[longest] / fps:.3f} s (limit {max_gap_s:g} s)",
        )
    frames = np.arange(angles.shape[0])
    valid = ~missing
    filled = angles.copy()
    for k in range(3):
        filled[missing, k] = np.interp(frames[missing], frames[valid], angles[valid, k])
    return filled, missing


def longest_gap(gaps: np.ndarray) -> tuple[int, int]:
    """``(start, length)`` of the longest run of ``True`` in ``gaps`` (``(0, 0)``: none)."""
    gaps = np.asarray(gaps, dtype=bool)
    if not gaps.any():
        return 0, 0
    starts, lengths = _runs(gaps)
    k = int(np.argmax(lengths))
    return int(starts[k]), int(lengths[k])


def resample_angles(
    times: np.ndarray, angles: np.ndarray, num_frames: int, fps: float = HEAD_FPS
) -> np.ndarray:
    """Linear interpolation of (N, 3) angles sampled at ``times`` onto ``t / fps``.

    Angles are unwrapped first so a crossing of +-180 degrees is not interpolated the long
    way round; frames outside the sampled range hold the edge value.
    """
    unwrapped = np.unwrap(np.asarray(angles, dtype=np.float64), period=360.0, axis=0)
    grid = np.arange(num_frames, dtype=np.float64) / fps
    out = np.stack([np.interp(grid, times, unwrapped[:, k]) for k in range(3)], axis=1)
    # Back into (-180, 180] so the result matches the file's convention.
    return (out + 180.0) % 360.0 - 180.0 if np.abs(out).max(initial=0.0) > 180.0 else out


def check_angles(angles, path) -> np.ndarray:
    """``(T, 3)`` finite float64 angles, or a ``ValueError`` naming ``path`` (a file or a
    description) and the problem (the check of the writers and the renderer)."""
    try:
        a = np.asarray(angles, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: angles are not numeric ({err})") from None
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 1:
        raise ValueError(f"{path}: angles must have shape (T, 3) with T >= 1, got {a.shape}")
    bad = ~np.all(np.isfinite(a), axis=1)
    if bad.any():
        raise ValueError(
            f"{path}: {int(bad.sum())} frame(s) with NaN/inf angles (first: frame "
            f"{int(np.argmax(bad))}); fill or drop them first"
        )
    return a


def numeric_columns(table: pd.DataFrame, columns: list[str], path: Path) -> np.ndarray:
    """(N, len(columns)) float64 of the columns; empty cells are NaN, text is an error."""
    out = np.empty((len(table), len(columns)))
    for k, name in enumerate(columns):
        column = table[name]
        values = pd.to_numeric(column, errors="coerce")
        bad = values.isna() & column.notna()
        if bad.any():
            row = int(np.argmax(bad.to_numpy()))
            raise BadInputError(
                path, f"non-numeric value {column.iloc[row]!r} in column {name!r}, row {row + 1}"
            )
        out[:, k] = values.to_numpy(dtype=np.float64)
    return out


def angle_values(table: pd.DataFrame, columns: list[str], path: Path) -> np.ndarray:
    """The angle columns, refusing magnitudes beyond :data:`MAX_ABS_ANGLE_DEG`."""
    angles = numeric_columns(table, columns, path)
    with np.errstate(invalid="ignore"):
        beyond = np.abs(angles) > MAX_ABS_ANGLE_DEG  # inf too: refused, not a gap
    if beyond.any():
        row, k = np.argwhere(beyond)[0]
        raise BadInputError(
            path,
            f"implausible head angle {angles[row, k]:g} deg in column {columns[k]!r}, "
            f"row {row + 1} (limit +-{MAX_ABS_ANGLE_DEG:g} deg)",
        )
    return angles


def check_excursion(angles: np.ndarray, fps: float, path: str | Path) -> None:
    """Refuse a rotation beyond :data:`MAX_EXCURSION_DEG` from the median pose."""
    unwrapped = np.unwrap(angles, period=360.0, axis=0)
    excursion = np.abs(unwrapped - np.median(unwrapped, axis=0))
    frame, k = np.unravel_index(np.argmax(excursion), excursion.shape)
    if excursion[frame, k] > MAX_EXCURSION_DEG:
        raise BadInputError(
            path,
            f"implausible head rotation: {HEAD_ANGLES[k]} {angles[frame, k]:.1f} deg at "
            f"{frame / fps:.3f} s is {excursion[frame, k]:.1f} deg from the median pose "
            f"(limit {MAX_EXCURSION_DEG:g} deg)",
        )


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start indices and lengths of the True runs of a 1-D bool mask."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.diff(padded)
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return starts, ends - starts
