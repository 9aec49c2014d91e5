r"""Head pose from talking-head video: MediaPipe face mesh, a rotation fit, shot cuts (host side).

:func:`track_head` runs the legacy MediaPipe FaceMesh (``mp.solutions.face_mesh``, video
mode, its tflite models ship in the ``mediapipe`` 0.10.14 wheel: nothing downloads) on every
frame and turns the 468 landmarks into hmjax head angles (pitch, yaw, roll), degrees, the
convention of :mod:`hmjax.data.formats.bvh`: $R = R_z(\mathrm{roll})\,R_y(\mathrm{yaw})\,
R_x(\mathrm{pitch})$, pitch > 0 chin down, yaw > 0 face to its own left, roll > 0 top of the
head to its right shoulder.

Rotation: an orthonormal head frame built from the landmark cloud. The mesh gives each
landmark in image pixels with a depth on the scale of x (``z * width``). In the camera frame
$X$ right, $Y$ up, $Z$ toward the viewer, the head's left axis is the mean of the unit vectors
from each right landmark to its mirror on the left (:data:`_SYMMETRIC_PAIRS`: eye corners,
lids, brows, cheeks, nose wings, mouth corners, jaw), its up axis the chin-to-forehead midline
direction made orthogonal to it (Gram-Schmidt), forward their cross product; $R$ has these
three as columns, so a frontal, upright face gives the identity. Averaging many mirror pairs
makes it robust to the expression of mouth and eyes, and it needs no 3-D face model: the
canonical face mesh is not in the wheel, and a PnP fit against the small anthropometric
six-point models (nose, chin, eye and mouth corners) rests on few, expression-dependent points.
The mesh's coordinates are weak-perspective (the landmark model's own 3-D output), so the
camera intrinsics enter only the translation. The chin-to-forehead line is not perpendicular
to the camera axis in a frontal face: :data:`PITCH_OFFSET_DEG`, measured against the
reference tracks of ``../shared/data/real-pool`` (median over clips of the mean difference),
puts pitch on the zero of MediaPipe FaceLandmarker's facial transformation matrix, whose
decomposition ``../shared/data/real-clips`` holds; yaw and roll need no offset (mirror
symmetry; measured median offsets -0.16 and +0.14 deg). The signs agree with that reference
on every axis (benchmarks/video_tracking.py: median r over the 19 clips 0.79 / 0.78 / 0.86,
and 0.88-0.99 on the clips whose head moves more than a degree). A Kabsch fit of all 468
landmarks to the clip's own mean shape (two passes, not streaming) raised r by about 0.01-0.03
on most clips: not worth a second pass.

Translation ``(tx, ty, tz)``: a pinhole camera with focal length ``max(width, height)``
pixels, principal point at the centre, and an assumed 9.0 cm between the outer eye corners
(landmarks 33 and 263; biocular width ex-ex of adults, about 87-91 mm, Farkas 1994,
*Anthropometry of the Head and Face*); centimetres, ``tz < 0`` in front of the camera as in
FaceLandmarker. A rough scale: it assumes an adult face and ignores yaw foreshortening.

Shot cuts (:func:`find_cuts`): either the Bhattacharyya distance between the hue-saturation
histograms of consecutive frames (64x64 thumbnails) beyond :data:`CUT_DISTANCE` (a change of
scene), or an isolated spike in the grey-level difference of consecutive thumbnails (a jump
cut within one scene: :data:`CUT_SPIKE_RATIO`, :data:`CUT_MIN_DIFFERENCE`). Thresholds were
measured on ``../shared/data/real-pool``: no false cut there.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from hmjax._util.files import atomic_file
from hmjax.data.features.video import VideoFrame, iter_video_frames, probe_video

__all__ = [
    "CUT_DISTANCE",
    "CUT_MIN_DIFFERENCE",
    "CUT_SPIKE_RATIO",
    "find_cuts",
    "PITCH_OFFSET_DEG",
    "HeadTrack",
    "track_head",
    "angles_from_landmarks",
]

#: Added to the fitted pitch so that its zero is FaceLandmarker's (see the module docstring).
PITCH_OFFSET_DEG = -4.8
#: Bhattacharyya distance of consecutive frames' HS histograms above which a cut is declared
#: (real-pool: at most 0.19 within a clip; 5 % of pairs of different clips below 0.26).
CUT_DISTANCE = 0.4
#: A jump in the mean absolute difference of 32x32 grey thumbnails (grey levels) is a cut when
#: it exceeds this many times the median of its 3 neighbours on each side (real-pool: at most
#: 5.2 within a clip; the jump cut between LatentSync-demo3 seg1 and seg2: about 11) ...
CUT_SPIKE_RATIO = 8.0
#: ... and this many grey levels (within a clip the median is about 0.3-1.8).
CUT_MIN_DIFFERENCE = 4.0
#: Assumed outer-eye-corner distance (cm, adult ex-ex, Farkas 1994) for the translation.
_EYE_CORNERS_CM = 9.0
_CSV_COLUMNS = "frame,time_s,face_found,pitch_deg,yaw_deg,roll_deg,tx,ty,tz,confidence".split(",")
# (subject's left, subject's right) face-mesh indices; the subject's left is the image's right.
_SYMMETRIC_PAIRS = np.array(
    [
        (263, 33),  # outer eye corners
        (362, 133),  # inner eye corners
        (386, 159),  # upper eyelids
        (374, 145),  # lower eyelids
        (276, 46),  # outer brows
        (282, 52),  # brows
        (285, 55),  # inner brows
        (291, 61),  # mouth corners
        (454, 234),  # cheeks (face contour)
        (323, 93),
        (361, 132),
        (397, 172),  # jaw
        (280, 50),  # cheek bones
        (358, 129),  # nose wings
        (266, 36),
    ]
)
_MIDLINE_TOP = np.array([10, 151, 9, 8])  # forehead to nose bridge
_MIDLINE_BOTTOM = np.array([152, 175, 199, 200])  # chin
_LEFT_EYE, _RIGHT_EYE = 263, 33


def _need(module: str):
    try:
        return __import__(module)
    except ImportError as err:
        raise ImportError(
            f"head tracking from video needs {module}: pip install 'hmjax[video]'"
        ) from err


class HeadTrack(NamedTuple):
    """One head-pose row per video frame; angles (pitch, yaw, roll) degrees, NaN without a face."""

    time_s: np.ndarray  # (N,) presentation timestamps
    face_found: np.ndarray  # (N,) bool
    angles: np.ndarray  # (N, 3) degrees
    translation: np.ndarray  # (N, 3) cm, camera frame (x right, y up, z toward the viewer)
    confidence: np.ndarray  # (N,) in [0, 1], 0 without a face
    width: int
    height: int
    faces: np.ndarray  # (N,) number of faces the mesh found
    cut: np.ndarray  # (N,) bool, a shot cut just before this frame

    def to_csv(self, path: str | Path) -> Path:
        """Write ``frame,time_s,face_found,pitch_deg,yaw_deg,roll_deg,tx,ty,tz,confidence``.

        The columns of ``../shared/data/real-clips`` plus ``confidence``; NaN angles (and
        translation) where ``face_found`` is 0. Written atomically.
        """
        path = Path(path)
        with atomic_file(path, "w") as f:
            f.write(",".join(_CSV_COLUMNS) + "\n")
            for i in range(len(self.time_s)):
                found = bool(self.face_found[i])
                vals = np.concatenate([self.angles[i], self.translation[i]])
                if not found:
                    vals = np.full(6, np.nan)
                cells = ",".join("nan" if np.isnan(v) else f"{v:.4f}" for v in vals)
                f.write(f"{i},{self.time_s[i]:.6f},{int(found)},{cells},{self.confidence[i]:.4f}\n")
        return path


def angles_from_landmarks(points: np.ndarray) -> np.ndarray:
    r"""(pitch, yaw, roll) degrees from (468, 3) face-mesh landmarks in pixels (x, y, z*width).

    Image axes (x right, y down, z away from the camera) become camera axes $X=x$, $Y=-y$,
    $Z=-z$; the head's left, up and forward axes are the columns of $R$, decomposed as
    pitch $= \operatorname{atan2}(R_{21}, R_{22})$, yaw $= -\arcsin R_{20}$, roll
    $= \operatorname{atan2}(R_{10}, R_{00})$ (:mod:`hmjax.data.formats.bvh`).
    """
    p = np.asarray(points, float) * np.array([1.0, -1.0, -1.0])
    d = p[_SYMMETRIC_PAIRS[:, 0]] - p[_SYMMETRIC_PAIRS[:, 1]]
    left = (d / np.linalg.norm(d, axis=1, keepdims=True)).mean(axis=0)
    left /= np.linalg.norm(left)
    up = p[_MIDLINE_TOP].mean(axis=0) - p[_MIDLINE_BOTTOM].mean(axis=0)
    up -= left * (up @ left)
    up /= np.linalg.norm(up)
    fwd = np.cross(left, up)
    r = np.stack([left, up, fwd], axis=1)
    pitch = np.degrees(np.arctan2(r[2, 1], r[2, 2])) + PITCH_OFFSET_DEG
    yaw = np.degrees(-np.arcsin(np.clip(r[2, 0], -1.0, 1.0)))
    roll = np.degrees(np.arctan2(r[1, 0], r[0, 0]))
    return np.array([pitch, yaw, roll])


def _translation(points: np.ndarray, width: int, height: int) -> np.ndarray:
    focal = float(max(width, height))
    eyes = np.linalg.norm(points[_LEFT_EYE, :3] - points[_RIGHT_EYE, :3])
    depth = focal * _EYE_CORNERS_CM / max(eyes, 1e-6)
    centre = points[:, :2].mean(axis=0)
    tx = (centre[0] - width / 2) / focal * depth
    ty = -(centre[1] - height / 2) / focal * depth
    return np.array([tx, ty, -depth])


def _box(points: np.ndarray) -> np.ndarray:
    return np.array([*points[:, :2].min(axis=0), *points[:, :2].max(axis=0)])


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    area = lambda x: (x[2] - x[0]) * (x[3] - x[1])
    return float(inter / (area(a) + area(b) - inter))


def _cut_histogram(rgb: np.ndarray, cv2) -> np.ndarray:
    small = cv2.resize(rgb, (64, 64), interpolation=cv2.INTER_AREA)
    hsv = cv2.cvtColor(small, cv2.COLOR_RGB2HSV)
    hist = cv2.calcHist([hsv], [0, 1], None, [16, 8], [0, 180, 0, 256])
    return cv2.normalize(hist, hist).astype(np.float32)


def _thumbnail(rgb: np.ndarray, cv2) -> np.ndarray:
    small = cv2.resize(rgb, (64, 64), interpolation=cv2.INTER_AREA)
    grey = cv2.cvtColor(small, cv2.COLOR_RGB2GRAY)
    return cv2.resize(grey, (32, 32), interpolation=cv2.INTER_AREA).astype(np.float32)


def find_cuts(hist_distance: np.ndarray, difference: np.ndarray) -> np.ndarray:
    """(N,) bool: a shot cut before frame t, from the (N,) distances of frame t to t - 1.

    ``hist_distance``: Bhattacharyya distance of the HS histograms; ``difference``: mean
    absolute grey-level difference of the thumbnails (both 0 for frame 0).
    """
    d = np.asarray(difference, float)
    cut = np.asarray(hist_distance, float) > CUT_DISTANCE
    for t in range(1, len(d)):
        near = np.r_[d[max(1, t - 3) : t], d[t + 1 : t + 4]]
        base = max(float(np.median(near)) if near.size else 0.0, 0.5)
        if d[t] > CUT_MIN_DIFFERENCE and d[t] > CUT_SPIKE_RATIO * base:
            cut[t] = True
    cut[:1] = False
    return cut


def _frames(source: str | Path | Iterable[VideoFrame], max_side: int | None):
    if isinstance(source, (str, os.PathLike)):
        yield from iter_video_frames(source, max_side=max_side)
        return
    for i, item in enumerate(source):
        if isinstance(item, VideoFrame):
            yield item
        else:
            raise TypeError(f"frame {i}: expected a VideoFrame, got {type(item).__name__}")


def track_head(
    path_or_frames: str | Path | Iterable[VideoFrame],
    *,
    max_faces: int = 3,
    min_confidence: float = 0.5,
    progress: bool = False,
    max_side: int | None = None,
) -> HeadTrack:
    """Track the head of the largest consistent face through a video, one row per frame.

    Args:
        path_or_frames: a video file (decoded by :func:`iter_video_frames`, presentation
            timestamps) or an iterable of :class:`~hmjax.data.features.video.VideoFrame`.
        max_faces: faces the mesh looks for; the tracked one starts as the largest and then
            follows the face whose box overlaps the previous frame's most (restarting from
            the largest after a cut or a frame without faces).
        min_confidence: MediaPipe's detection and tracking confidence thresholds.
        progress: show a tqdm progress bar.
        max_side: for a path, decode frames scaled so that their longest side is at most
            this (None: full size). On the 1080x1920 real-pool clips 960 changed r by at most
            0.001 and ran 1.3-1.5x faster (landmarks come from 192x192 face crops anyway).

    Returns:
        a :class:`HeadTrack`. ``confidence`` is the share of the tracked face's landmarks
        inside the frame times the box overlap (IoU) with the previous frame's face (1 for a
        fresh start), 0 without a face: the legacy face-mesh API exposes no detection or
        presence score to Python. ``faces`` counts the faces the mesh found (at most
        ``max_faces``); ``cut`` marks shot cuts (:func:`find_cuts`).

    Raises:
        BadInputError: from decoding (missing, unreadable, truncated file, no video).
        ImportError: mediapipe or opencv missing (``pip install 'hmjax[video]'``).
    """
    cv2 = _need("cv2")
    _need("mediapipe")
    import mediapipe as mp

    times, found, angles, trans, conf, faces, hist_d, diff = [], [], [], [], [], [], [], []
    prev_thumb = None
    width = height = 0
    prev_hist = None
    prev_box = None
    frames = _frames(path_or_frames, max_side)
    if progress:
        from tqdm import tqdm

        total = None
        if isinstance(path_or_frames, (str, os.PathLike)):
            info = probe_video(path_or_frames)
            if np.isfinite(info.duration_s * info.nominal_fps):
                total = round(info.duration_s * info.nominal_fps)  # an estimate (VFR)
        frames = tqdm(frames, desc="tracking", unit="frame", total=total)
    with mp.solutions.face_mesh.FaceMesh(
        static_image_mode=False,
        max_num_faces=max_faces,
        refine_landmarks=False,
        min_detection_confidence=min_confidence,
        min_tracking_confidence=min_confidence,
    ) as mesh:
        for frame in frames:
            rgb = np.ascontiguousarray(frame.rgb)
            height, width = rgb.shape[:2]
            hist, thumb = _cut_histogram(rgb, cv2), _thumbnail(rgb, cv2)
            if prev_hist is None:
                hist_d.append(0.0)
                diff.append(0.0)
            else:
                hist_d.append(cv2.compareHist(prev_hist, hist, cv2.HISTCMP_BHATTACHARYYA))
                diff.append(float(np.abs(thumb - prev_thumb).mean()))
            prev_hist, prev_thumb = hist, thumb
            with warnings.catch_warnings():  # protobuf's deprecation notice, once per call
                warnings.filterwarnings("ignore", message="SymbolDatabase.GetPrototype")
                result = mesh.process(rgb)
            clouds = [
                np.array([(lm.x * width, lm.y * height, lm.z * width) for lm in face.landmark])
                for face in (result.multi_face_landmarks or [])
            ]
            times.append(frame.time_s)
            faces.append(len(clouds))
            if not clouds:
                found.append(False)
                angles.append(np.full(3, np.nan))
                trans.append(np.full(3, np.nan))
                conf.append(0.0)
                prev_box = None
                continue
            boxes = [_box(c) for c in clouds]
            if prev_box is None:
                pick = int(np.argmax([(b[2] - b[0]) * (b[3] - b[1]) for b in boxes]))
                overlap = 1.0
            else:
                ious = [_iou(prev_box, b) for b in boxes]
                pick = int(np.argmax(ious))
                overlap = ious[pick]
                if overlap <= 0.0:  # the face moved away or a new shot: restart from the largest
                    pick = int(np.argmax([(b[2] - b[0]) * (b[3] - b[1]) for b in boxes]))
                    overlap = 1.0
            pts = clouds[pick]
            prev_box = boxes[pick]
            inside = np.mean(
                (pts[:, 0] >= 0) & (pts[:, 0] < width) & (pts[:, 1] >= 0) & (pts[:, 1] < height)
            )
            found.append(True)
            angles.append(angles_from_landmarks(pts))
            trans.append(_translation(pts, width, height))
            conf.append(float(inside * max(overlap, 0.0)))
    n = len(times)
    return HeadTrack(
        time_s=np.asarray(times, float),
        face_found=np.asarray(found, bool),
        angles=np.asarray(angles, float).reshape(n, 3),
        translation=np.asarray(trans, float).reshape(n, 3),
        confidence=np.asarray(conf, float),
        width=int(width),
        height=int(height),
        faces=np.asarray(faces, int),
        cut=find_cuts(np.asarray(hist_d), np.asarray(diff)),
    )
