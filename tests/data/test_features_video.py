"""Video decoding: presentation timestamps (VFR), audio decode, bad files
(hmjax.data.features.video)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers.optional_tools import require_video_wheels

require_video_wheels()

from hmjax._util.errors import BadInputError  # noqa: E402
from hmjax.data.features.audio import read_wav  # noqa: E402
from hmjax.data.features.video import (  # noqa: E402
    ffmpeg_exe,
    iter_video_frames,
    probe_video,
    read_video_audio,
)

POOL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real-pool"


def _ffmpeg(*args: str) -> None:
    subprocess.run([ffmpeg_exe(), "-y", "-v", "error", *args], check=True)


@pytest.fixture(scope="module")
def media(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("video")
    src = ["-f", "lavfi", "-i", "testsrc=size=128x96:rate=25:duration=2"]
    tone = ["-f", "lavfi", "-i", "sine=frequency=440:sample_rate=16000:duration=2"]
    h264 = ["-c:v", "libx264", "-bf", "0", "-pix_fmt", "yuv420p"]
    files = {k: d / v for k, v in dict(av="av.mp4", fs="fs.mp4", vfr="vfr.mp4").items()}
    files |= {"audio": d / "audio.m4a", "video": d / "video.mp4"}
    _ffmpeg(*src, *tone, *h264, "-c:a", "aac", "-shortest", str(files["av"]))
    _ffmpeg("-i", str(files["av"]), "-c", "copy", "-movflags", "+faststart", str(files["fs"]))
    _ffmpeg(*tone, "-c:a", "aac", str(files["audio"]))
    _ffmpeg(*src, *h264, str(files["video"]))
    # 30 frames at 30 fps, then 30 frames at 15 fps (integer pts in the 1/30 s time base).
    _ffmpeg(
        "-f", "lavfi", "-i", "testsrc=size=64x48:rate=30:duration=2",
        "-vf", "setpts='if(lt(N,30),N,2*N-30)'", "-fps_mode", "passthrough", *h264,
        str(files["vfr"]),
    )  # fmt: skip
    moov_last = files["av"].read_bytes()
    files["truncated"] = d / "truncated.mp4"  # index (moov) at the end: cut off
    files["truncated"].write_bytes(moov_last[: len(moov_last) // 2])
    fast = files["fs"].read_bytes()
    files["truncated_fs"] = d / "truncated_fs.mp4"  # index first: the samples end early
    files["truncated_fs"].write_bytes(fast[: len(fast) * 2 // 3])
    files["random"] = d / "random.mp4"
    files["random"].write_bytes(np.random.default_rng(0).bytes(20000))
    files["empty"] = d / "empty.mp4"
    files["empty"].write_bytes(b"")
    return files


def test_vfr_timestamps_are_presentation_times(media):
    frames = list(iter_video_frames(media["vfr"]))
    n = np.arange(60)
    expected = np.where(n < 30, n, 2 * n - 30) / 30
    assert [f.index for f in frames] == list(range(60))
    np.testing.assert_allclose([f.time_s for f in frames], expected, atol=1e-5)
    gaps = np.diff([f.time_s for f in frames])
    assert np.sum(np.isclose(gaps, 2 / 30, atol=1e-4)) == 29  # not i / fps


def test_frames_shape_and_max_side(media):
    frames = list(iter_video_frames(media["av"]))
    assert len(frames) == 50 and frames[0].rgb.shape == (96, 128, 3)
    assert frames[0].rgb.dtype == np.uint8
    small = list(iter_video_frames(media["av"], max_side=64))
    assert len(small) == 50 and small[0].rgb.shape == (48, 64, 3)
    np.testing.assert_allclose([f.time_s for f in small], np.arange(50) / 25, atol=1e-6)


def test_display_rotation(media, tmp_path):
    rotated = tmp_path / "rotated.mp4"
    _ffmpeg("-display_rotation", "90", "-i", str(media["video"]), "-c", "copy", str(rotated))
    info = probe_video(rotated)
    assert (info.width, info.height) == (96, 128)  # the frames' size, as displayed
    frames = list(iter_video_frames(rotated))
    assert len(frames) == 50 and frames[0].rgb.shape == (128, 96, 3)
    assert next(iter_video_frames(rotated, max_side=64)).rgb.shape == (64, 48, 3)


def test_probe(media):
    info = probe_video(media["av"])
    assert (info.width, info.height, info.nominal_fps) == (128, 96, 25.0)
    assert info.has_video and info.has_audio and info.duration_s == pytest.approx(2.0, abs=0.05)
    assert not probe_video(media["audio"]).has_video
    assert not probe_video(media["video"]).has_audio


def test_audio_tone(media):
    wave, sr = read_video_audio(media["av"])
    assert sr == 16000 and wave.dtype == np.float64 and wave.ndim == 1
    assert len(wave) == pytest.approx(32000, abs=1100)  # AAC priming/padding
    spectrum = np.abs(np.fft.rfft(wave * np.hanning(len(wave))))
    assert np.fft.rfftfreq(len(wave), 1 / sr)[np.argmax(spectrum)] == pytest.approx(440, abs=1)
    # lavfi's sine has amplitude 1/8
    assert np.sqrt(2) * np.std(wave[2000:-2000]) == pytest.approx(0.125, rel=0.05)
    wave8, sr8 = read_video_audio(media["audio"], sample_rate=8000)
    assert sr8 == 8000 and len(wave8) == pytest.approx(16000, abs=600)


@pytest.mark.parametrize(
    ("name", "call", "problem"),
    [
        ("truncated", probe_video, "unreadable video"),
        ("random", probe_video, "unreadable video"),
        ("empty", probe_video, "empty file"),
        ("missing", probe_video, "missing file"),
        ("video", read_video_audio, "no audio stream"),
        ("audio", lambda p: list(iter_video_frames(p)), "no video stream"),
        ("truncated_fs", lambda p: list(iter_video_frames(p)), "truncated video"),
        ("truncated_fs", read_video_audio, "truncated audio"),
        ("random", lambda p: list(iter_video_frames(p)), "unreadable video"),
    ],
)
def test_bad_files(media, tmp_path, name, call, problem):
    path = media.get(name, tmp_path / "missing.mp4")
    with pytest.raises(BadInputError, match=problem) as err:
        call(path)
    assert err.value.path == path and str(path) in str(err.value)


def _pool() -> Path:
    if not POOL.is_dir():
        pytest.skip(f"real-pool videos not found at {POOL} (a fresh clone has no ../shared)")
    return POOL


def test_real_pool_audio_matches_wav():
    pool = _pool()
    for name in ("LipNet-GRID_bbaf2n", "LatentSync-demo1_video"):
        wave, _ = read_video_audio(pool / f"{name}.mp4")
        ref, sr = read_wav(pool / f"{name}.wav")
        assert sr == 16000 and abs(len(wave) - len(ref)) < 0.02 * sr
        n = min(len(wave), len(ref))
        assert np.corrcoef(wave[:n], ref[:n])[0, 1] > 0.995


def test_real_pool_timestamps():
    import pandas as pd

    pool = _pool()
    for name in ("LipNet-GRID_bbaf2n", "LatentSync-demo3_video_seg1"):
        times = np.array([f.time_s for f in iter_video_frames(pool / f"{name}.mp4", max_side=64)])
        ref = pd.read_csv(pool / f"{name}.headpose.csv")
        assert len(times) == len(ref) and times[0] == 0.0
        np.testing.assert_allclose(times, ref["time_s"].to_numpy(), atol=1e-3)
