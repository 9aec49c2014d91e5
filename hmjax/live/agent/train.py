"""Train the default models of ``hmjax speak`` for one TTS voice on the SIMULATED corpus.

Recipe (Sec. 4-5 of Sadoughi & Busso 2016, at demo scale): generate the SIMULATED demo
corpus (:func:`hmjax.data.simulated.generate_demo_corpus`, ``minutes`` of audio), build its
time-aligned parallel corpus for the voice
(:func:`hmjax.data.parallel.builder.build_parallel_corpus`),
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
speech needs (:func:`hmjax.live.agent.model.speak_metadata`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hmjax.data.tts.voices import Voice
from hmjax.live.agent.cache import (
    CONDITIONS,
    DEFAULT_MINUTES,
    RECIPE_VERSION,
    corpus_path,
    model_path,
)
from hmjax.live.agent.model import speak_metadata

__all__ = ["train_corpus_models", "train_voice_models"]


def _complete(manifest: Path) -> bool:
    try:
        return bool(json.loads(manifest.read_text()).get("complete"))
    except (OSError, ValueError):
        return False


def _corpus(voice: Voice, corpus_dir: Path, minutes: float, seed: int, progress: bool):
    """The SIMULATED corpus at ``corpus_dir`` (generated unless complete) with the voice's
    parallel corpus; its protocol feature set."""
    from hmjax.data.corpus.folder import load_folder
    from hmjax.data.parallel.builder import build_parallel_corpus
    from hmjax.data.simulated import MANIFEST, generate_demo_corpus
    from hmjax.protocol import load_feature_set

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
    return load_feature_set(
        corpus_dir, corpus_dir / "parallel", voices=[voice.folder], progress=progress
    )


def train_voice_models(
    voice: Voice,
    root: str | Path,
    *,
    minutes: float = DEFAULT_MINUTES,
    seed: int = 0,
    progress: bool = True,
) -> dict[str, Path]:
    """Run the recipe of the module docstring for ``voice``; returns condition -> model file."""
    root = Path(root)
    fs = _corpus(voice, corpus_path(minutes, seed, root), minutes, seed, progress)
    provenance = {
        "corpus": "simulated",
        "corpus_minutes": float(minutes),
        "corpus_seed": int(seed),
        "recipe_version": RECIPE_VERSION,
    }
    paths = {c: model_path(voice, c, minutes, seed, root) for c in CONDITIONS}
    return _train_and_save(fs, voice, paths, provenance, seed=seed, progress=progress)


def train_corpus_models(
    root: str | Path,
    voice: Voice,
    out_dir: str | Path,
    *,
    layout: str = "auto",
    parallel_root: str | Path | None = None,
    seed: int = 0,
    num_workers: int | None = None,
    progress: bool = True,
) -> dict[str, Path]:
    """The recipe of the module docstring on your own corpus: ``hmjax speak --model`` files.

    Args:
        root: the natural corpus (any layout :func:`hmjax.data.corpus.load_corpus` reads, e.g. a
            folder written by ``hmjax corpus from-video``).
        voice: the TTS voice; its parallel corpus must be built (``hmjax corpus parallel
            ROOT --voices NAME``).
        out_dir: where ``C1.npz``, ``C2.npz``, ``C3-1.npz`` and ``C3-2.npz`` are written.
        layout: the corpus layout (``auto``: detected).
        parallel_root: the parallel corpus (default ``ROOT/parallel`` or ``ROOT-parallel``).
        seed: seed of the LBG initialisation.
        num_workers: processes reading files and extracting features.
        progress: progress bars.

    Returns:
        ``{condition: model file}``.

    Raises:
        FileNotFoundError: no corpus, no parallel corpus or no folder of that voice in it.
        ValueError: no utterance with both natural and synthetic features.
    """
    from hmjax.data.corpus import detect_layout
    from hmjax.protocol import load_feature_set

    root = Path(root)
    layout = detect_layout(root) if layout == "auto" else layout
    fs = load_feature_set(
        root,
        parallel_root,
        layout=layout,
        voices=[voice.folder],
        num_workers=num_workers,
        progress=progress,
    )
    provenance = {"corpus": fs.corpus, "corpus_root": str(root.resolve()), "layout": layout}
    paths = {c: Path(out_dir) / f"{c}.npz" for c in CONDITIONS}
    return _train_and_save(fs, voice, paths, provenance, seed=seed, progress=progress)


def _train_and_save(fs, voice: Voice, paths, provenance: dict, *, seed: int, progress: bool):
    """Normalise ``fs`` as the protocol does (the whole corpus as training part), train every
    condition with the paper's settings, and save each to ``paths[condition]``."""
    import jax

    from hmjax._util.devices import lanes_mesh
    from hmjax.data.features import FeatureConfig, SpeechNormaliser
    from hmjax.data.formats.model import save
    from hmjax.protocol import prepare_fold
    from hmjax.protocol.config import Settings
    from hmjax.protocol.train import train_conditions

    fd = prepare_fold(fs, np.arange(len(fs)), [], mesh=lanes_mesh())  # hmjax --host-devices N
    synthetic = SpeechNormaliser.from_dict(fd.normalisers["synthetic"])
    settings = Settings(progress=progress)
    trained = train_conditions(fd, CONDITIONS, settings, jax.random.key(seed))
    provenance = {
        **provenance,
        "corpus_frames": int(sum(len(x) for x in fd.natural.train.speech)),
        "parallel_frames": int(sum(len(x) for x in fd.synthetic.train.speech)),
    }
    out = {}
    for condition, model in trained.items():
        training = {"num_states": model.num_states, "em_iterations": model.num_iters}
        if condition.startswith("C3"):
            training = {
                "num_states": model.num_states,
                "em_iterations": settings.conditions.choices()["M1"].num_iters,  # the prior
                "map_iterations": model.num_iters,
                "map_update_covs": condition == "C3-2",
                "map_prior_weight": settings.adapt.prior_weight,
            }
        meta = speak_metadata(
            voice, condition, synthetic, FeatureConfig(), {**provenance, "training": training}
        )
        path = Path(paths[condition])
        path.parent.mkdir(parents=True, exist_ok=True)
        out[condition] = save(path, jax.tree.map(np.asarray, model.params), meta)
    return out
