"""Praat TextGrid word tiers (``NAME.TextGrid``): word intervals in seconds, read with praatio.

The corpus builders write one interval tier ``words`` (long TextGrid format, blank
intervals between the words); the reader takes a named tier, or the only interval tier.
Words are ``(word, start_s, end_s)`` triples, seconds from the start of the audio.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from praatio import textgrid

from hmjax._util.errors import BadInputError
from hmjax._util.files import atomic_path

__all__ = ["read_word_tier", "write_word_tier"]


def write_word_tier(
    path: str | Path,
    words: Iterable[tuple[str, float, float]],
    duration_s: float,
    *,
    tier: str = "words",
) -> Path:
    """Write ``(word, start_s, end_s)`` intervals as a one-tier TextGrid, atomically.

    Intervals without duration are left out; the tier spans ``0`` to ``duration_s`` (or to
    the last word's end, when later).

    Returns:
        the path written.
    """
    path = Path(path)
    entries = [(float(s), float(e), str(w)) for w, s, e in words if e > s]
    end = max([duration_s] + [e for _, e, _ in entries])
    grid = textgrid.Textgrid()
    grid.addTier(textgrid.IntervalTier(tier, entries, 0.0, end))
    with atomic_path(path) as tmp:
        grid.save(tmp, format="long_textgrid", includeBlankSpaces=True)
    return path


def read_word_tier(path: str | Path, tier: str | None = "words") -> list[tuple[str, float, float]]:
    """Non-empty intervals of a TextGrid word tier (``tier``, else the only interval tier).

    Returns:
        ``(word, start_s, end_s)`` per non-blank interval, labels stripped, in file order.

    Raises:
        BadInputError: unreadable TextGrid, no such tier, or no word in it.
    """
    path = Path(path)
    try:
        grid = textgrid.openTextgrid(str(path), includeEmptyIntervals=False)
    except Exception as err:
        raise BadInputError(path, f"unreadable TextGrid ({err})") from err
    names = list(grid.tierNames)
    interval_tiers = [n for n in names if type(grid.getTier(n)).__name__ == "IntervalTier"]
    if tier in names:
        chosen = tier
    elif len(interval_tiers) == 1:
        chosen = interval_tiers[0]
    else:
        raise BadInputError(path, f"no word tier {tier!r} (tiers: {names})")
    words = [
        (e.label.strip(), float(e.start), float(e.end))
        for e in grid.getTier(chosen).entries
        if e.label.strip()
    ]
    if not words:
        raise BadInputError(path, f"no words in tier {chosen!r}")
    return words
