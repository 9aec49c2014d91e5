r"""The BVH text format: parse the hierarchy and motion, write (pitch, yaw, roll) as a
Root -> Neck -> Head skeleton, Euler conventions.

Axes and angles. hmjax head angles are ``(pitch, yaw, roll)`` in degrees, the rotation
$R = R_z(\mathrm{roll})\,R_y(\mathrm{yaw})\,R_x(\mathrm{pitch})$ of the head relative to
the body, in a right-handed frame with **y up**, **z forward** (out of the face) and
**x to the head's own left** (:mod:`hmjax.data.formats.motion`). That is the BVH frame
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
"""

from __future__ import annotations

import io
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation

from hmjax._util.errors import BadInputError
from hmjax._util.files import atomic_file
from hmjax.data.formats.motion import (
    HEAD_FPS,
    MAX_ABS_ANGLE_DEG,
    check_angles,
)

__all__ = [
    "BVH_CHANNEL_ORDERS",
    "BvhSkeleton",
    "angles_to_euler",
    "angles_to_rotation",
    "bvh_skeleton",
    "euler_to_angles",
    "rotation_to_angles",
    "write_bvh",
]


BVH_CHANNEL_ORDERS = ("ZXY", "ZYX", "XYZ", "XZY", "YXZ", "YZX")


def angles_to_euler(angles: np.ndarray, order: str = "ZXY") -> np.ndarray:
    """(N, 3) (pitch, yaw, roll) degrees -> (N, 3) BVH channel values in ``order``."""
    rotation = angles_to_rotation(angles)
    return rotation.as_euler(order.upper(), degrees=True)


def euler_to_angles(euler: np.ndarray, order: str) -> np.ndarray:
    """(N, 3) intrinsic Euler angles in channel ``order`` -> (N, 3) (pitch, yaw, roll)."""
    rotation = Rotation.from_euler(order.upper(), np.asarray(euler, np.float64), degrees=True)
    return rotation_to_angles(rotation)


def angles_to_rotation(angles: np.ndarray) -> Rotation:
    r"""(N, 3) (pitch, yaw, roll) degrees -> the rotations $R_z(\mathrm{roll}) R_y(\mathrm{yaw})
    R_x(\mathrm{pitch})$ in hmjax axes."""
    a = np.asarray(angles, dtype=np.float64)
    return Rotation.from_euler("ZYX", a[:, [2, 1, 0]], degrees=True)  # Rz(roll) Ry(yaw) Rx(pitch)


def rotation_to_angles(rotation: Rotation) -> np.ndarray:
    """Rotations in hmjax axes -> (N, 3) (pitch, yaw, roll) degrees (the convention above)."""
    roll_yaw_pitch = rotation.as_euler("ZYX", degrees=True)
    return np.atleast_2d(roll_yaw_pitch)[:, [2, 1, 0]]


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


class BvhSkeleton(NamedTuple):
    """A BVH hierarchy: joints in file order (``ROOT`` and ``JOINT``; end sites left out).

    Attributes:
        names: joint names, parents before their children.
        parents: index of each joint's parent in ``names``; -1 for a root.
        offsets: (J, 3) ``OFFSET`` of each joint from its parent, in file units (NaN where
            the file's value is not a number).
        channels: each joint's channel names, in file order (empty for none).
        first_column: column of each joint's first channel in a motion row.
        path: the file read (named in errors).
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    first_column: tuple[int, ...]
    path: Path | None = None

    @property
    def positions(self) -> np.ndarray:
        """(J, 3) rest-pose joint positions: each joint's OFFSETs summed from its root."""
        out = np.array(self.offsets, dtype=np.float64, copy=True)
        for j, p in enumerate(self.parents):
            if p >= 0:
                out[j] += out[p]
        return out

    @property
    def num_channels(self) -> int:
        """Values per motion row."""
        return sum(len(c) for c in self.channels)

    def index(self, name: str) -> int:
        """Index of the joint ``name``; :class:`BadInputError` (naming the file) if it is
        absent or not unique."""
        found = [j for j, n in enumerate(self.names) if n == name]
        if not found:
            raise BadInputError(self.path, f"no joint named {name!r} (joints: {list(self.names)})")
        if len(found) > 1:
            raise BadInputError(self.path, f"joint name {name!r} appears {len(found)} times")
        return found[0]

    def ancestors(self, joint: int) -> list[int]:
        """Indices of ``joint``'s ancestors, its parent first, the root last."""
        out, a = [], self.parents[joint]
        while a >= 0:
            out.append(a)
            a = self.parents[a]
        return out


def bvh_skeleton(path: str | Path) -> BvhSkeleton:
    """The hierarchy of a BVH file (read up to its ``MOTION`` line only).

    Raises:
        BadInputError: missing or unreadable file, no ``HIERARCHY`` / ``MOTION`` sections, or
            a malformed hierarchy; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise BadInputError(path, "missing file")
    header = []
    try:
        with open(path) as handle:
            for line in handle:
                if line.strip() == "MOTION":
                    break
                header.append(line)
            else:
                header = None
    except (OSError, UnicodeDecodeError) as err:
        raise BadInputError(path, f"unreadable BVH ({err})") from err
    text = "".join(header or [])
    if header is None or not text.lstrip().startswith("HIERARCHY"):
        raise BadInputError(path, "not a BVH file (no HIERARCHY / MOTION sections)")
    return _parse_hierarchy(text, path)


_BVH_TOKEN = re.compile(r"\S+")


MIN_FRAME_TIME_S, MAX_FRAME_TIME_S = 1e-4, 1.0


MAX_CHANNEL_DEG = MAX_ABS_ANGLE_DEG  # a rotation channel beyond a full turn is corrupt


_NO_BLOCK = -2  # no ROOT / JOINT / End Site is waiting for its "{"


def _parse_hierarchy(text: str, path: Path | None) -> BvhSkeleton:
    """The joints, parents, offsets and channels of a ``HIERARCHY`` section."""
    tokens = _BVH_TOKEN.findall(text)
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    stack: list[int | None] = []  # open blocks: a joint index, or None for an End Site
    opening: int | None = _NO_BLOCK  # the block the next "{" opens
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        current = stack[-1] if stack else None
        if tok in ("ROOT", "JOINT"):
            if i + 1 >= len(tokens):
                raise BadInputError(path, f"malformed BVH hierarchy: {tok} without a name")
            parent = -1 if tok == "ROOT" else current
            if parent is None:
                raise BadInputError(
                    path, f"malformed BVH hierarchy: JOINT {tokens[i + 1]!r} outside a joint"
                )
            names.append(tokens[i + 1])
            parents.append(parent)
            offsets.append([np.nan] * 3)
            channels.append(())
            opening = len(names) - 1
            i += 2
            continue
        if tok == "End":  # End Site: no channels
            opening = None
        elif tok == "{":
            if opening == _NO_BLOCK:
                raise BadInputError(path, "malformed BVH hierarchy: '{' without a joint")
            stack.append(opening)
            opening = _NO_BLOCK
        elif tok == "}":
            if not stack:
                raise BadInputError(path, "malformed BVH hierarchy: unmatched '}'")
            stack.pop()
        elif tok == "OFFSET" and current is not None:
            try:
                offsets[current] = [float(v) for v in tokens[i + 1 : i + 4]]
            except ValueError:
                pass  # left NaN: only the axis detection needs offsets, and says so
            else:
                if len(offsets[current]) == 3:
                    i += 4
                    continue
                offsets[current] = [np.nan] * 3
        elif tok == "CHANNELS" and current is not None:
            try:
                count = int(tokens[i + 1])
            except (IndexError, ValueError):
                raise BadInputError(
                    path,
                    f"malformed BVH hierarchy: CHANNELS of {names[current]!r} without a count",
                ) from None
            chans = tokens[i + 2 : i + 2 + count]
            if len(chans) != count or any(not n.endswith(("position", "rotation")) for n in chans):
                raise BadInputError(
                    path,
                    f"malformed BVH hierarchy: CHANNELS {count} of {names[current]!r}: {chans}",
                )
            channels[current] = tuple(chans)
            i += 2 + count
            continue
        i += 1
    if not any(channels):
        raise BadInputError(path, "BVH hierarchy declares no channels")
    first = np.concatenate([[0], np.cumsum([len(c) for c in channels])[:-1]]).astype(int)
    return BvhSkeleton(
        names=tuple(names),
        parents=tuple(parents),
        offsets=np.array(offsets, dtype=np.float64).reshape(-1, 3),
        channels=tuple(channels),
        first_column=tuple(int(c) for c in first),
        path=None if path is None else Path(path),
    )


def _bvh_motion(motion: str, total: int, path: Path) -> tuple[float, np.ndarray]:
    """(frame time, (N, total) values) of the MOTION section."""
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
    body = motion[frame_time.end() :]
    values = _fast_rows(body, total)
    if values is None:  # the slow path finds and names the bad row or value
        values = _checked_rows(body, total, path)
    rows = values.shape[0]
    if declared is not None and declared != rows:
        raise BadInputError(
            path,
            f"{'truncated BVH: ' if rows < declared else ''}'Frames: {declared}' but "
            f"{rows} rows of {total} values",
        )
    return step, values


def _fast_rows(body: str, total: int) -> np.ndarray | None:
    """The rows parsed by NumPy's C reader (2x faster), or None if anything is off."""
    if not body.strip():
        return None
    try:
        values = np.loadtxt(io.StringIO(body), dtype=np.float64, comments=None, ndmin=2)
    except ValueError:
        return None
    return values if values.shape[1] == total else None


def _checked_rows(body: str, total: int, path: Path) -> np.ndarray:
    """The rows, or an error naming the first short row or non-numeric value."""
    lines = [line.split() for line in body.splitlines()]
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
        return np.array(lines, dtype=np.float64)
    except ValueError as err:
        raise BadInputError(path, f"non-numeric motion value ({err})") from None
