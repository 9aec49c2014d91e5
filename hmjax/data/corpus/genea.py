"""GENEA Challenge 2023 (and 2022) reader: Talking With Hands dyads, main agent only.

Layout of 2023, from the challenge's dataset README ("GENEA Challenge 2023", repository
``genea-workshop/genea_challenge_2023``, ``dataset/README.md``, sections *Folder structure*
and *Data normalization*)::

    genea2023_dataset/                          (or the folder holding trn/ val/ tst/)
        trn/ val/ tst/
            metadata.csv          prefix, main-agent_id, main-agent_has_fingers,
                                  interloctr_id, interloctr_has_fingers
            main-agent/{bvh,wav,tsv}/<split>_2023_v0_<NNN>_main-agent.{bvh,wav,tsv}
            interloctr/{bvh,wav,tsv}/<split>_2023_v0_<NNN>_interloctr.{bvh,wav,tsv}

- BVH at 30 fps, Y-up, root-normalised to face +Z (right-handed); the Talking With Hands
  skeleton's head joint is ``b_head`` (``b_root -> b_spine0..3 -> b_neck0 -> b_head``).
  Head motion is ``b_head`` in the torso's frame (``reference="auto"``).
- TSV: one interval per line, ``start<TAB>end<TAB>text`` (seconds); some intervals hold
  more than one word (filled pauses, contractions written out): they are split into words
  with the interval shared in proportion to the words' lengths. Punctuation around a word
  is dropped. An empty TSV (two in the 2023 train split) means no speech.
- The test split ships no main-agent BVH: those takes are reported (missing motion).
- Only ``main-agent`` files are read (the interlocutor's are that person's side of the
  same dyad; the 2023 train split repeats each dyad with the roles swapped, so every
  actor still appears as a main agent).

2022 (``dataset_v1/{trn,val,tst}/{bvh,wav,tsv}/<split>_2022_v1_<NNN>.*`` with
``<split>_metadata.csv``; one speaker per file) differs only in that flatter layout and is
read the same way. Its metadata columns are not documented where this was written: the
speaker id is taken as the first whole-number field after the prefix.

Speakers are the metadata's numeric actor ids (``"17"``); ``session`` is the speaker, so
folds by session hold whole speakers out. Takes (about a minute each) are split at the
pauses of the TSV words (:mod:`hmjax.data.corpus.takes`).
"""

from __future__ import annotations

import csv
import re
from collections.abc import Iterable
from pathlib import Path

from hmjax._util.errors import BadInputError, Exclusion, exclusion_from_error
from hmjax.data.corpus.build import (
    DEFAULT_MAX_LENGTH_MISMATCH_S,
    check_seconds,
)
from hmjax.data.corpus.records import Corpus, Word
from hmjax.data.corpus.takes import DEFAULT_SPLIT, SplitRule, Take, build_takes
from hmjax.data.features.headmotion import DEFAULT_MAX_GAP_S

__all__ = [
    "GENEA_HEAD_JOINT",
    "GENEA_SPLITS",
    "find_genea_root",
    "load_genea",
    "read_genea_metadata",
    "read_tsv_words",
]

GENEA_SPLITS = ("trn", "val", "tst")
GENEA_HEAD_JOINT = "b_head"
_MAIN = "main-agent"
_RELEASE_DIRS = ("genea2023_dataset", "dataset_v1")
_KINDS = {"bvh": ".bvh", "wav": ".wav", "tsv": ".tsv"}
_EDGE_PUNCTUATION = re.compile(r"^[^\w']+|[^\w']+$")


def read_tsv_words(path: str | Path) -> tuple[Word, ...]:
    """Word intervals of a GENEA transcript (``start<TAB>end<TAB>text`` per line).

    A line with several words is split into words sharing its interval in proportion to
    their lengths; punctuation around words is dropped; a blank text is skipped.

    Raises:
        BadInputError: missing/unreadable file, a malformed line, a word ending before it
            starts, or no word at all.
    """
    path = Path(path)
    if not path.is_file():
        raise BadInputError(path, "missing file")
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as err:
        raise BadInputError(path, f"unreadable transcript ({err.strerror})") from err
    words: list[Word] = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        parts = line.split("\t")
        if len(parts) < 3:
            raise BadInputError(path, f"line {number}: expected start<TAB>end<TAB>text")
        try:
            start, end = float(parts[0]), float(parts[1])
        except ValueError:
            raise BadInputError(path, f"line {number}: start/end are not numbers") from None
        if not (start == start and end == end) or end < start:  # NaN or reversed
            raise BadInputError(path, f"line {number}: interval {start}-{end} s is not valid")
        tokens = [_EDGE_PUNCTUATION.sub("", t) for t in "\t".join(parts[2:]).split()]
        tokens = [t for t in tokens if t]
        if not tokens:
            continue
        total = sum(len(t) for t in tokens)
        at = start
        for token in tokens:
            stop = at + (end - start) * len(token) / total
            words.append(Word(token, at, stop))
            at = stop
    if not words:
        raise BadInputError(path, "no words in the transcript")
    return tuple(words)


def read_genea_metadata(path: str | Path) -> dict[str, str]:
    """``prefix -> main speaker id`` from a split's metadata file (2023 or 2022 layout).

    A header line, when present, is skipped (its second field is not a number).

    Raises:
        BadInputError: the file cannot be read.
    """
    path = Path(path)
    try:
        rows = list(csv.reader(path.read_text(encoding="utf-8").splitlines()))
    except (OSError, UnicodeDecodeError) as err:
        raise BadInputError(path, f"unreadable metadata ({err})") from err
    out = {}
    for row in rows:
        fields = [f.strip() for f in row]
        ids = [f for f in fields[1:] if f.isdigit()]
        if fields and fields[0] and ids:
            out[fields[0]] = str(int(ids[0]))
    return out


def find_genea_root(root: str | Path) -> Path | None:
    """The folder holding the split folders, or None when ``root`` is not GENEA.

    Detection rule: ``root`` (or ``root/genea2023_dataset``, ``root/dataset_v1``) has a
    ``trn``, ``val`` or ``tst`` folder with a ``main-agent`` folder (2023) or with ``wav``
    and ``tsv`` folders (2022).
    """
    for here in (Path(root), *(Path(root) / d for d in _RELEASE_DIRS)):
        for split in GENEA_SPLITS:
            if (here / split / _MAIN).is_dir() or (
                (here / split / "wav").is_dir() and (here / split / "tsv").is_dir()
            ):
                return here
    return None


def load_genea(
    root: str | Path,
    *,
    splits: Iterable[str] = GENEA_SPLITS,
    speakers: Iterable[int | str] | None = None,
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
    """Load the main agent's takes of a GENEA 2023 (or 2022) release, split at pauses.

    Args:
        root: the dataset folder (see :func:`find_genea_root`).
        splits: which of ``trn``, ``val``, ``tst`` to read (missing ones are skipped).
        speakers: actor ids to keep (``17`` or ``"17"``); all by default.
        min_s, max_s, pause_s: utterance length bounds and the pause that ends an
            utterance (override ``split``).
        split: the other cutting settings (:class:`~hmjax.data.corpus.takes.SplitRule`).
        max_gap_s: longest motion gap (NaN frames) to interpolate.
        max_length_mismatch_s: audio/motion length tolerance per utterance.
        num_workers: processes reading files (``None``: all cores).
        progress: show a progress bar.
        keep_head: keep head arrays in memory (else they reload lazily).

    Returns:
        The corpus, split by split and take by take, ids ``<take stem>_<k:03d>``
        (``trn_2023_v0_000_main-agent_000``), with every take or stretch of words left out
        in ``corpus.excluded``.

    Raises:
        FileNotFoundError: ``root`` has no GENEA split folder.
        ValueError: a bad tolerance, split setting or split name.
    """
    release = find_genea_root(root)
    if release is None:
        raise FileNotFoundError(f"{root}: no GENEA split folder (trn/ val/ tst/) found")
    check_seconds(max_gap_s=max_gap_s, max_length_mismatch_s=max_length_mismatch_s)
    rule = split._replace(min_s=min_s, max_s=max_s, pause_s=pause_s).check()
    splits = tuple(splits)
    unknown = [s for s in splits if s not in GENEA_SPLITS]
    if unknown:
        raise ValueError(f"unknown GENEA split(s) {unknown}; expected some of {GENEA_SPLITS}")
    wanted = None if speakers is None else {str(int(s)) for s in speakers}
    head_options = {
        "joint": GENEA_HEAD_JOINT,
        "reference": "auto",
        "up": "+y",
        "forward": "+z",
        "max_gap_s": max_gap_s,
    }
    takes: list[Take] = []
    report: list[Exclusion] = []
    for name in splits:
        split_dir = release / name
        if not split_dir.is_dir():
            continue
        agent_dir = split_dir / _MAIN if (split_dir / _MAIN).is_dir() else split_dir
        meta_path = next(
            (
                p
                for p in (split_dir / "metadata.csv", split_dir / f"{name}_metadata.csv")
                if p.is_file()
            ),
            None,
        )
        metadata: dict[str, str] = {}
        if meta_path is None:
            report.append(Exclusion(str(split_dir), "no metadata.csv (speaker ids unknown)"))
        else:
            try:
                metadata = read_genea_metadata(meta_path)
            except BadInputError as err:
                report.append(exclusion_from_error(str(meta_path), err))
        files: dict[str, dict[str, Path]] = {}
        for kind, suffix in _KINDS.items():
            for path in sorted((agent_dir / kind).glob(f"*{suffix}")):
                files.setdefault(path.stem, {})[kind] = path
        for stem, found in sorted(files.items()):
            missing = [k for k in _KINDS if k not in found]
            if missing:
                path = agent_dir / missing[0] / f"{stem}{_KINDS[missing[0]]}"
                what = {"bvh": "motion", "wav": "audio", "tsv": "transcript"}[missing[0]]
                report.append(Exclusion(stem, f"missing file ({what}) [{path}]"))
                continue
            prefix = stem[: -len(_MAIN) - 1] if stem.endswith(f"_{_MAIN}") else stem
            speaker = metadata.get(stem) or metadata.get(prefix)
            if speaker is None:
                report.append(
                    Exclusion(stem, f"not in the split's metadata (speaker unknown) [{meta_path}]")
                )
                continue
            if wanted is not None and speaker not in wanted:
                continue
            try:
                words = read_tsv_words(found["tsv"])
            except BadInputError as err:
                report.append(exclusion_from_error(stem, err))
                continue
            takes.append(
                Take(
                    stem=stem,
                    speaker=speaker,
                    session=speaker,
                    gender=None,
                    emotion=None,
                    wav_path=found["wav"],
                    head_path=found["bvh"],
                    head_format="bvh",
                    head_options=head_options,
                    words=words,
                    words_path=found["tsv"],
                )
            )
    return build_takes(
        takes,
        report,
        rule,
        root=Path(root),
        layout="genea",
        max_length_mismatch_s=max_length_mismatch_s,
        num_workers=num_workers,
        progress=progress,
        keep_head=keep_head,
    )
