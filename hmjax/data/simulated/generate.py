"""Write the SIMULATED demo corpus: check the settings, run the plan, build the parallel
corpus, measure the coupling, write the manifest.

::

    demo = generate_demo_corpus("demo/", minutes=30, seed=0)   # + demo/parallel/
    print(demo.summary())         # sizes, head statistics, coupling numbers
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hmjax._util.workers import parallel_map
from hmjax.data.corpus.folder import load_folder
from hmjax.data.corpus.records import Corpus
from hmjax.data.features.extract import extract_corpus
from hmjax.data.formats.speakers_csv import write_speakers
from hmjax.data.parallel.builder import ParallelCorpus, build_parallel_corpus
from hmjax.data.simulated.coupling import CouplingStats, turn_coupling
from hmjax.data.simulated.folder import (
    FORMAT,
    LABEL,
    prepare_folder,
    write_manifest,
    write_readme,
)
from hmjax.data.simulated.recipe import (
    EMOTIONS,
    SPEAKERS,
    DemoCorpusError,
    check_settings,
    head_styles,
    jobs,
)
from hmjax.data.simulated.utterance import generate_utterance
from hmjax.data.tts import TTSError, synthesize
from hmjax.data.tts.voices import DEFAULT_VOICES

__all__ = ["DEFAULT_PARALLEL_VOICES", "DemoCorpus", "check_voice", "generate_demo_corpus"]

#: espeak voices of the demo's parallel corpus (the default parallel-corpus voices).
DEFAULT_PARALLEL_VOICES = DEFAULT_VOICES


@dataclass
class DemoCorpus:
    """Result of :func:`generate_demo_corpus`.

    Attributes:
        root: the corpus folder.
        corpus: the folder corpus as :func:`hmjax.data.corpus.load_folder` reads it.
        manifest: the content of ``hmjax_demo_corpus.json``.
        parallel: the parallel corpus (:func:`hmjax.data.parallel.builder.build_parallel_corpus`),
            or None.
        coupling: label -> :class:`CouplingStats` (``natural`` and one per TTS voice).
        failed: (utterance id, reason) of utterances that could not be generated.
    """

    root: Path
    corpus: Corpus
    manifest: dict
    parallel: ParallelCorpus | None = None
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


def check_voice(voice: str) -> None:
    """Raise :class:`DemoCorpusError` unless espeak-ng speaks with ``voice``."""
    try:
        synthesize("hello", voice)
    except TTSError as err:
        raise DemoCorpusError(f"voice {voice!r}: {err}") from None


def _check_voices(parallel_voices: Sequence[str]) -> tuple[str, ...]:
    if isinstance(parallel_voices, str):
        parallel_voices = (parallel_voices,)
    for voice in sorted({s.voice for s in SPEAKERS} | set(parallel_voices)):
        check_voice(voice)
    clash = set(parallel_voices) & {s.voice for s in SPEAKERS}
    if clash:
        raise DemoCorpusError(f"parallel voices {sorted(clash)} also play simulated actors")
    return tuple(parallel_voices)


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


def _first_manifest(minutes: float, seed: int) -> dict[str, Any]:
    styles = head_styles(seed)
    return {
        "format": FORMAT,
        "simulated": True,
        "label": LABEL,
        "complete": False,
        "seed": seed,
        "minutes": minutes,
        "generator": "hmjax.data.simulated + hmjax.data.simulated.headmodel",
        "emotions": {k: v._asdict() for k, v in EMOTIONS.items()},
        "speakers": [
            {**s._asdict(), "head_style": styles[i]._asdict()} for i, s in enumerate(SPEAKERS)
        ],
    }


def _generate_utterances(out: Path, minutes: float, seed: int, num_workers, progress):
    """Every planned utterance, in worker processes: ``(rows, failed)``."""
    todo = jobs(minutes, seed, str(out))
    rows: list[dict | None] = [None] * len(todo)
    # One worker per utterance at most (a spawned worker is a fresh interpreter, no JAX).
    results = parallel_map(
        generate_utterance,
        todo,
        num_workers=num_workers,
        desc="SIMULATED demo corpus",
        progress=progress,
        min_items_per_worker=1,
    )
    for i, row in results:
        rows[i] = row
    good = [r for r in rows if r is not None and "error" not in r]
    failed = [(r["id"], r["error"]) for r in rows if r is not None and "error" in r]
    return good, failed


def _write_speakers(out: Path, rows: list[dict]) -> None:
    by_id = {s.speaker: s for s in SPEAKERS}
    write_speakers(
        out / "speakers.csv",
        (dict(by_id[r["speaker"]]._asdict(), name=r["id"], emotion=r["emotion"]) for r in rows),
    )


def _coupling(corpus, parallel, cache: Path, seed: int, num_workers, progress) -> dict:
    """Turn-level coupling of the natural speech and of each voice's aligned TTS speech."""
    natural = extract_corpus(corpus, cache_dir=cache, num_workers=num_workers, progress=progress)
    heads = {u.id: u.head for u in natural}
    coupling: dict[str, CouplingStats] = {}
    if len(natural) >= 2:
        coupling["natural speech"] = turn_coupling(natural.speech, natural.head, seed)
    if parallel is not None:
        for voice, feats in parallel.features.items():
            utts = [u for u in feats if u.id in heads]
            if len(utts) >= 2:
                coupling[f"synthetic {voice} (time-aligned)"] = turn_coupling(
                    [u.speech for u in utts], [heads[u.id] for u in utts], seed
                )
    return coupling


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
            ``out/parallel`` with :func:`hmjax.data.parallel.builder.build_parallel_corpus`;
            empty: none (then the coupling summary has the natural speech only).
        num_workers: processes (spawned); ``None``: all cores; ``1``: this process.
        progress: progress bars.

    Returns:
        :class:`DemoCorpus`; ``summary()`` is the printed report.

    Raises:
        DemoCorpusError: non-positive minutes, a seed that is not a non-negative integer,
            an unknown voice, or ``out`` holding a corpus without ``overwrite``.
    """
    minutes, seed = check_settings(minutes, seed)
    parallel_voices = _check_voices(parallel_voices)
    out = Path(out)
    prepare_folder(out, overwrite)
    started = time.perf_counter()
    manifest = _first_manifest(minutes, seed)
    write_manifest(out, manifest)  # first, so --overwrite recognises a partial run
    write_readme(out, seed, minutes)

    good, failed = _generate_utterances(out, minutes, seed, num_workers, progress)
    _write_speakers(out, good)
    timings = {"corpus": time.perf_counter() - started}

    corpus = load_folder(out, num_workers=num_workers, progress=progress, keep_head=False)
    result = DemoCorpus(out, corpus, manifest, failed=failed)
    tick = time.perf_counter()
    cache = out / "parallel" / "features-cache" / "natural"
    if parallel_voices:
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
    result.coupling = _coupling(corpus, result.parallel, cache, seed, num_workers, progress)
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
    write_manifest(out, manifest)
    return result
