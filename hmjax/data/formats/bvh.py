r"""BVH head motion from any skeleton: the head joint, its chain, the skeleton's axes.

:func:`read_bvh` reads a joint's local rotation (or a parent-first chain of joints, e.g.
``("Neck", "Head")``, composed) from any BVH hierarchy with any channel order, resampled
onto the 120 fps grid; it is the reader of :func:`hmjax.data.corpus.load_folder` (``NAME.bvh``)
and, with the plausibility check of the other readers, of :func:`hmjax.data.features.load_head`.
:mod:`hmjax.render` re-exports :func:`read_bvh` and :func:`write_bvh`.

Head in the torso's frame (full-body mocap: BEAT, GENEA 2023 / Talking With Hands, ZEGGS).
In a BVH every joint's rest frame is parallel to the file's axes (the hierarchy has only
``OFFSET`` translations, no rest rotations), and a joint's channels give its rotation
$L_j$ relative to its parent in those axes, so its global rotation is the product of the
local ones from the root down, $G_j = L_{\mathrm{root}} \cdots L_{p(j)} L_j$. The head's
rotation in the frame of an ancestor ``reference`` joint $r$ is therefore

$$R = G_r^\top G_{\mathrm{head}} = L_{c_1} L_{c_2} \cdots L_{\mathrm{head}},$$

the local rotations of the joints strictly below $r$ down to the head, parent first: the
root, the spine and $r$ itself can turn in any way (the whole body turning, leaning,
walking) without changing $R$. ``reference="auto"`` takes the parent of the top-most
joint above the head whose name contains ``neck`` (BEAT's ``Spine3`` above ``Neck`` ->
``Neck1`` -> ``Head``; GENEA 2023's ``b_spine3`` above ``b_neck0`` -> ``b_head``), or the
head's parent when no neck joint exists: head and neck motion relative to the upper spine.

Skeleton axes. A skeleton whose rest pose does not stand on +y and face +z (z-up exports,
a character facing -z) is converted: with $C = [\hat l\;\hat u\;\hat f]$, the columns the
skeleton's left, up and forward unit axes in its own coordinates (a rotation: $\hat f =
\hat l \times \hat u$), a vector $v$ in hmjax axes is $C v$ in skeleton axes, so a rotation
$R$ in skeleton axes is $R_{\mathrm{hm}} = C^\top R\, C$ in hmjax axes, whose (pitch, yaw,
roll) follow the convention above. ``up`` and ``forward`` name the axes (``"+y"``,
``"-z"``, ...) or detect them (``"auto"``) from the rest pose (joint positions = sums of
OFFSETs from the root): up is the axis nearest the head's position minus the root's,
left the axis (perpendicular to up) nearest the sum of left-minus-right positions of the
joints whose names differ only by a side marker (``LeftArm``/``RightArm``, ``lShldr``/
``rShldr``, ``b_l_shoulder``/``b_r_shoulder``, ``shoulder.L``/``shoulder.R``), and
forward $= \hat l \times \hat u$. Each detected axis must lie within
:data:`MAX_AXIS_DEVIATION_DEG` of a coordinate axis, else the reader refuses and asks for
the axis by name; with no left/right pair, forward falls back to +z (refused when up is
±z).

"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from hmjax._util.errors import BadInputError
from hmjax.data.formats.bvh_file import (
    MAX_CHANNEL_DEG,
    BvhSkeleton,
    _bvh_motion,
    _parse_hierarchy,
    rotation_to_angles,
)
from hmjax.data.formats.motion import (
    DEFAULT_MAX_GAP_S,
    HEAD_FPS,
    HeadMotion,
    fill_gaps,
    resample_angles,
)

__all__ = [
    "MAX_AXIS_DEVIATION_DEG",
    "check_read_options",
    "find_head_joint",
    "head_motion_from_rotation",
    "read_bvh",
]


#: Largest angle (degrees) between a detected up/left direction and the axis it snaps to.
MAX_AXIS_DEVIATION_DEG = 35.0


_HEAD_NAME = re.compile(
    r"^(?:b_|j_|jnt_|def[-_]|bip0?1[_\s]|mixamorig_?|cc_base_)?head(?:_?jnt|_joint|_bind)?$",
    flags=re.IGNORECASE,
)


def find_head_joint(skeleton: BvhSkeleton) -> str:
    """The name of the head joint: the one joint named ``Head`` up to case, a rig prefix
    (``b_``, ``j_``, ``def-``, ``mixamorig:``/``mixamorig``, ``Bip01 ``, ``CC_Base_``) or a
    ``_Jnt``/``_joint`` suffix (``Head``, ``head``, ``b_head``, ``Head_Jnt``), namespaces
    (``rig:Head``) ignored. ``HeadEnd``/``HeadTop_End`` are not heads.

    Raises:
        BadInputError: no such joint, or several (the file is named; pass ``joint=``).
    """
    found = [n for n in skeleton.names if _HEAD_NAME.match(re.split(r"[:|]", n)[-1])]
    if len(found) == 1:
        return found[0]
    if not found:
        raise BadInputError(
            skeleton.path, f"no head joint found (joints: {list(skeleton.names)}); pass joint="
        )
    raise BadInputError(skeleton.path, f"several head joints {found}; pass joint=")


_AXIS_NAME = re.compile(r"^([+-]?)([xyz])$", flags=re.IGNORECASE)


_DEFAULT_UP, _DEFAULT_FORWARD = "+y", "+z"


def _axis_vector(name: str) -> np.ndarray:
    sign, axis = _AXIS_NAME.match(name).groups()
    v = np.zeros(3)
    v["xyz".index(axis.lower())] = -1.0 if sign == "-" else 1.0
    return v


def _axis_name(v: np.ndarray) -> str:
    k = int(np.argmax(np.abs(v)))
    return f"{'+' if v[k] > 0 else '-'}{'xyz'[k]}"


def check_read_options(
    *,
    fps: float = HEAD_FPS,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    joint: str | tuple[str, ...] | list[str] | None = None,
    reference: str | None = None,
    up: str | None = None,
    forward: str | None = None,
) -> None:
    """Raise ``ValueError`` for :func:`read_bvh` options it cannot use (a caller's mistake,
    not a bad file: checked before any file is read). ``joint=None`` skips the joint check."""
    if not isinstance(fps, int | float | np.number) or not np.isfinite(fps) or fps <= 0:
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    if not isinstance(max_gap_s, int | float | np.number) or not max_gap_s >= 0:
        raise ValueError(f"max_gap_s must be >= 0 seconds, got {max_gap_s!r}")
    if joint is not None:
        names = [joint] if isinstance(joint, str) else joint
        if not isinstance(names, list | tuple) or not names:
            raise ValueError(f"joint must be a name or a parent-first list of names, got {joint!r}")
        if not all(isinstance(n, str) and n for n in names):
            raise ValueError(f"joint names must be non-empty strings, got {joint!r}")
        if reference is not None and not isinstance(joint, str):
            raise ValueError(
                f"reference={reference!r} needs a single joint name, got the chain {joint!r}"
            )
    if reference is not None and (not isinstance(reference, str) or not reference):
        raise ValueError(f"reference must be a joint name, 'auto' or None, got {reference!r}")
    for option, value in (("up", up), ("forward", forward)):
        if value is None or value == "auto":
            continue
        if not isinstance(value, str) or not _AXIS_NAME.match(value):
            raise ValueError(
                f"{option} must be an axis ('+y', '-z', 'x', ...), 'auto' or None, got {value!r}"
            )
    if up != "auto" and forward != "auto":
        u = _axis_vector(up or _DEFAULT_UP)
        f = _axis_vector(forward or _DEFAULT_FORWARD)
        if abs(u @ f) > 0.5:
            raise ValueError(
                f"up {up or _DEFAULT_UP!r} and forward {forward or _DEFAULT_FORWARD!r} must be "
                "perpendicular axes (None means '+y' up, '+z' forward)"
            )


def read_bvh(
    path: str | Path,
    *,
    joint: str | tuple[str, ...] = "Head",
    fps: float = HEAD_FPS,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    reference: str | None = None,
    up: str | None = None,
    forward: str | None = None,
) -> HeadMotion:
    r"""Read a joint's rotation from a BVH file as (pitch, yaw, roll) at ``fps``.

    Rotation channels may come in any order (``Zrotation Xrotation Yrotation`` ...): BVH
    applies them as intrinsic rotations in channel order, ``R = R_c1 R_c2 R_c3``. With a
    tuple of joints (e.g. ``("Neck", "Head")``), their local rotations are composed parent
    first, giving the head relative to the neck's parent. The frame time comes from the
    file's ``Frame Time:`` line; other rates are resampled. NaN values on any joint of the
    chain are gaps (filled up to ``max_gap_s``, as for the other readers).

    Args:
        path: the ``.bvh``.
        joint: the head joint (or, with ``reference=None``, a parent-first chain).
        fps: output frame rate.
        max_gap_s: longest gap (seconds) filled.
        reference: ``None``: ``joint``'s local rotation (relative to its parent), or the
            chain's composition. An ancestor joint's name: the head's rotation in that
            joint's frame, $G_{\mathrm{ref}}^\top G_{\mathrm{joint}}$ (module docstring).
            ``"auto"``: the parent of the top-most ``neck``-named joint above ``joint``, or
            its parent when there is none.
        up, forward: the skeleton's up and facing axes in its rest pose (``"+y"``, ``"-z"``,
            ...), or ``"auto"`` to detect them from the rest pose; ``None`` is hmjax's
            ``+y`` up, ``+z`` forward (no conversion).

    Raises:
        BadInputError: missing file, malformed or truncated BVH (fewer rows or values than
            the header declares), a named joint absent / without 3 rotation channels,
            ``reference`` not an ancestor of ``joint``, or axes that cannot be detected; the
            message names the file.
        ValueError: an option it cannot use (:func:`check_read_options`), before the file
            is read.
    """
    check_read_options(
        fps=fps, max_gap_s=max_gap_s, joint=joint, reference=reference, up=up, forward=forward
    )
    path = Path(path)
    if not path.is_file():
        raise BadInputError(path, "missing file")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise BadInputError(path, f"unreadable BVH ({err})") from err
    match = re.search(r"^\s*MOTION\s*$", text, flags=re.MULTILINE)
    if not text.lstrip().startswith("HIERARCHY") or match is None:
        raise BadInputError(path, "not a BVH file (no HIERARCHY / MOTION sections)")
    skeleton = _parse_hierarchy(text[: match.start()], path)
    frame_time, data = _bvh_motion(text[match.end() :], skeleton.num_channels, path)
    chain = _chain(skeleton, joint, reference)
    rotation, missing = _compose(skeleton, data, chain)
    if (up or _DEFAULT_UP) != _DEFAULT_UP or (forward or _DEFAULT_FORWARD) != _DEFAULT_FORWARD:
        axes = Rotation.from_matrix(_skeleton_axes(skeleton, chain[-1], up, forward))
        rotation = axes.inv() * rotation * axes  # C^T R C: skeleton axes -> hmjax axes
    source_fps = 1.0 / frame_time
    if abs(source_fps - round(source_fps)) < 0.05:
        # "Frame Time: 0.008333" means 120 fps; 6 printed decimals are not a drift.
        source_fps = float(round(source_fps))
    return head_motion_from_rotation(
        rotation, missing, source_fps, fps=fps, max_gap_s=max_gap_s, path=path
    )


def head_motion_from_rotation(
    rotation: Rotation,
    missing: np.ndarray,
    source_fps: float,
    *,
    fps: float = HEAD_FPS,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    path: str | Path | None = None,
) -> HeadMotion:
    """Head rotations (hmjax axes) sampled at ``source_fps`` -> :class:`HeadMotion` at ``fps``.

    Frames flagged in ``missing`` are gaps, filled up to ``max_gap_s``
    (:func:`~hmjax.data.formats.motion.fill_gaps`); another rate is resampled linearly
    (:func:`~hmjax.data.formats.motion.resample_angles`). ``filled_frames`` counts the output
    frames that interpolate a filled frame.

    Raises:
        BadInputError: a gap longer than ``max_gap_s`` or no valid frame (naming ``path``).
    """
    angles = rotation_to_angles(rotation)
    missing = np.asarray(missing, dtype=bool)
    angles[missing] = np.nan
    filled, missing = fill_gaps(angles, source_fps, max_gap_s, path)
    if abs(source_fps - fps) < 1e-6:
        return HeadMotion(filled, fps, source_fps, int(missing.sum()), missing)
    times = np.arange(filled.shape[0]) / source_fps
    num_frames = int(round(filled.shape[0] * fps / source_fps))
    grid = np.arange(num_frames) / fps
    touched = np.interp(grid, times, missing.astype(np.float64)) > 0
    angles = resample_angles(times, filled, num_frames, fps)
    return HeadMotion(angles, fps, source_fps, int(touched.sum()), touched)


_NECK_NAME = re.compile("neck", flags=re.IGNORECASE)


def _chain(skeleton: BvhSkeleton, joint, reference: str | None) -> tuple[int, ...]:
    """Joint indices whose local rotations compose the result, parent first."""
    if not isinstance(joint, str):
        return tuple(skeleton.index(name) for name in joint)
    head = skeleton.index(joint)
    if reference is None:
        return (head,)
    above = skeleton.ancestors(head)
    if reference == "auto":
        if not above:
            raise BadInputError(skeleton.path, f"joint {joint!r} is a root: no joint above it")
        necks = [a for a in above if _NECK_NAME.search(skeleton.names[a])]
        ref = skeleton.parents[necks[-1]] if necks else above[0]
        if ref < 0:
            raise BadInputError(
                skeleton.path,
                f"neck joint {skeleton.names[necks[-1]]!r} is a root: no torso joint above it; "
                "pass reference=",
            )
    else:
        ref = skeleton.index(reference)
        if ref not in above:
            raise BadInputError(
                skeleton.path,
                f"reference joint {reference!r} is not an ancestor of {joint!r} (its "
                f"ancestors: {[skeleton.names[a] for a in above]})",
            )
    below = [head, *above[: above.index(ref)]]
    return tuple(reversed(below))


def _compose(
    skeleton: BvhSkeleton, data: np.ndarray, chain: tuple[int, ...]
) -> tuple[Rotation, np.ndarray]:
    """The product of the chain's local rotations per frame, and the frames with NaN."""
    rotation = Rotation.identity(data.shape[0])
    missing = np.zeros(data.shape[0], dtype=bool)
    for j in chain:
        name, chans = skeleton.names[j], skeleton.channels[j]
        rot = [(i, c[0].upper()) for i, c in enumerate(chans) if c.endswith("rotation")]
        if len(rot) != 3:
            raise BadInputError(skeleton.path, f"joint {name!r} has no 3 rotation channels")
        columns = [skeleton.first_column[j] + i for i, _ in rot]
        euler = data[:, columns]
        missing |= ~np.all(np.isfinite(euler), axis=1)
        wild = np.flatnonzero((np.abs(np.nan_to_num(euler)) > MAX_CHANNEL_DEG).any(axis=1))
        if wild.size:
            raise BadInputError(
                skeleton.path,
                f"joint {name!r}: rotation beyond ±{MAX_CHANNEL_DEG:g}° in {wild.size} frame(s), "
                f"first at frame {wild[0]} ({euler[wild[0]].tolist()})",
            )
        # Upper-case axes: intrinsic rotations in channel order (the BVH convention).
        order = "".join(axis for _, axis in rot)
        rotation = rotation * Rotation.from_euler(order, np.nan_to_num(euler), degrees=True)
    return rotation, missing


_SIDE_PATTERNS = (
    # LeftArm, left_arm, b_left_arm, mixamorig_LeftArm
    re.compile(r"^(?P<pre>(?:[A-Za-z0-9]+[_\s])*?)(?P<side>[Ll]eft|[Rr]ight)[_\s.]?(?P<part>.+)$"),
    # lShldr, LHipJoint, l_shoulder, b_l_shoulder, L_Hip, Bip01 L UpperArm
    re.compile(
        r"^(?P<pre>(?:[A-Za-z0-9]+[_\s])*?)(?P<side>[LlRr])(?:[_\s.](?P<part>.+)|(?P<camel>[A-Z].*))$"
    ),
    # shoulder.L, Arm_R, arm_left, ShoulderLeft
    re.compile(r"^(?P<part>.+?)[_\s.](?P<side>[Ll]eft|[Rr]ight|[LlRr])$"),
    re.compile(r"^(?P<part>.+?[a-z0-9])(?P<side>Left|Right)$"),
)


def _side(name: str) -> tuple[str, str] | None:
    """``("l" | "r", key)`` for a joint name with a side marker; key names the body part."""
    bare = re.split(r"[:|]", name)[-1]
    for pattern in _SIDE_PATTERNS:
        m = pattern.match(bare)
        if m:
            groups = m.groupdict()
            part = groups.get("part") or groups.get("camel") or ""
            key = (groups.get("pre") or "") + "|" + part
            return m.group("side")[0].lower(), re.sub(r"[^a-z0-9|]", "", key.lower())
    return None


def _left_direction(skeleton: BvhSkeleton, positions: np.ndarray) -> tuple[np.ndarray, int]:
    """Sum of left-minus-right rest positions over name pairs, and the number of pairs."""
    sides: dict[str, dict[str, list[int]]] = {}
    for j, name in enumerate(skeleton.names):
        found = _side(name)
        if found:
            side, key = found
            sides.setdefault(key, {"l": [], "r": []})[side].append(j)
    total, pairs = np.zeros(3), 0
    for both in sides.values():
        if len(both["l"]) == 1 and len(both["r"]) == 1:
            diff = positions[both["l"][0]] - positions[both["r"][0]]
            if np.all(np.isfinite(diff)):
                total += diff
                pairs += 1
    return total, pairs


def _snap(v: np.ndarray, candidates: list[np.ndarray], what: str, path) -> np.ndarray:
    """The candidate axis nearest ``v``, within :data:`MAX_AXIS_DEVIATION_DEG`."""
    norm = float(np.linalg.norm(v))
    if not np.isfinite(norm) or norm < 1e-9:
        raise BadInputError(path, f"cannot detect the {what} axis: {v.tolist()}; pass {what}=")
    cosines = [float(v @ c) / norm for c in candidates]
    best = int(np.argmax(cosines))
    if cosines[best] < np.cos(np.radians(MAX_AXIS_DEVIATION_DEG)):
        angle = np.degrees(np.arccos(np.clip(cosines[best], -1, 1)))
        raise BadInputError(
            path,
            f"cannot detect the {what} axis: the rest-pose direction "
            f"{np.round(v / norm, 3).tolist()} is {angle:.0f}° from the nearest axis "
            f"{_axis_name(candidates[best])} (limit {MAX_AXIS_DEVIATION_DEG:g}°); pass {what}=",
        )
    return candidates[best]


_AXES = [s * np.eye(3)[k] for k in range(3) for s in (1.0, -1.0)]


def _skeleton_axes(skeleton: BvhSkeleton, head: int, up: str | None, forward: str | None):
    r"""$C = [\hat l\;\hat u\;\hat f]$: the skeleton's left, up and forward axes as columns."""
    path = skeleton.path
    positions = skeleton.positions if "auto" in (up, forward) else None
    if up == "auto":
        root = ([head, *skeleton.ancestors(head)])[-1]
        u = _snap(positions[head] - positions[root], _AXES, "up", path)
    else:
        u = _axis_vector(up or _DEFAULT_UP)
    if forward == "auto":
        left, pairs = _left_direction(skeleton, positions)
        if pairs:
            perpendicular = [a for a in _AXES if abs(a @ u) < 0.5]
            lft = _snap(left, perpendicular, "left", path)
            f = np.cross(lft, u)
        elif abs(u[2]) < 0.5:
            f = _axis_vector(_DEFAULT_FORWARD)
        else:
            raise BadInputError(
                path,
                f"cannot detect the forward axis: no left/right joint pair (LeftArm/RightArm, "
                f"lShldr/rShldr, ...) and the up axis is {_axis_name(u)}; pass forward=",
            )
    else:
        f = _axis_vector(forward or _DEFAULT_FORWARD)
    if abs(u @ f) > 0.5:
        raise BadInputError(
            path, f"up axis {_axis_name(u)} and forward axis {_axis_name(f)} are parallel"
        )
    return np.stack([np.cross(u, f), u, f], axis=1)
