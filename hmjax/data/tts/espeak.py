"""espeak-ng through the ``espeakng-loader`` wheel, driven with ctypes (Sec. 4.1 voices).

The wheel ships ``libespeak-ng.so`` and its data, so no system package is needed. The
library is used in synchronous mode: one callback receives the audio and the event list
(word, phoneme, end-of-clause) of each chunk. espeak's word events carry starts only, and
they can sit 10-50 ms before the first phoneme, so word starts and ends are taken from the
phoneme events instead; pause phonemes (``_``, ``_:``) end a word.
"""

from __future__ import annotations

import ctypes
import re
import threading
from typing import NamedTuple

import numpy as np

from hmjax.data.tts._text import TTSError, Word, check_sentence, check_words

# espeak_EVENT_TYPE (speak_lib.h)
_EV_LIST_TERMINATED, _EV_WORD, _EV_SENTENCE, _EV_END, _EV_MSG_TERMINATED, _EV_PHONEME = (
    0,
    1,
    2,
    5,
    6,
    7,
)
_AUDIO_OUTPUT_SYNCHRONOUS = 2
_INIT_PHONEME_EVENTS = 0x0001
_INIT_DONT_EXIT = 0x8000
_POS_CHARACTER = 1
_CHARS_UTF8 = 0x1
_ENDPAUSE = 0x1000
_SSML = 0x10
# espeak_PARAMETER
_PARAMETERS = {"rate": 1, "volume": 2, "pitch": 3, "range": 4, "word_gap": 7}


class _EventId(ctypes.Union):
    _fields_ = [("number", ctypes.c_int), ("name", ctypes.c_char_p), ("string", ctypes.c_char * 8)]


class _Event(ctypes.Structure):
    _fields_ = [
        ("type", ctypes.c_int),
        ("unique_identifier", ctypes.c_uint),
        ("text_position", ctypes.c_int),  # 1-based character position in the text
        ("length", ctypes.c_int),
        ("audio_position", ctypes.c_int),  # ms
        ("sample", ctypes.c_int),  # samples since the start of the message
        ("user_data", ctypes.c_void_p),
        ("id", _EventId),
    ]


_CALLBACK = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int, ctypes.POINTER(_Event)
)


class Event(NamedTuple):
    """One espeak event: kind, 0-based character position, time in seconds, phoneme name."""

    kind: int
    char: int
    time_s: float
    phoneme: str


class _Engine:
    """Process-wide espeak-ng state (the C library is a singleton); calls are serialised."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.lib = None
        self.sample_rate = 0
        self._chunks: list[np.ndarray] = []
        self._events: list[Event] = []
        self._callback = _CALLBACK(self._on_synth)  # keep a reference: C holds the pointer

    def _load(self) -> None:
        if self.lib is not None:
            return
        try:
            import espeakng_loader
        except ImportError as error:
            raise TTSError(
                "espeak backend needs the 'espeakng-loader' package (pip install 'hmjax[tts]')"
            ) from error
        lib = ctypes.CDLL(espeakng_loader.get_library_path())
        lib.espeak_Initialize.restype = ctypes.c_int
        lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
        lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
        lib.espeak_SetParameter.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
        lib.espeak_Synth.argtypes = [
            ctypes.c_void_p,
            ctypes.c_size_t,
            ctypes.c_uint,
            ctypes.c_int,
            ctypes.c_uint,
            ctypes.c_uint,
            ctypes.c_void_p,
            ctypes.c_void_p,
        ]
        data = espeakng_loader.get_data_path().encode()
        rate = lib.espeak_Initialize(
            _AUDIO_OUTPUT_SYNCHRONOUS, 0, data, _INIT_PHONEME_EVENTS | _INIT_DONT_EXIT
        )
        if rate <= 0:
            raise TTSError(f"espeak-ng failed to initialise with data at {data.decode()}")
        lib.espeak_SetSynthCallback(self._callback)
        self.lib, self.sample_rate = lib, rate

    def _on_synth(self, wav, num_samples, events) -> int:
        if num_samples > 0:
            self._chunks.append(np.ctypeslib.as_array(wav, (num_samples,)).copy())
        i = 0
        while events[i].type != _EV_LIST_TERMINATED:
            ev = events[i]
            name = ev.id.string.decode("utf-8", "replace") if ev.type == _EV_PHONEME else ""
            self._events.append(
                Event(ev.type, ev.text_position - 1, ev.sample / self.sample_rate, name)
            )
            i += 1
        return 0  # 0 = continue

    def run(
        self, text: str, voice: str, options: dict, ssml: bool = False
    ) -> tuple[np.ndarray, list[Event]]:
        with self.lock:
            self._load()
            if self.lib.espeak_SetVoiceByName(voice.encode()) != 0:
                raise TTSError(f"espeak: unknown voice {voice!r} (try 'en-us' or 'en-us+f3')")
            for name, value in options.items():
                if name not in _PARAMETERS:
                    raise TTSError(f"espeak: unknown option {name!r}; known: {sorted(_PARAMETERS)}")
                self.lib.espeak_SetParameter(_PARAMETERS[name], int(value), 0)
            self._chunks, self._events = [], []
            data = text.encode("utf-8")
            buf = ctypes.create_string_buffer(data)
            flags = _CHARS_UTF8 | _ENDPAUSE | (_SSML if ssml else 0)
            status = self.lib.espeak_Synth(
                buf, len(data) + 1, 0, _POS_CHARACTER, 0, flags, None, None
            )
            # Restore defaults so options do not leak into the next call.
            for name in options:
                self.lib.espeak_SetParameter(_PARAMETERS[name], _DEFAULTS[name], 0)
            if status != 0:
                raise TTSError(f"espeak: synthesis of {text!r} failed (status {status})")
            audio = np.concatenate(self._chunks) if self._chunks else np.zeros(0, np.int16)
            return audio, list(self._events)


_DEFAULTS = {"rate": 175, "volume": 100, "pitch": 50, "range": 50, "word_gap": 0}
_ENGINE = _Engine()


def _is_pause(phoneme: str) -> bool:
    return phoneme.startswith("_") or not phoneme.strip()


def word_times(
    text: str, events: list[Event], duration_s: float, count_phonemes=None
) -> list[Word]:
    """Turn espeak events into one (word, start, end) per word token of ``text``.

    A word event opens a word; its phoneme events follow. The word starts at its first
    phoneme and ends where the next phoneme (or pause, or end of clause) begins. Word
    events inside a token (number expansions, punctuation read aloud) go to the written
    token that contains them, so "42" gives one interval. espeak sometimes speaks two
    words as one ("of the" -> one word event); the merged phonemes are then shared out by
    the phoneme counts of the words spoken alone (``count_phonemes(word) -> int``).
    """
    tokens = check_sentence(text)
    owner = {}
    for index, token in enumerate(tokens):
        for char in range(token.start, token.end):
            owner[char] = index
    starts: dict[int, list[float]] = {}
    ends: dict[int, float] = {}
    current = None
    pending_end = None  # token whose last phoneme waits for the next event's time
    for event in events:
        # Not on word events: they can precede the next word's first phoneme.
        if pending_end is not None and event.kind in (
            _EV_PHONEME,
            _EV_END,
            _EV_SENTENCE,
            _EV_MSG_TERMINATED,
        ):
            ends[pending_end] = event.time_s
            pending_end = None
        if event.kind == _EV_WORD:
            current = owner.get(event.char)  # None: punctuation read aloud, dropped
        elif event.kind in (_EV_END, _EV_SENTENCE, _EV_MSG_TERMINATED):
            current = None
        elif event.kind == _EV_PHONEME:
            if _is_pause(event.phoneme):
                current = None  # a pause ends the word
            elif current is not None:
                starts.setdefault(current, []).append(event.time_s)
                pending_end = current
    if pending_end is not None:
        ends[pending_end] = duration_s
    _share_merged(tokens, starts, ends, count_phonemes)
    words: list[Word] = []
    previous_end = 0.0
    for index, token in enumerate(tokens):
        if index in starts:
            start, end = starts[index][0], ends[index]
        else:  # a token espeak did not voice at all
            start = end = previous_end
        words.append((token.word, start, end))
        previous_end = end
    return words


def _share_merged(tokens, starts, ends, count_phonemes) -> None:
    """Split the phonemes of a word event that swallowed the following silent tokens."""
    index = 0
    while index < len(tokens):
        group = [index]
        while group[-1] + 1 < len(tokens) and group[-1] + 1 not in starts:
            group.append(group[-1] + 1)
        index = group[-1] + 1
        if len(group) == 1 or group[0] not in starts or count_phonemes is None:
            continue
        times = starts.pop(group[0])
        end = ends.pop(group[0])
        counts = np.array([max(1, count_phonemes(tokens[i].word)) for i in group], float)
        if counts.sum() != len(times):  # pronunciation changed in context: share by ratio
            counts = counts * len(times) / counts.sum()
        cuts = np.round(np.cumsum(counts)).astype(int)
        first = 0
        for k, i in enumerate(group):
            last = min(max(cuts[k], first + 1), len(times))
            if first >= len(times):
                break
            starts[i] = times[first:last]
            ends[i] = times[last] if last < len(times) else end
            first = last


def strip_markup(text: str) -> str:
    """``text`` with every ``<...>`` tag blanked out by spaces (character offsets kept).

    espeak's SSML events count characters of the marked-up input, so the word tokens of
    the blanked text sit at the offsets the events report.
    """
    return _TAG.sub(lambda m: " " * len(m.group(0)), text)


_TAG = re.compile(r"<[^<>]*>")


def synthesize(
    text: str, voice: str = "en-us", *, ssml: bool = False, **options
) -> tuple[np.ndarray, int, list[Word]]:
    """Synthesise one sentence with espeak-ng.

    Args:
        text: The sentence (UTF-8 text; several clauses are fine).
        voice: An espeak voice name, e.g. ``"en-us"`` (male) or ``"en-us+f3"`` (female).
        ssml: ``text`` is SSML (``<prosody>``, ``<emphasis>``, ``<break>``; no entities);
            the words are those of the text between the tags.
        **options: ``rate`` (words/min), ``pitch``, ``range`` (0-100), ``volume``,
            ``word_gap`` (units of 10 ms).

    Returns:
        (waveform float32 in [-1, 1], sample rate, [(word, start_s, end_s)]).

    Raises:
        TTSError: empty or word-less sentence, unknown voice or option, engine failure.
    """
    plain = strip_markup(text) if ssml else text
    check_sentence(plain)
    audio, events = _ENGINE.run(text, voice, options, ssml)
    if audio.size == 0:
        raise TTSError(f"espeak: no audio for sentence {text!r}")
    rate = _ENGINE.sample_rate
    waveform = (audio.astype(np.float32) / 32768.0).astype(np.float32)
    duration = waveform.size / rate
    words = word_times(plain, events, duration, lambda w: len(phonemes(w, voice)))
    return waveform, rate, check_words(plain, words, duration, "espeak")


def reset_seeds(seed: int = 1) -> None:
    """Load the engine and reset its random seeds (espeak-ng's and the C library's ``rand``).

    A fresh process that does this before its first sentence speaks it the same way every
    time (:mod:`hmjax.data.tts.pristine`).
    """
    _ENGINE._load()
    lib = _ENGINE.lib
    if hasattr(lib, "espeak_ng_SetRandSeed"):
        lib.espeak_ng_SetRandSeed(ctypes.c_long(seed))
    ctypes.CDLL(None).srand(seed)


def phonemes(word: str, voice: str = "en-us") -> list[str]:
    """espeak's phoneme mnemonics for one word (stress marks kept), pauses removed."""
    check_sentence(word)
    _, events = _ENGINE.run(word, voice, {})
    return [e.phoneme for e in events if e.kind == _EV_PHONEME and not _is_pause(e.phoneme)]
