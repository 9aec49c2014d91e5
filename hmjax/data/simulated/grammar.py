"""A small generative grammar of English sentences for the simulated demo corpus.

Written for hmjax (no sentence list is copied from any corpus). A sentence is one or more
clauses joined by conjunctions; a clause is ``NP VP`` with optional adverbials, or a short
question or exclamation. Every word is plain ASCII letters, so each written token is one word of
the TTS timing and of the TextGrid.

::

    rng = np.random.default_rng(0)
    phrases = sentence(rng, min_words=6)   # [["the", "old", "neighbour", ...], ["but", ...]]
    text = render(phrases)                 # "The old neighbour ..., but ..."
"""

from __future__ import annotations

import numpy as np

__all__ = ["CONTENT_WORDS", "clause", "is_question", "render", "sentence"]

_DET = ("the", "a", "my", "your", "that", "this", "our", "their")
_ADJ = (
    "old", "small", "quiet", "bright", "heavy", "early", "strange", "little", "broken", "empty",
    "new", "long", "green", "careful", "tired", "lucky", "yellow", "narrow", "famous", "warm",
)  # fmt: skip
_NOUN = (
    "neighbour", "garden", "letter", "window", "teacher", "kitchen", "bicycle", "doctor",
    "meeting", "river", "ticket", "sister", "brother", "station", "picture", "morning",
    "weekend", "office", "dinner", "message", "jacket", "market", "puppy", "bridge", "bus",
    "phone", "story", "plan", "car", "key", "door", "road", "party", "song", "house",
)  # fmt: skip
_NAME = ("Anna", "Peter", "Maria", "David", "Laura", "Tom", "Emily", "James", "Sarah", "Mark")
_VERB_T = (
    "found", "moved", "painted", "missed", "opened", "sold", "forgot", "cleaned", "carried",
    "fixed", "called", "watched", "borrowed", "finished", "lost", "brought", "needed", "liked",
)  # fmt: skip
_VERB_I = (
    "left", "waited", "smiled", "arrived", "laughed", "stayed", "worked", "listened",
    "complained", "agreed", "slept", "changed", "disappeared", "came back", "called again",
)  # fmt: skip
_ADV = (
    "yesterday", "again", "today", "tonight", "already", "finally", "suddenly", "slowly",
    "last week", "this morning", "every day", "before lunch", "after dinner", "at last",
)  # fmt: skip
_PREP = ("near", "behind", "under", "beside", "across", "inside", "outside", "along")
_CONJ = ("and", "but", "so", "because", "although", "then", "while", "and then")
_OPENER = ("well", "honestly", "you know", "oh", "listen", "okay", "actually", "look")
_QWORD = ("why", "when", "where", "how")
_AUX = ("did", "do", "can", "should", "would")
_PRON = ("I", "you", "we", "they", "she", "he")
_EXCL = ("I cannot believe it", "that is wonderful", "what a surprise", "this is too much")

#: Words that may carry the random emphasis (content words of the grammar).
CONTENT_WORDS = frozenset(
    w for group in (_ADJ, _NOUN, _NAME, _VERB_T, _VERB_I, _ADV) for p in group for w in p.split()
)


def _pick(rng: np.random.Generator, options: tuple[str, ...]) -> list[str]:
    return options[int(rng.integers(len(options)))].split()


def _noun_phrase(rng: np.random.Generator) -> list[str]:
    if rng.random() < 0.2:
        return _pick(rng, _NAME)
    words = _pick(rng, _DET)
    if rng.random() < 0.6:
        words += _pick(rng, _ADJ)
    words += _pick(rng, _NOUN)
    if words[0] == "a" and words[1][0] in "aeiou":
        words[0] = "an"
    if rng.random() < 0.2:
        words += _pick(rng, _PREP) + _pick(rng, ("the",)) + _pick(rng, _NOUN)
    return words


def clause(rng: np.random.Generator) -> list[str]:
    """One clause: a statement ``NP VP [ADV]``, a question, or an exclamation."""
    u = rng.random()
    if u < 0.12:
        return (
            _pick(rng, _QWORD)
            + _pick(rng, _AUX)
            + _pick(rng, _PRON)
            + _pick(rng, _VERB_T)[:1]
            + _noun_phrase(rng)
        )
    if u < 0.18:
        return _pick(rng, _EXCL)
    words = _noun_phrase(rng) if rng.random() < 0.7 else _pick(rng, _PRON)
    if rng.random() < 0.55:
        words += _pick(rng, _VERB_T) + _noun_phrase(rng)
    else:
        words += _pick(rng, _VERB_I)
    if rng.random() < 0.45:
        words += _pick(rng, _ADV)
    return words


def sentence(rng: np.random.Generator, min_words: int) -> list[list[str]]:
    """Phrases (lists of words) of one sentence with at least ``min_words`` words.

    Phrases are clauses; the second and later start with a conjunction. A phrase break
    (comma, and optionally a pause in the audio) falls between phrases.
    """
    phrases = []
    if rng.random() < 0.15:
        phrases.append(_pick(rng, _OPENER))
    phrases.append(clause(rng))
    while sum(len(p) for p in phrases) < min_words:
        phrases.append(_pick(rng, _CONJ) + clause(rng))
    return phrases


def is_question(phrases: list[list[str]]) -> bool:
    """Whether the last phrase is a question (it then ends with a question mark)."""
    last = phrases[-1]
    return any(w in _QWORD for w in last[:3]) and any(w in _AUX for w in last[:4])


def render(phrases: list[list[str]]) -> str:
    """The written sentence: capitalised, commas between phrases, final ``.`` or ``?``."""
    text = ", ".join(" ".join(p) for p in phrases)
    text = text[:1].upper() + text[1:]
    return text + ("?" if is_question(phrases) else ".")
