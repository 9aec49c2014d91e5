"""Guards for tests that need an optional tool: skip with the reason and the install
command on a user's machine; fail under CI (``CI`` set), which installs every tool
(``.ci/system-packages``) so that those tests always run there."""

from __future__ import annotations

import importlib.util
import os
import shutil

import pytest

INSTALL = {
    "festival": "apt-get install festival festvox-kallpc16k festvox-us-slt-hts",
    "ffprobe": "apt-get install ffmpeg",
    "chromium": "apt-get install chromium",
    "java": "apt-get install default-jdk-headless maven, then tools/marytts/fetch.sh",
}
WHEELS = {"espeakng_loader": "hmjax[tts]", "pocketsphinx": "hmjax[tts]"}


def missing(reason: str | None) -> None:
    """Skip the test with ``reason`` (None: nothing is missing); under CI, fail instead."""
    if reason is None:
        return
    if os.environ.get("CI"):
        pytest.fail(f"CI must provide this: {reason} (see .ci/system-packages)")
    pytest.skip(reason)


def need(tool: str) -> str:
    """The path of ``tool`` on PATH, or skip (fail under CI) naming its install command."""
    path = shutil.which(tool)
    if path is None:
        missing(f"{tool} is not installed (Debian: {INSTALL[tool]})")
    return path


def require_tts_wheels() -> None:
    """Skip the calling module without espeakng-loader/pocketsphinx; under CI, fail instead."""
    for module, extra in WHEELS.items():
        if importlib.util.find_spec(module) is None:
            if os.environ.get("CI"):
                raise ImportError(f"CI must install {module} (pip install -e '.[tts,dev]')")
            pytest.skip(
                f"{module} is not installed (pip install '{extra}')", allow_module_level=True
            )


def video_missing() -> str | None:
    """Why the video stack (``hmjax[video]``: mediapipe, OpenCV, the imageio ffmpeg) cannot
    run here, or None. OpenCV is imported, since its wheel needs libGL from the system."""
    for module in ("mediapipe", "cv2", "imageio_ffmpeg"):
        if importlib.util.find_spec(module) is None:
            return f"{module} is not installed (pip install 'hmjax[video]')"
    try:
        import cv2  # noqa: F401
    except ImportError as err:
        return f"OpenCV cannot load ({err}; Debian: apt-get install libgl1 libglib2.0-0)"
    return None


def require_video_wheels() -> None:
    """Skip the calling module without the video stack (:func:`video_missing`); under CI,
    fail instead."""
    reason = video_missing()
    if reason is not None:
        if os.environ.get("CI"):
            raise ImportError(f"CI must provide this: {reason}")
        pytest.skip(reason, allow_module_level=True)
