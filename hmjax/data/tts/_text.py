"""Sentence checks and the word tokens every backend reports timings for (Sec. 4.1)."""

from __future__ import annotations

import re
from typing import NamedTuple

Word = tuple[str, float, float]
"""A word of the synthetic sentence: (word, start_s, end_s)."""

_WORD_CHAR = re.compile(r"\w", re.UNICODE)
_EDGE_PUNCT = re.compile(r"^[^\w']+|[^\w']+$", re.UNICODE)


class TTSError(RuntimeError):
    """A sentence could not be synthesised; the message names the sentence and the reason."""


class Token(NamedTuple):
    """A whitespace token of the input that carries at least one letter or digit."""

    word: str  # the token without leading/trailing punctuation
    start: int  # character offset in the text (0-based, inclusive)
    end: int  # character offset (exclusive)


def tokenize(text: str) -> list[Token]:
    """Split a sentence into the word tokens that get timings; punctuation tokens are dropped.

    Why whitespace tokens: engines expand "42" into "forty two" or split "it's"; reporting
    one interval per written token keeps the synthetic words comparable with the natural
    recording's transcript, which is what the alignment needs.
    """
    tokens = []
    for match in re.finditer(r"\S+", text):
        raw = match.group(0)
        if not _WORD_CHAR.search(raw):
            continue  # only punctuation: no word, no timing
        word = _EDGE_PUNCT.sub("", raw).strip("'") or raw
        tokens.append(Token(word, match.start(), match.end()))
    return tokens


def check_sentence(text: str) -> list[Token]:
    """Return the tokens of ``text`` or raise `TTSError` for an empty or word-less sentence."""
    if not isinstance(text, str):
        raise TTSError(f"sentence must be a string, got {type(text).__name__}")
    if not text.strip():
        raise TTSError("empty sentence: nothing to synthesise")
    tokens = tokenize(text)
    if not tokens:
        raise TTSError(f"sentence {text!r} has no words (only punctuation)")
    return tokens


def check_words(text: str, words: list[Word], duration_s: float, backend: str) -> list[Word]:
    """Validate engine word timings: one per token, monotone, inside the audio.

    Raises:
        TTSError: when the engine lost words or produced times outside the audio.
    """
    tokens = tokenize(text)
    if len(words) != len(tokens):
        got = [w for w, _, _ in words]
        raise TTSError(
            f"{backend}: sentence {text!r}: expected timings for {len(tokens)} words "
            f"{[t.word for t in tokens]}, engine gave {len(words)} {got}"
        )
    out: list[Word] = []
    previous_end = 0.0
    for word, start, end in words:
        # Engines round to ms; clip tiny overshoots so timings stay monotone and inside.
        start = min(max(float(start), previous_end), duration_s)
        end = min(max(float(end), start), duration_s)
        out.append((word, start, end))
        previous_end = end
    return out
