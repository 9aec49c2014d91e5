"""IEMOCAP reader for the official release layout (Busso et al., 2008).

Per session ``SessionN``:

- ``sentences/wav/<dialog>/<utt>.wav`` - the utterance audio (16 kHz);
- ``sentences/MOCAP_head/<dialog>/<utt>.txt`` - head rotation at 120 fps (two header lines;
  ``Frame Time pitch roll yaw tra_x tra_y tra_z``);
- ``sentences/ForcedAlignment/<dialog>/<utt>.wdseg`` - word segmentation, 10 ms frames
  relative to the utterance (header ``SFrm EFrm SegAScr Word``; last line ``Total score``);
- ``dialog/transcriptions/<dialog>.txt`` - ``UTT [start-end]: text``;
- ``dialog/EmoEvaluation/<dialog>.txt`` - ``[start - end]<TAB>UTT<TAB>emotion<TAB>[v, a, d]``.

Only the actor who wears the markers has head motion: the letter after ``SesNN`` in the
dialog name (``Ses01F_impro01``: the female). Utterances of the other actor
(``Ses01F_impro01_M000``) are excluded and reported as such. Speakers are ``Ses01F``,
``Ses01M``, ... (10 speakers in 5 sessions).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path

from hmjax._util.errors import BadInputError, Exclusion, exclusion_from_error
from hmjax.data.corpus.build import (
    DEFAULT_MAX_LENGTH_MISMATCH_S,
    Candidate,
    build_corpus,
    check_seconds,
)
from hmjax.data.corpus.records import Corpus, Word
from hmjax.data.features.headmotion import DEFAULT_MAX_GAP_S

__all__ = [
    "load_iemocap",
    "read_emotions",
    "read_transcriptions",
    "read_wdseg",
]

# Silence, sentence-boundary and noise tokens of the forced alignment (not words).
_NON_WORD = re.compile(r"^(<s>|</s>|<sil>|\+\+.*\+\+|\[.*\])$", re.IGNORECASE)
_TRANSCRIPT_LINE = re.compile(r"^(\S+)\s+\[\s*([\d.]+)\s*-\s*([\d.]+)\s*\]\s*:\s?(.*)$")
_EMOTION_LINE = re.compile(r"^\[\s*([\d.]+)\s*-\s*([\d.]+)\s*\]\s+(\S+)\s+(\S+)\s+\[")
_WDSEG_FRAME_S = 0.01


def read_wdseg(path: str | Path) -> tuple[Word, ...]:
    """Word intervals of an IEMOCAP ``.wdseg`` file, in seconds from the utterance start.

    Frames are 10 ms; a word spans ``SFrm * 0.01`` to ``(EFrm + 1) * 0.01`` seconds.
    ``<s>``, ``</s>``, ``<sil>`` and ``++noise++``-style tokens are skipped; pronunciation
    variants ``WORD(2)`` become ``WORD``.

    Raises:
        BadInputError: missing/unreadable file, a word ending before it starts, or no word.
    """
    path = Path(path)
    if not path.is_file():
        raise BadInputError(path, "missing file")
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError as err:
        raise BadInputError(path, f"unreadable word segmentation ({err})") from err
    words = []
    for number, line in enumerate(lines, start=1):
        parts = line.split()
        if len(parts) < 4 or not (parts[0].isdigit() and parts[1].isdigit()):
            continue  # header, "Total score" line, blank lines
        token = parts[3]
        if _NON_WORD.match(token):
            continue
        start, end = int(parts[0]), int(parts[1])
        if end < start:
            raise BadInputError(path, f"word {token!r} ends before it starts (line {number})")
        word = re.sub(r"\(\d+\)$", "", token)
        words.append(Word(word, start * _WDSEG_FRAME_S, (end + 1) * _WDSEG_FRAME_S))
    if not words:
        raise BadInputError(path, "no words in the forced alignment")
    return tuple(words)


def read_transcriptions(path: str | Path) -> dict[str, str]:
    """``utterance id -> text`` from a dialog transcription (``UTT [start-end]: text``).

    Raises:
        BadInputError: the file cannot be read.
    """
    out = {}
    for line in _read_lines(path):
        match = _TRANSCRIPT_LINE.match(line.strip())
        if match:
            out[match.group(1)] = match.group(4).strip()
    return out


def read_emotions(path: str | Path) -> dict[str, str]:
    """``utterance id -> categorical emotion code`` from a dialog's EmoEvaluation file.

    A missing file gives ``{}`` (no labels).

    Raises:
        BadInputError: the file exists but cannot be read.
    """
    path = Path(path)
    if not path.exists():
        return {}
    out = {}
    for line in _read_lines(path):
        match = _EMOTION_LINE.match(line.strip())
        if match:
            out[match.group(3)] = match.group(4)
    return out


def load_iemocap(
    root: str | Path,
    sessions: Iterable[int | str] | None = None,
    *,
    exclude: Iterable[str] | str | Path | None = None,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    max_length_mismatch_s: float = DEFAULT_MAX_LENGTH_MISMATCH_S,
    require_words: bool = True,
    num_workers: int | None = 1,
    progress: bool = True,
    keep_head: bool = True,
) -> Corpus:
    """Load IEMOCAP utterances with the head motion of the marker wearer.

    Args:
        root: the release directory holding ``Session1`` ... ``Session5``.
        sessions: session numbers or names (``1`` or ``"Session1"``); all found by default.
        exclude: utterance ids to leave out (e.g. the overlapped-speech list), or a text
            file with one id per line (``#`` comments allowed). Each is reported.
        max_gap_s: longest dropped-marker gap to interpolate (longer: excluded, reported).
        max_length_mismatch_s: audio/motion length tolerance (beyond: excluded, reported;
            within: both trimmed to the shorter).
        require_words: exclude utterances without a usable forced alignment (the parallel
            corpus needs word times); when False they are kept with no words.
        num_workers: processes reading files (``None``: all cores).
        progress: show a progress bar.
        keep_head: keep head arrays in memory (else they reload lazily).

    Returns:
        The corpus, in session/dialog/utterance order, with ``corpus.excluded`` listing
        every utterance left out and why.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: IEMOCAP root directory not found")
    check_seconds(max_gap_s=max_gap_s, max_length_mismatch_s=max_length_mismatch_s)
    session_dirs = _session_dirs(root, sessions)
    excluded_ids = _read_exclusions(exclude)
    candidates: list[Candidate] = []
    report: list[Exclusion] = []
    referenced: set[str] = set()
    for session_dir in session_dirs:
        if not session_dir.is_dir():
            report.append(Exclusion(str(session_dir), "missing session directory"))
            continue
        transcription_dir = session_dir / "dialog" / "transcriptions"
        dialog_files = sorted(transcription_dir.glob("*.txt"))
        if not dialog_files:
            report.append(Exclusion(str(transcription_dir), "no dialog transcriptions"))
        for transcript_file in dialog_files:
            dialog = transcript_file.stem
            try:
                texts = read_transcriptions(transcript_file)
            except BadInputError as err:  # its wavs are reported below as unreferenced
                report.append(exclusion_from_error(str(transcript_file), err))
                continue
            try:
                emotions = read_emotions(session_dir / "dialog" / "EmoEvaluation" / f"{dialog}.txt")
            except BadInputError as err:  # the utterances stay, without labels
                report.append(exclusion_from_error(str(err.path), err))
                emotions = {}
            wearer = dialog[5] if len(dialog) > 5 else ""
            for utt_id in sorted(texts):
                referenced.add(utt_id)
                gender = utt_id.rsplit("_", 1)[-1][:1]
                if gender != wearer:
                    report.append(
                        Exclusion(
                            utt_id,
                            f"not the marker wearer (in {dialog} the "
                            f"{'female' if wearer == 'F' else 'male'} wears the markers)",
                        )
                    )
                    continue
                if utt_id in excluded_ids:
                    report.append(Exclusion(utt_id, "on the exclusion list (overlapped speech)"))
                    continue
                sentences = session_dir / "sentences"
                wdseg = sentences / "ForcedAlignment" / dialog / f"{utt_id}.wdseg"
                try:
                    words = read_wdseg(wdseg)
                except BadInputError as err:
                    if require_words:
                        report.append(exclusion_from_error(utt_id, err))
                        continue
                    words = ()
                candidates.append(
                    Candidate(
                        id=utt_id,
                        speaker=utt_id[:5] + gender,  # e.g. Ses01F
                        session=session_dir.name,
                        gender=gender,
                        emotion=emotions.get(utt_id),
                        wav_path=sentences / "wav" / dialog / f"{utt_id}.wav",
                        transcript=texts[utt_id],
                        words=words,
                        head_path=sentences / "MOCAP_head" / dialog / f"{utt_id}.txt",
                        head_format="iemocap",
                        head_options={"max_gap_s": max_gap_s},
                        words_path=wdseg if words else None,
                    )
                )
        # Audio no transcription refers to would otherwise vanish without a word.
        for wav in sorted((session_dir / "sentences" / "wav").glob("*/*.wav")):
            if wav.stem not in referenced:
                report.append(Exclusion(str(wav), "not in any dialog transcription"))
    return build_corpus(
        candidates,
        report,
        root=root,
        layout="iemocap",
        max_length_mismatch_s=max_length_mismatch_s,
        num_workers=num_workers,
        progress=progress,
        keep_head=keep_head,
    )


def _read_lines(path: str | Path) -> list[str]:
    try:
        return Path(path).read_text(errors="replace").splitlines()
    except OSError as err:
        raise BadInputError(path, f"unreadable file ({err.strerror})") from err


def _session_dirs(root: Path, sessions: Iterable[int | str] | None) -> list[Path]:
    if sessions is None:
        found = sorted(
            (p for p in root.iterdir() if re.fullmatch(r"Session\d+", p.name) and p.is_dir()),
            key=lambda p: int(p.name[7:]),
        )
        if not found:
            raise FileNotFoundError(f"{root}: no SessionN directories (is this IEMOCAP?)")
        return found
    names = [f"Session{int(s)}" if str(s).isdigit() else str(s) for s in sessions]
    return [root / name for name in names]


def _read_exclusions(exclude: Iterable[str] | str | Path | None) -> set[str]:
    if exclude is None:
        return set()
    if isinstance(exclude, str | Path):
        path = Path(exclude)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: exclusion list not found")
        lines = (line.split("#", 1)[0].strip() for line in path.read_text().splitlines())
        return {line for line in lines if line}
    return {str(e) for e in exclude}
