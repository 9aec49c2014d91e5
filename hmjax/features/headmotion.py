"""Head-motion readers: IEMOCAP MOCAP_head text, BVH, CSV; all to (T, 3) degrees at 120 fps.

Angles are always ``(pitch, yaw, roll)`` in degrees: rotations about the x (left-right),
y (vertical) and z (front-back) axes. Where a file stores a rotation matrix or Euler angles
in another order, they are recomposed and read back as ``R = Rz(roll) Ry(yaw) Rx(pitch)``
(pitch = atan2(R21, R22), yaw = -asin(R20), roll = atan2(R10, R00)), the decomposition the
real-clips head pose uses.

Frame ``t`` is the instant ``t / 120`` s after the start of the recording, the grid that
:func:`hmjax.features.prosody` uses. Motion capture drops markers: NaN gaps up to
``max_gap_s`` (0.25 s) are interpolated linearly; a longer gap, or no valid frame at all,
raises :class:`BadInputError` naming the file, the gap length and where it is.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from hmjax.features.errors import BadInputError

__all__ = [
    "HEAD_ANGLES",
    "HeadMotion",
    "fill_gaps",
    "load_head",
    "read_bvh",
    "read_headpose_csv",
    "read_iemocap_head",
    "resample_angles",
]

#: Column order of every head array.
HEAD_ANGLES: tuple[str, str, str] = ("pitch", "yaw", "roll")
HEAD_FPS = 120.0
DEFAULT_MAX_GAP_S = 0.25


class HeadMotion(NamedTuple):
    """Head rotation on the ``fps`` grid.

    Attributes:
        angles: (T, 3) degrees, (pitch, yaw, roll); no NaN.
        fps: frame rate of ``angles`` (120).
        source_fps: frame rate found in the file.
        filled_frames: number of output frames that lay in interpolated gaps.
    """

    angles: np.ndarray
    fps: float
    source_fps: float
    filled_frames: int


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
    """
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


def read_iemocap_head(path: str | Path, *, max_gap_s: float = DEFAULT_MAX_GAP_S) -> HeadMotion:
    """Read an IEMOCAP ``MOCAP_head`` sentence file.

    Format: two header lines, then whitespace-separated rows ``Frame Time pitch roll yaw
    tra_x tra_y tra_z`` at 120 fps. The angle columns are reordered to (pitch, yaw, roll).
    Frame numbers that skip (rows not written) count as missing frames; "NaN" entries
    (dropped markers) too. Frame ``t`` of the result is ``t / 120`` s after the first row.

    Raises:
        BadInputError: missing/unreadable file, no rows, or a gap longer than ``max_gap_s``.
    """
    path = Path(path)
    if not path.is_file():
        raise BadInputError(path, "missing file")
    try:
        table = pd.read_csv(
            path, sep=r"\s+", skiprows=2, header=None, engine="c", na_values=["NaN", "nan"]
        )
    except pd.errors.EmptyDataError:
        raise BadInputError(path, "no motion rows after the two header lines") from None
    except Exception as err:
        raise BadInputError(path, f"unreadable MOCAP_head file ({err})") from err
    if table.shape[1] < 5:
        raise BadInputError(path, f"expected 8 columns, found {table.shape[1]}")
    values = table.to_numpy(dtype=np.float64)
    frames = values[:, 0]
    if not np.all(np.isfinite(frames)):
        raise BadInputError(path, "non-numeric frame numbers")
    index = np.rint(frames - frames[0]).astype(np.int64)
    if np.any(np.diff(index) <= 0):
        raise BadInputError(path, "frame numbers are not increasing")
    # File columns are pitch, roll, yaw; ours are (pitch, yaw, roll).
    angles = np.full((index[-1] + 1, 3), np.nan)
    angles[index] = values[:, [2, 4, 3]]
    filled, missing = fill_gaps(angles, HEAD_FPS, max_gap_s, path)
    return HeadMotion(filled, HEAD_FPS, HEAD_FPS, int(missing.sum()))


def read_headpose_csv(
    path: str | Path,
    *,
    time_column: str = "time_s",
    angle_columns: tuple[str, str, str] = ("pitch_deg", "yaw_deg", "roll_deg"),
    valid_column: str | None = "face_found",
    fps: float = HEAD_FPS,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
) -> HeadMotion:
    """Read a CSV of head angles at any frame rate and resample it to ``fps``.

    Rows with ``valid_column == 0`` (e.g. no face found) or NaN angles are gaps. The source
    rate is the median row spacing; ``N`` rows at rate ``r`` cover ``N / r`` seconds and give
    ``round(N * fps / r)`` output frames.

    Raises:
        BadInputError: missing file or columns, no valid row, or a gap beyond ``max_gap_s``.
    """
    path = Path(path)
    if not path.is_file():
        raise BadInputError(path, "missing file")
    try:
        table = pd.read_csv(path)
    except pd.errors.EmptyDataError:
        raise BadInputError(path, "empty CSV") from None
    except Exception as err:
        raise BadInputError(path, f"unreadable CSV ({err})") from err
    needed = [time_column, *angle_columns] + ([valid_column] if valid_column else [])
    absent = [c for c in needed if c not in table.columns]
    if absent:
        raise BadInputError(path, f"missing column(s) {absent}; found {list(table.columns)}")
    if len(table) < 2:
        raise BadInputError(path, f"need at least 2 rows, found {len(table)}")
    times = table[time_column].to_numpy(dtype=np.float64)
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
        raise BadInputError(path, f"column {time_column!r} is not strictly increasing")
    angles = table[list(angle_columns)].to_numpy(dtype=np.float64)
    if valid_column:
        angles[table[valid_column].to_numpy() == 0] = np.nan
    source_fps = 1.0 / float(np.median(np.diff(times)))
    filled, missing = fill_gaps(angles, source_fps, max_gap_s, path)
    num_frames = int(round(len(table) * fps / source_fps))
    # Time origin: the file's times are seconds from the start of the recording (audio).
    out = resample_angles(times, filled, num_frames, fps)
    gap_frames = np.interp(np.arange(num_frames) / fps, times, missing.astype(float)) > 0
    return HeadMotion(out, fps, source_fps, int(gap_frames.sum()))


def read_bvh(path: str | Path, **options) -> HeadMotion:
    """Read head rotation from a BVH file; see :func:`hmjax.render.bvh.read_bvh`.

    The BVH format (reading and writing) lives in :mod:`hmjax.render.bvh`; this name stays
    here so every head-motion reader is in one place.
    """
    from hmjax.render.bvh import read_bvh as _read_bvh  # here: hmjax.render imports us

    return _read_bvh(path, **options)


def load_head(path: str | Path, fmt: str, **options) -> HeadMotion:
    """Dispatch to a reader by format name: ``"iemocap"``, ``"csv"`` or ``"bvh"``."""
    readers = {"iemocap": read_iemocap_head, "csv": read_headpose_csv, "bvh": read_bvh}
    if fmt not in readers:
        raise ValueError(f"unknown head-motion format {fmt!r}; expected one of {list(readers)}")
    if fmt == "bvh" and isinstance(options.get("joint"), list):
        options = {**options, "joint": tuple(options["joint"])}  # JSON gives lists
    if fmt == "csv" and isinstance(options.get("angle_columns"), list):
        options = {**options, "angle_columns": tuple(options["angle_columns"])}
    return readers[fmt](path, **options)


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start indices and lengths of the True runs of a 1-D bool mask."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.diff(padded)
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return starts, ends - starts
