"""Decode video files through the ffmpeg binary of the ``imageio-ffmpeg`` wheel (host side).

Three entry points, each a fresh ``ffmpeg`` process (exec at once; nothing forks the
Python process while JAX is loaded):

- :func:`probe_video` parses ``ffmpeg -i`` (stderr) into a :class:`VideoInfo`;
- :func:`read_video_audio` decodes the first audio stream to mono float64 at a given rate;
- :func:`iter_video_frames` yields RGB frames with their **presentation timestamps**, read
  from the ``showinfo`` filter (``pts_time``) with ``-fps_mode passthrough``, so a variable
  frame rate is kept as it is (never ``i / fps``).

Times are seconds of the file's timeline as ffmpeg reports them (``pts_time``; 0 for the
first frame of nearly every file). Bad files raise :class:`hmjax._util.errors.BadInputError`
naming the file.
"""

from __future__ import annotations

import queue
import re
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import numpy as np

from hmjax._util.errors import BadInputError

__all__ = [
    "VideoFrame",
    "VideoInfo",
    "ffmpeg_exe",
    "iter_video_frames",
    "probe_video",
    "read_video_audio",
]

_DURATION = re.compile(r"Duration:\s*(\d+):(\d+):(\d+(?:\.\d+)?)")
_VIDEO = re.compile(r"Stream #\S+.*?: Video: .*?(\d{2,5})x(\d{2,5})")
_FPS = re.compile(r"(\d+(?:\.\d+)?)\s*fps")
_TBR = re.compile(r"(\d+(?:\.\d+)?)\s*tbr")
_TRUNCATED = re.compile(
    r"partial file|Invalid data found|error while decoding|Error submitting|truncat", re.I
)
_ROTATION = re.compile(r"rotation of (-?[\d.]+) degrees")
_AUDIO = re.compile(r"Stream #\S+.*?: Audio: ")
_SHOWINFO = re.compile(
    r"\bn:\s*(\d+)\s+pts:\s*(-?\d+)\s+pts_time:\s*(-?[\d.]+(?:e-?\d+)?).*?\bs:(\d+)x(\d+)"
)


class VideoInfo(NamedTuple):
    """What ``ffmpeg -i`` says about a file (``nominal_fps``: the stream's declared rate).

    ``width`` and ``height`` are those of the decoded frames: swapped when a display matrix
    rotates the video by 90 degrees (ffmpeg rotates the frames for display).
    """

    duration_s: float
    width: int
    height: int
    nominal_fps: float
    has_video: bool
    has_audio: bool


class VideoFrame(NamedTuple):
    """One decoded frame: its index in decoding order, presentation time, RGB (H, W, 3) uint8."""

    index: int
    time_s: float
    rgb: np.ndarray


def ffmpeg_exe() -> str:
    """The ffmpeg binary of the ``imageio-ffmpeg`` wheel (never a system ffmpeg)."""
    try:
        import imageio_ffmpeg
    except ImportError as err:  # pragma: no cover - a dependency of hmjax[video]
        raise ImportError(
            "video decoding needs imageio-ffmpeg: pip install 'hmjax[video]'"
        ) from err
    return imageio_ffmpeg.get_ffmpeg_exe()


def _check_file(path: Path) -> None:
    if not path.is_file():
        raise BadInputError(path, "missing file")
    if path.stat().st_size == 0:
        raise BadInputError(path, "empty file")


def _last_error(stderr: str, path: Path) -> str:
    """The most telling line of ffmpeg's stderr, without the file name."""
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    bad = [
        ln
        for ln in lines
        if re.search(r"partial file|error|invalid|moov atom|no such|corrupt", ln, re.I)
    ]
    line = (bad or lines or ["no output"])[0]
    line = re.sub(r"^(\[[^\]]*@ 0x[0-9a-f]+\]\s*)+", "", line)
    return line.replace(str(path), "<file>")[:200]


def probe_video(path: str | Path) -> VideoInfo:
    """Parse ``ffmpeg -i PATH`` into a :class:`VideoInfo`.

    Raises:
        BadInputError: missing, empty or unreadable file; no audio or video stream at all.
    """
    path = Path(path)
    _check_file(path)
    proc = subprocess.run(
        [ffmpeg_exe(), "-hide_banner", "-nostdin", "-i", str(path)],
        capture_output=True,
        text=True,
        errors="replace",
        check=False,
    )
    err = proc.stderr
    if "Input #0" not in err:
        raise BadInputError(path, f"unreadable video ({_last_error(err, path)})")
    m = _DURATION.search(err)
    duration = (
        float(m.group(1)) * 3600 + float(m.group(2)) * 60 + float(m.group(3)) if m else float("nan")
    )
    video = _VIDEO.search(err)
    width = height = 0
    fps = float("nan")
    if video is not None:
        width, height = int(video.group(1)), int(video.group(2))
        line = err[video.start() : err.find("\n", video.start())]
        f = _FPS.search(line) or _TBR.search(line)
        fps = float(f.group(1)) if f else float("nan")
        rotation = _ROTATION.search(err, video.start())
        if rotation is not None and round(float(rotation.group(1))) % 180 == 90:
            width, height = height, width  # frames come out rotated for display
    has_audio = _AUDIO.search(err) is not None
    if video is None and not has_audio:
        raise BadInputError(path, "no audio or video stream")
    return VideoInfo(duration, width, height, fps, video is not None, has_audio)


def read_video_audio(path: str | Path, sample_rate: int = 16000) -> tuple[np.ndarray, int]:
    """Decode the first audio stream to mono float64 in [-1, 1] at ``sample_rate``.

    Channels are averaged by ffmpeg (``-ac 1``), resampled by its default resampler. Audio
    that ends more than ``max(0.5 s, 5 %)`` before the file's declared duration is refused as
    truncated (it is also no use to a corpus: head motion without speech).

    Raises:
        BadInputError: missing or unreadable file, ``no audio stream``, nothing decoded, a
            decoding error or samples that end early (truncated).
    """
    path = Path(path)
    info = probe_video(path)
    if not info.has_audio:
        raise BadInputError(path, "no audio stream")
    proc = subprocess.run(
        [
            ffmpeg_exe(),
            "-hide_banner",
            "-nostdin",
            "-v",
            "warning",
            "-i",
            str(path),
            "-vn",
            "-map",
            "0:a:0",
        ]
        + ["-ac", "1", "-ar", str(int(sample_rate)), "-f", "f32le", "-acodec", "pcm_f32le", "-"],
        capture_output=True,
        check=False,
    )
    data = np.frombuffer(proc.stdout, dtype="<f4")
    log = proc.stderr.decode(errors="replace")
    if proc.returncode != 0 and data.size == 0:
        raise BadInputError(path, f"unreadable audio ({_last_error(log, path)})")
    if data.size == 0:
        raise BadInputError(path, "empty audio (0 samples)")
    if _TRUNCATED.search(log):
        raise BadInputError(
            path,
            f"corrupt or truncated audio after {data.size / sample_rate:.2f} s "
            f"({_last_error(log, path)})",
        )
    decoded_s = data.size / sample_rate
    if np.isfinite(info.duration_s) and decoded_s < info.duration_s - max(
        0.5, 0.05 * info.duration_s
    ):
        # The samples end early without an error: an index that outlives its data.
        raise BadInputError(
            path,
            f"truncated audio: {decoded_s:.2f} s decoded of the {info.duration_s:.2f} s "
            "the file declares",
        )
    return np.clip(data.astype(np.float64), -1.0, 1.0), int(sample_rate)


def _scaled_filter(info: VideoInfo, max_side: int | None) -> str:
    if max_side is None or max(info.width, info.height) <= max_side:
        return "showinfo"
    # Longest side max_side (after any display rotation), aspect kept, both sides even.
    side = int(max_side)
    return (
        f"scale=w={side}:h={side}:force_original_aspect_ratio=decrease:force_divisible_by=2,"
        "showinfo"
    )


def iter_video_frames(path: str | Path, *, max_side: int | None = None) -> Iterator[VideoFrame]:
    """Yield every frame of the first video stream with its presentation timestamp.

    Frames are neither dropped nor duplicated (``-fps_mode passthrough``); ``time_s`` is
    the frame's ``pts_time`` from ffmpeg's ``showinfo`` filter, read from stderr on a
    thread while the RGB bytes come on stdout. ``max_side`` scales frames down so that
    their longest side is at most that many pixels.

    Raises:
        BadInputError: missing or unreadable file, no video stream, no frame decoded, or a
            decoding error before the end (a truncated or corrupt file).
    """
    path = Path(path)
    info = probe_video(path)
    if not info.has_video:
        raise BadInputError(path, "no video stream")
    cmd = [
        ffmpeg_exe(),
        "-hide_banner",
        "-nostdin",
        "-nostats",
        "-v",
        "info",
        "-i",
        str(path),
        "-map",
        "0:v:0",
        "-an",
    ]
    cmd += ["-vf", _scaled_filter(info, max_side), "-fps_mode", "passthrough"]
    cmd += ["-f", "rawvideo", "-pix_fmt", "rgb24", "-"]
    proc = subprocess.Popen(
        cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    frames: queue.Queue = queue.Queue()
    log: list[str] = []

    def read_stderr() -> None:
        for raw in proc.stderr:
            line = raw.decode(errors="replace")
            m = _SHOWINFO.search(line)
            if m is not None and "Parsed_showinfo" in line:
                frames.put((int(m.group(1)), float(m.group(3)), int(m.group(4)), int(m.group(5))))
            else:
                log.append(line)
        frames.put(None)

    thread = threading.Thread(target=read_stderr, daemon=True)
    thread.start()
    count = 0
    try:
        while True:
            item = frames.get()
            if item is None:
                break
            _, time_s, w, h = item
            size = w * h * 3
            buf = bytearray(proc.stdout.read(size))  # a writable frame
            if len(buf) < size:
                break
            yield VideoFrame(count, time_s, np.frombuffer(buf, np.uint8).reshape(h, w, 3))
            count += 1
        proc.stdout.read()
        rc = proc.wait()
        thread.join()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    text = "".join(log)
    if count == 0:
        raise BadInputError(path, f"no video frame decoded ({_last_error(text, path)})")
    if rc != 0 or _TRUNCATED.search(text):
        raise BadInputError(
            path, f"corrupt or truncated video after {count} frames ({_last_error(text, path)})"
        )
