"""Text in, TTS audio and its head motion out, chunk by chunk: ``hmjax speak --stream``.

:func:`speak_stream` speaks the text with the voice, then feeds the audio to a
:class:`~hmjax.live.stream.api.HeadMotionStream` in chunks of ``chunk_s`` as a player would
(paced to real time with ``pace=True``), yielding each chunk with the head frames that
are due after it. The audio is quantised to 16-bit PCM first, so the motion follows
exactly what is played.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import NamedTuple

import numpy as np

from hmjax.live.agent.api import _spoken
from hmjax.live.agent.options import FPS, check_text
from hmjax.live.stream.api import HeadMotionStream, StreamError

__all__ = ["SpokenChunk", "speak_stream", "spoken_audio"]


class SpokenChunk(NamedTuple):
    """One step of :func:`speak_stream`.

    Attributes:
        samples: the chunk's int16 mono samples.
        sample_rate: Hz.
        t0: time of the first of ``angles``, seconds from the start of the audio.
        angles: ``(n, 3)`` float32 degrees (pitch, yaw, roll) at 120 fps, possibly none.
    """

    samples: np.ndarray
    sample_rate: int
    t0: float
    angles: np.ndarray


def spoken_audio(text: str, voice) -> tuple[np.ndarray, int]:
    """``text`` spoken by ``voice`` (a :class:`~hmjax.data.tts.voices.Voice`) as int16 samples."""
    waveform, sample_rate = _spoken(check_text(text), voice)
    pcm = np.round(np.clip(waveform, -1.0, 1.0 - 2.0**-15) * 32768.0).astype(np.int16)
    return pcm, int(sample_rate)


def speak_stream(
    text: str,
    stream: HeadMotionStream,
    voice,
    *,
    chunk_s: float = 0.02,
    pace: bool = False,
) -> Iterator[SpokenChunk]:
    """Speak ``text`` with ``voice`` and yield its audio in chunks with their head frames.

    Args:
        text: the sentence(s).
        stream: a fresh :class:`HeadMotionStream` (flushed at the end).
        voice: the :class:`~hmjax.data.tts.voices.Voice`.
        chunk_s: chunk duration in seconds (the last chunk may be shorter).
        pace: sleep so that each chunk is pushed when a player would reach its end.

    Raises:
        SpeakError: empty text or a TTS failure. StreamError: a bad ``chunk_s``.
    """
    if not 0.001 <= chunk_s <= 10.0:
        raise StreamError(f"chunk_s must be in [0.001, 10] seconds, got {chunk_s}")
    pcm, rate = spoken_audio(text, voice)
    step = max(1, int(round(chunk_s * rate)))
    started = time.perf_counter()
    for start in range(0, len(pcm), step):
        piece = pcm[start : start + step]
        if pace:
            ahead = (start + len(piece)) / rate - (time.perf_counter() - started)
            if ahead > 0:
                time.sleep(ahead)
        t0 = stream.frames_out / FPS
        angles = stream.push(piece, rate)
        if start + step >= len(pcm):
            angles = np.concatenate([angles, stream.flush()])
        yield SpokenChunk(piece, rate, t0, angles)
