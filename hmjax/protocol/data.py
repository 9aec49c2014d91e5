"""The data of the protocol: natural speech, original head and aligned synthetic speech.

A :class:`FeatureSet` holds raw (unnormalised) features per utterance: the natural speech
``(T, 6)``, the original head angles ``(T, 3)`` in degrees, and for each TTS voice of the
parallel corpus the time-aligned synthetic speech ``(T, 6)`` of the same sentence (Sec. 4.1),
which shares the original head motion. Normalisation is fitted per fold
(:mod:`hmjax.protocol.folds`), never here.

Sources:

- :func:`load_feature_set`: a corpus of any layout :func:`hmjax.data.corpus.load_corpus` reads
  (the SIMULATED demo corpus, a folder, IEMOCAP, BEAT, GENEA, ZEGGS, BEAT2) and its
  parallel corpus as :func:`hmjax.data.parallel.builder.build_parallel_corpus` writes it;
  features through :func:`hmjax.data.features.extract_corpus` (cached).
- :func:`simulate_feature_set`: features sampled from a random jDBN plus a fixed per-voice
  distortion playing "TTS prosody", for tests and the protocol benchmark (labelled
  ``simulated-features``); no audio involved.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hmjax.data.formats.names import safe_name

__all__ = ["FeatureSet", "load_feature_set", "merge_feature_sets", "simulate_feature_set"]

NEUTRAL = ("neu", "neutral")


@dataclass
class FeatureSet:
    """Per-utterance raw features of a corpus and its parallel corpus.

    Attributes:
        ids, speakers, sessions, emotions: one entry per utterance.
        natural: natural speech, ``(T_i, 6)`` each.
        head: original head angles, ``(T_i, 3)`` degrees each.
        synthetic: voice -> per-utterance aligned synthetic speech ``(T_i, 6)``, or None
            where the parallel corpus lacks that utterance.
        corpus: label written to every result row (``simulated`` for the demo corpus).
        excluded: (item, reason) of everything left out while loading.
    """

    ids: list[str]
    speakers: list[str]
    sessions: list[str]
    emotions: list[str | None]
    natural: list[np.ndarray]
    head: list[np.ndarray]
    synthetic: dict[str, list[np.ndarray | None]]
    corpus: str = "corpus"
    excluded: list[tuple[str, str]] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def voices(self) -> list[str]:
        return list(self.synthetic)

    @property
    def num_frames(self) -> int:
        return int(sum(len(x) for x in self.natural))

    def subset(self, index: Sequence[int]) -> FeatureSet:
        """The utterances at ``index`` (in that order)."""
        index = list(index)
        pick = lambda xs: [xs[i] for i in index]
        return FeatureSet(
            pick(self.ids),
            pick(self.speakers),
            pick(self.sessions),
            pick(self.emotions),
            pick(self.natural),
            pick(self.head),
            {v: pick(xs) for v, xs in self.synthetic.items()},
            self.corpus,
            list(self.excluded),
        )

    def summary(self) -> str:
        minutes = self.num_frames / 120.0 / 60.0
        return (
            f"{self.corpus}: {len(self)} utterances, {minutes:.1f} min, "
            f"{len(set(self.speakers))} speakers, {len(set(self.sessions))} sessions, "
            f"voices {self.voices}; {len(self.excluded)} excluded"
        )


def _voice_dirs(parallel_root: Path) -> list[Path]:
    return sorted(
        p for p in parallel_root.iterdir() if p.is_dir() and (p / "speakers.csv").is_file()
    )


def load_feature_set(
    root: str | Path,
    parallel_root: str | Path | None = None,
    *,
    layout: str = "folder",
    reader_options: Mapping[str, Any] | None = None,
    sessions: Sequence[int | str] = (),
    max_utterances: int | None = None,
    voices: Sequence[str] | None = None,
    cache_dir: str | Path | None = None,
    corpus_label: str | None = None,
    num_workers: int | None = None,
    progress: bool = True,
    max_length_mismatch: int = 12,
    parallel: bool = True,
) -> FeatureSet:
    """Load a corpus and its parallel corpus into a :class:`FeatureSet`.

    Args:
        root: the natural corpus, read with :func:`hmjax.data.corpus.load_corpus`.
        parallel_root: the parallel corpus (``ROOT/parallel`` for the demo corpus, else
            ``ROOT-parallel``, where ``hmjax corpus parallel ROOT`` writes it); every
            sub-folder with a ``speakers.csv`` is a voice.
        layout: the corpus layout (``folder``, ``iemocap``, ``beat`` ...;
            :data:`hmjax.data.corpus.LAYOUTS`).
        reader_options: more options of the layout's reader (e.g. IEMOCAP ``exclude``).
        sessions: keep these sessions only (:func:`hmjax.data.corpus.load_corpus`: IEMOCAP
            ``1``/``"Session1"``, BEAT/BEAT2/GENEA speakers, else session names); empty: all.
        max_utterances: keep at most this many utterances, dealt in turn from each speaker
            so every fold keeps data (the others are listed as excluded); ``None``: all.
        voices: voice folder names to use (default all).
        cache_dir: feature cache (default ``<parallel_root>/features-cache``, the one the
            builder and the demo generator fill).
        corpus_label: label of the rows; default ``simulated`` when ``root`` holds the demo
            corpus manifest, the layout name for a release (``iemocap`` ...), else the folder
            name.
        num_workers: processes for reading and extraction.
        progress: progress bars.
        max_length_mismatch: synthetic and natural lengths may differ by this many frames
            (then both are cut to the shorter); larger mismatches are excluded and reported.
        parallel: read the parallel corpus; ``False``: natural speech only (``synthetic``
            is empty; the feature cache defaults to ``ROOT/features-cache``).

    Raises:
        FileNotFoundError: ``root`` or ``parallel_root`` is missing, or it holds no voice.
        ValueError: an unknown layout or reader option, or no usable utterance.
    """
    from hmjax.data.corpus import load_corpus, load_folder
    from hmjax.data.features import extract_corpus

    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"corpus folder {root} does not exist")
    if parallel_root is None:
        parallel_root = root / "parallel"
        if not parallel_root.is_dir():
            parallel_root = root.parent / f"{root.name}-parallel"
    parallel_root = Path(parallel_root)
    if parallel and not parallel_root.is_dir():
        only = f" --sessions {' '.join(map(str, sessions))}" if sessions else ""
        raise FileNotFoundError(
            f"parallel corpus {parallel_root} does not exist; build it first with "
            f"`hmjax corpus parallel {root}{only}`"
        )
    if cache_dir is not None:
        cache = Path(cache_dir)
    else:
        cache = (parallel_root if parallel else root) / "features-cache"
    if corpus_label is None:
        demo = (root / "hmjax_demo_corpus.json").is_file()
        corpus_label = "simulated" if demo else layout if layout != "folder" else root.name
    corpus = load_corpus(
        root,
        layout,
        sessions=list(sessions) or None,
        num_workers=num_workers,
        progress=progress,
        keep_head=False,
        **dict(reader_options or {}),
    )
    corpus, capped = _at_most(corpus, max_utterances)
    natural = extract_corpus(
        corpus, cache_dir=cache / "natural", num_workers=num_workers, progress=progress
    )
    excluded = [(str(e[0]), str(e[1])) for e in natural.excluded] + capped
    dirs = _voice_dirs(parallel_root) if parallel else []
    if voices is not None and parallel:
        wanted = set(voices)
        dirs = [d for d in dirs if d.name in wanted]
        missing = wanted - {d.name for d in dirs}
        if missing:
            raise FileNotFoundError(f"voices {sorted(missing)} not found in {parallel_root}")
    if parallel and not dirs:
        raise FileNotFoundError(f"no voice folder (with speakers.csv) in {parallel_root}")
    # A voice folder names each sentence by its file name, the safe form of the id.
    index = {safe_name(u.id): k for k, u in enumerate(natural.utterances)}
    synthetic: dict[str, list[np.ndarray | None]] = {}
    for folder in dirs:
        vcorpus = load_folder(folder, num_workers=num_workers, progress=progress, keep_head=False)
        feats = extract_corpus(
            vcorpus, cache_dir=cache / folder.name, num_workers=num_workers, progress=progress
        )
        excluded += [(f"{folder.name}/{e[0]}", str(e[1])) for e in feats.excluded]
        column: list[np.ndarray | None] = [None] * len(index)
        for u in feats.utterances:
            k = index.get(u.id)
            if k is None:
                continue
            column[k] = u.speech
        synthetic[folder.name] = column
    ids, speakers, sessions, emotions, nat, head = [], [], [], [], [], []
    syn: dict[str, list] = {v: [] for v in synthetic}
    for k, u in enumerate(natural.utterances):
        lengths = [len(u.speech)] + [len(c[k]) for c in synthetic.values() if c[k] is not None]
        if parallel and all(c[k] is None for c in synthetic.values()):
            excluded.append((u.id, "no synthetic version in the parallel corpus"))
            continue
        if max(lengths) - min(lengths) > max_length_mismatch:
            excluded.append((u.id, f"synthetic/natural lengths differ: {lengths} frames"))
            continue
        t = min(lengths)
        ids.append(u.id)
        speakers.append(u.speaker)
        sessions.append(u.session)
        emotions.append(u.emotion)
        nat.append(np.asarray(u.speech[:t], np.float64))
        head.append(np.asarray(u.head[:t], np.float64))
        for v, c in synthetic.items():
            syn[v].append(None if c[k] is None else np.asarray(c[k][:t], np.float64))
    if not ids:
        what = "both natural and synthetic features" if parallel else "usable features"
        raise ValueError(f"no utterance of {root} has {what}")
    return FeatureSet(ids, speakers, sessions, emotions, nat, head, syn, corpus_label, excluded)


def merge_feature_sets(sets: Sequence[FeatureSet], label: str) -> FeatureSet:
    """One :class:`FeatureSet` of several (e.g. two folders of clips) with the same voices.

    Raises:
        ValueError: an utterance id appears twice, or the sets have different voices.
    """
    voices = {tuple(sorted(fs.synthetic)) for fs in sets}
    if len(voices) > 1:
        raise ValueError(f"the corpora have different TTS voices: {sorted(voices)}")
    ids = [i for fs in sets for i in fs.ids]
    if len(set(ids)) != len(ids):
        twice = sorted({i for i in ids if ids.count(i) > 1})
        raise ValueError(f"utterance ids appear in more than one corpus: {twice[:5]}")
    join = lambda name: [x for fs in sets for x in getattr(fs, name)]
    synthetic = {v: [x for fs in sets for x in fs.synthetic[v]] for v in sets[0].synthetic}
    return FeatureSet(
        ids,
        join("speakers"),
        join("sessions"),
        join("emotions"),
        join("natural"),
        join("head"),
        synthetic,
        label,
        join("excluded"),
    )


def _at_most(corpus, max_utterances: int | None):
    """``corpus`` cut to ``max_utterances`` taken in turn from each speaker (in session
    order, so every session and speaker keeps data), and the exclusions of the rest."""
    if max_utterances is None or len(corpus) <= max_utterances:
        return corpus, []
    by_speaker: dict[tuple[str, str], list] = {}
    for u in corpus:
        by_speaker.setdefault((u.session, u.speaker), []).append(u)
    queues = [iter(us) for _, us in sorted(by_speaker.items())]
    kept: set[str] = set()
    while len(kept) < max_utterances:
        for queue in queues:
            u = next(queue, None)
            if u is not None and len(kept) < max_utterances:
                kept.add(u.id)
    reason = f"left out by data.max_utterances={max_utterances}"
    return corpus.select(kept), [(u.id, reason) for u in corpus if u.id not in kept]


def simulate_feature_set(
    seed: int = 0,
    *,
    num_utterances: int = 200,
    num_sessions: int = 5,
    speakers_per_session: int = 2,
    median_s: float = 3.5,
    max_s: float = 15.0,
    num_states: int = 8,
    voices: Sequence[str] = ("voice-a", "voice-b"),
    fps: float = 120.0,
) -> FeatureSet:
    """Features sampled from a random sticky jDBN, with a per-voice "TTS" distortion.

    Natural speech and head come from one jDBN (6 + 3 dims; per-speaker speech offsets so
    speaker normalisation matters); each voice's synthetic speech is a fixed affine map of
    the natural speech (mixing and flattening dimensions, shifting the mean) plus smooth
    noise, so a natural-speech model is mismatched on it while the head motion stays the
    original. Lengths are lognormal (median ``median_s``), as in IEMOCAP. Labelled
    ``simulated-features``.
    """
    rng = np.random.default_rng(seed)
    k, ds, dh = num_states, 6, 3
    sticky = 0.97
    trans = rng.dirichlet(np.ones(k), k) * (1 - sticky) + sticky * np.eye(k)
    jump = trans * (1 - np.eye(k))
    jump /= jump.sum(1, keepdims=True)
    speech_means = rng.normal(size=(k, ds)) * 1.5
    head_means = rng.normal(size=(k, dh)) * 6.0

    def covs(d, scale):
        a = rng.normal(size=(k, d, d)) * 0.4
        return (a @ np.swapaxes(a, -1, -2) + 0.3 * np.eye(d)) * scale

    speech_covs, head_covs = covs(ds, 1.0), covs(dh, 4.0)
    chol_s, chol_h = np.linalg.cholesky(speech_covs), np.linalg.cholesky(head_covs)
    distort = {}
    for v in voices:
        mix = np.eye(ds) * rng.uniform(0.4, 0.9, ds) + rng.normal(scale=0.35, size=(ds, ds))
        distort[v] = (mix, rng.normal(size=ds) * 2.0)
    speakers = [
        f"S{s + 1:02d}{'FM'[j % 2]}"
        for s in range(num_sessions)
        for j in range(speakers_per_session)
    ]
    offsets = {s: rng.normal(size=ds) * 0.8 for s in speakers}
    emotions = ("neu", "hap", "ang", "sad")
    lengths = np.clip(
        np.round(fps * rng.lognormal(np.log(median_s), 0.5, num_utterances)), 24, fps * max_s
    ).astype(int)
    ids, spk, ses, emo, nat, head = [], [], [], [], [], []
    syn: dict[str, list] = {v: [] for v in voices}
    for i, t in enumerate(lengths):
        s = speakers[i % len(speakers)]
        # The chain as runs: geometric durations, then a jump off the diagonal.
        runs, state, filled = [], int(rng.integers(k)), 0
        while filled < t:
            d = int(rng.geometric(1.0 - trans[state, state]))
            runs.append((state, d))
            filled += d
            state = int(rng.choice(k, p=jump[state]))
        z = np.repeat([r[0] for r in runs], [r[1] for r in runs])[:t]
        x = speech_means[z] + np.einsum("tij,tj->ti", chol_s[z], rng.normal(size=(t, ds)))
        h = head_means[z] + np.einsum("tij,tj->ti", chol_h[z], rng.normal(size=(t, dh)))
        ids.append(f"{s}_{i:05d}")
        spk.append(s)
        ses.append(f"Session{speakers.index(s) // speakers_per_session + 1}")
        emo.append(emotions[i % len(emotions)])
        nat.append(x + offsets[s])
        head.append(h)
        for v, (mix, shift) in distort.items():
            noise = np.cumsum(rng.normal(scale=0.05, size=(t, ds)), axis=0)
            syn[v].append(x @ mix + shift + noise - noise.mean(0))
    return FeatureSet(ids, spk, ses, emo, nat, head, syn, "simulated-features")
