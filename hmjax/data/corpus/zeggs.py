"""ZEGGS reader (Ubisoft La Forge ZeroEGGS dataset, Ghorbani et al., CGF 2023).

Layout, from the repository ``ubisoft/ubisoft-laforge-ZeroEGGS`` (``README.md``, section
*ZEGGS Dataset*; ``zeggs/data_pipeline.py``, which writes the ``clean`` files;
``data/info.csv``): the extracted zip holds ``original/`` (raw takes) and ``clean/``
(audio and motion aligned and trimmed, the other speaker's audio removed)::

    data/clean/<NNN>_<Style>_<k>[_mirror]_x_<r>_<d>.bvh     60 fps, Y-up, facing +Z
                                                    .wav     16 kHz
    e.g. 001_Neutral_0_x_1_0.bvh, 067_Speech_2_x_1_0.wav, 001_Neutral_0_mirror_x_1_0.bvh

- One female actor, 67 monologue takes in 19 styles (Agreement ... Tired); ``_mirror``
  takes repeat a take's audio with left-right mirrored motion (augmentation);
  ``_x_<r>_<d>`` is the time-stretch ratio r.d of the pipeline (1.0: none).
- Skeleton ``Hips -> Spine -> Spine1 -> Spine2 -> Spine3 -> Neck -> Neck1 -> Head``
  (``data/processed_v1/data_definition.json``); the pipeline takes +Y as up and the
  joints' +Z as forward. Head motion is ``Head`` in the torso's frame.
- **No transcripts.** The release has no words (its issue trackers confirm users
  transcribe it themselves). This reader takes the words of a take from a user-supplied
  ``NAME.TextGrid`` (tier ``words``) or ``NAME.tsv`` (``start<TAB>end<TAB>word``, the GENEA
  format) beside ``NAME.wav`` — e.g. from a forced aligner run on an ASR transcript — and
  reports takes without one as excluded, saying so. A ``_mirror`` take, whose audio is
  the mirrored take's, may use that take's word file.

Speaker: ``zeggs`` (gender F) for all takes; the style is the ``emotion``. With one
speaker, speaker-disjoint folds are impossible: ``session`` is the take (``001_Neutral_0``;
``session_by="style"``: the style), so folds by session hold whole takes (or styles) out.
Mirrored and time-stretched copies are reported, not read: their audio duplicates a take's
and would leak across folds.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import NamedTuple

from hmjax._util.errors import BadInputError, Exclusion, exclusion_from_error
from hmjax.data.corpus.build import (
    DEFAULT_MAX_LENGTH_MISMATCH_S,
    check_seconds,
)
from hmjax.data.corpus.folder import read_textgrid_words
from hmjax.data.corpus.genea import read_tsv_words
from hmjax.data.corpus.records import Corpus, Word
from hmjax.data.corpus.takes import DEFAULT_SPLIT, SplitRule, Take, build_takes
from hmjax.data.features.headmotion import DEFAULT_MAX_GAP_S

__all__ = ["ZEGGS_HEAD_JOINT", "ZEGGS_SPEAKER", "ZeggsName", "find_zeggs_root", "load_zeggs"]

ZEGGS_HEAD_JOINT = "Head"
ZEGGS_SPEAKER = "zeggs"
_NAME = re.compile(r"^(\d{3})_([A-Za-z]+)_(\d+)(_mirror)?(?:_x_(\d+)_(\d+))?$")


class ZeggsName(NamedTuple):
    """A decoded ZEGGS clean file name ``<NNN>_<Style>_<k>[_mirror]_x_<r>_<d>``."""

    number: int
    style: str
    index: int
    mirrored: bool
    stretch: float

    @property
    def take(self) -> str:
        """``001_Neutral_0``: the recorded take, shared by its mirrored/stretched copies."""
        return f"{self.number:03d}_{self.style}_{self.index}"


def parse_zeggs_name(stem: str) -> ZeggsName | None:
    """Decode ``001_Neutral_0_x_1_0`` (None when the stem does not follow the convention)."""
    match = _NAME.match(stem)
    if match is None:
        return None
    number, style, index, mirror, whole, frac = match.groups()
    stretch = 1.0 if whole is None else float(f"{whole}.{frac}")
    return ZeggsName(int(number), style, int(index), mirror is not None, stretch)


def find_zeggs_root(root: str | Path) -> Path | None:
    """The ``clean`` folder, or None when ``root`` is not ZEGGS.

    Detection rule: ``root``, ``root/clean`` or ``root/data/clean`` holds a BVH named like
    the pipeline's output, ``<NNN>_<Style>_<k>[_mirror]_x_<r>_<d>.bvh``.
    """
    for here in (Path(root), Path(root) / "clean", Path(root) / "data" / "clean"):
        if here.is_dir() and any(
            "_x_" in p.stem and parse_zeggs_name(p.stem) for p in here.glob("*.bvh")
        ):
            return here
    return None


def load_zeggs(
    root: str | Path,
    *,
    include_mirrored: bool = False,
    session_by: str = "take",
    word_tier: str | None = "words",
    min_s: float = DEFAULT_SPLIT.min_s,
    max_s: float = DEFAULT_SPLIT.max_s,
    pause_s: float = DEFAULT_SPLIT.pause_s,
    split: SplitRule = DEFAULT_SPLIT,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    max_length_mismatch_s: float = DEFAULT_MAX_LENGTH_MISMATCH_S,
    num_workers: int | None = 1,
    progress: bool = True,
    keep_head: bool = True,
) -> Corpus:
    """Load ZEGGS clean takes with user-supplied word alignments, split at pauses.

    Args:
        root: the ``clean`` folder or a folder above it (see :func:`find_zeggs_root`).
        include_mirrored: also read the ``_mirror`` takes (same audio as the take they
            mirror; off by default, and reported).
        session_by: ``"take"`` (``001_Neutral_0``) or ``"style"`` (``Neutral``).
        word_tier: TextGrid tier with the words (for ``NAME.TextGrid``).
        min_s, max_s, pause_s: utterance length bounds and the pause that ends an
            utterance (override ``split``).
        split: the other cutting settings (:class:`~hmjax.data.corpus.takes.SplitRule`).
        max_gap_s: longest motion gap (NaN frames) to interpolate.
        max_length_mismatch_s: audio/motion length tolerance per utterance.
        num_workers: processes reading files (``None``: all cores).
        progress: show a progress bar.
        keep_head: keep head arrays in memory (else they reload lazily).

    Returns:
        The corpus, take by take, ids ``<file stem>_<k:03d>``; every take or stretch of words
        left out is in ``corpus.excluded`` with the reason.

    Raises:
        FileNotFoundError: no ZEGGS clean folder under ``root``.
        ValueError: a bad tolerance, split setting or ``session_by``.
    """
    clean = find_zeggs_root(root)
    if clean is None:
        raise FileNotFoundError(f"{root}: no ZEGGS clean folder (<NNN>_<Style>_<k>_x_1_0.bvh)")
    if session_by not in ("take", "style"):
        raise ValueError(f"session_by must be 'take' or 'style', got {session_by!r}")
    check_seconds(max_gap_s=max_gap_s, max_length_mismatch_s=max_length_mismatch_s)
    rule = split._replace(min_s=min_s, max_s=max_s, pause_s=pause_s).check()
    head_options = {
        "joint": ZEGGS_HEAD_JOINT,
        "reference": "auto",
        "up": "+y",
        "forward": "+z",
        "max_gap_s": max_gap_s,
    }
    stems = sorted({p.stem for p in clean.glob("*.bvh")} | {p.stem for p in clean.glob("*.wav")})
    takes: list[Take] = []
    report: list[Exclusion] = []
    for stem in stems:
        name = parse_zeggs_name(stem)
        if name is None:
            report.append(
                Exclusion(str(clean / stem), "file name is not <NNN>_<Style>_<k>_x_<r>_<d> (ZEGGS)")
            )
            continue
        if name.stretch != 1.0:
            stretched = f"time-stretched copy (x{name.stretch:g}) of {name.take}"
            report.append(Exclusion(stem, stretched))
            continue
        if name.mirrored and not include_mirrored:
            report.append(Exclusion(stem, f"mirrored copy of {name.take} (include_mirrored=False)"))
            continue
        wav, bvh = clean / f"{stem}.wav", clean / f"{stem}.bvh"
        missing = [(what, p) for what, p in (("audio", wav), ("motion", bvh)) if not p.is_file()]
        if missing:
            report.append(Exclusion(stem, f"missing file ({missing[0][0]}) [{missing[0][1]}]"))
            continue
        try:
            words, words_path = _user_words(clean, stem, word_tier)
            if words_path is None and name.mirrored:  # same audio as the take it mirrors
                words, words_path = _user_words(clean, stem.replace("_mirror", ""), word_tier)
        except BadInputError as err:
            report.append(exclusion_from_error(stem, err))
            continue
        if words_path is None:
            report.append(
                Exclusion(
                    stem,
                    "no word alignment: the ZEGGS release has no transcripts; put a "
                    f"{stem}.TextGrid or {stem}.tsv (e.g. from a forced aligner) beside "
                    f"{stem}.wav [{clean}]",
                )
            )
            continue
        takes.append(
            Take(
                stem=stem,
                speaker=ZEGGS_SPEAKER,
                session=name.take if session_by == "take" else name.style,
                gender="F",
                emotion=name.style,
                wav_path=wav,
                head_path=bvh,
                head_format="bvh",
                head_options=head_options,
                words=words,
                words_path=words_path,
            )
        )
    return build_takes(
        takes,
        report,
        rule,
        root=Path(root),
        layout="zeggs",
        max_length_mismatch_s=max_length_mismatch_s,
        num_workers=num_workers,
        progress=progress,
        keep_head=keep_head,
    )


def _user_words(
    folder: Path, stem: str, word_tier: str | None
) -> tuple[tuple[Word, ...], Path | None]:
    """Words from ``stem.TextGrid`` (first) or ``stem.tsv``; ``((), None)`` when neither."""
    grid, tsv = folder / f"{stem}.TextGrid", folder / f"{stem}.tsv"
    if grid.is_file():
        return read_textgrid_words(grid, word_tier), grid
    if tsv.is_file():
        return read_tsv_words(tsv), tsv
    return (), None
