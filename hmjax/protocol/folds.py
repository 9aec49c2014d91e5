"""Speaker/session-disjoint folds, the validation split, and per-fold normalisation.

Sec. 5.1 of Sadoughi & Busso (2016): parameters are chosen on an 80 % / 20 %
speaker-disjoint train/validation split, and Table 1 comes from cross-validation whose
folds share no speaker (IEMOCAP: one session, i.e. two speakers, per fold). Every
normaliser is fitted on the training part only (Sec. 3.2 speaker normalisation; Sec. 4.1
per-voice synthetic normalisation, fitted again per fold with
:func:`hmjax.features.fit_synthetic_normaliser`, not the corpus-wide one the parallel
builder stores). A test speaker's mean is taken from that speaker's own speech (never its
head motion), as the paper normalises every speaker by its own mean; synthetic test speech
uses the voice statistics of the training part.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from hmjax.batching import bucket
from hmjax.protocol.data import NEUTRAL, FeatureSet

__all__ = ["FoldData", "make_folds", "prepare_fold", "validation_split"]


def make_folds(fs: FeatureSet, num_folds: int = 5) -> list[np.ndarray]:
    """Test indices of ``num_folds`` folds, disjoint in speakers (and sessions if possible).

    With at least ``num_folds`` sessions, whole sessions are dealt to folds (largest first,
    to the fold with the fewest frames so far); otherwise whole speakers are.

    Raises:
        ValueError: fewer sessions and speakers than folds.
    """
    groups = fs.sessions if len(set(fs.sessions)) >= num_folds else fs.speakers
    unique = sorted(set(groups))
    if len(unique) < num_folds:
        raise ValueError(
            f"{num_folds} speaker-disjoint folds need >= {num_folds} speakers, the corpus "
            f"has {len(unique)} ({unique})"
        )
    frames = {g: 0 for g in unique}
    for g, x in zip(groups, fs.natural, strict=True):
        frames[g] += len(x)
    load = np.zeros(num_folds)
    assignment = {}
    for g in sorted(unique, key=lambda g: (-frames[g], g)):
        f = int(np.argmin(load))
        assignment[g] = f
        load[f] += frames[g]
    labels = np.array([assignment[g] for g in groups])
    return [np.flatnonzero(labels == f) for f in range(num_folds)]


def validation_split(
    fs: FeatureSet, fraction: float = 0.2, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """(train, validation) indices, speaker-disjoint, validation ~``fraction`` of frames.

    Speakers are drawn in a random order (``seed``) into validation until it holds at least
    ``fraction`` of the frames; at least one speaker is on each side.
    """
    speakers = sorted(set(fs.speakers))
    if len(speakers) < 2:
        raise ValueError("a speaker-disjoint validation split needs >= 2 speakers")
    frames = {s: 0 for s in speakers}
    for s, x in zip(fs.speakers, fs.natural, strict=True):
        frames[s] += len(x)
    order = np.random.default_rng(seed).permutation(len(speakers))
    total, chosen, held = sum(frames.values()), set(), 0
    for i in order[:-1]:
        if held >= fraction * total:
            break
        chosen.add(speakers[i])
        held += frames[speakers[i]]
    is_val = np.array([s in chosen for s in fs.speakers])
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


@dataclass
class FoldData:
    """Normalised training and test sequences of one fold (lists of numpy arrays).

    Synthetic items are (utterance, voice) pairs: both voices' versions of a sentence are
    separate training and test items sharing the original head motion.
    """

    train_natural: list[np.ndarray]
    train_head: list[np.ndarray]
    train_synthetic: list[np.ndarray]
    train_synthetic_head: list[np.ndarray]
    test_ids: list[str]
    test_natural: list[np.ndarray]
    test_head: list[np.ndarray]
    test_synthetic: list[np.ndarray]
    test_synthetic_head: list[np.ndarray]
    test_synthetic_ids: list[str]
    test_synthetic_voices: list[str]
    normalisers: dict
    lane_length: int | None = None
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def cached(self, key, make):
        """``make()``, computed once per fold and ``key`` (packed batches, metric
        references) and kept with the fold."""
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    def packed(self, speech: str, head: str | None = None) -> Packed:
        """The sequences of attribute ``speech`` (with ``head``) packed once per fold and
        kept: every state count of the grid and every condition reuses the same batch
        (and, for training, its quadratic features). Lanes are ``lane_length`` long."""

        def make():
            from hmjax.batching import pack
            from hmjax.emissions import featurize

            batch, layout = pack(
                getattr(self, speech),
                None if head is None else getattr(self, head),
                lane_length=self.lane_length,
            )
            return Packed(batch, layout, None if head is None else featurize(batch))

        return self.cached(("packed", speech, head), make)


class Packed(NamedTuple):
    """A packed data set: the batch, where each sequence sits, and the EM features."""

    batch: Any
    layout: Any
    features: Any


def _synthetic_items(fs: FeatureSet, index: Sequence[int]):
    items = []
    for v, column in fs.synthetic.items():
        for i in index:
            if column[i] is not None:
                items.append((i, v, column[i]))
    return items


def prepare_fold(fs: FeatureSet, train: Sequence[int], test: Sequence[int]) -> FoldData:
    """Fit the normalisers on ``train`` and apply them to both parts."""
    from hmjax.features import fit_speaker_normaliser, fit_synthetic_normaliser

    train, test = list(train), list(test)
    if set(fs.speakers[i] for i in train) & set(fs.speakers[i] for i in test):
        raise ValueError("training and test parts share speakers")
    natural = fit_speaker_normaliser(
        [fs.natural[i] for i in train], [fs.speakers[i] for i in train]
    )
    for s in sorted(set(fs.speakers[i] for i in test)):
        natural = natural.with_group(s, [fs.natural[i] for i in test if fs.speakers[i] == s])
    neutral = [i for i in train if (fs.emotions[i] or "").lower() in NEUTRAL] or train
    syn_train = _synthetic_items(fs, train)
    if not syn_train:
        raise ValueError("the training part has no synthetic speech")
    synthetic = fit_synthetic_normaliser(
        [x for _, _, x in syn_train],
        [v for _, v, _ in syn_train],
        natural,
        [fs.natural[i] for i in neutral],
        [fs.speakers[i] for i in neutral],
    )
    syn_test = _synthetic_items(fs, test)
    nat = lambda idx: [natural.apply(fs.natural[i], fs.speakers[i]) for i in idx]
    return FoldData(
        train_natural=nat(train),
        train_head=[fs.head[i] for i in train],
        train_synthetic=[synthetic.apply(x, v) for _, v, x in syn_train],
        train_synthetic_head=[fs.head[i] for i, _, _ in syn_train],
        test_ids=[fs.ids[i] for i in test],
        test_natural=nat(test),
        test_head=[fs.head[i] for i in test],
        test_synthetic=[synthetic.apply(x, v) for _, v, x in syn_test],
        test_synthetic_head=[fs.head[i] for i, _, _ in syn_test],
        test_synthetic_ids=[fs.ids[i] for i, _, _ in syn_test],
        test_synthetic_voices=[v for _, v, _ in syn_test],
        normalisers={"natural": natural.to_dict(), "synthetic": synthetic.to_dict()},
        # One lane length for every part of every fold: fewer shapes to compile.
        lane_length=bucket(max(32, max(len(x) for x in fs.natural)), 3),
    )
