"""From the spoken waveform to head angles: the model's features, synthesis, the ``.npz`` file.

The features are those the model was trained on: the Praat prosody of Sec. 3.2
(:func:`hmjax.data.features.prosody`) of the speech with its digital silences filled by a
-60 dBFS noise floor (as the parallel corpus does, so pauses look like the training data),
normalised with the voice's statistics stored in the model file (Sec. 4.1).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hmjax._util.files import atomic_file
from hmjax.data.tts.voices import voice_gender
from hmjax.live.agent.model import SpeakModel, synthesis_method
from hmjax.live.agent.options import FPS

__all__ = ["expressive", "feature_key", "head_motion", "save_motion", "speech_features"]


def speech_features(waveform, sample_rate: int, model: SpeakModel) -> np.ndarray:
    """``(T, 6)`` normalised prosody of ``waveform`` for ``model``."""
    from hmjax.data.features import FeatureConfig, SpeechNormaliser, prosody
    from hmjax.data.parallel.silence import fill_silence

    meta = model.metadata
    config = FeatureConfig.from_dict(meta.get("features") or {})
    backend, _, name = model.voice.partition(":")
    options = config.prosody_options(meta["voice_group"], voice_gender(backend, name))
    filled = fill_silence(np.asarray(waveform, np.float32), sample_rate, seed=0)
    speech = prosody(filled, sample_rate, None, config.fps, **options)["speech"]
    normaliser = SpeechNormaliser.from_dict(meta["normalization"])
    return normaliser.apply(speech, meta["voice_group"])


def feature_key(model: SpeakModel) -> str:
    """Models with the same key share features (same options and normalisation)."""
    meta = model.metadata
    return json.dumps([meta.get("features"), meta["normalization"]], sort_keys=True)


def head_motion(model: SpeakModel, speech: np.ndarray, smooth_hz: float | None) -> np.ndarray:
    """``(T, 3)`` angles from ``speech`` with the model's synthesis method (MMSE by default;
    random methods draw with ``jax.random.key(0)``), low-passed at ``smooth_hz``."""
    from hmjax.jdbn.synthesis import synthesize

    method, key = synthesis_method(model)
    return synthesize(model.params, [speech], method, key, smooth_hz=smooth_hz)[0]


def expressive(
    model: SpeakModel, angles: np.ndarray, smooth_hz: float | None, expressiveness: float
) -> np.ndarray:
    """``angles`` with their deviation from the model's neutral pose scaled by
    ``expressiveness`` times the calibration gain
    (:func:`hmjax.live.agent.calibration.offline_gain`;
    1 where the model's corpus is not at hand)."""
    from hmjax.jdbn.synthesis import neutral_pose
    from hmjax.live.agent.calibration import offline_gain

    calibrated = offline_gain(model, smooth_hz) if expressiveness else None
    gain = expressiveness * (1.0 if calibrated is None else calibrated)
    if np.all(gain == 1.0):
        return angles
    neutral = neutral_pose(model.params)
    return (neutral + gain * (angles - neutral)).astype(np.asarray(angles).dtype)


def save_motion(path: Path, angles: np.ndarray, metadata: dict) -> Path:
    """Write ``angles`` (float32, degrees), ``fps`` and ``metadata`` (JSON) as ``.npz``."""
    with atomic_file(path) as f:
        angles = np.asarray(angles, np.float32)
        np.savez(f, angles=angles, fps=np.float64(FPS), metadata=np.array(json.dumps(metadata)))
    return path
