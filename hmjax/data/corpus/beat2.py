"""BEAT2 (BEAT-X) reader: SMPL-X poses at 30 fps (Liu et al., EMAGE, CVPR 2024).

Layout, from the PantoMatrix repository (EMAGE configs ``data_path:
./BEAT2/beat_english_v2.0.0/``, ``pose_rep: smplxflame_30``, ``word_rep: textgrid``; the
loader ``dataloaders/beat_sep_lower.py``, which reads ``train_test_split.csv`` columns
``id`` and ``type`` and finds the audio in ``wave16k``; ``emage_utils/motion_io.py``, which
writes the ``.npz`` keys)::

    BEAT2/beat_english_v2.0.0/
        smplxflame_30/<id>.npz      betas (300,), poses (N, 165) = 55 SMPL-X joints x
                                    axis-angle, expressions (N, 100), trans (N, 3),
                                    model, gender, mocap_frame_rate (30)
        wave16k/<id>.wav            16 kHz audio
        textgrid/<id>.TextGrid      words (tier "words")
        train_test_split.csv        id,type   (train / val / test / additional)

``<id>`` follows BEAT's naming (``2_scott_0_1_1``, :func:`hmjax.data.corpus.beat.parse_beat_name`)
and so gives the speaker and, for speech takes, the emotion. Head motion is the SMPL-X
head joint relative to ``spine3`` (the neck and head rotations composed), read by
:func:`hmjax.data.formats.smplx.read_smplx_head` (``head_format="smplx"``).

Speakers are ``<id>_<name>``; ``session`` is the speaker, so folds by session hold whole
speakers out. Takes are split at the pauses of the TextGrid words.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable
from pathlib import Path

from hmjax._util.errors import BadInputError, Exclusion, exclusion_from_error
from hmjax.data.corpus.beat import BEAT_RECORDING_TYPES, parse_beat_name
from hmjax.data.corpus.build import (
    DEFAULT_MAX_LENGTH_MISMATCH_S,
    check_seconds,
)
from hmjax.data.corpus.folder import read_textgrid_words
from hmjax.data.corpus.records import Corpus
from hmjax.data.corpus.takes import DEFAULT_SPLIT, SplitRule, Take, build_takes
from hmjax.data.features.headmotion import DEFAULT_MAX_GAP_S

__all__ = ["BEAT2_DIRS", "find_beat2_root", "load_beat2", "read_beat2_split"]

#: Sub-folders of the release: motion, audio, words (with the file suffix).
BEAT2_DIRS = {
    "motion": ("smplxflame_30", ".npz"),
    "audio": ("wave16k", ".wav"),
    "words": ("textgrid", ".TextGrid"),
}
_RELEASE_DIR = "beat_english_v2.0.0"
_SPLIT_FILE = "train_test_split.csv"


def find_beat2_root(root: str | Path) -> Path | None:
    """The ``beat_english_v2.0.0`` folder, or None when ``root`` is not BEAT2.

    Detection rule: ``root``, ``root/beat_english_v2.0.0`` or
    ``root/BEAT2/beat_english_v2.0.0`` has a ``smplxflame_30`` folder.
    """
    for here in (Path(root), Path(root) / _RELEASE_DIR, Path(root) / "BEAT2" / _RELEASE_DIR):
        if (here / BEAT2_DIRS["motion"][0]).is_dir():
            return here
    return None


def read_beat2_split(path: str | Path) -> dict[str, str]:
    """``take id -> split type`` from ``train_test_split.csv`` (columns ``id``, ``type``).

    Raises:
        BadInputError: unreadable file or no ``id``/``type`` columns.
    """
    path = Path(path)
    try:
        rows = list(csv.DictReader(path.read_text(encoding="utf-8").splitlines()))
    except (OSError, UnicodeDecodeError) as err:
        raise BadInputError(path, f"unreadable split file ({err})") from err
    if rows and not {"id", "type"} <= set(rows[0]):
        raise BadInputError(path, f"no 'id' and 'type' columns (columns: {list(rows[0])})")
    return {r["id"].strip(): r["type"].strip() for r in rows if r.get("id")}


def load_beat2(
    root: str | Path,
    *,
    split_types: Iterable[str] | None = None,
    speakers: Iterable[int | str] | None = None,
    recording_types: Iterable[int] = (0, 1),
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
    """Load BEAT2 SMPL-X takes, split into utterances at the pauses of their words.

    Args:
        root: ``beat_english_v2.0.0`` or a folder above it (see :func:`find_beat2_root`).
        split_types: ``train_test_split.csv`` types to keep (``"train"``, ``"val"``,
            ``"test"``, ``"additional"``); all by default. Others are reported.
        speakers: speaker ids (``2`` or ``"2_scott"``); all by default.
        recording_types: BEAT name ``type`` values to keep (English speech and
            conversation by default).
        word_tier: TextGrid tier with the words.
        min_s, max_s, pause_s: utterance length bounds and the pause that ends an
            utterance (override ``split``).
        split: the other cutting settings (:class:`~hmjax.data.corpus.takes.SplitRule`).
        max_gap_s: longest motion gap (NaN frames) to interpolate.
        max_length_mismatch_s: audio/motion length tolerance per utterance.
        num_workers: processes reading files (``None``: all cores).
        progress: show a progress bar.
        keep_head: keep head arrays in memory (else they reload lazily).

    Returns:
        The corpus, take by take, ids ``<take>_<k:03d>``; every take or stretch of words
        left out is in ``corpus.excluded`` with the reason.

    Raises:
        FileNotFoundError: no BEAT2 release under ``root``.
        ValueError: a bad tolerance or split setting.
    """
    release = find_beat2_root(root)
    if release is None:
        raise FileNotFoundError(f"{root}: no BEAT2 release (smplxflame_30/) found")
    check_seconds(max_gap_s=max_gap_s, max_length_mismatch_s=max_length_mismatch_s)
    rule = split._replace(min_s=min_s, max_s=max_s, pause_s=pause_s).check()
    types = {int(t) for t in recording_types}
    keep_splits = None if split_types is None else {str(s) for s in split_types}
    wanted = None if speakers is None else {str(s).split("_")[0] for s in speakers}
    report: list[Exclusion] = []
    split_of: dict[str, str] = {}
    if (release / _SPLIT_FILE).is_file():
        try:
            split_of = read_beat2_split(release / _SPLIT_FILE)
        except BadInputError as err:
            report.append(exclusion_from_error(str(release / _SPLIT_FILE), err))
    elif keep_splits is not None:
        raise FileNotFoundError(f"{release / _SPLIT_FILE}: needed to select split_types")
    files: dict[str, dict[str, Path]] = {}
    for kind, (folder, suffix) in BEAT2_DIRS.items():
        for path in sorted((release / folder).glob(f"*{suffix}")):
            files.setdefault(path.stem, {})[kind] = path
    head_options = {"reference": "spine3", "max_gap_s": max_gap_s}
    takes: list[Take] = []
    for stem in sorted(files, key=_order):
        found = files[stem]
        name = parse_beat_name(stem)
        if name is None:
            report.append(
                Exclusion(stem, "file name is not <id>_<name>_<type>_<start>_<end> (BEAT)")
            )
            continue
        if wanted is not None and str(name.speaker_id) not in wanted:
            continue
        if name.recording_type not in types:
            language, scenario = BEAT_RECORDING_TYPES.get(name.recording_type, ("?", "?"))
            report.append(
                Exclusion(
                    stem,
                    f"recording type {name.recording_type} ({language} {scenario}) not "
                    f"selected (recording_types={sorted(types)})",
                )
            )
            continue
        if keep_splits is not None and split_of.get(stem) not in keep_splits:
            report.append(
                Exclusion(
                    stem,
                    f"split {split_of.get(stem)!r} not selected "
                    f"(split_types={sorted(keep_splits)})",
                )
            )
            continue
        missing = [k for k in BEAT2_DIRS if k not in found]
        if missing:
            folder, suffix = BEAT2_DIRS[missing[0]]
            what = {"motion": "motion", "audio": "audio", "words": "transcript"}[missing[0]]
            report.append(
                Exclusion(stem, f"missing file ({what}) [{release / folder / (stem + suffix)}]")
            )
            continue
        try:
            words = read_textgrid_words(found["words"], word_tier)
        except BadInputError as err:
            report.append(exclusion_from_error(stem, err))
            continue
        takes.append(
            Take(
                stem=stem,
                speaker=name.speaker,
                session=name.speaker,
                gender=None,
                emotion=name.emotion,
                wav_path=found["audio"],
                head_path=found["motion"],
                head_format="smplx",
                head_options=head_options,
                words=words,
                words_path=found["words"],
            )
        )
    return build_takes(
        takes,
        report,
        rule,
        root=Path(root),
        layout="beat2",
        max_length_mismatch_s=max_length_mismatch_s,
        num_workers=num_workers,
        progress=progress,
        keep_head=keep_head,
    )


def _order(stem: str) -> tuple:
    name = parse_beat_name(stem)
    if name is None:
        return (1, 0, 0, 0, 0, stem)
    return (0, name.speaker_id, name.recording_type, name.start, name.end, stem)
