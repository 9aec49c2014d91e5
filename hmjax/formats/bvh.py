r"""BVH head motion: write (pitch, yaw, roll) as a Root -> Neck -> Head skeleton; read any BVH.

Axes and angles. hmjax head angles are ``(pitch, yaw, roll)`` in degrees, the rotation
$R = R_z(\mathrm{roll})\,R_y(\mathrm{yaw})\,R_x(\mathrm{pitch})$ of the head relative to
the body, in a right-handed frame with **y up**, **z forward** (out of the face) and
**x to the head's own left** (:mod:`hmjax.formats.motion`). That is the BVH frame
(Y up, the rest pose faces +Z, as in CMU and SmartBody skeletons), so the BVH ``Xrotation``
is a pitch, ``Yrotation`` a yaw and ``Zrotation`` a roll, and with the right-hand rule:

- pitch > 0: the face turns down (chin down, a nod);
- yaw > 0: the face turns to the head's left (+X; the viewer's right when facing it);
- roll > 0: the top of the head tilts to the head's right shoulder (-X).

Channel order. BVH applies a joint's rotation channels as intrinsic rotations in the order
they are listed: ``CHANNELS 3 Zrotation Xrotation Yrotation`` means
$R = R_z(c_1) R_x(c_2) R_y(c_3)$ (Blender's importer and SmartBody's reader both read it
so). :func:`write_bvh` writes that ``ZXY`` order by default, so the three numbers of a
frame are the ZXY Euler angles of $R$, which equal (roll, pitch, yaw) only when one of
them is zero; ``order="ZYX"`` writes (roll, yaw, pitch) exactly. Any order reads back to
the same $R$ and so the same (pitch, yaw, roll) (decomposed as ``pitch = atan2(R21, R22)``,
``yaw = -asin(R20)``, ``roll = atan2(R10, R00)``).

Skeleton of :func:`write_bvh` (centimetres): ``Root`` at the origin (6 channels, all zero),
``Neck`` 10 cm above it (3 rotation channels, zero), ``Head`` 10 cm above the neck (the
head rotation), and an end site 20 cm above the head. The frame time is ``1 / fps``
(120 fps: ``0.008333333``).

:func:`read_bvh` reads a joint's local rotation (or a parent-first chain of joints, e.g.
``("Neck", "Head")``, composed) from any BVH hierarchy with any channel order, resampled
onto the 120 fps grid; it is the reader of :func:`hmjax.corpus.load_folder` (``NAME.bvh``)
and, with the plausibility check of the other readers, of :func:`hmjax.features.load_head`.
:mod:`hmjax.render` re-exports :func:`read_bvh` and :func:`write_bvh`.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from hmjax.errors import BadInputError
from hmjax.files import atomic_file
from hmjax.formats.motion import (
    DEFAULT_MAX_GAP_S,
    HEAD_FPS,
    MAX_ABS_ANGLE_DEG,
    HeadMotion,
    check_angles,
    fill_gaps,
    resample_angles,
)

__all__ = [
    "BVH_CHANNEL_ORDERS",
    "angles_to_euler",
    "check_angles",
    "euler_to_angles",
    "read_bvh",
    "write_bvh",
]

#: Rotation channel orders :func:`write_bvh` can write (all six permutations of XYZ).
BVH_CHANNEL_ORDERS = ("ZXY", "ZYX", "XYZ", "XZY", "YXZ", "YZX")


def angles_to_euler(angles: np.ndarray, order: str = "ZXY") -> np.ndarray:
    """(N, 3) (pitch, yaw, roll) degrees -> (N, 3) BVH channel values in ``order``."""
    rotation = _rotation(angles)
    return rotation.as_euler(order.upper(), degrees=True)


def euler_to_angles(euler: np.ndarray, order: str) -> np.ndarray:
    """(N, 3) intrinsic Euler angles in channel ``order`` -> (N, 3) (pitch, yaw, roll)."""
    rotation = Rotation.from_euler(order.upper(), np.asarray(euler, np.float64), degrees=True)
    return _angles(rotation)


def _rotation(angles: np.ndarray) -> Rotation:
    a = np.asarray(angles, dtype=np.float64)
    return Rotation.from_euler("ZYX", a[:, [2, 1, 0]], degrees=True)  # Rz(roll) Ry(yaw) Rx(pitch)


def _angles(rotation: Rotation) -> np.ndarray:
    roll_yaw_pitch = rotation.as_euler("ZYX", degrees=True)
    return roll_yaw_pitch[:, [2, 1, 0]]


def write_bvh(
    path: str | Path,
    angles: np.ndarray,
    fps: float = HEAD_FPS,
    *,
    order: str = "ZXY",
    joint: str = "Head",
    decimals: int = 6,
) -> Path:
    """Write head rotations as a BVH file (Root -> Neck -> ``joint``), atomically.

    Args:
        path: the ``.bvh`` to write (parent folders are created).
        angles: (T, 3) degrees, (pitch, yaw, roll), T >= 1, all finite.
        fps: frame rate of ``angles`` (the model's 120).
        order: rotation channel order of the Neck and head joints (default ``"ZXY"``).
        joint: name of the head joint.
        decimals: decimals written per value (6: round trip within 1e-5 degrees).

    Returns:
        the path written.

    Raises:
        ValueError: wrong shape, NaN/inf angles, a non-positive frame rate, an unknown
            channel order or a joint name with whitespace; the message names ``path``.
    """
    path = Path(path)
    order = str(order).upper()
    if order not in BVH_CHANNEL_ORDERS:
        raise ValueError(f"{path}: channel order {order!r}; expected one of {BVH_CHANNEL_ORDERS}")
    if not joint or re.search(r"\s", joint) or joint in ("Root", "Neck"):
        raise ValueError(f"{path}: joint name {joint!r} must be one word other than Root/Neck")
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: fps must be a number, got {fps!r}") from None
    if not np.isfinite(fps) or fps <= 0:
        raise ValueError(f"{path}: fps must be positive, got {fps}")
    a = check_angles(angles, path)
    euler = angles_to_euler(a, order)
    channels = " ".join(f"{axis}rotation" for axis in order)
    text = [
        "HIERARCHY",
        "ROOT Root",
        "{",
        "  OFFSET 0.000000 0.000000 0.000000",
        "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        "  JOINT Neck",
        "  {",
        "    OFFSET 0.000000 10.000000 0.000000",
        f"    CHANNELS 3 {channels}",
        f"    JOINT {joint}",
        "    {",
        "      OFFSET 0.000000 10.000000 0.000000",
        f"      CHANNELS 3 {channels}",
        "      End Site",
        "      {",
        "        OFFSET 0.000000 20.000000 0.000000",
        "      }",
        "    }",
        "  }",
        "}",
        "MOTION",
        f"Frames: {a.shape[0]}",
        f"Frame Time: {1.0 / fps:.9f}",
    ]
    values = np.zeros((a.shape[0], 12))
    values[:, 9:] = euler
    values = np.round(values, decimals) + 0.0  # no "-0.000000"
    fmt = " ".join([f"%.{decimals}f"] * values.shape[1])
    body = "\n".join(fmt % tuple(row) for row in values)
    with atomic_file(path, "w") as f:
        f.write("\n".join(text) + "\n" + body + "\n")
    return path


def check_read_options(*, fps: float = HEAD_FPS, max_gap_s: float = DEFAULT_MAX_GAP_S) -> None:
    """Raise ``ValueError`` for :func:`read_bvh` options it cannot use (a caller's mistake,
    not a bad file: checked before any file is read)."""
    if not isinstance(fps, int | float | np.number) or not np.isfinite(fps) or fps <= 0:
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    if not isinstance(max_gap_s, int | float | np.number) or not max_gap_s >= 0:
        raise ValueError(f"max_gap_s must be >= 0 seconds, got {max_gap_s!r}")


def read_bvh(
    path: str | Path,
    *,
    joint: str | tuple[str, ...] = "Head",
    fps: float = HEAD_FPS,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
) -> HeadMotion:
    """Read a joint's local rotation from a BVH file as (pitch, yaw, roll) at ``fps``.

    Rotation channels may come in any order (``Zrotation Xrotation Yrotation`` ...): BVH
    applies them as intrinsic rotations in channel order, ``R = R_c1 R_c2 R_c3``. With a
    tuple of joints (e.g. ``("Neck", "Head")``), their local rotations are composed parent
    first, giving the head relative to the neck's parent. The frame time comes from the
    file's ``Frame Time:`` line; other rates are resampled. NaN values are gaps (filled up
    to ``max_gap_s``, as for the other readers).

    Raises:
        BadInputError: missing file, malformed or truncated BVH (fewer rows or values than
            the header declares), or the named joint absent / without 3 rotation channels;
            the message names the file.
    """
    check_read_options(fps=fps, max_gap_s=max_gap_s)
    path = Path(path)
    if not path.is_file():
        raise BadInputError(path, "missing file")
    joints = (joint,) if isinstance(joint, str) else tuple(joint)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise BadInputError(path, f"unreadable BVH ({err})") from err
    channels, motion_at = _bvh_channels(text, path)
    frame_time, num_frames, data = _bvh_motion(text[motion_at:], channels, path)
    offsets, start = {}, 0
    for name, chans in channels.items():
        offsets[name] = start
        start += len(chans)
    rotation = Rotation.identity(data.shape[0])
    nan = np.zeros(data.shape[0], dtype=bool)
    for name in joints:
        if name not in channels:
            raise BadInputError(path, f"no joint named {name!r} (joints: {list(channels)})")
        rot = [(i, c[0].upper()) for i, c in enumerate(channels[name]) if c.endswith("rotation")]
        if len(rot) != 3:
            raise BadInputError(path, f"joint {name!r} has no 3 rotation channels")
        columns = [offsets[name] + i for i, _ in rot]
        euler = data[:, columns]
        nan |= ~np.all(np.isfinite(euler), axis=1)
        wild = np.flatnonzero((np.abs(np.nan_to_num(euler)) > MAX_CHANNEL_DEG).any(axis=1))
        if wild.size:
            raise BadInputError(
                path,
                f"joint {name!r}: rotation beyond ±{MAX_CHANNEL_DEG:g}° in {wild.size} frame(s), "
                f"first at frame {wild[0]} ({euler[wild[0]].tolist()})",
            )
        # Upper-case axes: intrinsic rotations in channel order (the BVH convention).
        order = "".join(axis for _, axis in rot)
        rotation = rotation * Rotation.from_euler(order, np.nan_to_num(euler), degrees=True)
    angles = _angles(rotation)
    angles[nan] = np.nan
    source_fps = 1.0 / frame_time
    if abs(source_fps - round(source_fps)) < 0.05:
        # "Frame Time: 0.008333" means 120 fps; 6 printed decimals are not a drift.
        source_fps = float(round(source_fps))
    filled, missing = fill_gaps(angles, source_fps, max_gap_s, path)
    if abs(source_fps - fps) < 1e-6:
        return HeadMotion(filled, fps, source_fps, int(missing.sum()))
    times = np.arange(data.shape[0]) / source_fps
    num_frames = int(round(data.shape[0] * fps / source_fps))
    return HeadMotion(resample_angles(times, filled, num_frames, fps), fps, source_fps, 0)


_BVH_TOKEN = re.compile(r"\S+")
MIN_FRAME_TIME_S, MAX_FRAME_TIME_S = 1e-4, 1.0
MAX_CHANNEL_DEG = MAX_ABS_ANGLE_DEG  # a rotation channel beyond a full turn is corrupt


def _bvh_channels(text: str, path: Path) -> tuple[dict[str, list[str]], int]:
    """Joint name -> channel names, in file order, and the offset of the MOTION section."""
    match = re.search(r"^\s*MOTION\s*$", text, flags=re.MULTILINE)
    if not text.lstrip().startswith("HIERARCHY") or match is None:
        raise BadInputError(path, "not a BVH file (no HIERARCHY / MOTION sections)")
    tokens = _BVH_TOKEN.findall(text[: match.start()])
    channels: dict[str, list[str]] = {}
    current = None
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        if tok in ("ROOT", "JOINT"):
            if i + 1 >= len(tokens):
                raise BadInputError(path, f"malformed BVH hierarchy: {tok} without a name")
            current = tokens[i + 1]
            i += 2
            continue
        if tok == "End":  # End Site: no channels
            current = None
        elif tok == "CHANNELS" and current is not None:
            try:
                count = int(tokens[i + 1])
            except (IndexError, ValueError):
                raise BadInputError(
                    path, f"malformed BVH hierarchy: CHANNELS of {current!r} without a count"
                ) from None
            names = tokens[i + 2 : i + 2 + count]
            if len(names) != count or any(not n.endswith(("position", "rotation")) for n in names):
                raise BadInputError(
                    path, f"malformed BVH hierarchy: CHANNELS {count} of {current!r}: {names}"
                )
            channels[current] = names
            i += 2 + count
            continue
        i += 1
    if not channels:
        raise BadInputError(path, "BVH hierarchy declares no channels")
    return channels, match.end()


def _bvh_motion(
    motion: str, channels: dict[str, list[str]], path: Path
) -> tuple[float, int, np.ndarray]:
    """(frame time, frame count, (N, channels) values) of the MOTION section."""
    frames = re.search(r"^\s*Frames:\s*(\S+)\s*$", motion, flags=re.MULTILINE)
    frame_time = re.search(r"^\s*Frame Time:\s*(\S+)\s*$", motion, flags=re.MULTILINE)
    if frame_time is None:
        raise BadInputError(path, "no 'Frame Time:' line (truncated BVH?)")
    try:
        step = float(frame_time.group(1))
    except ValueError:
        raise BadInputError(path, f"bad 'Frame Time: {frame_time.group(1)}'") from None
    if not np.isfinite(step) or not MIN_FRAME_TIME_S <= step <= MAX_FRAME_TIME_S:
        raise BadInputError(
            path,
            f"no valid 'Frame Time:' ({step}; expected {MIN_FRAME_TIME_S} to "
            f"{MAX_FRAME_TIME_S} s, i.e. 1 to 10,000 fps)",
        )
    declared = None
    if frames is not None:
        try:
            declared = int(frames.group(1))
        except ValueError:
            raise BadInputError(path, f"bad 'Frames: {frames.group(1)}'") from None
    total = sum(len(c) for c in channels.values())
    lines = [line.split() for line in motion[frame_time.end() :].splitlines()]
    lines = [line for line in lines if line]
    if not lines:
        raise BadInputError(path, "no motion rows")
    short = next((k for k, line in enumerate(lines) if len(line) != total), None)
    if short is not None:
        raise BadInputError(
            path,
            f"{'truncated BVH: ' if short == len(lines) - 1 else ''}motion row {short + 1} has "
            f"{len(lines[short])} values, the hierarchy declares {total} channels",
        )
    try:
        values = np.array(lines, dtype=np.float64)
    except ValueError as err:
        raise BadInputError(path, f"non-numeric motion value ({err})") from None
    rows = values.shape[0]
    if declared is not None and declared != rows:
        raise BadInputError(
            path,
            f"{'truncated BVH: ' if rows < declared else ''}'Frames: {declared}' but "
            f"{rows} rows of {total} values",
        )
    return step, rows, values
