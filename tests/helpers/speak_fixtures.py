"""A small speak model trained on a few TTS sentences (a pipeline fixture, not corpus data)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import hmjax
from hmjax.data.features import (
    FeatureConfig,
    fit_speaker_normaliser,
    fit_synthetic_normaliser,
    prosody,
    read_wav,
)
from hmjax.data.parallel.silence import fill_silence
from hmjax.data.tts import synthesize as tts
from hmjax.data.tts.voices import resolve_voice
from hmjax.live.agent import speak_metadata

TRAINING = [
    "Hello there, how are you doing today?",
    "I really do not know what you mean by that.",
    "She sold the old house near the river last summer.",
    "Could you please tell me where the station is?",
]


def tts_features(text: str | Path, voice=None) -> np.ndarray:
    """Prosody of a sentence spoken by ``voice``, or of a wav file, as speak measures it."""
    if isinstance(text, Path):
        waveform, sr = read_wav(text)
    else:
        waveform, sr, _ = tts(text, voice.name, voice.backend)
    filled = fill_silence(waveform, sr, seed=0)
    return prosody(filled, sr, None, 120.0, **FeatureConfig().prosody_options())["speech"]


def train_female_model(path: Path) -> Path:
    """A 4-state speak model of espeak:en-us+f3 whose head motion is a smoothed function of
    the prosody, saved to ``path``."""
    import jax
    from scipy.ndimage import uniform_filter1d

    voice = resolve_voice("female")
    raw = [tts_features(t, voice) for t in TRAINING]
    natural = fit_speaker_normaliser(raw, ["spk"] * len(raw))
    synthetic = fit_synthetic_normaliser(raw, [voice.folder] * len(raw), natural, raw, ["spk"] * 4)
    speech = [synthetic.apply(x, voice.folder) for x in raw]
    head = [
        uniform_filter1d(np.stack([6 * x[:, 1], 4 * x[:, 0], 2 * x[:, 2]], 1), 24, 0)
        for x in speech
    ]
    params = hmjax.init_lbg(jax.random.key(0), speech, head, num_states=4)
    params, _ = hmjax.fit(params, speech, head, 2)
    meta = speak_metadata(voice, "test-C", synthetic, FeatureConfig(), {"corpus": "test"})
    return hmjax.save(path, params, meta)
