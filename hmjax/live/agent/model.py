"""Model files that ``hmjax speak`` can apply: what their metadata must hold, and reading one.

A speak model is an :func:`hmjax.save` model file (prosody (6) -> angles (3)) whose
metadata names the TTS voice it is adapted to and carries that voice's speech
normalisation, the feature options and the synthesis settings (:func:`speak_metadata`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hmjax.data.tts.voices import Voice
from hmjax.live.agent.options import SpeakError

__all__ = ["MODEL_KIND", "SpeakModel", "load_speak_model", "speak_metadata", "synthesis_method"]

MODEL_KIND = "hmjax.speak-model"


@dataclass(frozen=True)
class SpeakModel:
    """A model file checked by :func:`load_speak_model`.

    Attributes:
        path: the file.
        condition: its label (metadata ``condition``, else the file's stem).
        voice: ``backend:voice`` it is adapted to.
        params: the :class:`~hmjax.jdbn.params.JDBNParams`.
        metadata: the file's metadata (:func:`speak_metadata`'s keys).
    """

    path: Path
    condition: str
    voice: str
    params: Any
    metadata: dict


def speak_metadata(
    voice: Voice, condition: str, normaliser, feature_config, extra: dict | None = None
) -> dict[str, Any]:
    """Model-file metadata that lets ``hmjax speak`` apply a model to new speech of ``voice``.

    Keys: ``kind`` (:data:`MODEL_KIND`), ``voice`` (``backend:name``), ``voice_group`` (the
    normaliser group of the voice), ``condition``, ``normalization`` (a
    :class:`~hmjax.data.features.SpeechNormaliser` dict with that group), ``features``
    (:class:`~hmjax.data.features.FeatureConfig` dict), ``synthesis`` (``{"method": "mmse"}``), plus
    ``extra`` (training provenance).
    """
    if voice.folder not in normaliser.groups:
        raise ValueError(f"the normaliser has no group {voice.folder!r} ({normaliser.groups})")
    return {
        "kind": MODEL_KIND,
        "voice": voice.label,
        "voice_group": voice.folder,
        "condition": condition,
        "normalization": normaliser.to_dict(),
        "features": feature_config.to_dict(),
        "synthesis": {"method": "mmse"},
        **(extra or {}),
    }


def synthesis_method(model: SpeakModel) -> tuple[str, Any]:
    """The model's synthesis method (metadata ``synthesis.method``, MMSE by default) and its
    PRNG key: ``jax.random.key(0)`` for the random methods, else ``None``."""
    from hmjax.jdbn.synthesis import KEYED_METHODS

    method = (model.metadata.get("synthesis") or {}).get("method", "mmse")
    if method not in KEYED_METHODS:
        return method, None
    import jax

    return method, jax.random.key(0)


def _unfit_reason(meta: dict) -> str | None:
    """Why ``meta`` cannot drive ``hmjax speak``; ``None`` when it can."""
    from hmjax.data.features import SpeechNormaliser

    voice, group = meta.get("voice"), meta.get("voice_group")
    norm = meta.get("normalization")
    if not voice or not group:
        return "its metadata names no TTS voice ('voice', 'voice_group')"
    if not isinstance(norm, dict):
        return "its metadata has no speech normalisation ('normalization')"
    try:
        normaliser = SpeechNormaliser.from_dict(norm)
    except (ValueError, KeyError, TypeError) as err:
        return f"its 'normalization' is not a speech normaliser ({err})"
    if group not in normaliser.groups:
        return f"its normalisation has no statistics for voice group {group!r}"
    return None


def load_speak_model(path: str | Path, *, what: str = "--model") -> SpeakModel:
    """Read a model file and check it can drive ``hmjax speak``.

    ``what`` names the file's origin in messages (``--model``, ``cached model``).

    Raises:
        SpeakError: no such file, not a readable hmjax model (the reason from
            :func:`hmjax.load`), or one without the voice and its speech normalisation in
            its metadata, or not 6-d speech / 3-d head.
    """
    from hmjax.data.formats.model import ModelFileError, load  # JAX: only when a model is read

    path = Path(path)
    try:
        params, meta = load(path)
    except FileNotFoundError:
        raise SpeakError(f"{what} {path}: no such file") from None
    except ModelFileError as err:
        raise SpeakError(f"{what} {path}: {err.problem}") from None
    if params.speech_means.shape[1] != 6 or params.head_means.shape[1] != 3:
        raise SpeakError(
            f"{what} {path}: a model of {params.speech_means.shape[1]}-d speech and "
            f"{params.head_means.shape[1]}-d head; hmjax speak needs prosody (6) -> angles (3)"
        )
    why = _unfit_reason(meta)
    if why:
        raise SpeakError(
            f"{what} {path}: an hmjax model, but not one for `hmjax speak`: {why}. Use a "
            "model made by hmjax.speak (the default without --model), or save yours "
            "with hmjax.live.agent.speak_metadata(...) as metadata"
        )
    condition = str(meta.get("condition") or path.stem)
    return SpeakModel(path, condition, str(meta["voice"]), params, meta)
