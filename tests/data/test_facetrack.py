"""Head tracking from video (hmjax.data.features.facetrack) on the real videos of ../shared.

Against the reference (``real-pool/NAME.headpose.csv``, an independent MediaPipe
FaceLandmarker track) on a subset of clips and frames; geometry that needs no ground truth
(in-plane rotation, mirroring, frame-rate resampling); shot cuts; several faces; the CSV.
The full table over all clips is ``benchmarks/video_tracking.py --reference``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers.optional_tools import require_video_wheels

require_video_wheels()

import cv2  # noqa: E402

from hmjax.data.features.facetrack import HeadTrack, track_head  # noqa: E402
from hmjax.data.features.video import VideoFrame, iter_video_frames  # noqa: E402
from hmjax.data.formats.headpose_csv import read_headpose_csv  # noqa: E402

POOL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real-pool"
AXES = ("pitch", "yaw", "roll")


@pytest.fixture(scope="module")
def pool() -> Path:
    if not POOL.is_dir():
        pytest.skip(f"real-pool videos not found at {POOL} (a fresh clone has no ../shared)")
    return POOL


def _frames(pool: Path, name: str, count: int, max_side: int = 640):
    frames = []
    for frame in iter_video_frames(pool / f"{name}.mp4", max_side=max_side):
        frames.append(frame)
        if len(frames) == count:
            break
    return frames


@pytest.fixture(scope="module")
def clips(pool):
    """60 frames of two clips (different people, sizes and frame rates) and their tracks."""
    out = {}
    for name in ("MimicTalk-German_20s", "LipNet-GRID_bbaf2n"):
        frames = _frames(pool, name, 60)
        out[name] = (frames, track_head(frames))
    return out


# Measured on the clips and frames below (Pearson r after removing each track's mean):
# EDTalk 0.97/0.95/0.99, InfiniteTalk 0.93/0.89/0.97, MimicTalk 0.94/0.88/0.93 (pitch/yaw/roll,
# full clips); the floors sit a little below. The tiny GRID head motions (RMS < 0.5 deg) have
# r from -0.3 to 0.97: noise-limited, so they are in the benchmark table only.
REFERENCE_CLIPS = ("EDTalk-uncrop_Obama", "InfiniteTalk-ref_video", "MimicTalk-German_20s")


def test_agrees_with_reference_track(pool):
    rs, rms = [], []
    for name in REFERENCE_CLIPS:
        track = track_head(pool / f"{name}.mp4")
        ref = pd.read_csv(pool / f"{name}.headpose.csv")
        assert len(track.time_s) == len(ref) and track.face_found.all()
        np.testing.assert_allclose(track.time_s, ref["time_s"], atol=1e-3)
        for k, axis in enumerate(AXES):
            a = track.angles[:, k] - track.angles[:, k].mean()
            b = ref[f"{axis}_deg"].to_numpy() - ref[f"{axis}_deg"].mean()
            rs.append(np.corrcoef(a, b)[0, 1])
            rms.append(np.sqrt(np.mean((a - b) ** 2)))
        assert not track.cut.any()
    rs, rms = np.array(rs).reshape(-1, 3), np.array(rms).reshape(-1, 3)
    assert np.median(rs, axis=0).min() > 0.85, rs
    assert rs.min() > 0.8, rs
    assert rms.max() < 2.5, rms  # degrees; measured at most 2.0 (EDTalk pitch)


def test_in_plane_rotation_changes_roll(clips):
    # Measured: mean change of roll within 0.26 deg of theta, each frame within 1.03 deg.
    for frames, base in clips.values():
        h, w = frames[0].rgb.shape[:2]
        for theta in (10.0, -10.0):
            m = cv2.getRotationMatrix2D((w / 2, h / 2), theta, 1.0)  # counter-clockwise
            rotated = track_head([f._replace(rgb=cv2.warpAffine(f.rgb, m, (w, h))) for f in frames])
            change = rotated.angles[:, 2] - base.angles[:, 2]
            assert abs(change.mean() - theta) < 0.5
            assert np.abs(change - theta).max() < 1.5


def test_mirror_flips_yaw_and_roll(clips):
    # Measured: median |difference| at most 0.95 deg per axis, max 3.3 deg.
    for frames, base in clips.values():
        mirrored = track_head(
            [f._replace(rgb=np.ascontiguousarray(f.rgb[:, ::-1])) for f in frames]
        )
        diff = mirrored.angles * np.array([1.0, -1.0, -1.0]) - base.angles
        assert np.median(np.abs(diff), axis=0).max() < 1.5
        assert np.abs(diff).max() < 4.5
        # the opposite sign is far worse wherever the head turns
        flipped = np.abs(mirrored.angles[:, 1:] - base.angles[:, 1:])
        assert np.median(flipped) > np.median(np.abs(diff[:, 1:]))


def test_half_frame_rate_keeps_angles_at_their_times(clips):
    # Measured: median |difference| at most 0.27 deg, max 1.6 deg.
    for frames, base in clips.values():
        half = track_head(frames[::2])
        np.testing.assert_array_equal(half.time_s, base.time_s[::2])
        diff = np.abs(half.angles - base.angles[::2])
        assert np.median(diff) < 0.5 and diff.max() < 2.5


def test_cut_between_two_clips(clips, pool):
    (a, _), (b, _) = clips.values()
    b = [f._replace(rgb=cv2.resize(f.rgb, a[0].rgb.shape[1::-1])) for f in b]
    joined = [f._replace(index=i) for i, f in enumerate(a[:20] + b[:20])]
    track = track_head(joined)
    assert np.flatnonzero(track.cut).tolist() == [20]
    for _, base in clips.values():
        assert not base.cut.any()
    # the jump cut inside LatentSync demo3 (the pool splits the video there): same scene
    end = _frames(pool, "LatentSync-demo3_video_seg1", 270, max_side=320)[-15:]
    start = _frames(pool, "LatentSync-demo3_video_seg2", 15, max_side=320)
    track = track_head(end + start)
    assert np.flatnonzero(track.cut).tolist() == [15]


def test_largest_face_is_tracked(clips):
    (big, base), (small, _) = clips.values()
    canvas = []
    for f, g in zip(big[:30], small[:30], strict=True):
        h, w = f.rgb.shape[:2]
        side = cv2.resize(g.rgb, (w // 2, (w // 2) * g.rgb.shape[0] // g.rgb.shape[1]))
        pad = np.zeros((h, w // 2, 3), np.uint8)
        pad[: side.shape[0]] = side[:h]
        canvas.append(f._replace(rgb=np.ascontiguousarray(np.concatenate([f.rgb, pad], axis=1))))
    track = track_head(canvas)
    assert (track.faces == 2).mean() > 0.9
    # the big face's angles (the wider canvas moves the principal point: pitch/yaw shift a bit)
    assert np.median(np.abs(track.angles - base.angles[:30])) < 1.5


def test_csv_round_trip(clips, tmp_path):
    frames, track = clips["LipNet-GRID_bbaf2n"]
    gap = track._replace(
        face_found=track.face_found.copy(), angles=track.angles.copy(), confidence=track.confidence
    )
    gap.face_found[10:12] = False
    gap.angles[10:12] = np.nan
    path = gap.to_csv(tmp_path / "x.headpose.csv")
    table = pd.read_csv(path)
    assert list(table.columns) == (
        "frame,time_s,face_found,pitch_deg,yaw_deg,roll_deg,tx,ty,tz,confidence".split(",")
    )
    assert table.loc[10:11, ["pitch_deg", "tx"]].isna().all().all()
    assert (table["confidence"].between(0, 1)).all() and len(table) == 60
    motion = read_headpose_csv(path)
    assert np.isfinite(motion.angles).all()  # the 2-frame gap is filled
    assert isinstance(track, HeadTrack) and track.width == 360 and track.height == 288


def test_frames_without_a_face(tmp_path):
    rng = np.random.default_rng(0)
    frames = [
        VideoFrame(i, i / 25, rng.integers(0, 255, (96, 128, 3), dtype=np.uint8)) for i in range(5)
    ]
    track = track_head(frames)
    assert not track.face_found.any() and np.isnan(track.angles).all()
    assert (track.confidence == 0).all() and (track.faces == 0).all()
    table = pd.read_csv(track.to_csv(tmp_path / "none.headpose.csv"))
    assert (table["face_found"] == 0).all() and table["yaw_deg"].isna().all()
