"""SSML of a simulated sentence: the emotion's prosody, random emphasis and phrase breaks.

The speaker's voice variant sets the base pitch, range and rate; the SSML sets everything
relative to it: the emotion's pitch level, range, rate and volume (with a little jitter),
a pitch reset per phrase, 1-3 emphasised content words (higher, louder, slower) and pauses
between and, sometimes, inside phrases.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from hmjax.data.simulated.grammar import CONTENT_WORDS, is_question
from hmjax.data.simulated.recipe import Emotion

__all__ = ["Sentence", "sentence_ssml"]


class Sentence(NamedTuple):
    """A sentence ready for the synthesiser.

    Attributes:
        ssml: the ``<speak>`` document.
        text: the plain transcript (capitalised, punctuated).
        emphasised: the emphasised words, as written.
        breaks_ms: the pauses, in order, milliseconds.
    """

    ssml: str
    text: str
    emphasised: list[str]
    breaks_ms: list[int]


def sentence_ssml(phrases: list[list[str]], emotion: Emotion, rng: np.random.Generator) -> Sentence:
    """SSML and plain transcript of the phrases, with random emphasis and breaks."""
    flat = [(p, k) for p, words in enumerate(phrases) for k in range(len(words))]
    content = [i for i, (p, k) in enumerate(flat) if phrases[p][k] in CONTENT_WORDS]
    count = min(len(content), 1 + int(rng.poisson(0.8)))
    emphasised = set(rng.choice(content, size=count, replace=False).tolist()) if content else set()
    inner_break = int(rng.integers(1, len(flat))) if rng.random() < 0.25 and len(flat) > 3 else -1
    parts, plain, breaks, marked = [], [], [], []
    shifts = rng.normal(0.0, 12.0, len(phrases))  # phrase-level pitch resets, percent
    for i, (p, k) in enumerate(flat):
        word = phrases[p][k]
        if k == 0:
            parts.append(f'<prosody pitch="{shifts[p]:+.0f}%">')
        last_of_phrase = k == len(phrases[p]) - 1
        end = "?" if is_question(phrases) else "."
        punct = "" if not last_of_phrase else ("," if p < len(phrases) - 1 else end)
        if i == 0:
            word = word[:1].upper() + word[1:]
        if i == inner_break:
            ms = int(rng.integers(120, 300))
            parts.append(f'<break time="{ms}ms"/>')
            breaks.append(ms)
        if i in emphasised:
            marked.append(word)
            up, louder = int(rng.integers(30, 55)), int(rng.integers(30, 60))
            slower = int(rng.integers(78, 92))
            parts.append(
                f'<prosody pitch="+{up}%" volume="+{louder}%" rate="{slower}%">'
                f"{word}</prosody>{punct}"
            )
        else:
            parts.append(word + punct)
        plain.append(word + punct)
        if last_of_phrase:
            parts.append("</prosody>")
        if last_of_phrase and p < len(phrases) - 1 and rng.random() < 0.6:
            ms = int(rng.integers(150, 500))
            parts.append(f'<break time="{ms}ms"/>')
            breaks.append(ms)
    jitter = rng.normal(0.0, [3.0, 10.0, 4.0, 8.0])
    pitch = emotion.pitch_pct + jitter[0]
    attrs = (
        f'pitch="{pitch:+.0f}%" range="{max(20.0, emotion.range_pct + jitter[1]):.0f}%" '
        f'rate="{emotion.rate_pct + jitter[2]:.0f}%" volume="{emotion.volume_pct + jitter[3]:.0f}%"'
    )
    ssml = f"<speak><prosody {attrs}>{' '.join(parts)}</prosody></speak>"
    return Sentence(ssml, " ".join(plain), marked, breaks)
