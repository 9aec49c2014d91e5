"""Subtitles and plain transcripts of a video: ``NAME.srt``, ``NAME.vtt``, ``NAME.txt``.

A subtitle file is a list of :class:`Cue` s: ``[start_s, end_s)`` seconds from the start of
the video and the text shown then. The readers accept what real files contain: a UTF-8
byte-order mark, CRLF line ends, cue numbers or identifiers, WebVTT cue settings and
``NOTE`` / ``STYLE`` / ``REGION`` blocks, cues of several lines (joined with a space),
markup (``<i>``, ``<font ...>``, ``<v Speaker>``, ``<c.class>``, karaoke timestamps
``<00:00:01.500>``, ASS overrides ``{\\an8}``) and HTML entities (``&amp;``). A plain
``.txt`` transcript has no timing: its text, whitespace collapsed.
"""

from __future__ import annotations

import html
import re
from pathlib import Path
from typing import NamedTuple

from hmjax._util.errors import BadInputError

__all__ = [
    "SUBTITLE_SUFFIXES",
    "Cue",
    "clean_cue_text",
    "parse_srt",
    "parse_vtt",
    "read_plain_transcript",
    "read_subtitles",
]

#: Transcript files a video may have beside it, in order of preference.
SUBTITLE_SUFFIXES = (".srt", ".vtt", ".txt")


class Cue(NamedTuple):
    """One subtitle: ``[start_s, end_s)`` seconds of the video and its text (markup gone)."""

    start_s: float
    end_s: float
    text: str


# HH:MM:SS,mmm (SRT) or [HH:]MM:SS.mmm (WebVTT); both separators accepted in both.
_TIME = r"(?:(\d+):)?(\d{1,2}):(\d{1,2})[,.](\d{1,3})"
_TIMING = re.compile(rf"^\s*{_TIME}\s*-->\s*{_TIME}(?:\s+.*)?$")
_TAG = re.compile(r"<[^>]*>")
_ASS = re.compile(r"\{\\[^}]*\}")
_SPACE = re.compile(r"\s+")


def _seconds(hours: str | None, minutes: str, seconds: str, millis: str) -> float:
    return (
        int(hours or 0) * 3600 + int(minutes) * 60 + int(seconds) + int(millis.ljust(3, "0")) / 1000
    )


def clean_cue_text(text: str) -> str:
    """A cue's text without markup: tags and ASS overrides removed, entities decoded, lines
    joined, whitespace collapsed."""
    text = _ASS.sub("", _TAG.sub("", text))
    return _SPACE.sub(" ", html.unescape(text).replace("\u00a0", " ")).strip()


def _read_text(path: Path) -> str:
    if not path.is_file():
        raise BadInputError(path, "missing file")
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise BadInputError(path, f"unreadable file ({err.strerror})") from err
    for encoding in ("utf-8-sig", "cp1252"):
        try:
            return raw.decode(encoding)
        except UnicodeDecodeError:
            continue
    return raw.decode("latin-1")


def _parse_blocks(text: str, path: Path | None, *, vtt: bool) -> list[Cue]:
    text = text.lstrip("\ufeff").replace("\r\n", "\n").replace("\r", "\n")
    blocks = [b for b in re.split(r"\n[ \t]*\n", text) if b.strip()]
    if vtt:
        if not blocks or not blocks[0].lstrip().startswith("WEBVTT"):
            raise BadInputError(path, "not a WebVTT file (no 'WEBVTT' header)")
        blocks = blocks[1:]
    cues: list[Cue] = []
    for block in blocks:
        lines = block.strip("\n").split("\n")
        if vtt and lines[0].strip().split(" ", 1)[0] in ("NOTE", "STYLE", "REGION"):
            continue
        at = next((i for i, line in enumerate(lines[:2]) if "-->" in line), None)
        if at is None:
            raise BadInputError(path, f"cue without a timing line: {lines[0].strip()[:60]!r}")
        match = _TIMING.match(lines[at])
        if match is None:
            raise BadInputError(path, f"bad cue timing {lines[at].strip()!r}")
        g = match.groups()
        start, end = _seconds(*g[:4]), _seconds(*g[4:])
        if not end > start:
            raise BadInputError(path, f"cue ends before it starts: {lines[at].strip()!r}")
        words = clean_cue_text("\n".join(lines[at + 1 :]))
        if words:
            cues.append(Cue(start, end, words))
    if not cues:
        raise BadInputError(path, "no subtitle cue with text")
    return sorted(cues, key=lambda c: (c.start_s, c.end_s))


def parse_srt(text: str, path: str | Path | None = None) -> list[Cue]:
    """Cues of SubRip text (``path`` only names the source in errors).

    Raises:
        BadInputError: a block without a valid timing line, a cue ending before it starts,
            or no cue with text.
    """
    return _parse_blocks(text, None if path is None else Path(path), vtt=False)


def parse_vtt(text: str, path: str | Path | None = None) -> list[Cue]:
    """Cues of WebVTT text (``path`` only names the source in errors).

    Raises:
        BadInputError: no ``WEBVTT`` header, a bad timing line, or no cue with text.
    """
    return _parse_blocks(text, None if path is None else Path(path), vtt=True)


def read_plain_transcript(path: str | Path) -> str:
    """The words of a ``.txt`` transcript (whitespace collapsed, markup removed).

    Raises:
        BadInputError: missing, unreadable or empty file.
    """
    path = Path(path)
    words = clean_cue_text(_read_text(path))
    if not words:
        raise BadInputError(path, "empty transcript")
    return words


def read_subtitles(path: str | Path) -> list[Cue]:
    """Cues of a ``.srt`` or ``.vtt`` file (by suffix; a ``.srt`` holding WebVTT is read as
    WebVTT).

    Raises:
        BadInputError: unknown suffix, unreadable file, or a parse error.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".srt", ".vtt"):
        raise BadInputError(path, f"not a subtitle file (suffix {suffix!r}; need .srt or .vtt)")
    text = _read_text(path)
    if suffix == ".vtt" or text.lstrip("\ufeff \n").startswith("WEBVTT"):
        return parse_vtt(text, path)
    return parse_srt(text, path)
