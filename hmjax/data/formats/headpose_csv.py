"""Head-pose CSV (``NAME.headpose.csv``): ``time_s,pitch_deg,yaw_deg,roll_deg,face_found``.

One row per tracked frame: the time in seconds from the start of the audio, the head
angles in degrees (the convention of :mod:`hmjax.data.formats.motion`) and whether a face was
found (``0``: the row is a gap). The reader takes other column names and any frame rate
and resamples to 120 fps; the writer writes the 120 fps grid the corpus builders produce,
or a video's own frame times.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from hmjax._util.errors import BadInputError
from hmjax._util.files import atomic_file
from hmjax.data.formats.motion import (
    DEFAULT_MAX_GAP_S,
    HEAD_FPS,
    HeadMotion,
    angle_values,
    check_excursion,
    fill_gaps,
    numeric_columns,
    resample_angles,
)

__all__ = ["HEADPOSE_COLUMNS", "read_headpose_csv", "write_headpose_csv"]

#: The header :func:`write_headpose_csv` writes (and :func:`read_headpose_csv` expects).
HEADPOSE_COLUMNS = ("time_s", "pitch_deg", "yaw_deg", "roll_deg", "face_found")


def write_headpose_csv(
    path: str | Path,
    angles: np.ndarray,
    fps: float = HEAD_FPS,
    *,
    times: np.ndarray | None = None,
    face_found: np.ndarray | None = None,
    decimals: int = 6,
) -> Path:
    """Write (T, 3) (pitch, yaw, roll) degrees as a head-pose CSV, atomically.

    Row ``t`` has time ``t / fps``, or ``times[t]`` (a video's own frame times), with 6
    decimals; the angles with ``decimals`` decimals; ``face_found`` 1, or 0 with NaN angles
    where ``face_found[t]`` is false (a gap the reader fills or refuses).

    Returns:
        the path written.
    """
    path = Path(path)
    angles = np.asarray(angles, float)
    times = np.arange(len(angles)) / fps if times is None else np.asarray(times, float)
    found = np.ones(len(angles), bool) if face_found is None else np.asarray(face_found, bool)
    with atomic_file(path, "w") as f:
        f.write(",".join(HEADPOSE_COLUMNS) + "\n")
        for t, (p, y, r), ok in zip(times, angles, found, strict=True):
            if ok:
                f.write(f"{t:.6f},{p:.{decimals}f},{y:.{decimals}f},{r:.{decimals}f},1\n")
            else:
                f.write(f"{t:.6f},nan,nan,nan,0\n")
    return path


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
    times = numeric_columns(table, [time_column], path)[:, 0]
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
        raise BadInputError(path, f"column {time_column!r} is not strictly increasing")
    angles = angle_values(table, list(angle_columns), path)
    if valid_column:
        angles[numeric_columns(table, [valid_column], path)[:, 0] == 0] = np.nan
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
    check_excursion(filled, source_fps, path)
    # Time origin: the file's times are seconds from the start of the recording (audio).
    num_frames = int(round((times[-1] + period) * fps))
    if num_frames < 1:
        raise BadInputError(path, f"motion ends at {times[-1]:.3g} s, before one {fps:g} fps frame")
    out = resample_angles(times, filled, num_frames, fps)
    gap_frames = np.interp(np.arange(num_frames) / fps, times, missing.astype(float)) > 0
    return HeadMotion(out, fps, source_fps, int(gap_frames.sum()), gap_frames)
