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

import argparse
import hashlib
import json
import os
import re
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

__all__ = ["ParallelCorpus", "VoiceResult", "add_arguments", "build_parallel_corpus", "run"]

DEFAULT_VOICES = ("en-us", "en-us+f3")  # one male, one female (espeak-ng)
BUILD_VERSION = 1  # bump when the output of an unchanged input would change


class _Job(NamedTuple):
    ids: list[str]
    wavs: list[str]
    transcripts: list[str]
    words: list[list[tuple[str, float, float]]]
    heads: list[tuple[str, str, dict, int]]  # head_path, head_format, options, num_frames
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
        corpora: voice folder name -> the written folder corpus (`hmjax.corpus.Corpus`).
        features: voice folder name -> `hmjax.features.CorpusFeatures` (raw features).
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


def voice_folder(backend: str, voice: str) -> str:
    """Folder name of a voice, e.g. ``espeak-en-us+f3``."""
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", f"{backend}-{voice}")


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
        corpus: An `hmjax.corpus.Corpus` (utterances with transcript, and word times or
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
    from hmjax.features.parallel import parallel_map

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
    _atomic_write(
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
    return _Job(
        ids=[u.id for u in utts],
        wavs=[str(u.wav_path) for u in utts],
        transcripts=[speakable(u.transcript) for u in utts],
        words=[[(w[0], float(w[1]), float(w[2])) for w in u.words] for u in utts],
        heads=[(str(u.head_path), u.head_format, dict(u.head_options), u.num_frames) for u in utts],
        out_dir=str(folder),
        backend=backend,
        voice=voice,
        options=dict(options or {}),
        fill=fill,
        force=force,
    )


def _key(job: _Job, k: int) -> str:
    st = os.stat(job.wavs[k])
    head = job.heads[k]
    hst = os.stat(head[0])
    payload = {
        "version": BUILD_VERSION,
        "backend": job.backend,
        "voice": job.voice,
        "options": {k2: str(v) for k2, v in sorted(job.options.items()) if k2 != "base_url"},
        "fill": job.fill,
        "wav": [st.st_size, st.st_mtime_ns],
        "head": [hst.st_size, hst.st_mtime_ns, head[1], head[2], head[3]],
        "transcript": job.transcripts[k],
        "words": job.words[k],
    }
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
    from hmjax.tts import TTSError, synthesize_many

    folder = Path(job.out_dir)
    outcomes: list[tuple[str, str, Any]] = []
    todo = []
    keys = {}
    for k, utt_id in enumerate(job.ids):
        try:
            keys[k] = _key(job, k)
        except OSError as error:
            outcomes.append((utt_id, "failed", f"unreadable input ({error})"))
            continue
        name = _safe(utt_id)
        report = None if job.force else _cached(folder, name, keys[k])
        if report is not None:
            outcomes.append((utt_id, "cached", report))
        elif not job.transcripts[k].strip():
            outcomes.append((utt_id, "failed", f"no transcript to synthesise [{job.wavs[k]}]"))
        else:
            todo.append(k)
    texts = [job.transcripts[k] for k in todo]
    try:
        spoken = synthesize_many(texts, job.voice, job.backend, **job.options) if texts else []
    except TTSError as error:  # the engine itself is unusable: every sentence fails
        spoken = [error] * len(texts)
    for k, tts in zip(todo, spoken, strict=True):
        utt_id = job.ids[k]
        try:
            if isinstance(tts, Exception):
                raise tts
            report = _build_one(job, k, tts, keys[k])
            outcomes.append((utt_id, "built", report))
        except Exception as error:  # one bad utterance must not stop the corpus
            outcomes.append((utt_id, "failed", f"{type(error).__name__}: {error}"))
    return outcomes


def _build_one(job: _Job, k: int, tts, key: str) -> dict:
    import soundfile as sf

    from hmjax.features.audio import read_wav
    from hmjax.features.headmotion import load_head
    from hmjax.parallel.forced import force_align
    from hmjax.parallel.psola import align, resample
    from hmjax.parallel.silence import fill_silence

    natural, sr = read_wav(job.wavs[k])
    natural = natural.astype(np.float32)
    target = job.words[k] or force_align(natural, sr, job.transcripts[k])
    waveform, tts_rate, words = tts
    # A common rate first: HTS voices are 32/48 kHz, the recordings usually 16 kHz.
    waveform = resample(waveform, tts_rate, sr)
    aligned, report = align(waveform, sr, words, target, natural.size / sr)
    if job.fill:
        aligned = fill_silence(aligned, sr, natural)
    head_path, head_format, head_options, num_frames = job.heads[k]
    angles = load_head(head_path, head_format, **head_options).angles[:num_frames]

    folder, name = Path(job.out_dir), _safe(job.ids[k])
    with _atomic(folder / f"{name}.wav", "wb") as f:
        sf.write(f, np.clip(aligned, -1, 1), sr, subtype="PCM_16", format="WAV")
    _write_head_csv(folder / f"{name}.headpose.csv", angles)
    _write_textgrid(folder / f"{name}.TextGrid", target, natural.size / sr)
    _atomic_write(folder / f"{name}.txt", job.transcripts[k] + "\n")
    info = {
        "boundary_errors_ms": [round(float(e), 3) for e in report.boundary_errors_ms],
        **{
            k2: (float(v) if isinstance(v, float) else v)
            for k2, v in report._asdict().items()
            if k2 != "boundary_errors_ms"
        },
        "source_wav": job.wavs[k],
        "word_times_from": "corpus" if job.words[k] else "pocketsphinx",
    }
    info = json.loads(json.dumps(info, default=float).replace("NaN", "null"))
    _atomic_write(
        folder / f"{name}.alignment.json", json.dumps({"key": key, "report": info}, indent=1)
    )
    return info


def _safe(utt_id: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", utt_id)


class _atomic:
    """Write to a temporary file in the same folder, rename on success."""

    def __init__(self, path: Path, mode: str = "w"):
        self.path, self.mode = Path(path), mode

    def __enter__(self):
        fd, self.tmp = tempfile.mkstemp(dir=self.path.parent, suffix=".tmp")
        self.file = os.fdopen(fd, self.mode)
        return self.file

    def __exit__(self, kind, value, tb):
        self.file.close()
        if kind is None:
            os.replace(self.tmp, self.path)
        else:
            Path(self.tmp).unlink(missing_ok=True)
        return False


def _atomic_write(path: Path, text: str) -> None:
    with _atomic(path, "w") as f:
        f.write(text)


def _write_head_csv(path: Path, angles: np.ndarray, fps: float = 120.0) -> None:
    with _atomic(path, "w") as f:
        f.write("time_s,pitch_deg,yaw_deg,roll_deg,face_found\n")
        for t, (p, y, r) in enumerate(np.asarray(angles, float)):
            f.write(f"{t / fps:.6f},{p:.6f},{y:.6f},{r:.6f},1\n")


def _write_textgrid(path: Path, words, duration: float) -> None:
    from praatio import textgrid

    entries = [(float(s), float(e), str(w)) for w, s, e in words if e > s]
    end = max([duration] + [e for _, e, _ in entries])
    grid = textgrid.Textgrid()
    grid.addTier(textgrid.IntervalTier("words", entries, 0.0, end))
    tmp = path.with_name(path.name + ".tmp")
    grid.save(str(tmp), format="long_textgrid", includeBlankSpaces=True)
    os.replace(tmp, path)


def voice_gender(backend: str, voice: str) -> str:
    """``"F"`` or ``"M"`` for the voices hmjax knows (espeak ``+fN`` variants are female)."""
    female = re.search(r"\+f\d$", voice) or voice in ("female", "slt", "cmu_us_slt_arctic_hts")
    return "F" if female or backend == "marytts" else "M"


def _write_speakers(folder: Path, utterances, backend: str, voice: str) -> None:
    # Speaker = voice: per-voice mean removal (Sec. 4.1); the session is kept so the
    # synthetic sentence falls in the same cross-validation fold as its natural one.
    gender = voice_gender(backend, voice)
    lines = ["name,speaker,session,gender,emotion,source_speaker"]
    for u in utterances:
        fields = [
            _safe(u.id),
            voice_folder(backend, voice),
            u.session,
            gender,
            u.emotion or "",
            u.speaker,
        ]
        lines.append(",".join(_csv(x) for x in fields))
    _atomic_write(folder / "speakers.csv", "\n".join(lines) + "\n")


def _csv(value) -> str:
    text = str(value)
    return '"' + text.replace('"', '""') + '"' if any(c in text for c in ',"\n') else text


def _features(built: ParallelCorpus, natural_corpus, out_root: Path, num_workers, progress):
    """Load each voice's folder, extract (cached) features, fit the synthetic normaliser."""
    from hmjax.corpus import load_folder
    from hmjax.features import (
        extract_corpus,
        fit_speaker_normaliser,
        fit_synthetic_normaliser,
    )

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
    norm = fit_speaker_normaliser(natural.speech, natural.speakers)
    neutral = [u for u in natural.utterances if (u.emotion or "neu") in ("neu", "neutral")]
    neutral = neutral or natural.utterances  # no emotion labels: all sentences are neutral
    built.normaliser = fit_synthetic_normaliser(
        synthetic, voices, norm, [u.speech for u in neutral], [u.speaker for u in neutral]
    )
    _atomic_write(out_root / "synthetic_normaliser.json", built.normaliser.to_json())


# --- command line ---------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax corpus parallel``."""
    parser.add_argument("root", type=Path, help="the natural corpus (folder or IEMOCAP layout)")
    parser.add_argument(
        "--layout", choices=("auto", "folder", "iemocap"), default="auto", help="corpus layout"
    )
    parser.add_argument("--sessions", nargs="+", default=None, help="IEMOCAP sessions")
    parser.add_argument("--out", type=Path, default=None, help="output (default ROOT-parallel)")
    parser.add_argument(
        "--voices", nargs="+", default=list(DEFAULT_VOICES), help="TTS voices (male, female)"
    )
    parser.add_argument(
        "--backend", choices=("espeak", "festival", "marytts"), default="espeak", help="TTS engine"
    )
    parser.add_argument("--mary-url", default=None, help="MaryTTS server base URL")
    parser.add_argument("--num-workers", type=int, default=None, help="processes (default all)")
    parser.add_argument("--no-fill", action="store_true", help="keep digital silence")
    parser.add_argument("--no-features", action="store_true", help="skip feature extraction")
    parser.add_argument("--force", action="store_true", help="rebuild cached utterances")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    """Build, print the alignment report; 0 when every utterance was built, 1 otherwise."""
    from hmjax.corpus import load_folder, load_iemocap

    root: Path = args.root
    if not root.is_dir():
        print(f"hmjax corpus parallel: {root}: no such directory", file=sys.stderr)
        return 2
    layout = args.layout
    if layout == "auto":
        layout = "iemocap" if any(root.glob("Session[0-9]*")) else "folder"
    common = dict(num_workers=args.num_workers, progress=not args.quiet, keep_head=False)
    if layout == "iemocap":
        corpus = load_iemocap(root, args.sessions, **common)
    else:
        corpus = load_folder(root, **common)
    options = {"base_url": args.mary_url} if args.mary_url else {}
    built = build_parallel_corpus(
        corpus,
        args.out,
        voices=args.voices,
        backend=args.backend,
        backend_options=options,
        fill=not args.no_fill,
        features=not args.no_features,
        num_workers=args.num_workers,
        force=args.force,
        progress=not args.quiet,
    )
    if corpus.excluded:
        print(f"natural corpus: {len(corpus.excluded)} utterances excluded by the reader:")
        print(corpus.summary(max_lines=20))
    print(built.report())
    return 0 if all(not v.failed for v in built.voices) and len(corpus) else 1
