"""BEAT reader for the v0.2.1 BVH release (Liu et al., ECCV 2022).

Layout and conventions, from the dataset's README ("BEAT: Body-Expression-Audio-Text
Dataset", PantoMatrix repository ``scripts/BEAT_2022/readme_beat.md``) and its loaders
(``scripts/BEAT_2022/dataloaders/beat.py``)::

    beat_english_v0.2.1/            (the zip may nest a second beat_english_v0.2.1/)
        <speaker id>/<id>_<name>_<type>_<start>_<end>.bvh        120 fps motion, 75 joints
                                                       .wav      16 kHz audio
                                                       .TextGrid words (tier "words")
                                                       .json     60 fps blendshapes (unused)
                                                       .csv      emotion intervals (unused)
                                                       .txt      semantic labels (unused)

- ``1_wayne_0_1_1``: speaker id 1, name ``wayne``; ``type`` 0 English speech, 1 English
  conversation, 2/3 Chinese, 4/5 Spanish, 6/7 Japanese (speech/conversation); ``start``
  and ``end`` are sequence ids (1-118 for speech, 1-12 for conversation).
- Emotion: speech sequences 1-64 neutral, 65-72 happiness, 73-80 anger, 81-86 sadness,
  87-94 contempt, 95-102 surprise, 103-110 fear, 111-118 disgust; conversations are
  labelled neutral. A take whose sequence range spans two emotions gets none.
- Skeleton: ``Hips -> Spine -> Spine1 -> Spine2 -> Spine3 -> Neck -> Neck1 -> Head``
  (the loaders' ``beat_joints`` table). Head motion is ``Head`` in the torso's frame
  (``reference="auto"``); the README gives the axes as Blender's (Z-up, Y-forward), so the
  BVH axes are detected from the rest pose (``up``/``forward`` ``"auto"``).

Speakers are ``<id>_<name>`` (``2_scott``); ``session`` is the speaker, so folds by
session hold whole speakers out. Gender is not in the release's file names: None. Takes
(about a minute of speech, ten for conversations) are split at the pauses of the
TextGrid words (:mod:`hmjax.data.corpus.takes`).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path
from typing import NamedTuple

from hmjax._util.errors import BadInputError, Exclusion, exclusion_from_error
from hmjax.data.corpus.build import (
    DEFAULT_MAX_LENGTH_MISMATCH_S,
    check_seconds,
)
from hmjax.data.corpus.folder import read_textgrid_words
from hmjax.data.corpus.records import Corpus
from hmjax.data.corpus.takes import DEFAULT_SPLIT, SplitRule, Take, build_takes
from hmjax.data.features.headmotion import DEFAULT_MAX_GAP_S

__all__ = [
    "BEAT_EMOTIONS",
    "BEAT_HEAD_JOINT",
    "BEAT_RECORDING_TYPES",
    "BeatName",
    "find_beat_root",
    "load_beat",
    "parse_beat_name",
]

#: ``type`` field of a BEAT take name -> (language, scenario).
BEAT_RECORDING_TYPES = {
    0: ("english", "speech"),
    1: ("english", "conversation"),
    2: ("chinese", "speech"),
    3: ("chinese", "conversation"),
    4: ("spanish", "speech"),
    5: ("spanish", "conversation"),
    6: ("japanese", "speech"),
    7: ("japanese", "conversation"),
}
#: Emotion of the speech sequences: (first id, last id, label), from the README.
BEAT_EMOTIONS = (
    (0, 64, "neutral"),
    (65, 72, "happiness"),
    (73, 80, "anger"),
    (81, 86, "sadness"),
    (87, 94, "contempt"),
    (95, 102, "surprise"),
    (103, 110, "fear"),
    (111, 118, "disgust"),
)
BEAT_HEAD_JOINT = "Head"
_RELEASE_DIR = "beat_english_v0.2.1"
_NAME = re.compile(r"^(\d+)_([A-Za-z]+)_(\d+)_(\d+)_(\d+)$")
_SUFFIXES = (".bvh", ".wav", ".TextGrid")


class BeatName(NamedTuple):
    """A decoded BEAT take name ``<id>_<name>_<type>_<start>_<end>``."""

    speaker_id: int
    name: str
    recording_type: int
    start: int
    end: int

    @property
    def speaker(self) -> str:
        """``<id>_<name>``, e.g. ``2_scott``."""
        return f"{self.speaker_id}_{self.name}"

    @property
    def language(self) -> str | None:
        return BEAT_RECORDING_TYPES.get(self.recording_type, (None, None))[0]

    @property
    def scenario(self) -> str | None:
        """``"speech"`` or ``"conversation"`` (None for an unknown type)."""
        return BEAT_RECORDING_TYPES.get(self.recording_type, (None, None))[1]

    @property
    def emotion(self) -> str | None:
        """The README's label: by sequence id for speech, neutral for conversation."""
        if self.scenario == "conversation":
            return "neutral"
        if self.scenario != "speech":
            return None
        for first, last, label in BEAT_EMOTIONS:
            if first <= self.start <= last and first <= self.end <= last:
                return label
        return None


def parse_beat_name(stem: str) -> BeatName | None:
    """Decode ``1_wayne_0_65_65`` (None when the stem does not follow the convention)."""
    match = _NAME.match(stem)
    if match is None:
        return None
    sid, name, rtype, start, end = match.groups()
    return BeatName(int(sid), name.lower(), int(rtype), int(start), int(end))


def find_beat_root(root: str | Path) -> Path | None:
    """The directory holding the speaker folders, or None when ``root`` is not BEAT.

    Detection rule: ``root`` (or ``root/beat_english_v0.2.1``, nested up to twice) has a
    numeric sub-folder holding a ``<id>_<name>_<type>_<start>_<end>.bvh`` file.
    """
    here = Path(root)
    for _ in range(3):
        if not here.is_dir():
            return None
        for sub in sorted(p for p in here.iterdir() if p.is_dir() and p.name.isdigit()):
            if any(parse_beat_name(f.stem) for f in sub.glob("*.bvh")):
                return here
        here = here / _RELEASE_DIR
    return None


def load_beat(
    root: str | Path,
    *,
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
    """Load BEAT takes, split into utterances at the pauses of their words.

    Args:
        root: ``beat_english_v0.2.1`` (or a folder above it; see :func:`find_beat_root`).
        speakers: speaker ids (``2`` or ``"2"``) or folder names to read; all by default.
        recording_types: name ``type`` values to keep (default English speech and
            conversation; the TTS voices of the parallel corpus are English). Others are
            reported.
        word_tier: TextGrid tier with the words.
        min_s, max_s, pause_s: utterance length bounds and the pause that ends an
            utterance (override ``split``; :class:`~hmjax.data.corpus.takes.SplitRule`).
        split: the other cutting settings.
        max_gap_s: longest motion gap (NaN frames) to interpolate.
        max_length_mismatch_s: audio/motion length tolerance per utterance.
        num_workers: processes reading files (``None``: all cores).
        progress: show a progress bar.
        keep_head: keep head arrays in memory (else they reload lazily).

    Returns:
        The corpus, speaker by speaker and take by take, ids ``<take>_<k:03d>``; every take
        or stretch of words left out is in ``corpus.excluded`` with the reason.

    Raises:
        FileNotFoundError: ``root`` holds no BEAT speaker folder.
        ValueError: a bad tolerance or split setting.
    """
    release = find_beat_root(root)
    if release is None:
        raise FileNotFoundError(
            f"{root}: no BEAT speaker folder (<id>/<id>_<name>_<type>_<a>_<b>.bvh) found"
        )
    check_seconds(max_gap_s=max_gap_s, max_length_mismatch_s=max_length_mismatch_s)
    rule = split._replace(min_s=min_s, max_s=max_s, pause_s=pause_s).check()
    types = {int(t) for t in recording_types}
    wanted = None if speakers is None else {str(s).split("_")[0] for s in speakers}
    head_options = {
        "joint": BEAT_HEAD_JOINT,
        "reference": "auto",
        "up": "auto",
        "forward": "auto",
        "max_gap_s": max_gap_s,
    }
    takes: list[Take] = []
    report: list[Exclusion] = []
    speaker_dirs = sorted(
        (p for p in release.iterdir() if p.is_dir() and p.name.isdigit()), key=lambda p: int(p.name)
    )
    for speaker_dir in speaker_dirs:
        if wanted is not None and speaker_dir.name not in wanted:
            continue
        for stem, files in _takes(speaker_dir).items():
            name = parse_beat_name(stem)
            if name is None:
                report.append(
                    Exclusion(
                        str(speaker_dir / stem),
                        "file name is not <id>_<name>_<type>_<start>_<end> (BEAT convention)",
                    )
                )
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
            missing = [s for s in _SUFFIXES if s not in files]
            if missing:
                path = speaker_dir / f"{stem}{missing[0]}"
                what = {".bvh": "motion", ".wav": "audio", ".TextGrid": "transcript"}
                report.append(Exclusion(stem, f"missing file ({what[missing[0]]}) [{path}]"))
                continue
            try:
                words = read_textgrid_words(files[".TextGrid"], word_tier)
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
                    wav_path=files[".wav"],
                    head_path=files[".bvh"],
                    head_format="bvh",
                    head_options=head_options,
                    words=words,
                    words_path=files[".TextGrid"],
                )
            )
    return build_takes(
        takes,
        report,
        rule,
        root=Path(root),
        layout="beat",
        max_length_mismatch_s=max_length_mismatch_s,
        num_workers=num_workers,
        progress=progress,
        keep_head=keep_head,
    )


def _takes(folder: Path) -> dict[str, dict[str, Path]]:
    """``stem -> {suffix: path}`` of the BVH, wav and TextGrid files of a speaker folder."""
    out: dict[str, dict[str, Path]] = {}
    for path in sorted(folder.iterdir()):
        if path.is_file() and path.suffix in _SUFFIXES:
            out.setdefault(path.stem, {})[path.suffix] = path
    return dict(sorted(out.items(), key=lambda kv: _order(kv[0])))


def _order(stem: str) -> tuple:
    name = parse_beat_name(stem)
    return (0, name.recording_type, name.start, name.end) if name else (1, stem)
