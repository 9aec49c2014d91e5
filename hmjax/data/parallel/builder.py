"""Build the time-aligned parallel corpus of a whole corpus (Sec. 4.1).

For every utterance and every requested TTS voice: synthesise the transcript, warp it word
by word onto the natural word timing (PSOLA), fill digital silence with the recording's
background noise, and write it in the folder layout next to the original, with the same
utterance id and the original head motion. Then extract its speech features (cached) and
fit the synthetic-voice normalisation (per-voice mean, std matched to the neutral natural
sentences).

Layout, for a corpus at ``ROOT``::

    ROOT-parallel/<backend>-<voice>/NAME.wav           aligned TTS speech (natural rate)
                                    NAME.headpose.csv  the original head motion, 120 fps
                                    NAME.TextGrid      the natural word timing ("words")
                                    NAME.txt           transcript
                                    NAME.alignment.json  report + cache key
                                    speakers.csv       speaker = voice, session kept
    ROOT-parallel/report.json, synthetic_normaliser.json, features-cache/

Per-utterance failures (TTS error, out-of-vocabulary word, alignment failure, unreadable
input) are reported and skipped; the others are built. A second run reuses every
utterance whose inputs and options did not change.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import soundfile as sf

from hmjax._util.files import atomic_file
from hmjax._util.workers import parallel_map
from hmjax.data.corpus.folder import load_folder
from hmjax.data.features.audio import read_wav
from hmjax.data.features.extract import extract_corpus
from hmjax.data.features.headmotion import load_head
from hmjax.data.features.normalise import fit_parallel_normaliser
from hmjax.data.formats.headpose_csv import write_headpose_csv
from hmjax.data.formats.names import safe_name
from hmjax.data.formats.speakers_csv import write_speakers
from hmjax.data.formats.textgrid import write_word_tier
from hmjax.data.parallel.forced import force_align
from hmjax.data.parallel.psola import align, resample
from hmjax.data.parallel.silence import fill_silence
from hmjax.data.tts import TTSError, synthesize_many
from hmjax.data.tts.voices import DEFAULT_VOICES, voice_folder, voice_gender

__all__ = [
    "DEFAULT_VOICES",
    "ParallelCorpus",
    "VoiceResult",
    "build_parallel_corpus",
    "default_output",
    "speakable",
    "voice_folder",
    "voice_gender",
]

BUILD_VERSION = 1  # bump when the output of an unchanged input would change
#: Columns of a voice folder's ``speakers.csv`` (speaker = voice; the natural speaker kept).
SPEAKER_COLUMNS = ("name", "speaker", "session", "gender", "emotion", "source_speaker")


class _Source(NamedTuple):
    """One natural utterance to re-speak, as a worker process needs it (picklable)."""

    id: str
    wav: str
    transcript: str  # speakable: non-speech tags removed
    words: list[tuple[str, float, float]]  # natural word timing; [] for pocketsphinx
    head_path: str
    head_format: str
    head_options: dict
    num_frames: int
    start_s: float = 0.0  # the utterance's segment of its files (a long take)
    end_s: float | None = None


class _Job(NamedTuple):
    """Utterances one worker builds for one voice."""

    sources: list[_Source]
    out_dir: str
    backend: str
    voice: str
    options: dict
    fill: bool
    force: bool


@dataclass
class VoiceResult:
    """What was built for one voice.

    Attributes:
        voice: ``<backend>-<voice>`` folder name.
        folder: where it was written.
        built: ids written (or reused from the cache).
        reused: ids whose cached output was still valid.
        failed: (id, reason) of utterances that could not be built.
        reports: id -> alignment report (JSON-able dict).
    """

    voice: str
    folder: Path
    built: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)
    reports: dict[str, dict] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        errors = np.concatenate(
            [np.asarray(r["boundary_errors_ms"], float) for r in self.reports.values()]
            or [np.zeros(0)]
        )
        cents = [r["f0_abs_change_cents"] for r in self.reports.values()]
        cents = [c for c in cents if np.isfinite(c)]
        return {
            "voice": self.voice,
            "built": len(self.built),
            "reused": len(self.reused),
            "failed": len(self.failed),
            "boundary_error_median_ms": float(np.median(errors)) if errors.size else None,
            "boundary_error_p90_ms": float(np.percentile(errors, 90)) if errors.size else None,
            "f0_abs_change_median_cents": float(np.median(cents)) if cents else None,
        }


@dataclass
class ParallelCorpus:
    """Result of `build_parallel_corpus`.

    Attributes:
        root: the ``ROOT-parallel`` folder.
        voices: one `VoiceResult` per voice.
        corpora: voice folder name -> the written folder corpus (`hmjax.data.corpus.Corpus`).
        features: voice folder name -> `hmjax.data.features.CorpusFeatures` (raw features).
        normaliser: the synthetic-voice `SpeechNormaliser` (Sec. 4.1), or None.
    """

    root: Path
    voices: list[VoiceResult]
    corpora: dict[str, Any] = field(default_factory=dict)
    features: dict[str, Any] = field(default_factory=dict)
    normaliser: Any = None

    def report(self) -> str:
        """The alignment report: per voice counts and errors, then every failure."""
        lines = [f"parallel corpus: {self.root}"]
        for v in self.voices:
            s = v.summary()
            med, p90 = s["boundary_error_median_ms"], s["boundary_error_p90_ms"]
            cents = s["f0_abs_change_median_cents"]
            quality = (
                f"word-boundary error median {med:.1f} ms, p90 {p90:.1f} ms; "
                f"|F0 change| median {cents:.1f} cents"
                if med is not None
                else "no aligned utterance"
            )
            lines.append(
                f"  {v.voice}: {s['built']} built ({s['reused']} cached), "
                f"{s['failed']} failed; {quality}"
            )
        failures = [(v.voice, i, r) for v in self.voices for i, r in v.failed]
        if failures:
            lines.append("failed (skipped):")
            lines += [f"  {voice} {i}: {reason}" for voice, i, reason in failures]
        return "\n".join(lines)


def speakable(transcript: str) -> str:
    """The transcript without non-speech tags (IEMOCAP ``[LAUGHTER]``, ``<noise>``, ``{...}``)."""
    return " ".join(re.sub(r"\[[^\]]*\]|<[^>]*>|\{[^}]*\}", " ", transcript).split())


def default_output(root: str | Path) -> Path:
    """``ROOT-parallel`` next to the corpus folder."""
    root = Path(root).resolve()
    return root.parent / f"{root.name}-parallel"


def build_parallel_corpus(
    corpus,
    out_root: str | Path | None = None,
    *,
    voices: Sequence[str] = DEFAULT_VOICES,
    backend: str = "espeak",
    backend_options: dict | None = None,
    fill: bool = True,
    features: bool = True,
    num_workers: int | None = None,
    force: bool = False,
    progress: bool = True,
) -> ParallelCorpus:
    """Build the parallel corpus of ``corpus`` for each voice (Sec. 4.1).

    Args:
        corpus: An `hmjax.data.corpus.Corpus` (utterances with transcript, and word times or
            audio pocketsphinx can align).
        out_root: Output folder; default ``<corpus root>-parallel`` next to the original.
        voices: TTS voices (default one male ``en-us`` and one female ``en-us+f3``).
        backend: ``"espeak"``, ``"festival"`` or ``"marytts"``.
        backend_options: Passed to the backend (e.g. ``{"base_url": ...}`` for MaryTTS).
        fill: Fill digital silence with the natural recording's noise.
        features: Load each voice's folder, extract features (cached) and fit the
            synthetic-voice normaliser.
        num_workers: Processes (spawned, never forked); ``None``: all cores.
        force: Rebuild even when the cached output is valid.
        progress: Show progress bars.

    Returns:
        `ParallelCorpus`; ``report()`` gives the printed alignment report.
    """
    if out_root is None:
        if getattr(corpus, "root", None) is None:
            raise ValueError("the corpus has no root folder: pass out_root")
        out_root = default_output(corpus.root)
    out_root = Path(out_root)
    out_root.mkdir(parents=True, exist_ok=True)
    utterances = list(corpus)
    # festival synthesises a batch per process; the others go one sentence per job.
    chunk = 16 if backend == "festival" else 1
    results: list[VoiceResult] = []
    for voice in voices:
        folder = out_root / voice_folder(backend, voice)
        folder.mkdir(parents=True, exist_ok=True)
        result = VoiceResult(voice_folder(backend, voice), folder)
        jobs = [
            _make_job(
                utterances[i : i + chunk], folder, backend, voice, backend_options, fill, force
            )
            for i in range(0, len(utterances), chunk)
        ]
        for _, outcomes in parallel_map(
            _run_job,
            jobs,
            num_workers=num_workers,
            desc=f"parallel {result.voice}",
            progress=progress,
            min_items_per_worker=4,
        ):
            for utt_id, status, payload in outcomes:
                if status == "failed":
                    result.failed.append((utt_id, payload))
                    continue
                result.built.append(utt_id)
                if status == "cached":
                    result.reused.append(utt_id)
                result.reports[utt_id] = payload
        order = {u.id: k for k, u in enumerate(utterances)}
        result.built.sort(key=order.get)
        result.failed.sort(key=lambda f: order.get(f[0], 0))
        _write_speakers(folder, [u for u in utterances if u.id in result.reports], backend, voice)
        results.append(result)
    built = ParallelCorpus(out_root, results)
    if features:
        _features(built, corpus, out_root, num_workers, progress)
    _write_text(
        out_root / "report.json",
        json.dumps(
            {
                "backend": backend,
                "voices": [v.summary() for v in results],
                "failed": {v.voice: v.failed for v in results},
            },
            indent=2,
        ),
    )
    return built


def _make_job(utts, folder, backend, voice, options, fill, force) -> _Job:
    sources = [
        _Source(
            id=u.id,
            wav=str(u.wav_path),
            transcript=speakable(u.transcript),
            words=[(w[0], float(w[1]), float(w[2])) for w in u.words],
            head_path=str(u.head_path),
            head_format=u.head_format,
            head_options=dict(u.head_options),
            num_frames=u.num_frames,
            start_s=float(u.start_s),
            end_s=u.end_s,
        )
        for u in utts
    ]
    return _Job(
        sources=sources,
        out_dir=str(folder),
        backend=backend,
        voice=voice,
        options=dict(options or {}),
        fill=fill,
        force=force,
    )


def _key(job: _Job, source: _Source) -> str:
    st = os.stat(source.wav)
    hst = os.stat(source.head_path)
    payload = {
        "version": BUILD_VERSION,
        "backend": job.backend,
        "voice": job.voice,
        "options": {k2: str(v) for k2, v in sorted(job.options.items()) if k2 != "base_url"},
        "fill": job.fill,
        "wav": [st.st_size, st.st_mtime_ns],
        "head": [
            hst.st_size,
            hst.st_mtime_ns,
            source.head_format,
            source.head_options,
            source.num_frames,
        ],
        "transcript": source.transcript,
        "words": source.words,
    }
    if source.start_s or source.end_s is not None:  # keys of whole files stay as they were
        payload["segment"] = [source.start_s, source.end_s]
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


def _cached(folder: Path, name: str, key: str) -> dict | None:
    meta = folder / f"{name}.alignment.json"
    try:
        data = json.loads(meta.read_text())
    except (OSError, ValueError):
        return None
    needed = [folder / f"{name}{s}" for s in (".wav", ".headpose.csv", ".TextGrid", ".txt")]
    if data.get("key") != key or not all(p.is_file() for p in needed):
        return None
    return data.get("report")


def _run_job(job: _Job) -> list[tuple[str, str, Any]]:
    """Worker: build each utterance of the job; (id, "built"/"cached"/"failed", info)."""
    folder = Path(job.out_dir)
    outcomes: list[tuple[str, str, Any]] = []
    todo: list[tuple[_Source, str]] = []  # (utterance, cache key) to synthesise
    for source in job.sources:
        try:
            key = _key(job, source)
        except OSError as error:
            outcomes.append((source.id, "failed", f"unreadable input ({error})"))
            continue
        report = None if job.force else _cached(folder, safe_name(source.id), key)
        if report is not None:
            outcomes.append((source.id, "cached", report))
        elif not source.transcript.strip():
            outcomes.append((source.id, "failed", f"no transcript to synthesise [{source.wav}]"))
        else:
            todo.append((source, key))
    texts = [source.transcript for source, _ in todo]
    try:
        spoken = synthesize_many(texts, job.voice, job.backend, **job.options) if texts else []
    except TTSError as error:  # the engine itself is unusable: every sentence fails
        spoken = [error] * len(texts)
    for (source, key), tts in zip(todo, spoken, strict=True):
        try:
            if isinstance(tts, Exception):
                raise tts
            outcomes.append((source.id, "built", _build_one(job, source, tts, key)))
        except Exception as error:  # one bad utterance must not stop the corpus
            outcomes.append((source.id, "failed", f"{type(error).__name__}: {error}"))
    return outcomes


def _build_one(job: _Job, source: _Source, tts, key: str) -> dict:
    segment = {"start_s": source.start_s, "end_s": source.end_s}
    natural, sr = read_wav(source.wav, **segment)
    natural = natural.astype(np.float32)
    target = source.words or force_align(natural, sr, source.transcript)
    waveform, tts_rate, words = tts
    # A common rate first: HTS voices are 32/48 kHz, the recordings usually 16 kHz.
    waveform = resample(waveform, tts_rate, sr)
    aligned, report = align(waveform, sr, words, target, natural.size / sr)
    if job.fill:
        aligned = fill_silence(aligned, sr, natural)
    head = load_head(source.head_path, source.head_format, **segment, **source.head_options)
    angles = head.angles[: source.num_frames]

    folder, name = Path(job.out_dir), safe_name(source.id)
    with atomic_file(folder / f"{name}.wav", "wb") as f:
        sf.write(f, np.clip(aligned, -1, 1), sr, subtype="PCM_16", format="WAV")
    write_headpose_csv(folder / f"{name}.headpose.csv", angles)
    write_word_tier(folder / f"{name}.TextGrid", target, natural.size / sr)
    _write_text(folder / f"{name}.txt", source.transcript + "\n")
    info = {
        "boundary_errors_ms": [round(float(e), 3) for e in report.boundary_errors_ms],
        **{
            k2: (float(v) if isinstance(v, float) else v)
            for k2, v in report._asdict().items()
            if k2 != "boundary_errors_ms"
        },
        "source_wav": source.wav,
        "word_times_from": "corpus" if source.words else "pocketsphinx",
    }
    info = json.loads(json.dumps(info, default=float).replace("NaN", "null"))
    _write_text(
        folder / f"{name}.alignment.json", json.dumps({"key": key, "report": info}, indent=1)
    )
    return info


def _write_text(path: Path, text: str) -> None:
    with atomic_file(path, "w") as f:
        f.write(text)


def _write_speakers(folder: Path, utterances, backend: str, voice: str) -> None:
    # Speaker = voice: per-voice mean removal (Sec. 4.1); the session is kept so the
    # synthetic sentence falls in the same cross-validation fold as its natural one.
    gender, speaker = voice_gender(backend, voice), voice_folder(backend, voice)
    rows = [
        {
            "name": safe_name(u.id),
            "speaker": speaker,
            "session": u.session,
            "gender": gender,
            "emotion": u.emotion or "",
            "source_speaker": u.speaker,
        }
        for u in utterances
    ]
    write_speakers(folder / "speakers.csv", rows, SPEAKER_COLUMNS)


def _features(built: ParallelCorpus, natural_corpus, out_root: Path, num_workers, progress):
    """Load each voice's folder, extract (cached) features, fit the synthetic normaliser."""
    cache = out_root / "features-cache"
    synthetic, voices = [], []
    for v in built.voices:
        if not v.built:
            continue
        corpus = load_folder(v.folder, num_workers=num_workers, progress=progress, keep_head=False)
        corpus = corpus.select(set(v.built) & set(corpus.ids))
        feats = extract_corpus(
            corpus, cache_dir=cache / v.voice, num_workers=num_workers, progress=progress
        )
        built.corpora[v.voice] = corpus
        built.features[v.voice] = feats
        for utt in feats.utterances:
            synthetic.append(utt.speech)
            voices.append(v.voice)
        known = set(feats.ids)
        for e in feats.excluded:
            name = e[0] if isinstance(e, tuple) else str(e)
            if name in v.built and name not in known:
                v.built.remove(name)
                v.failed.append((name, f"features: {e[1] if isinstance(e, tuple) else e}"))
    if not synthetic:
        return
    natural = extract_corpus(
        natural_corpus, cache_dir=cache / "natural", num_workers=num_workers, progress=progress
    )
    if not natural.utterances:
        return
    built.normaliser = fit_parallel_normaliser(
        synthetic,
        voices,
        natural.speech,
        natural.speakers,
        [u.emotion for u in natural.utterances],
    )
    _write_text(out_root / "synthetic_normaliser.json", built.normaliser.to_json())
