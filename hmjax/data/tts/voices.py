"""Voice names for people: ``female`` / ``male`` or ``BACKEND:VOICE``, resolved to a backend.

``female`` is espeak-ng's ``en-us+f3`` and ``male`` its ``en-us``: the two voices of the
default parallel corpus (:data:`DEFAULT_VOICES`). Any backend voice
can be named explicitly, e.g. ``espeak:en-us+f3``, ``festival:slt`` (female HTS),
``festival:kal`` (male diphone), ``marytts:cmu-slt-hsmm`` (needs a running MaryTTS
server). ``BACKEND:female`` / ``BACKEND:male`` pick that backend's voice of that gender.

A voice's parallel-corpus folder (:func:`voice_folder`, also its normalisation group) and
its gender (:func:`voice_gender`) are worked out here, for the corpus builder and for
whoever speaks with a voice.
"""

from __future__ import annotations

import re
from typing import NamedTuple

from hmjax.data.formats.names import safe_name
from hmjax.data.tts._text import TTSError

__all__ = [
    "ALIASES",
    "BACKENDS",
    "DEFAULT_VOICES",
    "EXAMPLES",
    "Voice",
    "resolve_voice",
    "voice_folder",
    "voice_gender",
]

#: The TTS engines, by the names :func:`hmjax.data.tts.synthesize` takes.
BACKENDS = ("espeak", "festival", "marytts")

#: espeak-ng voices of the default parallel corpus: one male, one female.
DEFAULT_VOICES = ("en-us", "en-us+f3")

#: Short names and what they mean.
ALIASES: dict[str, tuple[str, str]] = {
    "female": ("espeak", DEFAULT_VOICES[1]),
    "male": ("espeak", DEFAULT_VOICES[0]),
}
#: ``BACKEND:female`` / ``BACKEND:male``.
_GENDERED = {
    ("espeak", "female"): DEFAULT_VOICES[1],
    ("espeak", "male"): DEFAULT_VOICES[0],
    ("festival", "female"): "cmu_us_slt_arctic_hts",
    ("festival", "male"): "kal_diphone",
    ("marytts", "female"): "cmu-slt-hsmm",
}
#: Explicit names shown in help texts.
EXAMPLES = (
    "espeak:en-us+f3",
    "espeak:en-us",
    "festival:slt",
    "festival:kal",
    "marytts:cmu-slt-hsmm",
)


class Voice(NamedTuple):
    """A TTS voice: the backend and its voice name."""

    backend: str
    name: str

    @property
    def label(self) -> str:
        """``backend:name``, e.g. ``espeak:en-us+f3``."""
        return f"{self.backend}:{self.name}"

    @property
    def folder(self) -> str:
        """The parallel corpus folder of this voice (also its normalisation group)."""
        return voice_folder(self.backend, self.name)

    @property
    def gender(self) -> str:
        """``"F"`` or ``"M"`` (:func:`voice_gender`)."""
        return voice_gender(self.backend, self.name)


def voice_folder(backend: str, voice: str) -> str:
    """Folder name of a voice, e.g. ``espeak-en-us+f3``."""
    return safe_name(f"{backend}-{voice}")


def voice_gender(backend: str, voice: str) -> str:
    """``"F"`` or ``"M"`` for the voices hmjax knows (espeak ``+fN`` variants are female)."""
    female = re.search(r"\+f\d$", voice) or voice in ("female", "slt", "cmu_us_slt_arctic_hts")
    return "F" if female or backend == "marytts" else "M"


def resolve_voice(name: str) -> Voice:
    """``female``, ``male`` or ``BACKEND:VOICE`` -> :class:`Voice`.

    Only the form is checked here; whether the backend knows the voice is found out when it
    speaks (a :class:`~hmjax.data.tts.TTSError` naming the voice).

    Raises:
        TTSError: an unknown short name or backend.
    """
    text = str(name).strip()
    if text.lower() in ALIASES:
        return Voice(*ALIASES[text.lower()])
    backend, sep, voice = text.partition(":")
    if not sep or not voice:
        raise TTSError(
            f"unknown voice {name!r}: use {' or '.join(ALIASES)}, or BACKEND:VOICE such as "
            f"{', '.join(EXAMPLES)}"
        )
    if backend not in BACKENDS:
        raise TTSError(f"unknown TTS backend {backend!r} in voice {name!r}; use one of {BACKENDS}")
    if (backend, voice.lower()) in _GENDERED:
        voice = _GENDERED[(backend, voice.lower())]
    elif voice.lower() in ("female", "male"):
        raise TTSError(f"{backend} has no {voice.lower()} voice")
    elif backend == "festival":  # one name per voice, so one cached model per voice
        from hmjax.data.tts.festival import ALIASES as FESTIVAL

        voice = FESTIVAL.get(voice, voice)
    elif backend == "marytts":
        from hmjax.data.tts.marytts import VOICES as MARY

        voice = MARY.get(voice, voice)
    return Voice(backend, voice)
