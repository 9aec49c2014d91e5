"""Head-motion readers: IEMOCAP MOCAP_head text, BVH, CSV; all to (T, 3) degrees at 120 fps.

Angles are always ``(pitch, yaw, roll)`` in degrees: rotations about the x (left-right),
y (vertical) and z (front-back) axes. Where a file stores a rotation matrix or Euler angles
in another order, they are recomposed and read back as ``R = Rz(roll) Ry(yaw) Rx(pitch)``
(pitch = atan2(R21, R22), yaw = -asin(R20), roll = atan2(R10, R00)), the decomposition the
real-clips head pose uses.

Frame ``t`` is the instant ``t / 120`` s after the start of the recording, the grid that
:func:`hmjax.features.prosody` uses. Motion capture drops markers: NaN gaps up to
``max_gap_s`` (0.25 s) are interpolated linearly; a longer gap, or no valid frame at all,
raises :class:`BadInputError` naming the file, the gap length and where it is. Rows that
are not written (frame numbers or times that jump) are gaps too.

Implausible angles are refused, never wrapped into range: a value in the file beyond
+-:data:`MAX_ABS_ANGLE_DEG` (360 degrees: trackers write (-180, 180] or [0, 360); ``1e300``
modulo 360 is noise), or a rotation more than :data:`MAX_EXCURSION_DEG` (120 degrees) from
the utterance's median pose after unwrapping (the neck turns about +-80 degrees, nods about
+-65 and tilts about +-45: a larger excursion is a tracking flip, not a head). Non-numeric
cells are refused with the file, row, column and value; NaN angles (or empty cells) are
missing frames.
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
        BadInputError: missing/unreadable file, no rows, a non-numeric cell, an implausible
            angle, or a gap longer than ``max_gap_s``.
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
    # File columns are Frame, Time, pitch, roll, yaw; ours are (pitch, yaw, roll).
    table = table.iloc[:, [0, 2, 4, 3]].set_axis(["Frame", "pitch", "yaw", "roll"], axis=1)
    frames = _numeric(table, ["Frame"], path)[:, 0]
    if not np.all(np.isfinite(frames)):
        raise BadInputError(path, "missing frame numbers")
    index = np.rint(frames - frames[0])
    steps = np.diff(index)
    if np.any(steps <= 0):
        raise BadInputError(path, "frame numbers are not increasing")
    if steps.size and (steps.max() - 1) / HEAD_FPS > max_gap_s + 1e-9:
        # Checked before allocating the frame grid: a corrupt frame number is not a 1e12-row
        # array.
        at = int(np.argmax(steps))
        raise BadInputError(
            path,
            f"motion gap too long: {(steps[at] - 1) / HEAD_FPS:.3f} s of missing frames at "
            f"{(index[at] + 1) / HEAD_FPS:.3f} s (frame numbers jump from {frames[at]:.0f} "
            f"to {frames[at + 1]:.0f}; limit {max_gap_s:g} s)",
        )
    values = _angle_values(table, list(HEAD_ANGLES), path)
    angles = np.full((int(index[-1]) + 1, 3), np.nan)
    angles[index.astype(np.int64)] = values
    filled, missing = fill_gaps(angles, HEAD_FPS, max_gap_s, path)
    _check_excursion(filled, HEAD_FPS, path)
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

    Rows with ``valid_column == 0`` (e.g. no face found) or NaN angles are gaps, and so are
    rows not written (a jump in ``time_column``). The source rate ``r`` is the median row
    spacing; times are seconds from the start of the audio, and rows up to time ``t_last``
    cover ``t_last + 1 / r`` seconds: ``round((t_last + 1 / r) * fps)`` output frames
    (``N`` rows from time 0 give ``round(N * fps / r)``).

    Raises:
        BadInputError: missing file or columns, a non-numeric cell, an implausible angle,
            no valid row, a gap beyond ``max_gap_s`` (rows farther apart included).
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
    times = _numeric(table, [time_column], path)[:, 0]
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
        raise BadInputError(path, f"column {time_column!r} is not strictly increasing")
    angles = _angle_values(table, list(angle_columns), path)
    if valid_column:
        angles[_numeric(table, [valid_column], path)[:, 0] == 0] = np.nan
    steps = np.diff(times)
    period = float(np.median(steps))
    # Rows not written are missing frames: the time a step skips beyond one period.
    skipped = np.concatenate([[times[0]], steps - period])
    at = int(np.argmax(skipped))
    if period > max_gap_s + 1e-9:
        raise BadInputError(
            path, f"motion gap too long: rows every {period:.3g} s (limit {max_gap_s:g} s)"
        )
    if skipped[at] > max_gap_s + 1e-9:
        where = "before the first row" if at == 0 else f"after row {at} ({times[at - 1]:.3f} s)"
        raise BadInputError(
            path,
            f"motion gap too long: {skipped[at]:.4g} s without rows {where} "
            f"(limit {max_gap_s:g} s)",
        )
    source_fps = 1.0 / period
    filled, missing = fill_gaps(angles, source_fps, max_gap_s, path)
    _check_excursion(filled, source_fps, path)
    # Time origin: the file's times are seconds from the start of the recording (audio).
    num_frames = int(round((times[-1] + period) * fps))
    if num_frames < 1:
        raise BadInputError(path, f"motion ends at {times[-1]:.3g} s, before one {fps:g} fps frame")
    out = resample_angles(times, filled, num_frames, fps)
    gap_frames = np.interp(np.arange(num_frames) / fps, times, missing.astype(float)) > 0
    return HeadMotion(out, fps, source_fps, int(gap_frames.sum()))


def read_bvh(path: str | Path, **options) -> HeadMotion:
    """Read head rotation from a BVH file; see :func:`hmjax.render.bvh.read_bvh`.

    The BVH format (reading and writing) lives in :mod:`hmjax.render.bvh`; this name stays
    here so every head-motion reader is in one place. Here the rotations also pass the
    plausibility check of the other readers.

    Raises:
        BadInputError: what :func:`hmjax.render.bvh.read_bvh` refuses, a header it cannot
            compute with, or an implausible rotation.
    """
    from hmjax.render.bvh import read_bvh as _read_bvh  # here: hmjax.render imports us

    try:
        head = _read_bvh(path, **options)
    except BadInputError:
        raise
    except (ArithmeticError, ValueError) as err:  # a header value it cannot compute with
        raise BadInputError(path, f"unreadable BVH ({type(err).__name__}: {err})") from err
    _check_excursion(head.angles, head.fps, path)
    return head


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


def _numeric(table: pd.DataFrame, columns: list[str], path: Path) -> np.ndarray:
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


def _angle_values(table: pd.DataFrame, columns: list[str], path: Path) -> np.ndarray:
    """The angle columns, refusing magnitudes beyond :data:`MAX_ABS_ANGLE_DEG`."""
    angles = _numeric(table, columns, path)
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


def _check_excursion(angles: np.ndarray, fps: float, path: str | Path) -> None:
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
