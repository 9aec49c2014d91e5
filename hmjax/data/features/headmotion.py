"""Head-motion readers: IEMOCAP MOCAP_head text, BVH, CSV, SMPL-X; all to (T, 3) degrees at 120 fps.

Angles are always ``(pitch, yaw, roll)`` in degrees: rotations about the x (left-right),
y (vertical) and z (front-back) axes. Where a file stores a rotation matrix or Euler angles
in another order, they are recomposed and read back as ``R = Rz(roll) Ry(yaw) Rx(pitch)``
(pitch = atan2(R21, R22), yaw = -asin(R20), roll = atan2(R10, R00)), the decomposition the
real-clips head pose uses.

The BVH and head-pose CSV formats, the 120 fps grid, gap filling and the plausibility
checks live in :mod:`hmjax.data.formats` (their names are re-exported here); this module holds
the IEMOCAP reader, the BVH reader with the plausibility check, and :func:`load_head`, the
dispatch by format name. Frame ``t`` is the instant ``t / 120`` s after the start of the
recording; NaN gaps up to ``max_gap_s`` (0.25 s) are interpolated, a longer gap raises
:class:`BadInputError` naming the file (see :mod:`hmjax.data.formats.motion`). Rows that are
not written (frame numbers or times that jump) are gaps too.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pandas as pd

from hmjax._util.errors import BadInputError
from hmjax.data.formats import bvh, smplx
from hmjax.data.formats.headpose_csv import read_headpose_csv
from hmjax.data.formats.motion import (
    DEFAULT_MAX_GAP_S,
    HEAD_ANGLES,
    HEAD_FPS,
    MAX_ABS_ANGLE_DEG,
    MAX_EXCURSION_DEG,
    HeadMotion,
    angle_values,
    check_excursion,
    fill_gaps,
    longest_gap,
    numeric_columns,
    resample_angles,
)

__all__ = [
    "DEFAULT_MAX_GAP_S",
    "HEAD_ANGLES",
    "HEAD_FPS",
    "MAX_ABS_ANGLE_DEG",
    "MAX_EXCURSION_DEG",
    "HeadMotion",
    "fill_gaps",
    "load_head",
    "read_bvh",
    "read_headpose_csv",
    "read_iemocap_head",
    "resample_angles",
]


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
    frames = numeric_columns(table, ["Frame"], path)[:, 0]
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
    values = angle_values(table, list(HEAD_ANGLES), path)
    angles = np.full((int(index[-1]) + 1, 3), np.nan)
    angles[index.astype(np.int64)] = values
    filled, missing = fill_gaps(angles, HEAD_FPS, max_gap_s, path)
    check_excursion(filled, HEAD_FPS, path)
    return HeadMotion(filled, HEAD_FPS, HEAD_FPS, int(missing.sum()), missing)


def read_bvh(path: str | Path, **options) -> HeadMotion:
    """Read head rotation from a BVH file; see :func:`hmjax.data.formats.bvh.read_bvh`.

    The BVH format (reading and writing) lives in :mod:`hmjax.data.formats.bvh`; this name stays
    here so every head-motion reader is in one place. Here the rotations also pass the
    plausibility check of the other readers.

    Raises:
        BadInputError: what :func:`hmjax.data.formats.bvh.read_bvh` refuses, a header it cannot
            compute with, or an implausible rotation.
        ValueError: an option it cannot use (``fps``, ``max_gap_s``, ``joint``, ``reference``,
            ``up``, ``forward``), before the file is read.
    """
    bvh.check_read_options(**options)
    try:  # below, only the file's content can fail
        head = bvh.read_bvh(path, **options)
    except BadInputError:
        raise
    except (ArithmeticError, ValueError) as err:  # a header value it cannot compute with
        raise BadInputError(path, f"unreadable BVH ({type(err).__name__}: {err})") from err
    check_excursion(head.angles, head.fps, path)
    return head


def load_head(
    path: str | Path,
    fmt: str,
    *,
    start_s: float = 0.0,
    end_s: float | None = None,
    **options,
) -> HeadMotion:
    """Dispatch to a reader by format name: ``"iemocap"``, ``"csv"``, ``"bvh"`` or ``"smplx"``.

    Args:
        path: the motion file.
        fmt: its format.
        start_s, end_s: the segment to return (an utterance of a long take): frames
            ``round(start_s * 120)`` to ``round(end_s * 120)`` of the 120 fps grid;
            ``end_s=None``: to the end. The whole take is read once and kept for the next
            segments of the same file (a few takes per process). ``max_gap_s`` applies to
            the segment: a long gap elsewhere in the take does not exclude it.
        **options: the reader's options.

    Raises:
        BadInputError: what the reader refuses, a segment outside the motion, or a gap
            longer than ``max_gap_s`` inside the segment.
        ValueError: an unknown format.
    """
    if fmt not in _READERS:
        raise ValueError(f"unknown head-motion format {fmt!r}; expected one of {list(_READERS)}")
    for key in ("joint", "angle_columns"):  # JSON gives lists
        if isinstance(options.get(key), list):
            options = {**options, key: tuple(options[key])}
    if not start_s and end_s is None:
        return _READERS[fmt](path, **options)
    stat = Path(path).stat() if Path(path).is_file() else None
    stamp = None if stat is None else (stat.st_size, stat.st_mtime_ns)
    max_gap_s = options.pop("max_gap_s", DEFAULT_MAX_GAP_S)
    # The take is read with every gap filled; the segment's own gaps are checked below.
    whole = _whole_take(str(path), stamp, fmt, tuple(sorted(options.items())))
    first = int(round(start_s * whole.fps))
    last = whole.angles.shape[0] if end_s is None else int(round(end_s * whole.fps))
    last = min(last, whole.angles.shape[0])
    if not 0 <= first < last:
        raise BadInputError(
            path,
            f"segment {start_s:.3f} s to {'the end' if end_s is None else f'{end_s:.3f} s'} is "
            f"not inside the motion (0-{whole.angles.shape[0] / whole.fps:.3f} s)",
        )
    gaps = None if whole.gaps is None else whole.gaps[first:last]
    if gaps is not None:
        at, length = longest_gap(gaps)
        if length / whole.fps > max_gap_s + 1e-9:
            raise BadInputError(
                path,
                f"motion gap too long: {length / whole.fps:.3f} s of missing frames at "
                f"{(first + at) / whole.fps:.3f} s of the take (limit {max_gap_s:g} s)",
            )
    return whole._replace(
        angles=whole.angles[first:last].copy(),
        filled_frames=0 if gaps is None else int(gaps.sum()),
        gaps=gaps,
    )


def _read_smplx(path: str | Path, **options) -> HeadMotion:
    """:func:`hmjax.data.formats.smplx.read_smplx_head` with the plausibility check of the
    others."""
    smplx.check_smplx_options(**options)
    head = smplx.read_smplx_head(path, **options)
    check_excursion(head.angles, head.fps, path)
    return head


_READERS = {
    "iemocap": read_iemocap_head,
    "csv": read_headpose_csv,
    "bvh": read_bvh,
    "smplx": _read_smplx,
}


#: Gaps a take is read with (a segment's own limit is checked on its frames); finite, so a
#: corrupt frame number does not allocate a grid of 10^12 frames.
_TAKE_MAX_GAP_S = 600.0


@functools.lru_cache(maxsize=4)
def _whole_take(path: str, stamp, fmt: str, options: tuple) -> HeadMotion:
    # ``stamp`` (size, mtime) is part of the key so a changed file is read again.
    head = _READERS[fmt](path, **dict(options), max_gap_s=_TAKE_MAX_GAP_S)
    head.angles.setflags(write=False)
    return head
