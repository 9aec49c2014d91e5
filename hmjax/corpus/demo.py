"""The SIMULATED IEMOCAP-shaped demo corpus: ``hmjax corpus demo --out DIR``.

IEMOCAP cannot ship, so hmjax generates its own default data. Everything in it is
SIMULATED: the "natural" speech is espeak-ng speech and the head motion comes from the
stochastic model of :mod:`hmjax.corpus.headmodel`, driven by the Praat prosody
(:func:`hmjax.features.prosody`) measured on that speech.

::

    demo = generate_demo_corpus("demo/", minutes=30, seed=0)   # + demo/parallel/
    print(demo.summary())         # sizes, head statistics, coupling numbers
    corpus = hmjax.corpus.load_folder("demo/")

Shape (IEMOCAP's): 5 sessions x (one female, one male) = 10 speakers ``Sim01F`` ...
``Sim05M``, each an espeak-ng voice variant with its own pitch level, pitch range and rate;
utterances of 1-8 s; emotions ``neu``/``hap``/``ang``/``sad`` realised by SSML prosody
(pitch level and range, rate, volume); 1-3 emphasised words (louder, higher, slower) and
phrase breaks (pauses) at random; a low room-noise floor (never digital silence). Text comes
from the project's own grammar (:mod:`hmjax.corpus.grammar`); words and their times come
from the synthesiser's events (TextGrid tier ``words``).

Folder layout (the one :func:`hmjax.corpus.load_folder` reads)::

    DIR/NAME.wav NAME.headpose.csv NAME.TextGrid NAME.txt   per utterance
    DIR/speakers.csv                                         name,speaker,session,gender,emotion
    DIR/hmjax_demo_corpus.json   manifest: "simulated": true, settings, speakers, utterances,
                                 failures, head statistics, coupling numbers
    DIR/README_SIMULATED.txt
    DIR/parallel/                the time-aligned TTS parallel corpus (build_parallel_corpus)

Generation is deterministic for a seed: utterance ``k`` draws from
``numpy.random.default_rng([seed, k])``, whatever process builds it.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from hmjax.corpus.coupling import CouplingStats, turn_coupling
from hmjax.corpus.headmodel import FPS, HeadStyle, simulate_head

__all__ = [
    "EMOTIONS",
    "MANIFEST",
    "SPEAKERS",
    "DemoCorpus",
    "DemoCorpusError",
    "add_arguments",
    "generate_demo_corpus",
    "run",
]

MANIFEST = "hmjax_demo_corpus.json"
FORMAT = "hmjax.demo_corpus/1"
LABEL = "SIMULATED corpus (hmjax demo generator): synthetic speech, simulated head motion"
MIN_S, MAX_S = 1.0, 8.0
DEFAULT_PARALLEL_VOICES = ("en-us", "en-us+f3")


class DemoCorpusError(ValueError):
    """Bad settings for the demo corpus (minutes, seed, voice, output directory)."""


class VoiceSpec(NamedTuple):
    """An espeak-ng voice variant and its base parameters (pitch/range 0-100, rate wpm)."""

    speaker: str
    session: str
    gender: str
    voice: str
    pitch: int
    range: int
    rate: int


#: The 10 simulated actors (5 sessions x F/M); none is a voice of the parallel corpus.
SPEAKERS: tuple[VoiceSpec, ...] = (
    VoiceSpec("Sim01F", "Session1", "F", "en-us+f1", 62, 60, 165),
    VoiceSpec("Sim01M", "Session1", "M", "en-us+m1", 40, 55, 160),
    VoiceSpec("Sim02F", "Session2", "F", "en-us+f2", 70, 75, 180),
    VoiceSpec("Sim02M", "Session2", "M", "en-us+m2", 34, 45, 150),
    VoiceSpec("Sim03F", "Session3", "F", "en-us+f4", 56, 50, 155),
    VoiceSpec("Sim03M", "Session3", "M", "en-us+m3", 48, 65, 175),
    VoiceSpec("Sim04F", "Session4", "F", "en-us+f5", 76, 85, 172),
    VoiceSpec("Sim04M", "Session4", "M", "en-us+m4", 30, 40, 168),
    VoiceSpec("Sim05F", "Session5", "F", "en-us+steph", 58, 90, 190),
    VoiceSpec("Sim05M", "Session5", "M", "en-us+m6", 44, 70, 185),
)


class Emotion(NamedTuple):
    """SSML prosody of an emotion (relative to the speaker) and its head-motion energy."""

    pitch_pct: float
    range_pct: float
    rate_pct: float
    volume_pct: float
    energy: float
    probability: float


EMOTIONS: dict[str, Emotion] = {
    "neu": Emotion(0.0, 100.0, 100.0, 100.0, 1.0, 0.4),
    "hap": Emotion(12.0, 150.0, 108.0, 115.0, 1.3, 0.2),
    "ang": Emotion(6.0, 135.0, 112.0, 150.0, 1.6, 0.2),
    "sad": Emotion(-10.0, 60.0, 82.0, 70.0, 0.6, 0.2),
}


class _Job(NamedTuple):
    index: int
    id: str
    speaker: VoiceSpec
    style: HeadStyle
    emotion: str
    target_s: float
    seed: int
    out_dir: str


@dataclass
class DemoCorpus:
    """Result of :func:`generate_demo_corpus`.

    Attributes:
        root: the corpus folder.
        corpus: the folder corpus as :func:`hmjax.corpus.load_folder` reads it.
        manifest: the content of ``hmjax_demo_corpus.json``.
        parallel: the :class:`hmjax.parallel.builder.ParallelCorpus`, or None.
        coupling: label -> :class:`CouplingStats` (``natural`` and one per TTS voice).
        failed: (utterance id, reason) of utterances that could not be generated.
    """

    root: Path
    corpus: Any
    manifest: dict
    parallel: Any = None
    coupling: dict[str, CouplingStats] = field(default_factory=dict)
    failed: list[tuple[str, str]] = field(default_factory=list)

    def summary(self) -> str:
        """The printed corpus summary (sizes, head statistics, coupling, parallel report)."""
        m = self.manifest
        emotions = Counter(u.emotion for u in self.corpus)
        lines = [
            f"{LABEL}; NOT real recordings",
            f"  root: {self.root}  (seed {m['seed']}, --minutes {m['minutes']:g})",
            f"  {len(self.corpus)} utterances, {self.corpus.duration_s / 60:.1f} min, "
            f"{len(self.corpus.speakers)} speakers in {len(self.corpus.sessions)} sessions; "
            + ", ".join(f"{k} {v}" for k, v in sorted(emotions.items())),
            f"  failed: {len(self.failed)}"
            + "".join(f"\n    {i}: {r}" for i, r in self.failed[:20]),
        ]
        h = m.get("head_stats")
        if h:
            lines.append(
                "  SIMULATED head motion, per-utterance std (median [p10, p90]) deg: "
                + "; ".join(
                    f"{a} {h['std_median'][k]:.2f} [{h['std_p10'][k]:.2f}, {h['std_p90'][k]:.2f}]"
                    for k, a in enumerate(("pitch", "yaw", "roll"))
                )
            )
            lines.append(
                f"  peak angular speed per utterance: median {h['peak_speed_median']:.0f}, "
                f"max {h['peak_speed_max']:.0f} deg/s"
            )
        if self.coupling:
            lines.append(
                "  coupling (turn-level first canonical correlation, 6-d prosody vs head):"
            )
            for label, stats in self.coupling.items():
                lines.append("    " + stats.line(label))
        if self.parallel is not None:
            lines += ["  " + line for line in self.parallel.report().splitlines()]
        t = m.get("timings_s", {})
        if t:
            lines.append("  time: " + ", ".join(f"{k} {v:.0f} s" for k, v in t.items()))
        return "\n".join(lines)


# ---- settings checks --------------------------------------------------------------------


def _check_settings(minutes: Any, seed: Any) -> tuple[float, int]:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise DemoCorpusError(f"seed must be an integer, got {seed!r}")
    if seed < 0:
        raise DemoCorpusError(f"seed must be >= 0, got {seed}")
    try:
        minutes = float(minutes)
    except (TypeError, ValueError):
        raise DemoCorpusError(f"minutes must be a positive number, got {minutes!r}") from None
    if not math.isfinite(minutes) or minutes <= 0:
        raise DemoCorpusError(f"minutes must be a positive number, got {minutes!r}")
    return minutes, int(seed)


def check_voice(voice: str) -> None:
    """Raise :class:`DemoCorpusError` unless espeak-ng speaks with ``voice``."""
    from hmjax.tts import TTSError, synthesize

    try:
        synthesize("hello", voice)
    except TTSError as err:
        raise DemoCorpusError(f"voice {voice!r}: {err}") from None


_CORPUS_PATTERNS = ("*.wav", "*.headpose.csv", "*.bvh", "*.TextGrid", "*.txt", "speakers.csv")


def _prepare_out(out: Path, overwrite: bool) -> None:
    """Refuse a folder that holds a corpus unless ``overwrite``; then clear our files."""
    if out.exists() and not out.is_dir():
        raise DemoCorpusError(f"{out}: exists and is not a directory")
    if not out.is_dir():
        out.mkdir(parents=True)
        return
    ours = (out / MANIFEST).is_file()
    found = [p.name for pat in _CORPUS_PATTERNS for p in sorted(out.glob(pat))]
    found += [p.name for p in sorted(out.glob("Session[0-9]*"))]
    if not ours and not found:
        return
    if not overwrite:
        what = "an hmjax demo corpus" if ours else f"a corpus ({', '.join(found[:3])} ...)"
        raise DemoCorpusError(f"{out}: already holds {what}; pass --overwrite to replace it")
    if not ours:
        # Not written by us: deleting someone's recordings is never what --overwrite means.
        raise DemoCorpusError(
            f"{out}: holds a corpus that is not an hmjax demo corpus (no {MANIFEST}); "
            "refusing to delete it even with --overwrite: choose another --out"
        )
    for pat in _CORPUS_PATTERNS:
        for p in out.glob(pat):
            p.unlink()
    for name in (MANIFEST, "README_SIMULATED.txt"):
        (out / name).unlink(missing_ok=True)
    for sub in ("parallel", "features-cache"):
        if (out / sub).is_dir():
            shutil.rmtree(out / sub)


# ---- plan ---------------------------------------------------------------------------------


def _styles(seed: int) -> list[HeadStyle]:
    rng = np.random.default_rng([seed, 10**6])
    out = []
    for _ in SPEAKERS:
        out.append(
            HeadStyle(
                nod_gain=float(rng.uniform(1.1, 1.8)),
                turn_gain=float(rng.uniform(3.5, 6.0)),
                roll_gain=float(rng.uniform(0.3, 0.6) * rng.choice([-1.0, 1.0])),
                noise_std=float(rng.uniform(0.2, 0.35)),
                lag_s=float(rng.uniform(0.05, 0.10)),
                offsets=tuple(float(v) for v in rng.normal(0.0, [3.0, 4.0, 2.0])),
            )
        )
    return out


def plan(minutes: float, seed: int) -> list[tuple[int, int, str, float]]:
    """``(index, speaker index, emotion, target seconds)`` per utterance.

    Target lengths are drawn until they add up to ``minutes``; at least one utterance per
    speaker. Speakers go round a seeded permutation, so every block of 10 has all of them.
    """
    rng = np.random.default_rng([seed, 10**6 + 1])
    names = list(EMOTIONS)
    probs = np.array([EMOTIONS[e].probability for e in names])
    out: list[tuple[int, int, str, float]] = []
    total = 0.0
    order: list[int] = []
    while total < minutes * 60.0 or len(out) < len(SPEAKERS):
        if not order:
            order = list(rng.permutation(len(SPEAKERS)))
        target = float(np.clip(rng.lognormal(np.log(3.8), 0.4), 1.5, 7.2))
        emotion = names[int(rng.choice(len(names), p=probs / probs.sum()))]
        out.append((len(out), int(order.pop(0)), emotion, target))
        total += target
    return out


# ---- one utterance (worker) -------------------------------------------------------------


def _ssml(phrases: list[list[str]], emotion: Emotion, rng: np.random.Generator):
    """SSML and plain transcript of the phrases, with random emphasis and breaks."""
    from hmjax.corpus.grammar import CONTENT_WORDS, is_question

    flat = [(p, k) for p, words in enumerate(phrases) for k in range(len(words))]
    content = [i for i, (p, k) in enumerate(flat) if phrases[p][k] in CONTENT_WORDS]
    count = min(len(content), 1 + int(rng.poisson(0.8)))
    emphasised = set(rng.choice(content, size=count, replace=False).tolist()) if content else set()
    inner_break = int(rng.integers(1, len(flat))) if rng.random() < 0.25 and len(flat) > 3 else -1
    parts, plain, breaks, marked = [], [], [], []
    shifts = rng.normal(0.0, 12.0, len(phrases))  # phrase-level pitch resets, percent
    for i, (p, k) in enumerate(flat):
        word = phrases[p][k]
        if k == 0:
            parts.append(f'<prosody pitch="{shifts[p]:+.0f}%">')
        last_of_phrase = k == len(phrases[p]) - 1
        end = "?" if is_question(phrases) else "."
        punct = "" if not last_of_phrase else ("," if p < len(phrases) - 1 else end)
        if i == 0:
            word = word[:1].upper() + word[1:]
        if i == inner_break:
            ms = int(rng.integers(120, 300))
            parts.append(f'<break time="{ms}ms"/>')
            breaks.append(ms)
        if i in emphasised:
            marked.append(word)
            up, louder = int(rng.integers(30, 55)), int(rng.integers(30, 60))
            slower = int(rng.integers(78, 92))
            parts.append(
                f'<prosody pitch="+{up}%" volume="+{louder}%" rate="{slower}%">'
                f"{word}</prosody>{punct}"
            )
        else:
            parts.append(word + punct)
        plain.append(word + punct)
        if last_of_phrase:
            parts.append("</prosody>")
        if last_of_phrase and p < len(phrases) - 1 and rng.random() < 0.6:
            ms = int(rng.integers(150, 500))
            parts.append(f'<break time="{ms}ms"/>')
            breaks.append(ms)
    jitter = rng.normal(0.0, [3.0, 10.0, 4.0, 8.0])
    pitch = emotion.pitch_pct + jitter[0]
    attrs = (
        f'pitch="{pitch:+.0f}%" range="{max(20.0, emotion.range_pct + jitter[1]):.0f}%" '
        f'rate="{emotion.rate_pct + jitter[2]:.0f}%" volume="{emotion.volume_pct + jitter[3]:.0f}%"'
    )
    ssml = f"<speak><prosody {attrs}>{' '.join(parts)}</prosody></speak>"
    return ssml, " ".join(plain), marked, breaks


def _room_noise(rng: np.random.Generator, n: int, sr: int) -> np.ndarray:
    """Low room noise: brownish rumble plus a white hiss, about -58 dBFS RMS."""
    from scipy.signal import lfilter

    rumble = lfilter([1.0], [1.0, -0.97], rng.standard_normal(n))
    rumble *= 10 ** (-60 / 20) / max(float(np.std(rumble)), 1e-12)
    hiss = rng.standard_normal(n) * 10 ** (-66 / 20)
    return rumble + hiss


def _write_textgrid(path: Path, words, duration: float) -> None:
    from praatio import textgrid

    grid = textgrid.Textgrid()
    grid.addTier(textgrid.IntervalTier("words", words, 0.0, duration))
    grid.save(str(path), format="long_textgrid", includeBlankSpaces=True)


def _write_head_csv(path: Path, angles: np.ndarray) -> None:
    t = np.arange(angles.shape[0]) / FPS
    table = np.column_stack([t, angles, np.ones(angles.shape[0])])
    header = "time_s,pitch_deg,yaw_deg,roll_deg,face_found"
    np.savetxt(path, table, fmt=["%.6f", "%.4f", "%.4f", "%.4f", "%d"], delimiter=",",
               header=header, comments="")  # fmt: skip


def generate_utterance(job: _Job) -> dict:
    """Worker: synthesise, add noise, measure prosody, simulate and write the head motion.

    Returns the manifest row, or ``{"id", "error"}`` when no attempt gave a usable
    utterance (the corpus goes on without it).
    """
    import soundfile as sf

    from hmjax.corpus.grammar import sentence
    from hmjax.features.errors import BadInputError
    from hmjax.features.prosody import frame_count, prosody
    from hmjax.tts import TTSError, pristine

    rng = np.random.default_rng([job.seed, job.index])
    spk, emo = job.speaker, EMOTIONS[job.emotion]
    words_per_s = spk.rate / 60.0 * emo.rate_pct / 100.0
    target = job.target_s
    error = "no attempt"
    for _ in range(6):
        phrases = sentence(rng, max(2, int(round(target * words_per_s * 0.5))))
        ssml, text, emphasised, breaks = _ssml(phrases, emo, rng)
        try:
            wave, sr, words = pristine.synthesize(
                ssml, spk.voice, pitch=spk.pitch, range=spk.range, rate=spk.rate
            )
        except TTSError as err:
            error = f"TTS: {err}"
            continue
        lead, tail = rng.uniform(0.12, 0.35, size=2)
        duration = wave.size / sr + lead + tail
        if not MIN_S <= duration <= MAX_S:
            error = f"length {duration:.2f} s outside [{MIN_S}, {MAX_S}]"
            target *= 0.75 if duration > MAX_S else 1.4
            continue
        if any(e <= s for _, s, e in words):
            error = "a word without duration in the TTS timing"
            continue
        pad0, pad1 = int(round(lead * sr)), int(round(tail * sr))
        audio = np.concatenate([np.zeros(pad0), wave.astype(np.float64), np.zeros(pad1)])
        audio = audio + _room_noise(rng, audio.size, sr)
        pcm = np.clip(np.round(audio * 32768.0), -32768, 32767).astype(np.int16)
        num_frames = frame_count(pcm.size, sr, FPS)
        try:
            measures = prosody(pcm, sr, num_frames=num_frames)
        except BadInputError as err:
            error = f"prosody: {err}"
            continue
        head = simulate_head(measures, job.style, emo.energy, rng)
        break
    else:
        return {"id": job.id, "error": error}
    out = Path(job.out_dir)
    sf.write(out / f"{job.id}.wav", pcm, sr, subtype="PCM_16", format="WAV")
    _write_head_csv(out / f"{job.id}.headpose.csv", head)
    shift = pad0 / sr
    _write_textgrid(
        out / f"{job.id}.TextGrid",
        [(round(s + shift, 4), round(e + shift, 4), w) for w, s, e in words],
        pcm.size / sr,
    )
    (out / f"{job.id}.txt").write_text(text + "\n")
    speed = np.linalg.norm(np.diff(head, axis=0), axis=1) * FPS
    return {
        "id": job.id,
        "speaker": spk.speaker,
        "emotion": job.emotion,
        "duration_s": round(pcm.size / sr, 4),
        "num_frames": int(num_frames),
        "text": text,
        "ssml": ssml,
        "emphasised": emphasised,
        "breaks_ms": breaks,
        "head_std_deg": [round(float(v), 4) for v in head.std(axis=0)],
        "head_peak_speed_deg_s": round(float(speed.max()), 3),
    }


# ---- the corpus -------------------------------------------------------------------------


def _head_stats(rows: list[dict]) -> dict:
    if not rows:
        return {}
    std = np.array([r["head_std_deg"] for r in rows])
    speed = np.array([r["head_peak_speed_deg_s"] for r in rows])
    return {
        "std_median": np.median(std, axis=0).round(3).tolist(),
        "std_p10": np.percentile(std, 10, axis=0).round(3).tolist(),
        "std_p90": np.percentile(std, 90, axis=0).round(3).tolist(),
        "peak_speed_median": round(float(np.median(speed)), 2),
        "peak_speed_max": round(float(speed.max()), 2),
    }


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)


_README = """SIMULATED CORPUS - NOT REAL RECORDINGS

Generated by `hmjax corpus demo` (hmjax.corpus.demo), seed {seed}, {minutes:g} minutes.
The speech is espeak-ng synthesis (10 voice variants playing IEMOCAP-like actors, emotions
acted through SSML prosody) with a low room-noise floor; the head motion (120 fps, degrees,
pitch/yaw/roll) is simulated by the stochastic model documented in hmjax.corpus.headmodel,
driven by the Praat prosody measured on this audio. It is demo and test data: no finding
about human head motion may rest on it. See hmjax_demo_corpus.json for every setting.
"""


def _spawned_map(fn, jobs: list, num_workers: int | None, progress: bool):
    """``(index, fn(job))`` from spawned worker processes, always (never this process).

    Workers are fresh interpreters (no JAX); each sentence is spoken by its own fresh
    espeak-ng process (:mod:`hmjax.tts.pristine`).
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm.auto import tqdm

    from hmjax.features.parallel import available_cores

    workers = available_cores() if num_workers is None else int(num_workers)
    workers = max(1, min(workers, len(jobs)))
    context = multiprocessing.get_context("spawn")
    bar = tqdm(total=len(jobs), desc="SIMULATED demo corpus", disable=not progress, unit="utt")
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            futures = {pool.submit(fn, job): i for i, job in enumerate(jobs)}
            for future in as_completed(futures):
                bar.update(1)
                yield futures[future], future.result()
    finally:
        bar.close()


def generate_demo_corpus(
    out: str | Path,
    minutes: float = 30.0,
    seed: int = 0,
    *,
    overwrite: bool = False,
    parallel_voices: Sequence[str] = DEFAULT_PARALLEL_VOICES,
    num_workers: int | None = None,
    progress: bool = True,
) -> DemoCorpus:
    """Write the SIMULATED demo corpus (and its parallel corpus) to ``out``.

    Args:
        out: corpus folder (created; an existing corpus there needs ``overwrite``).
        minutes: total audio, about; at least one utterance per speaker is made, so a
            tiny corpus (<= 1 minute) has 10-15 utterances.
        seed: non-negative integer; the same seed gives the same files.
        overwrite: replace a demo corpus already in ``out`` (a foreign corpus is refused).
        parallel_voices: espeak voices of the time-aligned parallel corpus, written to
            ``out/parallel`` with :func:`hmjax.parallel.builder.build_parallel_corpus`;
            empty: none (then the coupling summary has the natural speech only).
        num_workers: processes (spawned); ``None``: all cores; ``1``: this process.
        progress: progress bars.

    Returns:
        :class:`DemoCorpus`; ``summary()`` is the printed report.

    Raises:
        DemoCorpusError: non-positive minutes, a seed that is not a non-negative integer,
            an unknown voice, or ``out`` holding a corpus without ``overwrite``.
    """
    from hmjax.corpus.folder import load_folder
    from hmjax.features.extract import extract_corpus

    minutes, seed = _check_settings(minutes, seed)
    if isinstance(parallel_voices, str):
        parallel_voices = (parallel_voices,)
    for voice in sorted({s.voice for s in SPEAKERS} | set(parallel_voices)):
        check_voice(voice)
    clash = set(parallel_voices) & {s.voice for s in SPEAKERS}
    if clash:
        raise DemoCorpusError(f"parallel voices {sorted(clash)} also play simulated actors")
    out = Path(out)
    _prepare_out(out, overwrite)
    started = time.perf_counter()
    styles = _styles(seed)
    manifest: dict[str, Any] = {
        "format": FORMAT,
        "simulated": True,
        "label": LABEL,
        "complete": False,
        "seed": seed,
        "minutes": minutes,
        "generator": "hmjax.corpus.demo + hmjax.corpus.headmodel",
        "emotions": {k: v._asdict() for k, v in EMOTIONS.items()},
        "speakers": [
            {**s._asdict(), "head_style": styles[i]._asdict()} for i, s in enumerate(SPEAKERS)
        ],
    }
    _write_json(out / MANIFEST, manifest)  # first, so --overwrite recognises a partial run
    (out / "README_SIMULATED.txt").write_text(_README.format(seed=seed, minutes=minutes))

    jobs = []
    for index, spk_index, emotion, target in plan(minutes, seed):
        spk = SPEAKERS[spk_index]
        name = f"{spk.speaker}_{emotion}_{index:05d}"
        jobs.append(_Job(index, name, spk, styles[spk_index], emotion, target, seed, str(out)))
    rows: list[dict | None] = [None] * len(jobs)
    for i, row in _spawned_map(generate_utterance, jobs, num_workers, progress):
        rows[i] = row
    good = [r for r in rows if r is not None and "error" not in r]
    failed = [(r["id"], r["error"]) for r in rows if r is not None and "error" in r]
    by_id = {s.speaker: s for s in SPEAKERS}
    lines = ["name,speaker,session,gender,emotion"]
    for r in good:
        s = by_id[r["speaker"]]
        lines.append(f"{r['id']},{s.speaker},{s.session},{s.gender},{r['emotion']}")
    (out / "speakers.csv").write_text("\n".join(lines) + "\n")
    timings = {"corpus": time.perf_counter() - started}

    corpus = load_folder(out, num_workers=num_workers, progress=progress, keep_head=False)
    result = DemoCorpus(out, corpus, manifest, failed=failed)
    tick = time.perf_counter()
    cache = out / "parallel" / "features-cache" / "natural"
    if parallel_voices:
        from hmjax.parallel.builder import build_parallel_corpus

        result.parallel = build_parallel_corpus(
            corpus,
            out / "parallel",
            voices=list(parallel_voices),
            backend="espeak",
            num_workers=num_workers,
            progress=progress,
        )
        timings["parallel"] = time.perf_counter() - tick
        tick = time.perf_counter()
    else:
        cache = out / "features-cache"
    natural = extract_corpus(corpus, cache_dir=cache, num_workers=num_workers, progress=progress)
    heads = {u.id: u.head for u in natural}
    if len(natural) >= 2:
        result.coupling["natural speech"] = turn_coupling(natural.speech, natural.head, seed)
    if result.parallel is not None:
        for voice, feats in result.parallel.features.items():
            utts = [u for u in feats if u.id in heads]
            if len(utts) >= 2:
                result.coupling[f"synthetic {voice} (time-aligned)"] = turn_coupling(
                    [u.speech for u in utts], [heads[u.id] for u in utts], seed
                )
    timings["coupling"] = time.perf_counter() - tick
    timings["total"] = time.perf_counter() - started
    manifest.update(
        complete=True,
        num_utterances=len(good),
        duration_s=round(sum(r["duration_s"] for r in good), 3),
        failed=[list(f) for f in failed],
        reader_excluded=[list(e) for e in corpus.excluded],
        head_stats=_head_stats(good),
        coupling={k: v._asdict() for k, v in result.coupling.items()},
        parallel=None
        if result.parallel is None
        else {"root": "parallel", "voices": [v.summary() for v in result.parallel.voices]},
        timings_s={k: round(v, 2) for k, v in timings.items()},
        utterances=good,
    )
    _write_json(out / MANIFEST, manifest)
    return result


# ---- command line -----------------------------------------------------------------------


def _seed(text: str) -> int:
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be an integer, got {text!r}") from None
    return value


def _minutes(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"minutes must be a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"minutes must be positive, got {text!r}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax corpus demo``."""
    parser.add_argument("--out", type=Path, required=True, help="corpus folder to write")
    parser.add_argument("--minutes", type=_minutes, default=30.0, help="audio minutes (30)")
    parser.add_argument("--seed", type=_seed, default=0, help="random seed, an integer (0)")
    parser.add_argument("--overwrite", action="store_true", help="replace a demo corpus in --out")
    parser.add_argument(
        "--parallel-voices",
        nargs="*",
        default=list(DEFAULT_PARALLEL_VOICES),
        help="espeak voices of the parallel corpus (none: skip it)",
    )
    parser.add_argument("--num-workers", type=int, default=None, help="processes (default all)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    """Generate and print the summary; 0 when every utterance was made, 1 when some failed."""
    try:
        demo = generate_demo_corpus(
            args.out,
            args.minutes,
            args.seed,
            overwrite=args.overwrite,
            parallel_voices=args.parallel_voices,
            num_workers=args.num_workers,
            progress=not args.quiet,
        )
    except DemoCorpusError as err:
        print(f"hmjax corpus demo: error: {err}", file=sys.stderr)
        return 2
    print(demo.summary())
    failed = demo.failed or (
        demo.parallel is not None and any(v.failed for v in demo.parallel.voices)
    )
    return 1 if failed else 0


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="hmjax corpus demo", description=__doc__.splitlines()[0])
    add_arguments(_parser)
    sys.exit(run(_parser.parse_args()))
