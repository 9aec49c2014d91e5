"""The default models of ``hmjax speak``: read from the cache, trained there on first use.

A lock file serialises concurrent first runs; later runs only read the model file. A cached
model that is not a readable model file is reported on stderr and rebuilt.
"""

from __future__ import annotations

import fcntl
import sys
from pathlib import Path

from hmjax.data.tts.voices import Voice
from hmjax.live.agent.cache import CONDITIONS, DEFAULT_MINUTES, cache_dir, model_path
from hmjax.live.agent.train import train_voice_models

__all__ = ["default_model"]


def _unreadable(path: Path) -> str | None:
    """Why ``path`` is not a readable model file; ``None`` if it is one."""
    from hmjax.data.formats.model import ModelFileError, load  # JAX: only when a model is read

    try:
        load(path)
    except FileNotFoundError:
        return "no such file"
    except ModelFileError as err:
        return err.problem
    return None


def default_model(
    voice: Voice,
    condition: str = "C3-1",
    *,
    minutes: float = DEFAULT_MINUTES,
    seed: int = 0,
    root: str | Path | None = None,
    progress: bool = True,
    log=print,
    warn=None,
) -> Path:
    """The cached default model file of ``voice``; trains every condition on first use, and
    again when the cached file is not a readable model (damaged, truncated).

    Args:
        voice: the TTS voice the model is adapted to.
        condition: ``C1``, ``C2``, ``C3-1`` or ``C3-2``.
        minutes, seed: size and seed of the SIMULATED training corpus.
        root: cache folder (default :func:`~hmjax.live.agent.cache.cache_dir`).
        progress: progress bars while training.
        log: where the one-time training message goes.
        warn: where the message about an unreadable cached model goes (default stderr).
    """
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; choose one of {CONDITIONS}")
    warn = warn or (lambda message: print(message, file=sys.stderr))
    root = Path(root) if root is not None else cache_dir()
    path = model_path(voice, condition, minutes, seed, root)
    if _unreadable(path) is None:
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.parent / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # a concurrent first run waits, then reuses
        problem = _unreadable(path)
        if problem is None:
            return path
        if path.exists():
            warn(f"hmjax speak: cached model {path} is unreadable ({problem}); rebuilding")
        else:
            log(
                f"hmjax: no model for voice {voice.label} yet: training one once on the "
                f"SIMULATED demo corpus ({minutes:g} min of audio; a few minutes) and caching "
                f"it in {path.parent} (set HMJAX_CACHE_DIR to move the cache)"
            )
        train_voice_models(voice, root, minutes=minutes, seed=seed, progress=progress)
    return path
