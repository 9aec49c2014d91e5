"""What the SIMULATED demo corpus is made of: the cast, the emotions and the plan of utterances.

Shape (IEMOCAP's): 5 sessions x (one female, one male) = 10 speakers ``Sim01F`` ...
``Sim05M``, each an espeak-ng voice variant with its own pitch level, pitch range and rate
(:data:`SPEAKERS`) and its own head-motion style (:func:`head_styles`); emotions
``neu``/``hap``/``ang``/``sad`` (:data:`EMOTIONS`) realised by SSML prosody and a
head-motion energy; utterances of :data:`MIN_S` to :data:`MAX_S` seconds (:func:`plan`).
Every draw is seeded: the recipe is a function of the seed alone.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from hmjax.data.simulated.headmodel import HeadStyle

__all__ = [
    "EMOTIONS",
    "MAX_S",
    "MIN_S",
    "SPEAKERS",
    "DemoCorpusError",
    "Emotion",
    "UtteranceJob",
    "VoiceSpec",
    "check_settings",
    "head_styles",
    "jobs",
    "plan",
]

MIN_S, MAX_S = 1.0, 8.0


class DemoCorpusError(ValueError):
    """Bad settings for the demo corpus (minutes, seed, voice, output directory)."""


class VoiceSpec(NamedTuple):
    """An espeak-ng voice variant and its base parameters (pitch/range 0-100, rate wpm)."""

    speaker: str
    session: str
    gender: str
    voice: str
    pitch: int
    range: int
    rate: int


#: The 10 simulated actors (5 sessions x F/M); none is a voice of the parallel corpus.
SPEAKERS: tuple[VoiceSpec, ...] = (
    VoiceSpec("Sim01F", "Session1", "F", "en-us+f1", 62, 60, 165),
    VoiceSpec("Sim01M", "Session1", "M", "en-us+m1", 40, 55, 160),
    VoiceSpec("Sim02F", "Session2", "F", "en-us+f2", 70, 75, 180),
    VoiceSpec("Sim02M", "Session2", "M", "en-us+m2", 34, 45, 150),
    VoiceSpec("Sim03F", "Session3", "F", "en-us+f4", 56, 50, 155),
    VoiceSpec("Sim03M", "Session3", "M", "en-us+m3", 48, 65, 175),
    VoiceSpec("Sim04F", "Session4", "F", "en-us+f5", 76, 85, 172),
    VoiceSpec("Sim04M", "Session4", "M", "en-us+m4", 30, 40, 168),
    VoiceSpec("Sim05F", "Session5", "F", "en-us+steph", 58, 90, 190),
    VoiceSpec("Sim05M", "Session5", "M", "en-us+m6", 44, 70, 185),
)


class Emotion(NamedTuple):
    """SSML prosody of an emotion (relative to the speaker) and its head-motion energy."""

    pitch_pct: float
    range_pct: float
    rate_pct: float
    volume_pct: float
    energy: float
    probability: float


EMOTIONS: dict[str, Emotion] = {
    "neu": Emotion(0.0, 100.0, 100.0, 100.0, 1.0, 0.4),
    "hap": Emotion(12.0, 150.0, 108.0, 115.0, 1.3, 0.2),
    "ang": Emotion(6.0, 135.0, 112.0, 150.0, 1.6, 0.2),
    "sad": Emotion(-10.0, 60.0, 82.0, 70.0, 0.6, 0.2),
}


class UtteranceJob(NamedTuple):
    """One utterance to generate (:func:`hmjax.data.simulated.utterance.generate_utterance`).

    Attributes:
        index: position in the plan; with ``seed`` it seeds the utterance's generator.
        id: file stem, ``<speaker>_<emotion>_<index:05d>``.
        speaker, style: the actor and its head-motion style.
        emotion: key of :data:`EMOTIONS`.
        target_s: planned length in seconds (the sentence is sized for it).
        seed: the corpus seed.
        out_dir: the corpus folder the files are written to.
    """

    index: int
    id: str
    speaker: VoiceSpec
    style: HeadStyle
    emotion: str
    target_s: float
    seed: int
    out_dir: str


def check_settings(minutes: Any, seed: Any) -> tuple[float, int]:
    """``(minutes, seed)`` as float and int, or :class:`DemoCorpusError`."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise DemoCorpusError(f"seed must be an integer, got {seed!r}")
    if seed < 0:
        raise DemoCorpusError(f"seed must be >= 0, got {seed}")
    try:
        minutes = float(minutes)
    except (TypeError, ValueError):
        raise DemoCorpusError(f"minutes must be a positive number, got {minutes!r}") from None
    if not math.isfinite(minutes) or minutes <= 0:
        raise DemoCorpusError(f"minutes must be a positive number, got {minutes!r}")
    return minutes, int(seed)


def head_styles(seed: int) -> list[HeadStyle]:
    """The head-motion style of each of :data:`SPEAKERS`, drawn from the seed."""
    rng = np.random.default_rng([seed, 10**6])
    out = []
    for _ in SPEAKERS:
        out.append(
            HeadStyle(
                nod_gain=float(rng.uniform(1.1, 1.8)),
                turn_gain=float(rng.uniform(3.5, 6.0)),
                roll_gain=float(rng.uniform(0.3, 0.6) * rng.choice([-1.0, 1.0])),
                noise_std=float(rng.uniform(0.2, 0.35)),
                lag_s=float(rng.uniform(0.05, 0.10)),
                offsets=tuple(float(v) for v in rng.normal(0.0, [3.0, 4.0, 2.0])),
            )
        )
    return out


def plan(minutes: float, seed: int) -> list[tuple[int, int, str, float]]:
    """``(index, speaker index, emotion, target seconds)`` per utterance.

    Target lengths are drawn until they add up to ``minutes``; at least one utterance per
    speaker. Speakers go round a seeded permutation, so every block of 10 has all of them.
    """
    rng = np.random.default_rng([seed, 10**6 + 1])
    names = list(EMOTIONS)
    probs = np.array([EMOTIONS[e].probability for e in names])
    out: list[tuple[int, int, str, float]] = []
    total = 0.0
    order: list[int] = []
    while total < minutes * 60.0 or len(out) < len(SPEAKERS):
        if not order:
            order = list(rng.permutation(len(SPEAKERS)))
        target = float(np.clip(rng.lognormal(np.log(3.8), 0.4), 1.5, 7.2))
        emotion = names[int(rng.choice(len(names), p=probs / probs.sum()))]
        out.append((len(out), int(order.pop(0)), emotion, target))
        total += target
    return out


def jobs(minutes: float, seed: int, out_dir: str) -> list[UtteranceJob]:
    """The :func:`plan` as jobs for ``out_dir``, each with its speaker's style."""
    styles = head_styles(seed)
    out = []
    for index, spk_index, emotion, target in plan(minutes, seed):
        spk = SPEAKERS[spk_index]
        name = f"{spk.speaker}_{emotion}_{index:05d}"
        out.append(
            UtteranceJob(index, name, spk, styles[spk_index], emotion, target, seed, out_dir)
        )
    return out
