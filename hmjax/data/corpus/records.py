"""Utterance and Corpus records, the exclusion report, and the parquet manifest."""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from hmjax._util.errors import BadInputError, Exclusion, exclusion_from_error, reason_category
from hmjax._util.files import atomic_path
from hmjax.data.features.headmotion import HEAD_FPS, load_head

__all__ = [
    "Corpus",
    "Exclusion",
    "Utterance",
    "UtteranceInfo",
    "Word",
    "exclusion_from_error",
    "reason_category",
]

_MANIFEST_FORMAT = "hmjax.corpus_manifest/2"  # /2 adds start_s, end_s (segments)
_MANIFEST_FORMAT_V1 = "hmjax.corpus_manifest/1"


class Word(NamedTuple):
    """A word interval, seconds from the start of the utterance's audio."""

    word: str
    start_s: float
    end_s: float


@dataclass(frozen=True, eq=False)
class UtteranceInfo:
    """What a reader knows of an utterance before its files are read: who, what, where.

    Attributes:
        id: unique id (IEMOCAP: ``Ses01F_impro01_F000``; folder: the file stem).
        speaker: speaker id (IEMOCAP: ``Ses01F`` ...), the unit of mean normalisation.
        session: recording session (IEMOCAP: ``Session1`` ...), the unit of folds.
        gender: ``"F"``, ``"M"`` or None when unknown.
        emotion: categorical label (IEMOCAP codes: ``neu``, ``ang`` ...) or None.
        wav_path: audio file.
        transcript: text, ``""`` when none.
        words: word intervals, seconds from the start of the audio.
        head_path: head-motion file; ``head_format`` (``iemocap``/``csv``/``bvh``/``smplx``)
            and ``head_options`` (JSON-able reader options, in the subclasses) say how to
            read it.
        start_s, end_s: where the utterance lies in its audio and motion files: a segment
            ``[start_s, end_s)`` of a long take (full-body corpora), its words relative to
            ``start_s``; ``0.0`` and ``None`` (the defaults): the whole files.
    """

    id: str
    speaker: str
    session: str
    gender: str | None
    emotion: str | None
    wav_path: Path
    transcript: str
    words: tuple[Word, ...]
    head_path: Path
    head_format: str
    start_s: float = field(default=0.0, kw_only=True)
    end_s: float | None = field(default=None, kw_only=True)

    def info(self) -> dict[str, Any]:
        """The :class:`UtteranceInfo` fields by name."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(UtteranceInfo)}


@dataclass(frozen=True, eq=False)
class Utterance(UtteranceInfo):
    """One utterance: speech file, words and head motion of the speaker.

    Attributes:
        (those of :class:`UtteranceInfo`, then)
        num_frames: T, the common length of audio and motion on the 120 fps grid (both are
            trimmed to the shorter; frame t is t / 120 s).
        head_options: JSON-able options of the head-motion reader.
        fps: the frame rate (120).
    """

    num_frames: int
    head_options: Mapping[str, Any] = field(default_factory=dict)
    fps: float = HEAD_FPS
    _head: np.ndarray | None = field(default=None, repr=False)

    @property
    def segment(self) -> dict[str, float | None]:
        """``{"start_s": ..., "end_s": ...}``, the keywords of the audio and motion readers."""
        return {"start_s": self.start_s, "end_s": self.end_s}

    @property
    def duration_s(self) -> float:
        """Length in seconds, ``num_frames / fps``."""
        return self.num_frames / self.fps

    @property
    def head(self) -> np.ndarray:
        """(T, 3) head angles in degrees, (pitch, yaw, roll), at 120 fps (read lazily)."""
        if self._head is None:
            angles = load_head(
                self.head_path, self.head_format, **self.segment, **self.head_options
            ).angles
            if angles.shape[0] < self.num_frames:
                raise BadInputError(
                    self.head_path,
                    f"has {angles.shape[0]} frames, the manifest expects {self.num_frames} "
                    "(file changed since the corpus was built?)",
                )
            object.__setattr__(self, "_head", np.ascontiguousarray(angles[: self.num_frames]))
        return self._head

    def without_head(self) -> Utterance:
        """A copy that does not hold the head array (it reloads on access)."""
        return dataclasses.replace(self, _head=None)


class Corpus:
    """Utterances of a corpus and the report of what was excluded, and why.

    Iterating gives :class:`Utterance` objects in corpus order; ``corpus["id"]`` or
    ``corpus[i]`` selects one; ``corpus.excluded`` is a list of :class:`Exclusion`
    ``(utterance_or_file, reason)``.
    """

    def __init__(
        self,
        utterances: Iterable[Utterance],
        excluded: Iterable[Exclusion] = (),
        *,
        root: str | Path | None = None,
        layout: str | None = None,
    ):
        self.utterances: tuple[Utterance, ...] = tuple(utterances)
        self.excluded: list[Exclusion] = [Exclusion(*e) for e in excluded]
        self.root = None if root is None else Path(root)
        self.layout = layout
        self._by_id = {u.id: u for u in self.utterances}
        if len(self._by_id) != len(self.utterances):
            dup = [k for k, n in Counter(u.id for u in self.utterances).items() if n > 1]
            raise ValueError(f"duplicate utterance ids: {dup[:5]}")

    def __iter__(self) -> Iterator[Utterance]:
        return iter(self.utterances)

    def __len__(self) -> int:
        return len(self.utterances)

    def __getitem__(self, key: int | str) -> Utterance:
        return self._by_id[key] if isinstance(key, str) else self.utterances[key]

    def __contains__(self, key: object) -> bool:
        return key in self._by_id

    def __repr__(self) -> str:
        return (
            f"Corpus({len(self)} utterances, {len(self.speakers)} speakers, "
            f"{len(self.excluded)} excluded, layout={self.layout!r})"
        )

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(u.id for u in self.utterances)

    @property
    def speakers(self) -> tuple[str, ...]:
        """Distinct speakers, sorted."""
        return tuple(sorted({u.speaker for u in self.utterances}))

    @property
    def sessions(self) -> tuple[str, ...]:
        """Distinct sessions, sorted."""
        return tuple(sorted({u.session for u in self.utterances}))

    @property
    def duration_s(self) -> float:
        return float(sum(u.duration_s for u in self.utterances))

    def select(self, keep: Callable[[Utterance], bool] | Iterable[str]) -> Corpus:
        """A sub-corpus (e.g. a fold): by predicate or by ids; the report is carried over."""
        if callable(keep):
            chosen = [u for u in self.utterances if keep(u)]
        else:
            wanted = set(keep)
            unknown = wanted - set(self._by_id)
            if unknown:
                raise KeyError(f"unknown utterance ids: {sorted(unknown)[:5]}")
            chosen = [u for u in self.utterances if u.id in wanted]
        return Corpus(chosen, self.excluded, root=self.root, layout=self.layout)

    def summary(self, *, lines: bool = True, max_lines: int | None = None) -> str:
        """Kept/excluded counts, reasons by kind, then one line per exclusion."""
        kept = (
            f"kept {len(self)} utterances ({self.duration_s / 60:.1f} min, "
            f"{len(self.speakers)} speakers); excluded {len(self.excluded)}"
        )
        out = [kept]
        counts = Counter(reason_category(e.reason) for e in self.excluded)
        for category, n in counts.most_common():
            out.append(f"  {n:6d}  {category}")
        if lines and self.excluded:
            out.append("excluded:")
            shown = self.excluded if max_lines is None else self.excluded[:max_lines]
            out.extend(f"  {e}" for e in shown)
            if len(shown) < len(self.excluded):
                out.append(f"  ... and {len(self.excluded) - len(shown)} more")
        return "\n".join(out)

    # ---- manifest -------------------------------------------------------------------

    def manifest(self) -> pd.DataFrame:
        """One row per utterance (no head arrays; they reload from ``head_path``)."""
        rows = []
        for u in self.utterances:
            rows.append(
                {
                    "id": u.id,
                    "speaker": u.speaker,
                    "session": u.session,
                    "gender": u.gender,
                    "emotion": u.emotion,
                    "wav_path": str(u.wav_path),
                    "transcript": u.transcript,
                    "words": [w.word for w in u.words],
                    "word_start_s": [float(w.start_s) for w in u.words],
                    "word_end_s": [float(w.end_s) for w in u.words],
                    "head_path": str(u.head_path),
                    "head_format": u.head_format,
                    "head_options": json.dumps(dict(u.head_options), sort_keys=True),
                    "num_frames": int(u.num_frames),
                    "fps": float(u.fps),
                    "start_s": float(u.start_s),
                    "end_s": None if u.end_s is None else float(u.end_s),
                }
            )
        return pd.DataFrame(rows, columns=_MANIFEST_COLUMNS)

    def to_parquet(self, path: str | Path) -> Path:
        """Write the manifest; the exclusion report travels in the file's metadata.

        Written atomically (temporary file, then rename).
        """
        path = Path(path)
        table = pa.Table.from_pandas(self.manifest(), schema=_MANIFEST_SCHEMA, preserve_index=False)
        meta = {
            b"hmjax": json.dumps(
                {
                    "format": _MANIFEST_FORMAT,
                    "root": None if self.root is None else str(self.root),
                    "layout": self.layout,
                    "excluded": [list(e) for e in self.excluded],
                }
            ).encode()
        }
        table = table.replace_schema_metadata({**(table.schema.metadata or {}), **meta})
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
        return path

    @classmethod
    def from_parquet(cls, path: str | Path) -> Corpus:
        """Read a manifest written by :meth:`to_parquet` (heads load lazily)."""
        table = pq.read_table(path)
        raw = (table.schema.metadata or {}).get(b"hmjax")
        if raw is None:
            raise ValueError(f"{path}: not an hmjax corpus manifest (no 'hmjax' metadata)")
        meta = json.loads(raw)
        if meta.get("format") not in (_MANIFEST_FORMAT, _MANIFEST_FORMAT_V1):
            raise ValueError(f"{path}: unsupported manifest format {meta.get('format')!r}")
        utterances = []
        for row in table.to_pylist():
            words = tuple(
                Word(w, float(s), float(e))
                for w, s, e in zip(
                    row["words"], row["word_start_s"], row["word_end_s"], strict=True
                )
            )
            utterances.append(
                Utterance(
                    id=row["id"],
                    speaker=row["speaker"],
                    session=row["session"],
                    gender=row["gender"],
                    emotion=row["emotion"],
                    wav_path=Path(row["wav_path"]),
                    transcript=row["transcript"],
                    words=words,
                    head_path=Path(row["head_path"]),
                    head_format=row["head_format"],
                    num_frames=int(row["num_frames"]),
                    head_options=json.loads(row["head_options"]),
                    fps=float(row["fps"]),
                    start_s=float(row.get("start_s") or 0.0),
                    end_s=None if row.get("end_s") is None else float(row["end_s"]),
                )
            )
        excluded = [Exclusion(*e) for e in meta["excluded"]]
        return cls(utterances, excluded, root=meta.get("root"), layout=meta.get("layout"))


_MANIFEST_SCHEMA = pa.schema(
    [
        ("id", pa.string()),
        ("speaker", pa.string()),
        ("session", pa.string()),
        ("gender", pa.string()),
        ("emotion", pa.string()),
        ("wav_path", pa.string()),
        ("transcript", pa.string()),
        ("words", pa.list_(pa.string())),
        ("word_start_s", pa.list_(pa.float64())),
        ("word_end_s", pa.list_(pa.float64())),
        ("head_path", pa.string()),
        ("head_format", pa.string()),
        ("head_options", pa.string()),
        ("num_frames", pa.int64()),
        ("fps", pa.float64()),
        ("start_s", pa.float64()),
        ("end_s", pa.float64()),
    ]
)
_MANIFEST_COLUMNS: Sequence[str] = _MANIFEST_SCHEMA.names
