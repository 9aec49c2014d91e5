"""The checks ``hmjax speak`` makes before any work: text, numbers, lists, output folder."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

from hmjax._util.checks import check_number
from hmjax.data.formats.motion import HEAD_FPS as FPS  # the motion's frame rate
from hmjax.data.tts import TTSError, check_sentence

__all__ = [
    "FPS",
    "MAX_MINUTES",
    "MAX_SIZE",
    "SpeakError",
    "check_expressiveness",
    "check_names",
    "check_options",
    "check_out",
    "check_text",
]

MAX_SIZE = 4096  # pixels per panel
MAX_MINUTES = 24 * 60.0  # a day of simulated audio for a default model
MAX_EXPRESSIVENESS = 10.0  # ten times the training corpus' amplitude


class SpeakError(ValueError):
    """Bad input to ``hmjax speak``: text, voice, model file or output folder."""


def check_text(text) -> str:
    """The sentence(s), stripped; SpeakError when empty or word-less."""
    try:
        check_sentence(text)
    except TTSError as err:
        raise SpeakError(f"text: {err}") from None
    return text.strip()


def check_out(out_dir: Path) -> Path:
    """``out_dir`` (created) once a file can be written in it; else SpeakError."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out_dir, prefix=".hmjax-speak-", suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise SpeakError(f"cannot write to the output folder {out_dir}: {err}") from None
    return out_dir


def _number(value, name: str, *, integer: bool = False):
    """``value`` if it is a real (whole) number, not a bool or a string; else SpeakError."""
    return check_number(value, name, integer=integer, error=SpeakError)


def check_options(size, video_fps, smooth_hz, minutes) -> float | None:
    """Refuse bad values of the numeric options before any work; returns the smoothing
    cutoff (``None``: no smoothing)."""
    size = _number(size, "size (--size)", integer=True)
    if not 16 <= size <= MAX_SIZE or size % 2:
        raise SpeakError(f"size (--size) must be even pixels in 16..{MAX_SIZE}, got {size}")
    video_fps = _number(video_fps, "video_fps (--fps)")
    if not 0 < video_fps <= FPS:  # also refuses NaN
        raise SpeakError(
            f"video_fps (--fps) must be in (0, {FPS:g}] (the motion's rate), got {video_fps}"
        )
    if smooth_hz is not None:
        smooth_hz = _number(smooth_hz, "smooth_hz (--smooth-hz)")
        if not (smooth_hz == 0 or 0 < smooth_hz < FPS / 2):
            raise SpeakError(
                f"smooth_hz (--smooth-hz) must be 0 (none) or in (0, {FPS / 2:g}) Hz (below "
                f"Nyquist at {FPS:g} fps), got {smooth_hz}"
            )
    if minutes is not None:
        minutes = _number(minutes, "minutes (--minutes)")
        if not 0 < minutes <= MAX_MINUTES:
            raise SpeakError(f"minutes (--minutes) must be in (0, {MAX_MINUTES:g}], got {minutes}")
    return float(smooth_hz) if smooth_hz else None


def check_expressiveness(value) -> float:
    """The expressiveness gain, a number in [0, MAX_EXPRESSIVENESS]; else SpeakError."""
    value = _number(value, "expressiveness (--expressiveness)")
    if not 0 <= value <= MAX_EXPRESSIVENESS:
        raise SpeakError(
            f"expressiveness (--expressiveness) must be in [0, {MAX_EXPRESSIVENESS:g}], got {value}"
        )
    return float(value)


def check_names(values, name: str) -> list:
    """A list of paths or names; a lone string (whose letters would be iterated) refused."""
    if values is None:
        return []
    if isinstance(values, str | os.PathLike) or not isinstance(values, Sequence):
        raise SpeakError(f"{name} must be a list, got {values!r}")
    return list(values)
