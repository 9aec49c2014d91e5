"""Where the default models of ``hmjax speak`` and their SIMULATED corpus are cached.

``$HMJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/hmjax``, else ``~/.cache/hmjax``::

    corpus/v2-5min-seed0/          the demo corpus and its parallel/ corpus (all voices)
    models/v2-5min-seed0/<voice>/  C1.npz C2.npz C3-1.npz C3-2.npz

The tag names the recipe version (:data:`RECIPE_VERSION`), the corpus minutes and seed, so
a changed recipe never reuses an old model.
"""

from __future__ import annotations

import os
from pathlib import Path

from hmjax.data.tts.voices import Voice

__all__ = [
    "CONDITIONS",
    "DEFAULT_MINUTES",
    "RECIPE_VERSION",
    "cache_dir",
    "corpus_path",
    "model_path",
]

CONDITIONS = ("C1", "C2", "C3-1", "C3-2")
DEFAULT_MINUTES = 5.0
RECIPE_VERSION = 2  # 2: nods chin-down in the simulated corpus; LBG on host-drawn subsets


def cache_dir() -> Path:
    """``$HMJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/hmjax``, else ``~/.cache/hmjax``."""
    if os.environ.get("HMJAX_CACHE_DIR"):
        return Path(os.environ["HMJAX_CACHE_DIR"]).expanduser()
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]).expanduser() / "hmjax"
    return Path.home() / ".cache" / "hmjax"


def _tag(minutes: float, seed: int) -> str:
    return f"v{RECIPE_VERSION}-{minutes:g}min-seed{seed}"


def corpus_path(minutes: float, seed: int, root: Path) -> Path:
    """The SIMULATED training corpus of the default models (shared by every voice)."""
    return root / "corpus" / _tag(minutes, seed)


def model_path(voice: Voice, condition: str, minutes: float, seed: int, root: Path) -> Path:
    """Where the default model of ``voice`` and ``condition`` is cached."""
    return root / "models" / _tag(minutes, seed) / voice.folder / f"{condition}.npz"
