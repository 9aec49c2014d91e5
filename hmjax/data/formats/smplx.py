r"""SMPL-X parameter files (``.npz``): the head's rotation in the torso's frame.

Layout. BEAT2 (``beat_english_v2.0.0/smplxflame_30/<take>.npz``, the EMAGE/PantoMatrix
release) stores per take ``poses`` (N, 165): 55 joints x 3 axis-angle (radians) local
rotations in SMPL-X joint order, with ``trans`` (N, 3), ``betas`` (300,), ``expressions``
(N, 100), ``mocap_frame_rate`` (30), ``gender`` and ``model`` (strings); AMASS SMPL-X files
have the same ``poses`` / ``mocap_frame_rate`` keys (SMPL-H ones: ``poses`` (N, 156),
``mocap_framerate``). Fits written by the ``smplx`` body-model code instead keep
``global_orient`` (N, 3) and ``body_pose`` (N, 63 = 21 body joints x 3, the pelvis left
out), with the frame rate as ``fps``. :func:`read_smplx_head` reads all of these; it never
unpickles (``allow_pickle=False``), so a key holding Python objects is refused and a
TalkSHOW-style ``.pkl`` must be converted first.

Joint order (vchoutas/smplx ``joint_names.py``, the first 22 shared by SMPL, SMPL-H and
SMPL-X): 0 pelvis, 1 left_hip, 2 right_hip, 3 spine1, 4 left_knee, 5 right_knee, 6 spine2,
7 left_ankle, 8 right_ankle, 9 spine3, 10 left_foot, 11 right_foot, 12 neck, 13 left_collar,
14 right_collar, 15 head, 16 left_shoulder, 17 right_shoulder, 18 left_elbow, 19 right_elbow,
20 left_wrist, 21 right_wrist, then jaw, the eyes and 30 finger joints. The head's chain is
pelvis -> spine1 -> spine2 -> spine3 -> neck -> head (SMPL kinematic tree).

Maths. A joint's axis-angle vector $\omega_j$ is its rotation $L_j = \exp([\omega_j]_\times)$
relative to its parent, in the model's canonical axes: the body model has no rest rotations
(its joints are points), so as in a BVH the global rotation is $G_j = L_0 \cdots L_{p(j)} L_j$
and the head in the frame of an ancestor $r$ is

$$R = G_r^\top G_{15} = L_{c_1} \cdots L_{15},$$

e.g. $L_{12} L_{15}$ (neck, head) for the default ``reference="spine3"``. The canonical axes
are +y up, the body facing +z, +x the body's left (the template's ``left_hip`` and
``left_shoulder`` lie at +x): hmjax's axes (:mod:`hmjax.data.formats.bvh`), so no axis
conversion. The capture world's axes (BEAT2 and AMASS are z up) enter only through the
pelvis's global orientation, which a torso reference leaves out.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from hmjax._util.errors import BadInputError
from hmjax._util.files import atomic_file
from hmjax.data.formats.bvh import head_motion_from_rotation
from hmjax.data.formats.motion import DEFAULT_MAX_GAP_S, HEAD_FPS, HeadMotion

__all__ = [
    "FPS_KEYS",
    "SMPLX_BODY_PARENTS",
    "SMPLX_JOINT_NAMES",
    "SMPLX_REFERENCES",
    "check_smplx_options",
    "read_smplx_head",
    "write_smplx_npz",
]

#: The 55 SMPL-X joints in ``poses`` order (vchoutas/smplx ``joint_names.py``).
SMPLX_JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "jaw", "left_eye_smplhf", "right_eye_smplhf",
    *(f"{side}_{finger}{k}" for side in ("left", "right")
      for finger in ("index", "middle", "pinky", "ring", "thumb") for k in (1, 2, 3)),
)  # fmt: skip
#: Parent of each of the 22 body joints (SMPL kinematic tree; -1: the pelvis is the root).
SMPLX_BODY_PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
)  # fmt: skip
_HEAD = 15
#: Reference joints the head can be read against (its ancestors); ``"auto"`` is spine3,
#: the parent of the neck (the rule of :func:`hmjax.data.formats.bvh.read_bvh`).
SMPLX_REFERENCES: tuple[str, ...] = ("pelvis", "spine1", "spine2", "spine3", "neck", "auto")
#: Keys looked for, in order, for the frame rate.
FPS_KEYS: tuple[str, ...] = ("mocap_frame_rate", "mocap_framerate", "fps")
#: ``poses`` widths accepted: joints x 3 of SMPL-X, SMPL-H, SMPL and body-only files.
_POSE_JOINTS = (55, 52, 24, 22)
_MIN_FPS, _MAX_FPS = 1.0, 10_000.0
_MAX_ROTVEC_RAD = 2 * np.pi  # an axis-angle beyond a full turn is corrupt
_PICKLE_MAGIC = b"\x80"


def check_smplx_options(
    *,
    fps: float = HEAD_FPS,
    reference: str = "spine3",
    max_gap_s: float = DEFAULT_MAX_GAP_S,
) -> None:
    """Raise ``ValueError`` for :func:`read_smplx_head` options it cannot use (the caller's
    mistake, checked before any file is read)."""
    if not isinstance(fps, int | float | np.number) or not np.isfinite(fps) or fps <= 0:
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    if not isinstance(max_gap_s, int | float | np.number) or not max_gap_s >= 0:
        raise ValueError(f"max_gap_s must be >= 0 seconds, got {max_gap_s!r}")
    if reference not in SMPLX_REFERENCES:
        raise ValueError(
            f"reference must be one of the head's ancestors {SMPLX_REFERENCES}, got {reference!r}"
        )


def read_smplx_head(
    path: str | Path,
    *,
    fps: float = HEAD_FPS,
    reference: str = "spine3",
    max_gap_s: float = DEFAULT_MAX_GAP_S,
) -> HeadMotion:
    r"""Read the head's rotation relative to ``reference`` from an SMPL-X ``.npz``.

    Args:
        path: the ``.npz`` (``poses`` (N, 165), or ``body_pose`` (N, 63); module docstring).
        fps: output frame rate (the file's own, e.g. BEAT2's 30, is resampled).
        reference: an ancestor of the head (:data:`SMPLX_REFERENCES`): the result is
            $G_{\mathrm{ref}}^\top G_{\mathrm{head}}$, the local rotations below it composed
            (spine3: neck then head).
        max_gap_s: longest run of NaN frames (on the chain's joints) filled.

    Returns:
        (pitch, yaw, roll) degrees at ``fps`` (hmjax's convention, :mod:`hmjax.data.formats.bvh`).

    Raises:
        BadInputError: missing file, not an ``.npz``, pickled content, no pose key, wrong
            shapes, no frame rate (the keys looked for are named), infinite or beyond a full
            turn rotations, or NaN gaps longer than ``max_gap_s``; the message names the file.
        ValueError: an option it cannot use, before the file is read.
    """
    check_smplx_options(fps=fps, reference=reference, max_gap_s=max_gap_s)
    path = Path(path)
    rotvecs, source_fps = _read_pose(path)
    chain = _chain("spine3" if reference == "auto" else reference)
    needed = rotvecs[:, chain]  # (N, len(chain), 3)
    if np.isinf(needed).any():
        frame = int(np.flatnonzero(np.isinf(needed).any(axis=(1, 2)))[0])
        raise BadInputError(path, f"infinite rotation value (first at frame {frame})")
    norms = np.linalg.norm(np.nan_to_num(needed), axis=2)
    wild = np.flatnonzero((norms > _MAX_ROTVEC_RAD + 1e-6).any(axis=1))
    if wild.size:
        raise BadInputError(
            path,
            f"axis-angle rotation beyond a full turn (2π rad) in {wild.size} frame(s), first "
            f"at frame {wild[0]} ({norms[wild[0]].max():.3g} rad)",
        )
    missing = ~np.isfinite(needed).all(axis=(1, 2))
    rotation = Rotation.identity(needed.shape[0])
    for k in range(len(chain)):  # parent first
        rotation = rotation * Rotation.from_rotvec(np.nan_to_num(needed[:, k]))
    return head_motion_from_rotation(
        rotation, missing, source_fps, fps=fps, max_gap_s=max_gap_s, path=path
    )


def write_smplx_npz(path: str | Path, local_rotvecs: np.ndarray, fps: float, **extra) -> Path:
    """Write an SMPL-X ``.npz`` in BEAT2's layout, atomically (for tests and fixtures).

    Keys: ``poses`` (N, 165) float64 from ``local_rotvecs`` (N, 55, 3) radians, zero
    ``trans`` (N, 3), ``betas`` (300,) and ``expressions`` (N, 100), ``model``
    ``"smplx2020"``, ``gender`` ``"neutral"``, ``mocap_frame_rate`` ``fps``. ``extra`` adds
    or replaces keys (arrays or strings, stored without pickling); ``key=None`` leaves a
    key out (e.g. ``mocap_frame_rate=None`` for a file without a frame rate).

    Raises:
        ValueError: ``local_rotvecs`` not (N, 55, 3) with N >= 1, or a non-positive ``fps``.
    """
    path = Path(path)
    rotvecs = np.asarray(local_rotvecs, dtype=np.float64)
    if rotvecs.ndim != 3 or rotvecs.shape[1:] != (55, 3) or rotvecs.shape[0] < 1:
        raise ValueError(f"{path}: local_rotvecs must be (N, 55, 3), got {rotvecs.shape}")
    if not isinstance(fps, int | float | np.number) or not fps > 0:
        raise ValueError(f"{path}: fps must be positive, got {fps!r}")
    n = rotvecs.shape[0]
    arrays = {
        "poses": rotvecs.reshape(n, 165),
        "trans": np.zeros((n, 3)),
        "betas": np.zeros(300),
        "expressions": np.zeros((n, 100)),
        "model": np.asarray("smplx2020"),
        "gender": np.asarray("neutral"),
        "mocap_frame_rate": np.asarray(fps),
    }
    for key, value in extra.items():
        if value is None:
            arrays.pop(key, None)
        else:
            arrays[key] = np.asarray(value)
    if any(a.dtype == object for a in arrays.values()):
        raise ValueError(f"{path}: object arrays would need pickling; give numbers or strings")
    with atomic_file(path, "wb") as handle:
        np.savez(handle, **arrays)
    return path


def _chain(reference: str) -> list[int]:
    """Joint indices strictly below ``reference`` down to the head, parent first."""
    ref = SMPLX_JOINT_NAMES.index(reference)
    below, j = [], _HEAD
    while j != ref:
        below.append(j)
        j = SMPLX_BODY_PARENTS[j]
    return below[::-1]


def _read_pose(path: Path) -> tuple[np.ndarray, float]:
    """(N, 22, 3) body rotation vectors (the pelvis NaN when the file has only
    ``body_pose``) and the frame rate."""
    if not path.is_file():
        raise BadInputError(path, "missing file")
    try:
        with open(path, "rb") as handle:
            magic = handle.read(1)
    except OSError as err:
        raise BadInputError(path, f"unreadable file ({err})") from err
    if not zipfile.is_zipfile(path):
        what = "a pickle file" if magic == _PICKLE_MAGIC else "not a zip archive"
        raise BadInputError(
            path, f"not an .npz file ({what}; hmjax reads SMPL-X parameters from .npz only)"
        )
    try:
        archive = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise BadInputError(path, f"unreadable .npz ({err})") from err
    with archive:
        keys = set(archive.files)
        if "poses" in keys:
            rotvecs = _pose_array(archive, "poses", path)
        elif "body_pose" in keys or "pose_body" in keys:
            key = "body_pose" if "body_pose" in keys else "pose_body"
            body = _numeric(archive, key, path)
            n = body.shape[0] if body.ndim >= 1 else 0
            if body.ndim == 2 and body.shape[1] == 63:
                body = body.reshape(n, 21, 3)
            if body.ndim != 3 or body.shape[1:] != (21, 3) or n < 1:
                raise BadInputError(
                    path, f"{key!r} has shape {body.shape}; expected (N, 63) or (N, 21, 3)"
                )
            rotvecs = np.concatenate([np.full((n, 1, 3), np.nan), body], axis=1)
        else:
            raise BadInputError(
                path,
                f"no pose key: expected 'poses' (N, 165) or 'body_pose' (N, 63); keys: "
                f"{sorted(keys)}",
            )
        source_fps = _frame_rate(archive, keys, path)
    return rotvecs, source_fps


def _numeric(archive, key: str, path: Path) -> np.ndarray:
    try:
        value = archive[key]
    except ValueError as err:
        if "pickle" in str(err).lower():
            raise BadInputError(
                path, f"key {key!r} holds pickled Python objects (refused: hmjax never unpickles)"
            ) from None
        raise BadInputError(path, f"unreadable key {key!r} ({err})") from err
    except (OSError, EOFError, zipfile.BadZipFile) as err:
        raise BadInputError(path, f"unreadable key {key!r} ({err})") from err
    if value.dtype.kind not in "fiu":
        raise BadInputError(path, f"key {key!r} is not numeric (dtype {value.dtype})")
    return value.astype(np.float64)


def _pose_array(archive, key: str, path: Path) -> np.ndarray:
    poses = _numeric(archive, key, path)
    widths = [3 * j for j in _POSE_JOINTS]
    if poses.ndim == 2 and poses.shape[1] in widths:
        poses = poses.reshape(poses.shape[0], poses.shape[1] // 3, 3)
    if poses.ndim != 3 or poses.shape[1] not in _POSE_JOINTS or poses.shape[2] != 3:
        raise BadInputError(
            path,
            f"{key!r} has shape {poses.shape}; expected (N, 165) (SMPL-X: 55 joints x 3) or "
            f"another SMPL-family width {widths[1:]}",
        )
    if poses.shape[0] < 1:
        raise BadInputError(path, f"{key!r} has no frames")
    return poses[:, :22]


def _frame_rate(archive, keys: set[str], path: Path) -> float:
    key = next((k for k in FPS_KEYS if k in keys), None)
    if key is None:
        raise BadInputError(
            path, f"no frame rate: none of the keys {list(FPS_KEYS)} (keys: {sorted(keys)})"
        )
    value = _numeric(archive, key, path)
    if value.size != 1:
        raise BadInputError(
            path, f"frame rate {key!r} has shape {value.shape}; expected one number"
        )
    fps = float(value.reshape(()))
    if not np.isfinite(fps) or not _MIN_FPS <= fps <= _MAX_FPS:
        raise BadInputError(
            path, f"frame rate {key!r} is {fps}; expected {_MIN_FPS:g} to {_MAX_FPS:g} fps"
        )
    return fps
