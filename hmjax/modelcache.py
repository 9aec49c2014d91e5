"""Default models of ``hmjax speak``: trained once per TTS voice on the SIMULATED corpus, cached.

Recipe (Sec. 4-5 of Sadoughi & Busso 2016, at demo scale): generate the SIMULATED demo
corpus (:func:`hmjax.corpus.demo.generate_demo_corpus`, ``minutes`` of audio), build its
time-aligned parallel corpus for the voice (:func:`hmjax.parallel.builder.build_parallel_corpus`),
normalise as the protocol does (per-speaker natural normalisation, Sec. 3.2; per-voice
synthetic normalisation matched to the neutral natural sentences, Sec. 4.1; fitted on the
whole corpus, since nothing is held out), then train with the paper's settings
(:mod:`hmjax.protocol.config` defaults):

- ``C1``: M1, the jDBN trained on natural speech (K = 18, 4 EM iterations), applied to
  TTS speech;
- ``C2``: a jDBN trained on the voice's aligned synthetic speech (K = 16, 4 iterations);
- ``C3-1``: M1 MAP-adapted on the parallel corpus, means only, 4 iterations (the default of
  ``hmjax speak``);
- ``C3-2``: the same adapting means and covariances, 2 iterations.

Each is one :func:`hmjax.save` model file whose metadata carries what applying it to new
speech needs: the voice, the condition, the synthetic normaliser (``normalization``, the
voice's group), the feature options and the synthesis settings; see :func:`speak_metadata`.

Cache: ``$HMJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/hmjax``, else ``~/.cache/hmjax``::

    corpus/v2-5min-seed0/          the demo corpus and its parallel/ corpus (all voices)
    models/v2-5min-seed0/<voice>/  C1.npz C2.npz C3-1.npz C3-2.npz

A lock file serialises concurrent first runs; later runs only read the model file. A cached
model that is not a readable model file is reported on stderr and rebuilt.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from hmjax.tts.voices import Voice

__all__ = [
    "CONDITIONS",
    "DEFAULT_MINUTES",
    "MODEL_KIND",
    "cache_dir",
    "default_model",
    "speak_metadata",
    "train_voice_models",
]

CONDITIONS = ("C1", "C2", "C3-1", "C3-2")
DEFAULT_MINUTES = 5.0
RECIPE_VERSION = 2  # 2: nods chin-down in the simulated corpus; LBG on host-drawn subsets
MODEL_KIND = "hmjax.speak-model"


def cache_dir() -> Path:
    """``$HMJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/hmjax``, else ``~/.cache/hmjax``."""
    if os.environ.get("HMJAX_CACHE_DIR"):
        return Path(os.environ["HMJAX_CACHE_DIR"]).expanduser()
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"]).expanduser() / "hmjax"
    return Path.home() / ".cache" / "hmjax"


def _tag(minutes: float, seed: int) -> str:
    return f"v{RECIPE_VERSION}-{minutes:g}min-seed{seed}"


def model_path(voice: Voice, condition: str, minutes: float, seed: int, root: Path) -> Path:
    """Where the default model of ``voice`` and ``condition`` is cached."""
    return root / "models" / _tag(minutes, seed) / voice.folder / f"{condition}.npz"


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
        root: cache folder (default :func:`cache_dir`).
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
    import fcntl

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
                f"hmjax speak: no model for voice {voice.label} yet: training one once on the "
                f"SIMULATED demo corpus ({minutes:g} min of audio; a few minutes) and caching "
                f"it in {path.parent} (set HMJAX_CACHE_DIR to move the cache)"
            )
        train_voice_models(voice, root, minutes=minutes, seed=seed, progress=progress)
    return path


def _unreadable(path: Path) -> str | None:
    """Why ``path`` is not a readable model file; ``None`` if it is one."""
    from hmjax.io import ModelFileError, load

    try:
        load(path)
    except FileNotFoundError:
        return "no such file"
    except ModelFileError as err:
        return err.problem
    return None


def speak_metadata(
    voice: Voice, condition: str, normaliser, feature_config, extra: dict | None = None
) -> dict[str, Any]:
    """Model-file metadata that lets ``hmjax speak`` apply a model to new speech of ``voice``.

    Keys: ``kind`` (:data:`MODEL_KIND`), ``voice`` (``backend:name``), ``voice_group`` (the
    normaliser group of the voice), ``condition``, ``normalization`` (a
    :class:`~hmjax.features.SpeechNormaliser` dict with that group), ``features``
    (:class:`~hmjax.features.FeatureConfig` dict), ``synthesis`` (``{"method": "mmse"}``), plus
    ``extra`` (training provenance).
    """
    if voice.folder not in normaliser.groups:
        raise ValueError(f"the normaliser has no group {voice.folder!r} ({normaliser.groups})")
    return {
        "kind": MODEL_KIND,
        "voice": voice.label,
        "voice_group": voice.folder,
        "condition": condition,
        "normalization": normaliser.to_dict(),
        "features": feature_config.to_dict(),
        "synthesis": {"method": "mmse"},
        **(extra or {}),
    }


def train_voice_models(
    voice: Voice,
    root: str | Path,
    *,
    minutes: float = DEFAULT_MINUTES,
    seed: int = 0,
    progress: bool = True,
) -> dict[str, Path]:
    """Run the recipe of the module docstring for ``voice``; returns condition -> model file."""
    import jax

    import hmjax
    from hmjax.corpus.demo import MANIFEST, generate_demo_corpus
    from hmjax.corpus.folder import load_folder
    from hmjax.features import FeatureConfig, SpeechNormaliser
    from hmjax.parallel.builder import build_parallel_corpus
    from hmjax.protocol.conditions import Settings, train_conditions
    from hmjax.protocol.data import load_feature_set
    from hmjax.protocol.folds import prepare_fold

    root = Path(root)
    corpus_dir = root / "corpus" / _tag(minutes, seed)
    if not _complete(corpus_dir / MANIFEST):
        espeak = (voice.name,) if voice.backend == "espeak" else ()
        generate_demo_corpus(
            corpus_dir, minutes, seed, overwrite=True, parallel_voices=espeak, progress=progress
        )
    corpus = load_folder(corpus_dir, progress=progress, keep_head=False)
    # Reuses every utterance already built (e.g. by the demo generator above).
    build_parallel_corpus(
        corpus,
        corpus_dir / "parallel",
        voices=[voice.name],
        backend=voice.backend,
        progress=progress,
    )
    fs = load_feature_set(
        corpus_dir, corpus_dir / "parallel", voices=[voice.folder], progress=progress
    )
    # The protocol's normalisation and training, with the whole corpus as training part.
    fd = prepare_fold(fs, np.arange(len(fs)), [])
    synthetic = SpeechNormaliser.from_dict(fd.normalisers["synthetic"])
    settings = Settings(progress=progress)
    trained = train_conditions(fd, CONDITIONS, settings, jax.random.key(seed))
    provenance = {
        "corpus": "simulated",
        "corpus_minutes": float(minutes),
        "corpus_seed": int(seed),
        "corpus_frames": int(sum(len(x) for x in fd.train_natural)),
        "parallel_frames": int(sum(len(x) for x in fd.train_synthetic)),
        "recipe_version": RECIPE_VERSION,
    }
    out = {}
    for condition, (params, k, iters) in trained.items():
        training = {"num_states": k, "em_iterations": iters}
        if condition.startswith("C3"):
            training = {
                "num_states": k,
                "em_iterations": settings.train.num_iters,
                "map_iterations": iters,
                "map_update_covs": condition == "C3-2",
                "map_prior_weight": settings.adapt.prior_weight,
            }
        meta = speak_metadata(
            voice, condition, synthetic, FeatureConfig(), {**provenance, "training": training}
        )
        path = model_path(voice, condition, minutes, seed, root)
        out[condition] = hmjax.save(path, jax.tree.map(np.asarray, params), meta)
    return out


def _complete(manifest: Path) -> bool:
    import json

    try:
        return bool(json.loads(manifest.read_text()).get("complete"))
    except (OSError, ValueError):
        return False
