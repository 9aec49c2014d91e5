"""Features of a whole corpus, in parallel processes, with an on-disk cache.

``extract_corpus(corpus, cache_dir=..., num_workers=...)`` gives, per kept utterance, the
(T, 6) speech features and the (T, 3) head angles on the same 120 fps grid (frame t of
both is t / 120 s), plus the report of everything excluded.

Cache: one ``.npz`` per utterance (``allow_pickle=False``), named after the utterance and
its audio path, holding a key: the SHA-256 of the effective feature options, the reader
options, and the size and mtime of the audio and motion files. A second run with the same
key reads the file; any change of option or source recomputes; an unreadable entry is
recomputed and overwritten, never fatal.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from hmjax._util.errors import BadInputError, Exclusion, exclusion_from_error
from hmjax._util.files import atomic_file
from hmjax._util.workers import parallel_map
from hmjax.data.features.audio import read_wav
from hmjax.data.features.headmotion import load_head
from hmjax.data.features.prosody import MAX_FPS, ProsodyConfig, frame_count, prosody
from hmjax.data.formats.names import safe_name

__all__ = [
    "CorpusFeatures",
    "FeatureConfig",
    "UtteranceFeatures",
    "extract_corpus",
    "utterance_features",
]

# Bump when the meaning of cached arrays changes, so old entries are recomputed.
CACHE_VERSION = 1
_ARRAYS = ("speech", "head", "voiced", "f0_hz", "intensity_db")


@dataclass(frozen=True)
class FeatureConfig:
    """Feature options of a corpus extraction.

    Attributes:
        prosody: Praat settings (:class:`ProsodyConfig`).
        fps: frame grid rate (120, the motion-capture rate).
        pitch_ceiling_by_gender: e.g. ``{"M": 300, "F": 500}``; overrides the default.
        pitch_ceiling_by_speaker: e.g. ``{"Ses01M": 280}``; overrides gender and default.
    """

    prosody: ProsodyConfig = field(default_factory=ProsodyConfig)
    fps: float = 120.0
    pitch_ceiling_by_gender: Mapping[str, float] = field(default_factory=dict)
    pitch_ceiling_by_speaker: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        # Bad options fail here, once, not as one exclusion per utterance.
        if not 0 < self.fps <= MAX_FPS:
            raise ValueError(f"fps must be in (0, {MAX_FPS:g}], got {self.fps}")
        for ceiling in [
            *self.pitch_ceiling_by_gender.values(),
            *self.pitch_ceiling_by_speaker.values(),
        ]:
            dataclasses.replace(self.prosody, pitch_ceiling=float(ceiling))  # validates

    def prosody_options(self, speaker: str | None = None, gender: str | None = None) -> dict:
        """Effective Praat options for one speaker (ceiling: speaker > gender > default)."""
        options = self.prosody.to_dict()
        if gender in self.pitch_ceiling_by_gender:
            options["pitch_ceiling"] = float(self.pitch_ceiling_by_gender[gender])
        if speaker in self.pitch_ceiling_by_speaker:
            options["pitch_ceiling"] = float(self.pitch_ceiling_by_speaker[speaker])
        return options

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict (for results and model metadata)."""
        out = dataclasses.asdict(self)
        out["pitch_ceiling_by_gender"] = dict(self.pitch_ceiling_by_gender)
        out["pitch_ceiling_by_speaker"] = dict(self.pitch_ceiling_by_speaker)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FeatureConfig:
        """Inverse of :meth:`to_dict`."""
        data = dict(data)
        data["prosody"] = ProsodyConfig(**data.get("prosody", {}))
        return cls(**data)


class UtteranceFeatures(NamedTuple):
    """Frame-aligned features of one utterance (T frames at 120 fps)."""

    id: str
    speaker: str
    session: str
    gender: str | None
    emotion: str | None
    speech: np.ndarray  # (T, 6) [F0, I, dF0, dI, ddF0, ddI]
    head: np.ndarray  # (T, 3) degrees (pitch, yaw, roll)
    voiced: np.ndarray  # (T,) bool
    f0_hz: np.ndarray  # (T,)
    intensity_db: np.ndarray  # (T,)


@dataclass
class CorpusFeatures:
    """Result of :func:`extract_corpus`.

    Attributes:
        utterances: features of the kept utterances, in corpus order.
        excluded: the corpus report followed by utterances whose features failed.
        config: the options used.
        cache_hits, cache_misses, cache_corrupt: how entries were served.
    """

    utterances: list[UtteranceFeatures]
    excluded: list
    config: FeatureConfig
    cache_hits: int = 0
    cache_misses: int = 0
    cache_corrupt: int = 0

    def __len__(self) -> int:
        return len(self.utterances)

    def __iter__(self):
        return iter(self.utterances)

    @property
    def ids(self) -> list[str]:
        return [u.id for u in self.utterances]

    @property
    def speakers(self) -> list[str]:
        return [u.speaker for u in self.utterances]

    @property
    def speech(self) -> list[np.ndarray]:
        return [u.speech for u in self.utterances]

    @property
    def head(self) -> list[np.ndarray]:
        return [u.head for u in self.utterances]


class _Job(NamedTuple):
    id: str
    wav_path: str
    head_path: str
    head_format: str
    head_options: dict
    num_frames: int
    prosody_options: dict
    fps: float
    cache_path: str | None
    start_s: float = 0.0
    end_s: float | None = None


def utterance_features(utterance, config: FeatureConfig | None = None) -> UtteranceFeatures:
    """Features of one :class:`~hmjax.data.corpus.Utterance` (no cache, this process).

    Raises:
        BadInputError: the audio or motion cannot give features.
    """
    config = config or FeatureConfig()
    arrays, _ = _compute(_job(utterance, config, None))
    return _features(utterance, arrays)


def extract_corpus(
    corpus: Iterable,
    *,
    cache_dir: str | Path | None = None,
    num_workers: int | None = None,
    config: FeatureConfig | None = None,
    progress: bool = True,
) -> CorpusFeatures:
    """Speech and head features of every utterance of a corpus (Sec. 3.2).

    Args:
        corpus: a :class:`~hmjax.data.corpus.Corpus` (or any iterable of utterances).
        cache_dir: directory of cached ``.npz`` entries (created); ``None``: no cache.
        num_workers: processes (``None``: all available cores; ``1``: this process).
        config: feature options (defaults: the paper's).
        progress: show a tqdm progress bar.

    Returns:
        :class:`CorpusFeatures`; utterances whose features fail (e.g. no voiced frame) are
        reported in ``excluded`` with the file and the reason, and the others go on.
    """
    config = config or FeatureConfig()
    utterances = list(corpus)
    if cache_dir is not None:
        cache_dir = Path(cache_dir)
        cache_dir.mkdir(parents=True, exist_ok=True)
    jobs = [_job(u, config, cache_dir) for u in utterances]
    results: list[Any] = [None] * len(jobs)
    for i, result in parallel_map(
        _run_job, jobs, num_workers=num_workers, desc="speech features", progress=progress
    ):
        results[i] = result
    out = CorpusFeatures([], list(getattr(corpus, "excluded", [])), config)
    for utt, result in zip(utterances, results, strict=True):
        if isinstance(result, tuple) and len(result) == 2 and isinstance(result[0], str):
            out.excluded.append(Exclusion(*result))
            continue
        arrays, status = result
        out.cache_hits += status == "hit"
        out.cache_misses += status in ("miss", "corrupt")
        out.cache_corrupt += status == "corrupt"
        out.utterances.append(_features(utt, arrays))
    return out


def _job(utt, config: FeatureConfig, cache_dir: Path | None) -> _Job:
    start_s, end_s = float(getattr(utt, "start_s", 0.0)), getattr(utt, "end_s", None)
    cache_path = None
    if cache_dir is not None:
        # The name says which utterance; the key inside says which options and sources.
        source = str(Path(utt.wav_path).resolve())
        if start_s or end_s is not None:  # a segment of a take
            source += f"@{start_s!r}"
        tag = hashlib.sha1(source.encode()).hexdigest()[:10]
        cache_path = str(cache_dir / f"{safe_name(utt.id)}-{tag}.npz")
    return _Job(
        id=utt.id,
        wav_path=str(utt.wav_path),
        head_path=str(utt.head_path),
        head_format=utt.head_format,
        head_options=dict(utt.head_options),
        num_frames=int(utt.num_frames),
        prosody_options=config.prosody_options(utt.speaker, utt.gender),
        fps=float(config.fps),
        cache_path=cache_path,
        start_s=start_s,
        end_s=end_s,
    )


def _features(utt, arrays: Mapping[str, np.ndarray]) -> UtteranceFeatures:
    return UtteranceFeatures(
        utt.id,
        utt.speaker,
        utt.session,
        utt.gender,
        utt.emotion,
        *(arrays[name] for name in _ARRAYS),
    )


def _cache_key(job: _Job) -> str:
    def stamp(path: str) -> list[int]:
        st = os.stat(path)
        return [st.st_size, st.st_mtime_ns]

    payload = {
        "version": CACHE_VERSION,
        "prosody": job.prosody_options,
        "fps": job.fps,
        "num_frames": job.num_frames,
        "head_format": job.head_format,
        "head_options": job.head_options,
        "wav": stamp(job.wav_path),
        "head": stamp(job.head_path),
    }
    if job.start_s or job.end_s is not None:  # keys of whole files stay as they were
        payload["segment"] = [job.start_s, job.end_s]
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def _compute(job: _Job) -> tuple[dict[str, np.ndarray], str]:
    segment = {"start_s": job.start_s, "end_s": job.end_s}
    waveform, sample_rate = read_wav(job.wav_path, **segment)
    audio_frames = frame_count(waveform.size, sample_rate, job.fps)
    if audio_frames < job.num_frames:
        raise BadInputError(
            job.wav_path,
            f"{audio_frames} audio frames, expected {job.num_frames} "
            "(file changed since the corpus was built?)",
        )
    speech = prosody(
        waveform, sample_rate, job.num_frames, job.fps, source=job.wav_path, **job.prosody_options
    )
    head = load_head(job.head_path, job.head_format, **segment, **job.head_options).angles
    if head.shape[0] < job.num_frames:
        raise BadInputError(
            job.head_path, f"{head.shape[0]} motion frames, expected {job.num_frames}"
        )
    arrays = {
        "speech": speech["speech"],
        "head": np.ascontiguousarray(head[: job.num_frames]),
        "voiced": speech["voiced"],
        "f0_hz": speech["f0_hz"],
        "intensity_db": speech["intensity_db"],
    }
    return arrays, "computed"


def _read_cache(path: str, key: str, num_frames: int) -> dict[str, np.ndarray] | None:
    """The cached arrays, ``None`` on a key mismatch; raises on a corrupt entry."""
    with np.load(path, allow_pickle=False) as data:
        if str(data["key"]) != key:
            return None
        arrays = {name: data[name] for name in _ARRAYS}
    if any(a.shape[0] != num_frames for a in arrays.values()):
        raise ValueError("cached arrays have the wrong length")
    return arrays


def _write_cache(path: str, key: str, arrays: Mapping[str, np.ndarray]) -> None:
    # Temporary file in the same directory, then an atomic rename: a crash or a
    # concurrent run never leaves a half-written entry under the final name.
    with atomic_file(path) as f:
        np.savez(f, key=np.array(key), **arrays)


def _run_job(job: _Job) -> tuple[dict[str, np.ndarray], str] | tuple[str, str]:
    """Worker: cached or computed arrays and how they were served, or ``(id, reason)``."""
    try:
        status = "off"
        if job.cache_path is not None:
            key = _cache_key(job)
            status = "miss"
            if os.path.exists(job.cache_path):
                try:
                    arrays = _read_cache(job.cache_path, key, job.num_frames)
                except Exception:  # corrupt entry: recompute, never fatal
                    arrays, status = None, "corrupt"
                if arrays is not None:
                    return arrays, "hit"
        arrays, _ = _compute(job)
        if job.cache_path is not None:
            _write_cache(job.cache_path, key, arrays)
        return arrays, status
    except Exception as err:  # one bad utterance must not stop the corpus
        return tuple(exclusion_from_error(job.id, err))
