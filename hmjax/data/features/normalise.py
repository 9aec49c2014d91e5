"""Speech-feature normalisation: per-speaker mean removal, global standard deviation.

Sec. 3.2 of Sadoughi & Busso (2016): each speaker's mean is subtracted from that speaker's
features, and every feature is divided by the standard deviation of the whole training set.
The statistics are fitted on training folds only and travel with the model as a JSON dict
(:meth:`SpeechNormaliser.to_dict`), so test folds are normalised with training statistics.

Sec. 4.1 (synthetic speech of the parallel corpus): per-voice mean removal, and a scale that
matches each voice's standard deviation to that of the neutral natural sentences
(:func:`fit_synthetic_normaliser`), so TTS prosody lands in the space the model was trained
on.

Every normaliser maps a group's features ``x`` (T, D) to ``(x - offsets[group]) /
scales[group]``.

Bad input is a ``ValueError`` naming the utterance (its index and group) or the statistic:
features that are not (T, D) real numbers with D the number of feature names, NaN or
infinite values, values so large that the statistics overflow, a group with no frames, or
a stored normaliser with missing, non-finite or non-positive statistics. A feature that is
constant over the fitting data (std below 1e-12) is left unscaled (scale 1).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hmjax.data.features.prosody import SPEECH_FEATURES

__all__ = [
    "NEUTRAL_EMOTIONS",
    "SpeechNormaliser",
    "fit_parallel_normaliser",
    "fit_speaker_normaliser",
    "fit_synthetic_normaliser",
]

#: Emotion labels of neutral sentences in :func:`fit_parallel_normaliser` (no label too).
NEUTRAL_EMOTIONS = ("neu", "neutral")

_FORMAT = "hmjax.speech_normaliser/1"


@dataclass(frozen=True)
class SpeechNormaliser:
    """Per-group offset and scale, ``z = (x - offsets[g]) / scales[g]``.

    Attributes:
        mode: ``"speaker"`` (natural speech, Sec. 3.2) or ``"synthetic"`` (TTS voices,
            Sec. 4.1).
        offsets: group (speaker or voice) -> (D,) mean removed.
        scales: group -> (D,) divisor. In speaker mode all groups share the global std.
        global_std: (D,) training-set std after per-speaker mean removal.
        feature_names: names of the D columns.
        neutral_std: synthetic mode only: (D,) std of the neutral natural sentences after
            speaker-mean removal, the target each voice is matched to.
    """

    mode: str
    offsets: Mapping[str, np.ndarray]
    scales: Mapping[str, np.ndarray]
    global_std: np.ndarray
    feature_names: tuple[str, ...] = SPEECH_FEATURES
    neutral_std: np.ndarray | None = None

    def __post_init__(self):
        if self.mode not in ("speaker", "synthetic"):
            raise ValueError(f"mode must be 'speaker' or 'synthetic', got {self.mode!r}")
        if self.mode == "synthetic" and self.neutral_std is None:
            raise ValueError("synthetic mode needs neutral_std")
        if set(self.offsets) != set(self.scales):
            raise ValueError(
                f"offsets and scales name different groups: {sorted(self.offsets)} vs "
                f"{sorted(self.scales)}"
            )
        dim = len(self.feature_names)
        named = [("global_std", self.global_std, True)]
        named += [(f"offsets[{g!r}]", v, False) for g, v in self.offsets.items()]
        named += [(f"scales[{g!r}]", v, True) for g, v in self.scales.items()]
        if self.neutral_std is not None:
            named.append(("neutral_std", self.neutral_std, True))
        for name, value, positive in named:
            v = np.asarray(value)
            if v.shape != (dim,) or v.dtype.kind not in "iuf":
                raise ValueError(f"{name} must be {dim} numbers, got {v.dtype} {v.shape}")
            if not np.all(np.isfinite(v)) or (positive and not np.all(v > 0)):
                kind = "positive and finite" if positive else "finite"
                raise ValueError(f"{name} must be {kind}, got {v.tolist()}")

    @property
    def groups(self) -> tuple[str, ...]:
        """Speakers (or voices) with fitted statistics."""
        return tuple(self.offsets)

    def apply(self, features: np.ndarray, group: str) -> np.ndarray:
        """Normalise one utterance's (T, D) features of ``group``.

        Raises:
            KeyError: ``group`` has no statistics; add it with :meth:`with_group` (a test
                speaker's mean is fitted on that speaker's own speech, never its motion).
            ValueError: ``features`` are not (T, D) finite numbers.
        """
        if group not in self.offsets:
            raise KeyError(
                f"no normalisation statistics for {group!r} (have {list(self.offsets)}); "
                "use with_group() to add a new speaker or voice"
            )
        x = _checked(features, len(self.feature_names), f"features of {group!r}")
        return (x - self.offsets[group]) / self.scales[group]

    def invert(self, normalised: np.ndarray, group: str) -> np.ndarray:
        """Undo :meth:`apply`."""
        return np.asarray(normalised) * self.scales[group] + self.offsets[group]

    def with_group(self, group: str, features: Iterable[np.ndarray]) -> SpeechNormaliser:
        """A copy with ``group``'s mean taken from its own ``features``; scale unchanged.

        In speaker mode the scale is the training global std. In synthetic mode the voice's
        own std is matched to the stored target (Sec. 4.1).
        """
        what = f"group {group!r}"
        stacked = _stack(features, len(self.feature_names), what)
        offsets = dict(self.offsets)
        scales = dict(self.scales)
        offsets[group] = _mean(stacked, what)
        if self.mode == "synthetic":
            scales[group] = _std(stacked, what) * self.global_std / self.neutral_std
        else:
            scales[group] = self.global_std.copy()
        return SpeechNormaliser(
            self.mode, offsets, scales, self.global_std, self.feature_names, self.neutral_std
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable dict (lists of floats) for a model file's metadata."""
        return {
            "format": _FORMAT,
            "mode": self.mode,
            "feature_names": list(self.feature_names),
            "global_std": self.global_std.tolist(),
            "offsets": {g: v.tolist() for g, v in self.offsets.items()},
            "scales": {g: v.tolist() for g, v in self.scales.items()},
            "neutral_std": None if self.neutral_std is None else self.neutral_std.tolist(),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SpeechNormaliser:
        """Inverse of :meth:`to_dict`.

        Raises:
            ValueError: not a normaliser dict, a missing field, or bad statistics.
        """
        if not isinstance(data, Mapping) or data.get("format") != _FORMAT:
            found = data.get("format") if isinstance(data, Mapping) else type(data).__name__
            raise ValueError(f"not a speech normaliser dict (format {found!r})")

        def array(v):
            return None if v is None else np.asarray(v, dtype=np.float64)

        try:
            return cls(
                mode=str(data["mode"]),
                offsets={g: array(v) for g, v in data["offsets"].items()},
                scales={g: array(v) for g, v in data["scales"].items()},
                global_std=array(data["global_std"]),
                feature_names=tuple(data["feature_names"]),
                neutral_std=array(data.get("neutral_std")),
            )
        except (KeyError, TypeError, AttributeError, ValueError) as err:
            raise ValueError(f"bad speech normaliser dict ({type(err).__name__}: {err})") from None

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict`."""
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> SpeechNormaliser:
        """Inverse of :meth:`to_json` (ValueError for text that is not such JSON)."""
        try:
            data = json.loads(text)
        except (TypeError, json.JSONDecodeError) as err:
            raise ValueError(f"speech normaliser JSON does not parse ({err})") from None
        return cls.from_dict(data)


def fit_speaker_normaliser(
    features: Sequence[np.ndarray],
    speakers: Sequence[str],
    feature_names: Sequence[str] = SPEECH_FEATURES,
) -> SpeechNormaliser:
    """Fit Sec. 3.2's normalisation on training utterances only.

    Args:
        features: training utterances, each (T_i, D).
        speakers: speaker of each utterance.
        feature_names: names of the D columns.

    Returns:
        Speaker means (frame-weighted over all of a speaker's frames) and the global std of
        the mean-removed training frames, so the normalised training set has per-speaker
        means 0 and global std 1.

    Raises:
        ValueError: no utterances, labels that do not match, or bad features (see the module
            docstring); the message names the utterance.
    """
    dim = len(feature_names)
    by_speaker = _group(features, speakers, dim)
    stacked = {s: _stack(xs, dim, f"speaker {s!r}") for s, xs in by_speaker.items()}
    offsets = {s: _mean(x, f"speaker {s!r}") for s, x in stacked.items()}
    # Global std after mean removal: between-speaker offsets are not prosodic variation.
    centred = np.concatenate([x - offsets[s] for s, x in stacked.items()])
    global_std = _std(centred, "training speech")
    scales = {s: global_std.copy() for s in offsets}
    return SpeechNormaliser("speaker", offsets, scales, global_std, tuple(feature_names))


def fit_synthetic_normaliser(
    synthetic_features: Sequence[np.ndarray],
    voices: Sequence[str],
    natural: SpeechNormaliser,
    neutral_features: Sequence[np.ndarray],
    neutral_speakers: Sequence[str],
) -> SpeechNormaliser:
    """Sec. 4.1: per-voice mean removal, std matched to the neutral natural sentences.

    Each TTS voice ``v`` gets ``z = (x - m_v) / s_v`` with ``s_v = sigma_v * g / sigma_n``,
    where ``sigma_v`` is the voice's std, ``g`` the natural global std and ``sigma_n`` the std
    of the neutral natural sentences after their speaker's mean is removed. Normalised
    synthetic speech then has zero mean and the same std as the normalised neutral natural
    speech (``sigma_n / g``), i.e. lies where the model saw neutral prosody.

    Args:
        synthetic_features: TTS utterances, each (T_i, D).
        voices: voice of each synthetic utterance.
        natural: the speaker-mode normaliser fitted on the training folds.
        neutral_features: neutral-emotion natural training utterances, each (T_i, D).
        neutral_speakers: their speakers (must be groups of ``natural``).
    """
    if natural.mode != "speaker":
        raise ValueError("natural must be a speaker-mode normaliser")
    dim = len(natural.feature_names)
    neutral = _group(neutral_features, neutral_speakers, dim, "neutral natural")
    unknown = sorted(set(neutral) - set(natural.offsets))
    if unknown:
        raise ValueError(f"neutral speakers {unknown} have no statistics in the natural normaliser")
    centred = np.concatenate(
        [
            _stack(xs, dim, f"neutral speaker {s!r}") - natural.offsets[s]
            for s, xs in neutral.items()
        ]
    )
    neutral_std = _std(centred, "neutral natural speech")
    offsets, scales = {}, {}
    for voice, xs in _group(synthetic_features, voices, dim, "synthetic").items():
        stacked = _stack(xs, dim, f"voice {voice!r}")
        offsets[voice] = _mean(stacked, f"voice {voice!r}")
        scales[voice] = _std(stacked, f"voice {voice!r}") * natural.global_std / neutral_std
    return SpeechNormaliser(
        "synthetic", offsets, scales, natural.global_std.copy(), natural.feature_names, neutral_std
    )


def fit_parallel_normaliser(
    synthetic_features: Sequence[np.ndarray],
    voices: Sequence[str],
    natural_features: Sequence[np.ndarray],
    natural_speakers: Sequence[str],
    natural_emotions: Sequence[str | None],
) -> SpeechNormaliser:
    """Sec. 4.1 for a whole parallel corpus: the synthetic normaliser against all of the
    natural corpus (the one :func:`hmjax.data.parallel.builder.build_parallel_corpus` stores).

    The natural normaliser is :func:`fit_speaker_normaliser` of every natural utterance;
    the neutral sentences are those labelled ``neu`` / ``neutral`` or not labelled at all
    (every sentence when none is), then :func:`fit_synthetic_normaliser`.

    Args:
        synthetic_features: TTS utterances, each (T_i, D).
        voices: voice of each synthetic utterance.
        natural_features: natural utterances, each (T_i, D).
        natural_speakers: their speakers.
        natural_emotions: their emotion labels (None: unlabelled).
    """
    natural = fit_speaker_normaliser(natural_features, natural_speakers)
    neutral = [
        k for k, emotion in enumerate(natural_emotions) if (emotion or "neu") in NEUTRAL_EMOTIONS
    ] or list(range(len(natural_features)))
    return fit_synthetic_normaliser(
        synthetic_features,
        voices,
        natural,
        [natural_features[k] for k in neutral],
        [natural_speakers[k] for k in neutral],
    )


def _group(
    features: Sequence[np.ndarray], groups: Sequence[str], dim: int, what: str = "training"
) -> dict[str, list[np.ndarray]]:
    """Checked (T_i, dim) arrays by group label, in first-seen order."""
    if len(features) != len(groups):
        raise ValueError(f"{len(features)} feature arrays but {len(groups)} group labels")
    if not len(features):
        raise ValueError(f"no {what} utterances")
    out: dict[str, list[np.ndarray]] = {}
    for i, (x, g) in enumerate(zip(features, groups, strict=True)):
        out.setdefault(str(g), []).append(_checked(x, dim, f"{what} utterance {i} ({g!r})"))
    return out


def _checked(x: Any, dim: int, what: str) -> np.ndarray:
    """``x`` as a finite (T, dim) float64 array, or a ValueError naming ``what``."""
    try:
        a = np.asarray(x)
    except Exception as err:  # ragged lists and the like
        raise ValueError(f"{what}: not an array ({err})") from None
    if a.ndim != 2 or a.shape[1] != dim or a.dtype.kind not in "iuf":
        raise ValueError(f"{what}: expected (T, {dim}) numbers, got {a.dtype} {a.shape}")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: holds NaN or infinite values")
    return a


def _stack(features: Iterable[np.ndarray], dim: int, what: str) -> np.ndarray:
    arrays = [_checked(x, dim, what) for x in features]
    if not arrays or sum(a.shape[0] for a in arrays) == 0:
        raise ValueError(f"{what}: no frames to fit statistics on")
    return np.concatenate(arrays, axis=0)


def _mean(x: np.ndarray, what: str) -> np.ndarray:
    with np.errstate(over="ignore", invalid="ignore"):
        return _finite(x.mean(axis=0), f"mean of {what}")


def _std(x: np.ndarray, what: str) -> np.ndarray:
    with np.errstate(over="ignore", invalid="ignore"):
        std = _finite(x.std(axis=0), f"std of {what}")
    # A constant feature would divide by zero; leave it unscaled instead.
    return np.where(std > 1e-12, std, 1.0)


def _finite(stat: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(stat)):
        raise ValueError(f"{what} overflows: feature values too large")
    return stat
