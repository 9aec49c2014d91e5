"""Shared guard for tests that need the TTS wheels (the ``tts`` extra)."""

import importlib.util
import os

import pytest


def require_tts_wheels() -> None:
    """Skip the calling module without espeakng-loader/pocketsphinx; under CI, fail instead."""
    for module in ("espeakng_loader", "pocketsphinx"):
        if importlib.util.find_spec(module) is None:
            if os.environ.get("CI"):
                raise ImportError(f"CI must install {module} (pip install -e '.[tts,dev]')")
            pytest.skip(
                f"{module} is not installed (pip install 'hmjax[tts]')", allow_module_level=True
            )
