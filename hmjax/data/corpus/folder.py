"""Folder corpus reader: ``NAME.wav`` + ``NAME.headpose.csv`` or ``NAME.bvh`` per utterance.

Optional per utterance: ``NAME.txt`` (transcript) and ``NAME.TextGrid`` (word intervals from
the ``words`` tier, read with praatio). Optional ``speakers.csv`` with columns ``name,
speaker[, session, gender, emotion]`` maps names to speakers; an unlisted name is its own
speaker (so speaker-mean normalisation never mixes unknown voices). This is the format of
the simulated demo corpus and of ``../shared/data/real-clips``. The file formats are those
of :mod:`hmjax.data.formats` (``NAME.bvh``: :func:`hmjax.data.formats.bvh.read_bvh`, joint
``bvh_joint``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hmjax._util.errors import BadInputError, Exclusion, exclusion_from_error
from hmjax.data.corpus.build import (
    DEFAULT_MAX_LENGTH_MISMATCH_S,
    Candidate,
    build_corpus,
    check_seconds,
)
from hmjax.data.corpus.records import Corpus, Word
from hmjax.data.features.headmotion import DEFAULT_MAX_GAP_S
from hmjax.data.formats.speakers_csv import read_speakers
from hmjax.data.formats.textgrid import read_word_tier

__all__ = ["load_folder", "read_speakers", "read_textgrid_words"]

_MOTION_SUFFIXES = {".headpose.csv": "csv", ".bvh": "bvh"}


def read_textgrid_words(path: str | Path, tier: str | None = "words") -> tuple[Word, ...]:
    """Non-empty intervals of a TextGrid word tier (``tier``, else the only interval tier).

    The format is :mod:`hmjax.data.formats.textgrid`.

    Raises:
        BadInputError: unreadable TextGrid, no such tier, or no word in it.
    """
    return tuple(Word(*w) for w in read_word_tier(path, tier))


def load_folder(
    root: str | Path,
    *,
    speakers: Mapping[str, Mapping[str, Any]] | None = None,
    word_tier: str | None = "words",
    require_words: bool = False,
    bvh_joint: str | Sequence[str] = "Head",
    csv_options: Mapping[str, Any] | None = None,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    max_length_mismatch_s: float = DEFAULT_MAX_LENGTH_MISMATCH_S,
    num_workers: int | None = 1,
    progress: bool = True,
    keep_head: bool = True,
) -> Corpus:
    """Load a folder corpus (see the module docstring for the layout).

    Args:
        root: the directory.
        speakers: ``name -> {speaker, session, gender, emotion}``; by default read from
            ``root/speakers.csv`` when present.
        word_tier: TextGrid tier with the words.
        require_words: exclude utterances without a usable TextGrid (off: a missing
            TextGrid means no word times; a broken one is still reported).
        bvh_joint: joint (or parent-first chain, e.g. ``("Neck", "Head")``) read from BVH.
        csv_options: options of :func:`hmjax.data.features.headmotion.read_headpose_csv`
            (column names).
        max_gap_s: longest motion gap to interpolate.
        max_length_mismatch_s: audio/motion length tolerance.
        num_workers: processes reading files (``None``: all cores).
        progress: show a progress bar.
        keep_head: keep head arrays in memory (else they reload lazily).

    Returns:
        The corpus, by name, with ``corpus.excluded`` listing every file left out and why
        (a bad file never stops the others).

    Raises:
        FileNotFoundError: ``root`` is not a directory.
        ValueError: a negative or NaN tolerance.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: corpus folder not found")
    check_seconds(max_gap_s=max_gap_s, max_length_mismatch_s=max_length_mismatch_s)
    report: list[Exclusion] = []
    if speakers is None:
        speakers = {}
        if (root / "speakers.csv").is_file():
            try:
                speakers = read_speakers(root / "speakers.csv")
            except BadInputError as err:
                report.append(exclusion_from_error(str(root / "speakers.csv"), err))
    wavs = {p.stem: p for p in sorted(root.glob("*.wav"))}
    motions: dict[str, list[Path]] = {}
    for suffix in _MOTION_SUFFIXES:
        for p in sorted(root.glob(f"*{suffix}")):
            motions.setdefault(p.name[: -len(suffix)], []).append(p)
    for name in sorted(set(motions) - set(wavs)):
        report.append(Exclusion(name, f"head motion without audio: no {name}.wav [{root}]"))
    candidates = []
    for name, wav in wavs.items():
        found = motions.get(name, [])
        if not found:
            report.append(
                Exclusion(name, f"no head-motion file ({name}.headpose.csv or {name}.bvh) [{root}]")
            )
            continue
        head_path = found[0]  # .headpose.csv before .bvh when both exist
        fmt = next(f for s, f in _MOTION_SUFFIXES.items() if head_path.name.endswith(s))
        options: dict[str, Any] = {"max_gap_s": max_gap_s}
        if fmt == "bvh":
            options["joint"] = bvh_joint if isinstance(bvh_joint, str) else list(bvh_joint)
        else:
            options.update(
                {
                    k: (list(v) if isinstance(v, tuple) else v)
                    for k, v in (csv_options or {}).items()
                }
            )
        words: tuple[Word, ...] = ()
        grid = root / f"{name}.TextGrid"
        if grid.is_file():
            try:
                words = read_textgrid_words(grid, word_tier)
            except BadInputError as err:
                report.append(exclusion_from_error(name, err))
                continue
        elif require_words:
            report.append(Exclusion(name, f"missing file [{grid}]"))
            continue
        text_file = root / f"{name}.txt"
        try:
            transcript = text_file.read_text(errors="replace").strip() if text_file.exists() else ""
        except OSError as err:
            report.append(Exclusion(name, f"unreadable transcript ({err.strerror}) [{text_file}]"))
            continue
        if not transcript and words:
            transcript = " ".join(w.word for w in words)
        meta = speakers.get(name, {})
        candidates.append(
            Candidate(
                id=name,
                speaker=str(meta.get("speaker") or name),
                session=str(meta.get("session") or ""),
                gender=meta.get("gender") or None,
                emotion=meta.get("emotion") or None,
                wav_path=wav,
                transcript=transcript,
                words=words,
                head_path=head_path,
                head_format=fmt,
                head_options=options,
                words_path=grid if words else None,
            )
        )
    return build_corpus(
        candidates,
        report,
        root=root,
        layout="folder",
        max_length_mismatch_s=max_length_mismatch_s,
        num_workers=num_workers,
        progress=progress,
        keep_head=keep_head,
    )
