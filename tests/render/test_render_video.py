"""Head video (hmjax.render): streams and durations by ffprobe, frames decoded back."""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from helpers.optional_tools import need

from hmjax.render import RenderError, head_mesh, render_clips, render_frames, render_video

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="the dev/render extra ships it")
FFPROBE = shutil.which("ffprobe")


@pytest.fixture
def ffprobe():
    """ffprobe checks the files (skips without it, fails under CI)."""
    return need("ffprobe")


needs_ffprobe = pytest.mark.usefixtures("ffprobe")
GREEN = (0.0, 1.0, 0.0)


def _ffprobe(path: Path) -> dict:
    out = subprocess.run(
        [FFPROBE, "-v", "error", "-show_streams", "-show_format", "-of", "json", str(path)],
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(out.stdout)


def _decode(path: Path) -> tuple[np.ndarray, dict]:
    """RGB frames ``(n, h, w, 3)`` and ``{"size", "fps"}``, decoded by the wheel's ffmpeg.

    A plain exec'd subprocess: ``imageio_ffmpeg.read_frames`` passes a ``preexec_fn``,
    which runs Python between fork and exec in this JAX-threaded process.
    """
    stream = _ffprobe(path)["streams"][0]
    w, h = int(stream["width"]), int(stream["height"])
    num, den = (int(x) for x in stream["r_frame_rate"].split("/"))
    out = subprocess.run(
        [imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(path)]
        + ["-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
        check=True,
        capture_output=True,
    )
    frames = np.frombuffer(out.stdout, np.uint8).reshape(-1, h, w, 3)
    return frames, {"size": (w, h), "fps": num / den}


def _top_level_boxes(path: Path) -> list[str]:
    """MP4 box types in file order (read by hand, not by ffmpeg)."""
    names, data, at = [], path.read_bytes(), 0
    while at + 8 <= len(data):
        size, kind = struct.unpack(">I4s", data[at : at + 8])
        if size == 1:
            size = struct.unpack(">Q", data[at + 8 : at + 16])[0]
        names.append(kind.decode("latin-1"))
        at += size if size else len(data)
    return names


def _green_centroid(image: np.ndarray) -> np.ndarray:
    """(x, y) centre of the pure-green (recoloured nose) pixels."""
    r, g, b = (image[..., k].astype(int) for k in range(3))
    mask = (g > 110) & (g - r > 60) & (g - b > 60)
    assert mask.sum() > 20, "nose not found"
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()])


@pytest.fixture(scope="module")
def speech(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("audio") / "speech.wav"
    sr, seconds = 16000, 2.0
    t = np.arange(int(sr * seconds)) / sr
    sf.write(path, 0.3 * np.sin(2 * np.pi * 180 * t), sr, subtype="PCM_16")
    return path


def _motion(seconds: float, fps: float = 120.0) -> np.ndarray:
    t = np.arange(int(round(seconds * fps))) / fps
    return np.stack([8 * np.sin(2 * np.pi * t), 20 * np.sin(np.pi * t), 5 * np.cos(np.pi * t)], 1)


@needs_ffprobe
def test_mp4_has_h264_and_aac_of_the_audio_length(tmp_path, speech):
    out = render_video(tmp_path / "clip.mp4", _motion(2.0), 120.0, speech, size=160)
    info = _ffprobe(out)
    streams = {s["codec_type"]: s for s in info["streams"]}
    assert set(streams) == {"video", "audio"}
    video, audio = streams["video"], streams["audio"]
    assert video["codec_name"] == "h264" and video["pix_fmt"] == "yuv420p"
    assert (video["width"], video["height"]) == (160, 160)
    assert video["r_frame_rate"] == "30/1" and int(video["nb_frames"]) == 60
    assert audio["codec_name"] == "aac"
    frame = 1 / 30
    v, a = float(video["duration"]), float(audio["duration"])
    assert abs(v - a) <= frame and abs(v - 2.0) <= frame and abs(a - 2.0) <= frame
    boxes = _top_level_boxes(out)
    assert boxes.index("moov") < boxes.index("mdat")  # +faststart: plays while loading
    assert out.stat().st_mode & 0o044  # readable by a web server
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]  # no temporary left


@needs_ffprobe
def test_side_by_side_and_separate_clips(tmp_path, speech):
    tracks = {"C1": _motion(2.0), "C2": -_motion(2.0), "C3-1": 0.5 * _motion(2.0)}
    out = render_video(
        tmp_path / "cmp.mp4", list(tracks.values()), 120.0, speech, labels=list(tracks), size=96
    )
    video = next(s for s in _ffprobe(out)["streams"] if s["codec_type"] == "video")
    assert (video["width"], video["height"]) == (3 * 96, 96)
    frames, _ = _decode(out)
    panels = frames[30].reshape(96, 3, 96, 3).transpose(1, 0, 2, 3).astype(int)
    assert np.abs(panels[0] - panels[1]).mean() > 3  # different motion, different picture
    clips = render_clips(tmp_path / "clips", tracks, 120.0, speech, size=96)
    assert [p.name for p in clips.values()] == ["C1.mp4", "C2.mp4", "C3-1.mp4"]
    single, _ = _decode(clips["C2"])
    # The unlabelled clip shows the same head as the C2 panel, below the panel's label.
    below = slice(30, 96)
    assert np.abs(single[30][below].astype(int) - panels[1][below]).mean() < 4


def test_yaw_left_and_right_are_mirror_images():
    frames = render_frames(np.array([[0, 30, 0], [0, -30, 0], [0, 0, 0]]), size=200)
    left, right, ahead = (f.astype(int) for f in frames)
    mirrored = np.abs(left - right[:, ::-1]).mean()
    assert mirrored < 1.5, mirrored
    assert np.abs(left - right).mean() > 5 * mirrored + 3
    assert np.abs(ahead - ahead[:, ::-1]).mean() < 1.5  # the head is symmetric


@needs_ffprobe
def test_nose_moves_as_the_angles_say_in_the_decoded_video(tmp_path):
    """pitch > 0: nose down; yaw > 0: to the viewer's right; roll > 0: to the viewer's left."""
    mesh = head_mesh().recolor({"nose": GREEN})
    poses = np.array([[0, 0, 0], [20, 0, 0], [0, 25, 0], [0, 0, 20]], dtype=float)
    angles = np.repeat(poses, 60, axis=0)  # 0.5 s each at 120 fps
    out = render_video(tmp_path / "poses.mp4", angles, 120.0, size=240, mesh=mesh)
    frames, meta = _decode(out)
    assert meta["fps"] == 30 and len(frames) == 60
    # Middle of each pose's 15 video frames, away from the transitions.
    rest, nod, turn, tilt = (_green_centroid(frames[15 * k + 7]) for k in range(4))
    assert nod[1] - rest[1] > 8 and abs(nod[0] - rest[0]) < 2
    assert turn[0] - rest[0] > 8
    assert rest[0] - tilt[0] > 8


def test_angles_are_resampled_to_the_video_clock():
    from hmjax.render.video import resample_poses

    t = np.arange(240) / 120.0
    ramp = np.stack([10 * t, -4 * t, np.zeros_like(t)], axis=1)
    poses = resample_poses(ramp, 120.0, 30.0, 60)
    # A linear ramp is unchanged by the box filter (away from the ends).
    np.testing.assert_allclose(poses[2:-2], ramp[::4][2:-2], atol=1e-9)
    held = resample_poses(ramp[:100], 120.0, 30.0, 60)
    np.testing.assert_allclose(held[-1], ramp[99], atol=0.2)


def test_missing_ffmpeg_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", str(tmp_path / "no-ffmpeg-here"))
    with pytest.raises(RenderError, match=r"ffmpeg executable .*no-ffmpeg-here.* does not exist"):
        render_video(tmp_path / "x.mp4", np.zeros((12, 3)), size=32)
    assert not (tmp_path / "x.mp4").exists()


def test_bad_inputs_are_clear_errors(tmp_path, speech):
    good = np.zeros((240, 3))
    nan = good.copy()
    nan[3] = np.nan
    out = tmp_path / "bad.mp4"
    with pytest.raises(ValueError, match=r"bad\.mp4: angles: 1 frame\(s\) with NaN"):
        render_video(out, nan)
    with pytest.raises(ValueError, match=r"shape \(T, 3\)"):
        render_video(out, np.zeros((10, 2)))
    with pytest.raises(ValueError, match="2 labels for 1 motion tracks"):
        render_video(out, good, labels=["a", "b"])
    with pytest.raises(ValueError, match="must be even"):
        render_video(out, good, size=101)
    with pytest.raises(ValueError, match=r"lasts 4\.00 s but .*speech\.wav lasts 2\.00 s"):
        render_video(out, np.zeros((480, 3)), 120.0, speech)
    with pytest.raises(FileNotFoundError, match="no-such.wav"):
        render_video(out, good, 120.0, tmp_path / "no-such.wav")
    assert not out.exists()
