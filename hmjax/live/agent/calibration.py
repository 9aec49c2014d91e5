r"""Expressiveness 1.0: the gain that gives synthesized motion the training corpus' amplitude.

MMSE synthesis averages the state means under the posterior, so it moves the head less
than the people of the training corpus did (:func:`hmjax.jdbn.synthesis.calibrate_gain`). A
speak model's expressiveness scales the motion's deviation from the model's neutral
pose (:func:`hmjax.jdbn.synthesis.neutral_pose`) by ``expressiveness * gain``, where ``gain``
is, per axis, the training corpus' head standard deviation over that of the synthesis
from the corpus' speech of the model's voice (the parallel corpus: the voice's speech
aligned to the recorded motion) — computed for the exact synthesis that will run
(offline MMSE with its low-pass, or a stream's lag and causal filter).

The corpus is found from the model's metadata: the cached SIMULATED corpus of a default
model, or the ``corpus_root`` of a model trained by
:func:`hmjax.live.agent.train.train_corpus_models`. Gains are cached in a JSON file beside the
model (``<model>.gains.json``, keyed by the model file's size and time and the synthesis
settings); a model whose corpus is not at hand gets gain 1 (its raw amplitude).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hmjax._util.files import atomic_file
from hmjax.live.agent.model import SpeakModel, synthesis_method

__all__ = ["cached_gain", "offline_gain", "training_data"]


def _corpus_location(model: SpeakModel) -> tuple[Path, Path | None, str] | None:
    """``(root, parallel_root, layout)`` of the model's training corpus, if it still exists."""
    meta = model.metadata
    if meta.get("corpus") == "simulated":
        # <cache>/models/<tag>/<voice>/<condition>.npz -> <cache>/corpus/<tag>
        path = model.path.resolve()
        if len(path.parents) < 4:
            return None
        root = path.parents[3] / "corpus" / path.parents[1].name
        return (root, root / "parallel", "folder") if root.is_dir() else None
    root = meta.get("corpus_root")
    if root and Path(root).is_dir():
        return Path(root), None, str(meta.get("layout") or "auto")
    return None


def training_data(model: SpeakModel) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
    """The model voice's speech of its training corpus, normalised as the model expects,
    and the recorded head motion it is aligned to; ``None`` when the corpus is not at hand.
    """
    from hmjax.data.corpus import detect_layout
    from hmjax.data.features import SpeechNormaliser
    from hmjax.protocol import load_feature_set

    location = _corpus_location(model)
    if location is None:
        return None
    root, parallel_root, layout = location
    group = model.metadata["voice_group"]
    try:
        layout = detect_layout(root) if layout == "auto" else layout
        fs = load_feature_set(root, parallel_root, layout=layout, voices=[group], progress=False)
    except (OSError, ValueError):
        return None
    if group not in fs.synthetic:
        return None
    normaliser = SpeechNormaliser.from_dict(model.metadata["normalization"])
    pairs = [(s, h) for s, h in zip(fs.synthetic[group], fs.head, strict=True) if s is not None]
    if not pairs:
        return None
    return [normaliser.apply(s, group) for s, _ in pairs], [h for _, h in pairs]


def _gains_file(model: SpeakModel) -> Path:
    return model.path.with_name(model.path.name + ".gains.json")


def cached_gain(
    model: SpeakModel, settings: dict, compute: Callable[[list, list], np.ndarray]
) -> np.ndarray | None:
    """The per-axis gain of ``model`` for synthesis ``settings`` (a JSON-able dict).

    Read from the model's gains file when it holds this model file and these settings;
    else ``compute(speech, head)`` on :func:`training_data` and stored (best effort: a
    read-only folder only loses the cache). ``None`` when the corpus is not at hand.
    """
    stat = model.path.stat()
    key = json.dumps({"model": [stat.st_size, stat.st_mtime_ns], **settings}, sort_keys=True)
    path = _gains_file(model)
    try:
        stored = json.loads(path.read_text())
        if not isinstance(stored, dict):
            stored = {}
    except (OSError, ValueError):
        stored = {}
    if key in stored:
        gain = np.asarray(stored[key], np.float64)
        if gain.shape == (model.params.head_means.shape[-1],) and np.all(np.isfinite(gain)):
            return gain
    data = training_data(model)
    if data is None:
        return None
    gain = np.asarray(compute(*data), np.float64)
    stored[key] = gain.tolist()
    try:
        with atomic_file(path, "w") as f:
            json.dump(stored, f, indent=1)
    except OSError:
        pass
    return gain


def offline_gain(model: SpeakModel, smooth_hz: float | None) -> np.ndarray | None:
    """The gain of :func:`hmjax.live.agent.motion.head_motion` (the model's synthesis method,
    low-passed at ``smooth_hz``) for ``model``; ``None`` when its corpus is not at hand."""
    from hmjax.jdbn.synthesis import calibrate_gain

    method, key = synthesis_method(model)
    settings = {"synthesis": "offline", "method": method, "smooth_hz": smooth_hz}
    compute = lambda speech, head: calibrate_gain(  # noqa: E731
        model.params, speech, head, method, key, smooth_hz
    )
    return cached_gain(model, settings, compute)
