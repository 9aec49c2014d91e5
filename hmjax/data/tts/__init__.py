"""Text-to-speech with word timings: one interface, three engines (Sec. 4.1).

The paper re-speaks each natural sentence with a TTS voice and warps it onto the original
word timing. Every backend returns the same triple: a float32 waveform, its sample rate,
and one (word, start_s, end_s) per written word of the sentence (punctuation dropped).

Backends: ``"espeak"`` (espeak-ng from the ``espeakng-loader`` wheel, the default),
``"festival"`` (Debian packages) and ``"marytts"`` (a running MaryTTS 5.2.1 server; pass
``base_url=``). Voices by name (``female``, ``male``, ``BACKEND:VOICE``), their folders and
genders: :mod:`hmjax.data.tts.voices`.
"""

from __future__ import annotations

import numpy as np

from hmjax.data.tts._text import TTSError, Word, check_sentence, tokenize
from hmjax.data.tts.voices import (
    BACKENDS,
    DEFAULT_VOICES,
    Voice,
    resolve_voice,
    voice_folder,
    voice_gender,
)

__all__ = [
    "BACKENDS",
    "DEFAULT_VOICES",
    "TTSError",
    "Voice",
    "Word",
    "check_sentence",
    "resolve_voice",
    "synthesize",
    "synthesize_many",
    "tokenize",
    "voice_folder",
    "voice_gender",
]


def synthesize(
    text: str, voice: str = "en-us", backend: str = "espeak", **options
) -> tuple[np.ndarray, int, list[Word]]:
    """Synthesise one sentence and report when each word is spoken.

    Args:
        text: The sentence.
        voice: Backend voice name. ``"en-us"`` is each backend's default (male for espeak
            and festival; MaryTTS serves only the female ``cmu-slt-hsmm``); ``"en-us+f3"``
            selects the female voice of espeak and festival.
        backend: ``"espeak"``, ``"festival"`` or ``"marytts"``.
        **options: Backend options: espeak ``rate``, ``pitch``, ``range``, ``volume``, ``ssml``,
            ``word_gap``; festival ``timeout_s``; marytts ``base_url``, ``timeout_s``.

    Returns:
        (waveform float32 (N,), sample_rate, [(word, start_s, end_s)]), word times
        monotone and inside the audio.

    Raises:
        TTSError: empty or punctuation-only sentence, unknown backend/voice/option,
            engine missing or failing; the message names the sentence.
    """
    if backend == "espeak":
        from hmjax.data.tts import espeak as engine
    elif backend == "festival":
        from hmjax.data.tts import festival as engine
    elif backend == "marytts":
        from hmjax.data.tts import marytts as engine
    else:
        raise TTSError(f"unknown TTS backend {backend!r}; choose one of {BACKENDS}")
    return engine.synthesize(text, voice, **options)


def synthesize_many(
    texts: list[str], voice: str = "en-us", backend: str = "espeak", **options
) -> list[tuple[np.ndarray, int, list[Word]] | TTSError]:
    """Synthesise many sentences; each entry is a result or the `TTSError` of that sentence.

    festival runs the whole batch in one process; the other backends go sentence by
    sentence (MaryTTS: one request per sentence, since its multi-sentence timings are off).
    """
    if backend == "festival":
        from hmjax.data.tts import festival

        return festival.synthesize_many(texts, voice, **options)
    results: list = []
    for text in texts:
        try:
            results.append(synthesize(text, voice, backend, **options))
        except TTSError as error:
            results.append(error)
    return results
