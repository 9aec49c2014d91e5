"""Speaker/session-disjoint folds, the validation split, and per-fold normalisation.

Sec. 5.1 of Sadoughi & Busso (2016): parameters are chosen on an 80 % / 20 %
speaker-disjoint train/validation split, and Table 1 comes from cross-validation whose
folds share no speaker (IEMOCAP: one session, i.e. two speakers, per fold). Every
normaliser is fitted on the training part only (Sec. 3.2 speaker normalisation; Sec. 4.1
per-voice synthetic normalisation, fitted again per fold with
:func:`hmjax.data.features.fit_synthetic_normaliser`, not the corpus-wide one the parallel
builder stores). A test speaker's mean is taken from that speaker's own speech (never its
head motion), as the paper normalises every speaker by its own mean; synthetic test speech
uses the voice statistics of the training part.

:func:`prepare_fold` returns ``FoldData(natural=Split(train=Part, test=Part),
synthetic=Split(...))``; :func:`pack_fold` packs the parts that a set of conditions uses,
once per fold, so every condition and state count reuses the same batches.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from hmjax.jdbn.batching import Batch, Layout, bucket, pack
from hmjax.jdbn.emissions import featurize
from hmjax.protocol.data import NEUTRAL, FeatureSet

__all__ = [
    "FoldData",
    "Packed",
    "Part",
    "Split",
    "make_folds",
    "pack_fold",
    "pack_part",
    "prepare_fold",
    "validation_split",
]


def make_folds(fs: FeatureSet, num_folds: int = 5, *, by: str = "speaker") -> list[np.ndarray]:
    """Test indices of the CV folds.

    Args:
        fs: the data.
        num_folds: number of folds (not used with ``by="session"``).
        by: ``speaker``: ``num_folds`` folds disjoint in speakers (and in sessions if
            possible: with at least ``num_folds`` sessions, each speaker in one of them,
            whole sessions are dealt to folds,
            largest first, to the fold with the fewest frames so far; otherwise whole
            speakers are); ``session``: leave one session out, one fold per session in
            sorted order (IEMOCAP: 5 folds of 2 speakers); ``take``: whole sessions (takes,
            styles) dealt to ``num_folds`` folds that may share speakers (a one-speaker
            corpus).

    Raises:
        ValueError: fewer sessions/speakers than folds, or an unknown rule.
    """
    if by == "session":
        sessions = np.asarray(fs.sessions)
        unique = sorted(set(fs.sessions))
        if len(unique) < 2:
            raise ValueError(f"leave-one-session-out needs >= 2 sessions, the corpus has {unique}")
        return [np.flatnonzero(sessions == s) for s in unique]
    if by == "take":
        groups = fs.sessions
    elif by == "speaker":
        # Whole sessions only where they nest the speakers (each speaker in one session).
        nested = len(set(zip(fs.speakers, fs.sessions, strict=True))) == len(set(fs.speakers))
        groups = fs.sessions if nested and len(set(fs.sessions)) >= num_folds else fs.speakers
    else:
        raise ValueError(f"unknown fold rule {by!r}; expected session, speaker or take")
    unique = sorted(set(groups))
    if len(unique) < num_folds:
        what = "takes/sessions" if by == "take" else "speakers"
        raise ValueError(
            f"{num_folds} {by}-disjoint folds need >= {num_folds} {what}, the corpus "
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
    fs: FeatureSet, fraction: float = 0.2, seed: int = 0, *, by: str = "speaker"
) -> tuple[np.ndarray, np.ndarray]:
    """(train, validation) indices, speaker-disjoint, validation ~``fraction`` of frames.

    Speakers are drawn in a random order (``seed``) into validation until it holds at least
    ``fraction`` of the frames; at least one speaker is on each side. With ``by="take"``
    (a one-speaker corpus) whole sessions (takes) are drawn instead of speakers.
    """
    labels = fs.sessions if by == "take" else fs.speakers
    unit = "take" if by == "take" else "speaker"
    groups = sorted(set(labels))
    if len(groups) < 2:
        raise ValueError(f"a {unit}-disjoint validation split needs >= 2 {unit}s")
    frames = {s: 0 for s in groups}
    for s, x in zip(labels, fs.natural, strict=True):
        frames[s] += len(x)
    order = np.random.default_rng(seed).permutation(len(groups))
    total, chosen, held = sum(frames.values()), set(), 0
    for i in order[:-1]:
        if held >= fraction * total:
            break
        chosen.add(groups[i])
        held += frames[groups[i]]
    is_val = np.array([s in chosen for s in labels])
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


class Packed(NamedTuple):
    """A packed data set: the batch, where each sequence sits, and the EM features (``None``
    for speech only)."""

    batch: Batch
    layout: Layout
    features: Any
    mesh: Any = None


@dataclass(frozen=True, eq=False)
class Part:
    """Normalised sequences of one side of a split, and what they are.

    Attributes:
        speech: speech ``(T_i, 6)`` per item.
        head: the original head angles ``(T_i, 3)`` (degrees) of each item.
        ids: the utterance of each item.
        voices: the TTS voice of each item (``""`` for natural speech).
        packed: the items packed as the protocol uses them (:func:`pack_fold`: training
            parts with head and EM features, test parts speech only), or ``None``.
    """

    speech: list[np.ndarray]
    head: list[np.ndarray]
    ids: list[str]
    voices: list[str]
    packed: Packed | None = None

    def __len__(self) -> int:
        return len(self.speech)


@dataclass(frozen=True, eq=False)
class Split:
    """The training and test parts of one kind of speech in a fold."""

    train: Part
    test: Part


@dataclass(frozen=True, eq=False)
class FoldData:
    """Normalised training and test data of one fold (:func:`prepare_fold`).

    Attributes:
        natural: natural speech with the original head, one item per utterance.
        synthetic: the parallel corpus: one item per (utterance, voice), both voices'
            versions of a sentence sharing the original head motion.
        normalisers: the fitted normalisers (``natural``, ``synthetic``) as dicts.
        lane_length: lane length of every packed part (one for all folds: fewer shapes
            to compile).
        mesh: the devices every packed part's lanes are sharded over
            (:func:`hmjax._util.devices.lanes_mesh`; ``None``: one device), and so the ones its
            training runs on.
    """

    natural: Split
    synthetic: Split
    normalisers: dict
    lane_length: int
    mesh: Any = None

    def tested_on(self, condition: str) -> Split:
        """The speech a condition is tested with: natural for M1, else the parallel corpus."""
        return self.natural if condition == "M1" else self.synthetic


#: Conditions whose model is the natural one (M1, C1) or adapts it (C3-1, C3-2).
USES_NATURAL_MODEL = frozenset({"M1", "C1", "C3-1", "C3-2"})
#: Conditions trained or adapted on the parallel corpus.
USES_PARALLEL_CORPUS = frozenset({"C2", "C3-1", "C3-2"})


def pack_part(part: Part, lane_length: int, *, with_head: bool, mesh=None) -> Part:
    """``part`` with :attr:`Part.packed` set: packed into lanes of ``lane_length`` frames
    (sharded over ``mesh``), with the head and its EM features (training) or speech only
    (synthesis)."""
    head = part.head if with_head else None
    batch, layout = pack(part.speech, head, lane_length=lane_length, mesh=mesh)
    features = featurize(batch) if with_head else None
    return replace(part, packed=Packed(batch, layout, features, mesh))


def pack_fold(fd: FoldData, conditions: Sequence[str], *, test: bool = True) -> FoldData:
    """``fd`` with the parts that ``conditions`` train on (and, with ``test``, are tested
    on) packed; parts already packed are kept.

    Packing once per fold lets every state count of the grid and every condition reuse the
    same batches (and, for training, their quadratic features).
    """
    wanted = set(conditions)

    def packed(part: Part, needed: bool, with_head: bool) -> Part:
        if not needed or part.packed is not None:
            return part
        return pack_part(part, fd.lane_length, with_head=with_head, mesh=fd.mesh)

    def split(old: Split, train: bool, tested: bool) -> Split:
        return Split(packed(old.train, train, True), packed(old.test, test and tested, False))

    return replace(
        fd,
        natural=split(fd.natural, bool(wanted & USES_NATURAL_MODEL), "M1" in wanted),
        synthetic=split(fd.synthetic, bool(wanted & USES_PARALLEL_CORPUS), bool(wanted - {"M1"})),
    )


def _synthetic_items(fs: FeatureSet, index: Sequence[int]):
    items = []
    for v, column in fs.synthetic.items():
        for i in index:
            if column[i] is not None:
                items.append((i, v, column[i]))
    return items


def prepare_fold(
    fs: FeatureSet,
    train: Sequence[int],
    test: Sequence[int],
    *,
    mesh=None,
    shared_speakers: bool = False,
) -> FoldData:
    """Fit the normalisers on ``train`` and apply them to both parts; ``mesh``: the
    devices the parts will be packed and trained on (:attr:`FoldData.mesh`).

    The parts must not share speakers unless ``shared_speakers`` (folds by take of a
    one-speaker corpus); a test speaker also in training keeps its training statistics.
    """
    from hmjax.data.features import fit_speaker_normaliser, fit_synthetic_normaliser

    train, test = list(train), list(test)
    trained = set(fs.speakers[i] for i in train)
    if not shared_speakers and trained & set(fs.speakers[i] for i in test):
        raise ValueError("training and test parts share speakers")
    natural = fit_speaker_normaliser(
        [fs.natural[i] for i in train], [fs.speakers[i] for i in train]
    )
    for s in sorted(set(fs.speakers[i] for i in test) - trained):
        natural = natural.with_group(s, [fs.natural[i] for i in test if fs.speakers[i] == s])
    neutral = [i for i in train if (fs.emotions[i] or "").lower() in NEUTRAL] or train
    syn_train = _synthetic_items(fs, train)
    if not syn_train and fs.synthetic:
        raise ValueError("the training part has no synthetic speech")
    synthetic = None
    if syn_train:  # a corpus without a parallel corpus (natural only) has no voices
        synthetic = fit_synthetic_normaliser(
            [x for _, _, x in syn_train],
            [v for _, v, _ in syn_train],
            natural,
            [fs.natural[i] for i in neutral],
            [fs.speakers[i] for i in neutral],
        )
    syn_test = _synthetic_items(fs, test)
    nat = lambda idx: [natural.apply(fs.natural[i], fs.speakers[i]) for i in idx]

    def natural_part(idx):
        return Part(nat(idx), [fs.head[i] for i in idx], [fs.ids[i] for i in idx], [""] * len(idx))

    def synthetic_part(items):
        return Part(
            [synthetic.apply(x, v) for _, v, x in items],
            [fs.head[i] for i, _, _ in items],
            [fs.ids[i] for i, _, _ in items],
            [v for _, v, _ in items],
        )

    return FoldData(
        natural=Split(natural_part(train), natural_part(test)),
        synthetic=Split(synthetic_part(syn_train), synthetic_part(syn_test)),
        normalisers={
            "natural": natural.to_dict(),
            "synthetic": synthetic.to_dict() if synthetic is not None else None,
        },
        lane_length=bucket(max(32, max(len(x) for x in fs.natural)), 3),
        mesh=mesh,
    )
