"""The models ``hmjax serve`` holds: one speak model per voice, loaded and compiled once.

:class:`ModelRegistry` resolves a request's voice to its model, speaks text offline
(:func:`speak_arrays`: the TTS audio and the motion of ``hmjax speak``, in memory) and
opens :class:`~hmjax.live.stream.HeadMotionStream` objects that share the model, its compiled
smoother and its calibration.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hmjax.data.tts import TTSError
from hmjax.data.tts.voices import ALIASES, Voice, resolve_voice
from hmjax.live.agent.api import _default_models
from hmjax.live.agent.model import SpeakModel, load_speak_model
from hmjax.live.agent.motion import expressive, head_motion, speech_features
from hmjax.live.agent.options import SpeakError
from hmjax.live.stream import HeadMotionStream
from hmjax.live.stream.speak import spoken_audio
from hmjax.serve.config import ServeError

__all__ = ["ModelRegistry", "Served", "speak_arrays"]

#: Low-pass of the offline motion, as ``hmjax speak``.
SMOOTH_HZ = 4.0
_WARM_TEXT = "Hello, and thank you for coming along today."


@dataclass(frozen=True)
class Served:
    """A voice and the model that moves the head for it."""

    voice: Voice
    model: SpeakModel

    @property
    def aliases(self) -> list[str]:
        return [a for a, v in ALIASES.items() if Voice(*v) == self.voice]

    def describe(self) -> dict:
        return {
            "voice": self.voice.label,
            "aliases": self.aliases,
            "condition": self.model.condition,
            "name": self.model.path.name,
        }


def speak_arrays(
    served: Served, text: str, expressiveness: float = 1.0
) -> tuple[np.ndarray, int, np.ndarray]:
    """``text`` spoken by the voice: ``(pcm int16, sample_rate, angles (T, 3) float32)``,
    the motion of ``hmjax speak`` for exactly that 16-bit audio.

    Raises:
        SpeakError: no words, a TTS failure. hmjax._util.errors.BadInputError: audio too short.
    """
    pcm, rate = spoken_audio(text, served.voice)
    speech = speech_features(pcm / 32768.0, rate, served.model)
    angles = head_motion(served.model, speech, SMOOTH_HZ)
    return pcm, rate, expressive(served.model, angles, SMOOTH_HZ, expressiveness).astype(np.float32)


class ModelRegistry:
    """Voices -> models, loaded (default models trained on first use); :meth:`warm`
    compiles them.

    Args:
        voices: voice names with default models; the first is the default voice.
        models: speak model files; each replaces its voice's default model.
        progress, log: while a default model trains.

    Raises:
        ServeError: an unknown voice, an unreadable model file, two files for one voice.
    """

    def __init__(self, voices=("female",), models=(), *, progress=True, log=print):
        log = log or (lambda *_: None)
        files: dict[str, SpeakModel] = {}
        for path in models:
            try:
                m = load_speak_model(path)
            except SpeakError as err:
                raise ServeError(str(err)) from None
            if m.voice in files:
                raise ServeError(f"--model {path} and {files[m.voice].path} are both for {m.voice}")
            files[m.voice] = m
        chosen = []
        for name in voices:
            try:
                chosen.append(resolve_voice(name))
            except TTSError as err:
                raise ServeError(f"--voice {name}: {err}") from None
        self.served: dict[str, Served] = {}
        for voice in chosen:
            if voice.label not in files and voice.label not in self.served:
                model = _default_models(voice, ["C3-1"], None, progress, log)[0]
                self.served[voice.label] = Served(voice, model)
        for label, m in files.items():
            self.served[label] = Served(resolve_voice(label), m)
        self.default_voice = chosen[0].label if chosen else next(iter(files))

    def warm(self, lags=()) -> float:
        """Compile the smoother of each of ``lags`` and the offline synthesis, and compute
        the calibrations, for every model (here, not in a client's first request); the
        seconds it took."""
        tick = time.perf_counter()
        for served in self.served.values():
            for lag in lags:
                self.open_stream(served, lag, 1.0)
            try:
                speak_arrays(served, _WARM_TEXT)
            except SpeakError as err:  # the TTS is broken: say so now, not per request
                raise ServeError(f"voice {served.voice.label}: {err}") from None
        return time.perf_counter() - tick

    def resolve(self, name: str | None) -> Served:
        """The served voice called ``name`` (``None``: the default voice).

        Raises:
            SpeakError: a voice the server does not serve.
        """
        if name is None:
            return self.served[self.default_voice]
        if not isinstance(name, str):
            raise SpeakError(f"voice must be a name, got {name!r}")
        try:
            label = resolve_voice(name).label
        except TTSError as err:
            raise SpeakError(str(err)) from None
        if label not in self.served:
            raise SpeakError(f"voice {name!r} is not served here; choose from {self.voices()}")
        return self.served[label]

    def voices(self) -> list[str]:
        return [n for s in self.served.values() for n in [*s.aliases, s.voice.label]]

    def open_stream(self, served: Served, lag_s: float, expressiveness: float) -> HeadMotionStream:
        """A new stream of ``served``'s model (StreamError for a bad lag or expressiveness)."""
        return HeadMotionStream(served.model, lag_s=lag_s, expressiveness=expressiveness)

    def describe(self) -> list[dict]:
        return [s.describe() for s in self.served.values()]

    def model_files(self) -> list[str]:
        """The model file of every served voice (what a worker process loads)."""
        return [str(s.model.path) for s in self.served.values()]
