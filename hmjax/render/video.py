"""Head videos: a flat-shaded 3D head driven by (pitch, yaw, roll), speech muxed in, H.264.

::

    render_video("take.mp4", angles, fps=120, audio_path="take.wav")            # one head
    render_video("cmp.mp4", [c1, c2, c31], audio_path="take.wav",
                 labels=["C1", "C2", "C3-1"])                                    # side by side
    render_clips("clips/", {"C1": c1, "C2": c2, "C3-1": c31}, audio_path="take.wav")

Angles are degrees (pitch, yaw, roll) at ``fps`` (the model's 120), in the convention of
:mod:`hmjax.data.formats.bvh`: the camera faces the head, so pitch > 0 moves the nose down,
yaw > 0 turns it to the viewer's right (the head's left) and roll > 0 tilts the top of the
head to the viewer's left. Frame ``k`` of the video shows the pose at ``k / video_fps`` s,
the mean pose over that frame's interval (a box filter of ``fps / video_fps`` samples, then
linear interpolation). With ``audio_path`` the clip lasts as long as the audio (a motion
track up to 0.5 s shorter or longer is held or cut at the end; a bigger mismatch is an
error, since it means the motion is not this audio's).

Encoding: raw RGB frames are piped to the ffmpeg executable that the ``imageio-ffmpeg``
wheel ships (``IMAGEIO_FFMPEG_EXE`` overrides it): H.264 (libx264, yuv420p, ``crf``, preset
``veryfast``), AAC audio at 128 kb/s, ``-movflags +faststart`` so browsers start playing
before the download ends. The file is written under a temporary name and renamed when
complete, readable by all (0644), so a web server can serve it.

Speed (2-core machine, one process): a 10 s clip at 480 x 480 and 30 fps renders in a few
seconds (see the README for the measured numbers); drawing is
:class:`hmjax.render.raster.PanelRenderer`.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from hmjax._util.files import atomic_path
from hmjax.data.formats.motion import check_angles, resample_angles
from hmjax.data.formats.names import safe_name

__all__ = ["RenderError", "ffmpeg_exe", "render_clips", "render_frames", "render_video"]

MAX_AUDIO_MISMATCH_S = 0.5


class RenderError(RuntimeError):
    """ffmpeg is missing or failed; the message says which and how to fix it."""


def ffmpeg_exe() -> str:
    """Path of the ffmpeg executable (imageio-ffmpeg's, or ``$IMAGEIO_FFMPEG_EXE``).

    Raises:
        RenderError: imageio-ffmpeg is not installed or its executable is missing.
    """
    try:
        import imageio_ffmpeg
    except ImportError:
        raise RenderError(
            "video output needs the imageio-ffmpeg package, whose wheel ships ffmpeg: "
            "pip install 'hmjax[render]'"
        ) from None
    try:
        exe = imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as err:
        raise RenderError(f"no ffmpeg executable found ({err})") from None
    if not (os.path.isfile(exe) and os.access(exe, os.X_OK)):
        raise RenderError(
            f"ffmpeg executable {exe!r} does not exist or is not executable "
            "(check IMAGEIO_FFMPEG_EXE, or reinstall imageio-ffmpeg)"
        )
    return exe


def render_video(
    out_path: str | Path,
    angles: np.ndarray | Sequence[np.ndarray],
    fps: float = 120.0,
    audio_path: str | Path | None = None,
    *,
    labels: Sequence[str] | None = None,
    size: int | tuple[int, int] = 480,
    video_fps: float = 30.0,
    title: str | None = None,
    crf: int = 20,
    preset: str = "veryfast",
    mesh=None,
) -> Path:
    """Render head motion to an H.264/AAC ``.mp4`` (yuv420p, ``+faststart``).

    Args:
        out_path: the ``.mp4`` to write (parent folders are created).
        angles: (T, 3) degrees (pitch, yaw, roll) at ``fps``, or a list of them: one panel
            each, side by side left to right, all on the same clock (the clip lasts as long
            as the longest; shorter ones hold their last pose).
        fps: frame rate of ``angles`` (the model's 120).
        audio_path: speech to mux in (wav, flac or ogg; AAC in the output); the clip
            then lasts as long as the audio.
        labels: one text label per panel (e.g. ``["C1", "C2", "C3-1"]``), drawn at its top;
            ``None``: no labels (e.g. blind stimuli).
        size: panel size in pixels, ``480`` or ``(width, height)``; even numbers.
        video_fps: frame rate of the video (angles are resampled to it).
        title: optional text across the top of the whole frame.
        crf: x264 quality (lower is better; 18-23 look the same on this content).
        preset: x264 speed preset (``veryfast``: half the CPU of ``medium``, same size here).
        mesh: the head (:class:`hmjax.render.head.HeadMesh`; default the standard head).

    Returns:
        the path written.

    Raises:
        ValueError: bad angles (shape, NaN), sizes, labels, rates, or an audio file whose
            duration does not match the motion; the message names the input.
        FileNotFoundError: ``audio_path`` does not exist.
        RenderError: ffmpeg is missing or fails (its message included).
    """
    out_path = Path(out_path)
    tracks = _tracks(angles, out_path)
    width, height = _size(size)
    fps, video_fps = _rate(fps, "fps"), _rate(video_fps, "video_fps")
    if labels is not None:
        labels = [str(label) for label in labels]
        if len(labels) != len(tracks):
            raise ValueError(f"{out_path}: {len(labels)} labels for {len(tracks)} motion tracks")
    if not 0 <= int(crf) <= 51:
        raise ValueError(f"{out_path}: crf must be in 0..51, got {crf}")
    duration = max(len(a) for a in tracks) / fps
    if audio_path is not None:
        audio_path = Path(audio_path)
        audio_s = _audio_duration(audio_path)
        if abs(audio_s - duration) > MAX_AUDIO_MISMATCH_S:
            raise ValueError(
                f"{out_path}: the motion lasts {duration:.2f} s but {audio_path} lasts "
                f"{audio_s:.2f} s (more than {MAX_AUDIO_MISMATCH_S} s apart: not its audio?)"
            )
        duration = audio_s
    num_frames = max(1, int(np.ceil(duration * video_fps - 1e-6)))
    poses = [resample_poses(a, fps, video_fps, num_frames) for a in tracks]
    exe = ffmpeg_exe()
    frames = _frames(poses, width, height, labels, title, mesh)
    total_width = width * len(tracks)
    command = [
        exe,
        "-hide_banner",
        "-loglevel",
        "error",
        "-y",
        "-f",
        "rawvideo",
        "-pix_fmt",
        "rgb24",
        "-s",
        f"{total_width}x{height}",
        "-framerate",
        f"{video_fps:g}",
        "-i",
        "-",
    ]
    if audio_path is not None:
        command += ["-i", str(audio_path), "-map", "0:v:0", "-map", "1:a:0"]
    command += ["-c:v", "libx264", "-preset", str(preset), "-crf", str(int(crf))]
    command += ["-pix_fmt", "yuv420p", "-movflags", "+faststart"]
    if audio_path is not None:
        command += ["-c:a", "aac", "-b:a", "128k"]
    with atomic_path(out_path) as tmp:  # readable by all: a web server can serve it
        _encode(command + ["-f", "mp4", tmp], frames, out_path)
    return out_path


def render_clips(
    out_dir: str | Path,
    angles_by_label: Mapping[str, np.ndarray],
    fps: float = 120.0,
    audio_path: str | Path | None = None,
    *,
    show_labels: bool = False,
    **options,
) -> dict[str, Path]:
    """One :func:`render_video` clip per label, ``out_dir/<label>.mp4``; returns the paths.

    Labels name the files (characters other than letters, digits, ``_.+-`` become ``_``)
    and are drawn only with ``show_labels=True`` (stimuli for raters stay unlabelled).
    Other options are those of :func:`render_video`.
    """
    out_dir = Path(out_dir)
    names = {label: safe_name(label) for label in angles_by_label}
    if len(set(names.values())) != len(names):
        raise ValueError(f"labels {list(names)} give clashing file names {list(names.values())}")
    return {
        label: render_video(
            out_dir / f"{names[label]}.mp4",
            angles,
            fps,
            audio_path,
            labels=[str(label)] if show_labels else None,
            **options,
        )
        for label, angles in angles_by_label.items()
    }


def render_frames(
    angles: np.ndarray, size: int | tuple[int, int] = 480, *, label=None, mesh=None
) -> np.ndarray:
    """(N, H, W, 3) uint8 images of the head at each row of (N, 3) ``angles`` (no video)."""
    track = _tracks(angles, "angles")
    if len(track) != 1:
        raise ValueError("render_frames takes one (N, 3) motion track")
    width, height = _size(size)
    from hmjax.render.raster import PanelRenderer, rotation_matrices

    panel = PanelRenderer(width, height, mesh=mesh, label=label)
    return np.stack([np.asarray(panel.draw(r)) for r in rotation_matrices(track[0])])


def resample_poses(angles: np.ndarray, fps: float, video_fps: float, num_frames: int):
    """(num_frames, 3) poses at ``k / video_fps``: box-filtered over a video frame, then
    linearly interpolated; the last pose is held past the end of the track."""
    from scipy.ndimage import convolve1d

    a = np.asarray(angles, dtype=np.float64)
    width = int(round(fps / video_fps))
    if width > 1 and len(a) > 1:
        # A centred box of `width` samples (an even width gets half-weight end taps).
        kernel = np.ones(width + 1 - width % 2)
        if width % 2 == 0:
            kernel[[0, -1]] = 0.5
        a = np.unwrap(a, period=360.0, axis=0)
        a = convolve1d(a, kernel / kernel.sum(), axis=0, mode="nearest")
    times = np.arange(len(a)) / fps
    if len(a) == 1:
        return np.repeat(a, num_frames, axis=0)
    return resample_angles(times, a, num_frames, video_fps)


def _frames(poses, width, height, labels, title, mesh):
    """Yield the RGB bytes of each video frame (panels side by side)."""
    from PIL import Image, ImageDraw

    from hmjax.render.raster import PanelRenderer, _font, rotation_matrices

    panels = [
        PanelRenderer(width, height, mesh=mesh, label=None if labels is None else labels[i])
        for i in range(len(poses))
    ]
    rotations = [rotation_matrices(p) for p in poses]
    font = _font(max(12, height // 18)) if title else None
    for k in range(len(poses[0])):
        if len(panels) == 1 and not title:
            yield panels[0].draw(rotations[0][k]).tobytes()
            continue
        canvas = Image.new("RGB", (width * len(panels), height))
        for i, panel in enumerate(panels):
            canvas.paste(panel.draw(rotations[i][k]), (i * width, 0))
        if title:
            draw = ImageDraw.Draw(canvas)
            draw.text((10, height - height // 18 - 12), title, font=font, fill=(20, 20, 20))
        yield canvas.tobytes()


def _encode(command: list[str], frames, out_path: Path) -> None:
    try:
        process = subprocess.Popen(
            command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
    except OSError as err:
        raise RenderError(f"{out_path}: cannot start ffmpeg {command[0]!r}: {err}") from None
    broken = False
    try:
        for frame in frames:
            try:
                process.stdin.write(frame)
            except BrokenPipeError:
                broken = True
                break
    finally:
        try:
            process.stdin.close()
        except BrokenPipeError:
            broken = True
        stderr = process.stderr.read().decode("utf-8", "replace")
        code = process.wait()
    if code != 0 or broken:
        raise RenderError(f"{out_path}: ffmpeg failed (exit {code}): {stderr.strip()[-2000:]}")


def _tracks(angles, where) -> list[np.ndarray]:
    if isinstance(angles, np.ndarray) or (
        isinstance(angles, Sequence) and angles and np.ndim(angles[0]) == 1
    ):
        angles = [angles]
    if not len(angles):
        raise ValueError(f"{where}: no motion track given")
    names = [f"track {i}" if len(angles) > 1 else "angles" for i in range(len(angles))]
    return [check_angles(a, f"{where}: {name}") for a, name in zip(angles, names, strict=True)]


def _size(size) -> tuple[int, int]:
    width, height = (size, size) if np.ndim(size) == 0 else tuple(size)
    if int(width) != width or int(height) != height or width < 16 or height < 16:
        raise ValueError(f"size must be whole pixels >= 16, got {size!r}")
    if width % 2 or height % 2:
        raise ValueError(f"size must be even (H.264 4:2:0 needs it), got {size!r}")
    return int(width), int(height)


def _rate(value, name: str) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be positive, got {value}")
    return value


def _audio_duration(path: Path) -> float:
    import soundfile as sf

    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such audio file")
    try:
        info = sf.info(str(path))
    except RuntimeError as err:
        raise ValueError(f"{path}: unreadable audio ({err})") from None
    if info.frames == 0:
        raise ValueError(f"{path}: empty audio")
    return info.frames / info.samplerate
