"""Stimuli of the perceptual study: ``hmjax study build --conditions C1,C2,C3-1 --segments N``.

Sec. 5.3 of Sadoughi & Busso (2016): raters compare head motion synthesized from TTS
speech under the conditions of Table 1, on segments of two consecutive turns. Here:

1. **Data**: a folder corpus and its parallel corpus (default: the SIMULATED demo corpus
   in ``outputs/data/demo-corpus``, generated when missing) as a
   :class:`hmjax.protocol.FeatureSet`; a speaker-disjoint split
   (:func:`hmjax.protocol.validation_split`) holds out the speakers the segments come from,
   and the normalisers are fitted on the rest (:func:`hmjax.protocol.prepare_fold`).
2. **Segments**: pairs of consecutive utterances (adjacent in the id order) of one speaker
   of one session, never sharing an utterance, drawn at random; each is spoken by one TTS
   voice of the parallel corpus (the one of the speaker's gender when the ``speakers.csv``
   files say so).
3. **Models**, trained as the protocol trains them
   (:func:`hmjax.protocol.train.train_jdbn`,
   :func:`~hmjax.protocol.train.adapt_jdbn`): C1 the natural-speech jDBN; C2 a
   jDBN trained on the aligned synthetic speech; C3-1 / C3-2 the natural model
   MAP-adapted on it (means / means and covariances). ``original`` is the recorded head
   motion, a reference.
4. **Stimuli**: the two turns' time-aligned TTS speech, cut to their feature frames and
   concatenated (``DIR/audio/SEGMENT.wav``); head motion synthesized from the two turns'
   normalised synthetic speech as one sequence (so it runs on across the turn boundary);
   one video per (segment, condition) by :func:`hmjax.render.render_video`, without any
   label, stored under a random name (:mod:`hmjax.study.layout`); the angles themselves
   (120 fps, degrees, one array per condition) in ``DIR/motion/SEGMENT.npz``.
"""

from __future__ import annotations

import re
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hmjax._util.errors import BadInputError
from hmjax.data.formats.motion import HEAD_FPS as FPS
from hmjax.study.layout import Study, StudyError, check_conditions, write_study

__all__ = [
    "CONDITIONS",
    "SegmentPlan",
    "build_study",
    "consecutive_pairs",
    "segment_audio",
    "segment_motion",
    "select_segments",
    "train_models",
]

#: Conditions a study can show. M1 is driven by natural speech and so has no place in a
#: study of TTS-driven motion; ``original`` is the recorded head motion.
CONDITIONS = ("original", "C1", "C2", "C3-1", "C3-2")
DEMO_CORPUS = Path("outputs/data/demo-corpus")


@dataclass(frozen=True)
class SegmentPlan:
    """One segment: two consecutive utterances (indices into the FeatureSet), one voice."""

    id: str
    utterances: tuple[int, int]
    voice: str


def _order_key(utt_id: str):
    m = re.search(r"(\d+)$", utt_id)
    return (int(m[1]) if m else -1, utt_id)


def consecutive_pairs(fs, index: Sequence[int]) -> list[tuple[int, int]]:
    """Disjoint pairs of consecutive utterances among ``index``: same session and speaker,
    adjacent when that speaker's utterances are ordered by the number their id ends with
    (then the id); ``(0, 1), (2, 3), ...`` of each speaker's sequence."""
    groups: dict[tuple[str, str], list[int]] = {}
    for i in index:
        groups.setdefault((fs.sessions[i], fs.speakers[i]), []).append(int(i))
    pairs = []
    for key in sorted(groups):
        items = sorted(groups[key], key=lambda i: _order_key(fs.ids[i]))
        pairs += [(items[k], items[k + 1]) for k in range(0, len(items) - 1, 2)]
    return pairs


def select_segments(
    fs,
    index: Sequence[int],
    num_segments: int,
    rng: np.random.Generator,
    voice_genders: dict[str, str] | None = None,
    speaker_genders: dict[str, str] | None = None,
) -> list[SegmentPlan]:
    """``num_segments`` random segments of two consecutive turns among ``index``.

    A pair qualifies when some voice has synthetic speech for both turns; the voice is
    the first of the speaker's gender (``voice_genders`` / ``speaker_genders``), else the
    first available.

    Raises:
        StudyError: fewer qualifying pairs than ``num_segments``.
    """
    voice_genders = voice_genders or {}
    speaker_genders = speaker_genders or {}
    candidates = []
    for a, b in consecutive_pairs(fs, index):
        voices = [v for v, col in fs.synthetic.items() if col[a] is not None and col[b] is not None]
        if not voices:
            continue
        gender = speaker_genders.get(fs.speakers[a])
        same = [v for v in voices if gender and voice_genders.get(v) == gender]
        candidates.append(((a, b), (same or voices)[0]))
    if len(candidates) < num_segments:
        raise StudyError(
            f"{num_segments} segments requested, but the held-out speakers have only "
            f"{len(candidates)} pairs of consecutive turns with synthetic speech; use a larger "
            "corpus, a larger --test-fraction or fewer --segments"
        )
    chosen = sorted(rng.choice(len(candidates), size=num_segments, replace=False))
    width = max(2, len(str(num_segments)))
    return [
        SegmentPlan(f"seg{k + 1:0{width}d}", candidates[c][0], candidates[c][1])
        for k, c in enumerate(chosen)
    ]


def train_models(fd, conditions: Sequence[str], settings, key) -> dict:
    """The jDBN of each synthesized condition, trained as for Table 1
    (:func:`hmjax.protocol.train.train_conditions`: the paper's K and iterations
    unless ``settings`` says otherwise)."""
    from hmjax.protocol.train import train_conditions

    wanted = [c for c in conditions if c != "original"]
    return {c: m.params for c, m in train_conditions(fd, wanted, settings, key).items()}


def segment_motion(fd, fs, plans: Sequence[SegmentPlan], models: dict, conditions, settings):
    """``{segment id: {condition: (T, 3) degrees}}``: each condition's model driven by the
    two turns' normalised synthetic speech as one sequence; ``original``: the recording."""
    from hmjax.protocol.score import synthesize

    test = fd.synthetic.test
    where = {(u, v): k for k, (u, v) in enumerate(zip(test.ids, test.voices, strict=True))}
    speech, heads = [], []
    for plan in plans:
        parts = [where[(fs.ids[i], plan.voice)] for i in plan.utterances]
        speech.append(np.concatenate([test.speech[k] for k in parts]))
        heads.append(np.concatenate([fs.head[i] for i in plan.utterances]))
    out = {p.id: {} for p in plans}
    for condition in conditions:
        if condition == "original":
            motion = heads
        else:
            motion = synthesize(models[condition], speech, settings)
        for plan, m in zip(plans, motion, strict=True):
            out[plan.id][condition] = np.asarray(m, np.float64)
    return out


def segment_audio(fs, plan: SegmentPlan, parallel_root: Path, out_path: Path) -> float:
    """Concatenate the two turns' TTS audio, each cut (or padded with silence) to its
    feature frames so the audio and the motion stay in step; returns seconds."""
    import soundfile as sf

    pieces, rate = [], None
    for i in plan.utterances:
        path = parallel_root / plan.voice / f"{fs.ids[i]}.wav"
        if not path.is_file():
            raise StudyError(f"segment {plan.id}: no TTS audio {path}")
        wave, sr = sf.read(str(path), dtype="float64", always_2d=True)
        if rate is not None and sr != rate:
            raise StudyError(f"segment {plan.id}: sample rates {rate} and {sr} differ")
        rate = sr
        n = int(round(len(fs.head[i]) * sr / FPS))
        wave = wave[:, 0][:n]
        pieces.append(np.pad(wave, (0, n - wave.size)))
    audio = np.concatenate(pieces)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    sf.write(str(out_path), audio, rate, subtype="PCM_16")
    return audio.size / rate


def _parallel_root(root: Path, parallel_root: Path | None) -> Path:
    if parallel_root is not None:
        return Path(parallel_root)
    inside = root / "parallel"
    return inside if inside.is_dir() else root.parent / f"{root.name}-parallel"


def _genders(root: Path, parallel_root: Path, voices) -> tuple[dict, dict]:
    from hmjax.data.corpus.folder import read_speakers

    def table(path):
        try:
            return read_speakers(path) if path.is_file() else {}
        except BadInputError:
            return {}

    speakers = {r["speaker"]: r["gender"] for r in table(root / "speakers.csv").values()}
    voice_genders = {}
    for v in voices:
        genders = {r["gender"] for r in table(parallel_root / v / "speakers.csv").values()}
        if len(genders) == 1:
            voice_genders[v] = genders.pop()
    return voice_genders, speakers


def build_study(
    out: str | Path,
    conditions: Sequence[str] = ("C1", "C2", "C3-1"),
    num_segments: int = 20,
    *,
    corpus_root: str | Path | None = None,
    parallel_root: str | Path | None = None,
    settings=None,
    test_fraction: float = 0.2,
    seed: int = 0,
    size: int = 480,
    demo_minutes: float = 30.0,
    overwrite: bool = False,
    progress: bool = True,
) -> Study:
    """Build a study folder (videos, page, ``manifest.json``; see the module docstring).

    Args:
        out: the study folder.
        conditions: which of ``original, C1, C2, C3-1, C3-2`` (at least two).
        num_segments: segments of two consecutive turns (the paper: 20).
        corpus_root: a folder corpus with a parallel corpus; ``None``: the SIMULATED demo
            corpus in ``outputs/data/demo-corpus``, generated (``demo_minutes`` of audio,
            seed 0, as ``hmjax demo`` makes it) when it is not there.
        parallel_root: the parallel corpus (default ``ROOT/parallel`` or ``ROOT-parallel``).
        settings: :class:`hmjax.protocol.config.Settings` (default: the paper's K and
            iterations).
        test_fraction: share of frames of the held-out speakers the segments come from.
        seed: seed of the split, the segment draw and the initialisation.
        size: video panel size in pixels.
        overwrite: replace a study already in ``out``.
        progress: progress messages and bars.

    Raises:
        StudyError: bad conditions, too few segments available, or ``out`` holding a study.
    """
    import jax

    from hmjax._util.devices import lanes_mesh
    from hmjax.protocol import load_feature_set, prepare_fold, validation_split
    from hmjax.protocol.config import Settings
    from hmjax.protocol.runtime import code_version
    from hmjax.render import render_video

    conditions = check_conditions(list(conditions), CONDITIONS)
    if num_segments < 1:
        raise StudyError(f"--segments must be >= 1, got {num_segments}")
    out = Path(out)
    if (out / "manifest.json").exists() and not overwrite:
        raise StudyError(f"{out}: already holds a study (manifest.json); pass --overwrite")
    if overwrite:
        for sub in ("audio", "motion", ".render"):  # ours; stale segments must not linger
            if (out / sub).is_dir():
                shutil.rmtree(out / sub)
    settings = settings if settings is not None else Settings(progress=progress)
    say = print if progress else (lambda *a, **k: None)
    timings: dict[str, float] = {}
    tick = time.perf_counter()
    root = Path(corpus_root) if corpus_root is not None else DEMO_CORPUS
    if corpus_root is None and not (root / "speakers.csv").is_file():
        from hmjax.protocol.loading import ensure_demo_corpus

        ensure_demo_corpus(root, demo_minutes, 0, progress=progress)
    fs = load_feature_set(root, parallel_root, progress=progress)
    parallel = _parallel_root(root, parallel_root)
    timings["load"] = time.perf_counter() - tick
    say(fs.summary())

    tick = time.perf_counter()
    train, test = validation_split(fs, test_fraction, seed)
    fd = prepare_fold(fs, train, test, mesh=lanes_mesh())  # hmjax --host-devices N
    voice_genders, speaker_genders = _genders(root, parallel, fs.voices)
    rng = np.random.default_rng([seed, 53])
    plans = select_segments(fs, test, num_segments, rng, voice_genders, speaker_genders)
    models = train_models(fd, conditions, settings, jax.random.key(seed))
    motion = segment_motion(fd, fs, plans, models, conditions, settings)
    timings["train + synthesize"] = time.perf_counter() - tick

    tick = time.perf_counter()
    scratch = out / ".render"
    scratch.mkdir(parents=True, exist_ok=True)
    stimuli, info = {}, {}
    for n, plan in enumerate(plans, start=1):
        audio = out / "audio" / f"{plan.id}.wav"
        seconds = segment_audio(fs, plan, parallel, audio)
        (out / "motion").mkdir(exist_ok=True)
        np.savez(out / "motion" / f"{plan.id}.npz", **motion[plan.id])
        stimuli[plan.id] = {}
        for k, condition in enumerate(conditions):
            path = scratch / f"{plan.id}-{k}.mp4"
            render_video(path, motion[plan.id][condition], FPS, audio, size=size)
            stimuli[plan.id][condition] = path
        a, b = plan.utterances
        info[plan.id] = {
            "utterances": [fs.ids[a], fs.ids[b]],
            "speaker": fs.speakers[a],
            "session": fs.sessions[a],
            "voice": plan.voice,
            "duration_s": round(seconds, 3),
            "audio": f"audio/{plan.id}.wav",
            "motion": f"motion/{plan.id}.npz",
        }
        say(f"rendered {plan.id} ({n}/{len(plans)}, {seconds:.1f} s x {len(conditions)})")
    timings["render"] = time.perf_counter() - tick
    m, c, ad = settings.model, settings.conditions, settings.adapt
    meta = {
        "corpus": fs.corpus,
        "corpus_root": str(root),
        "held_out_speakers": sorted({fs.speakers[i] for i in test}),
        "num_train_utterances": len(train),
        "settings": {
            "num_states": c.num_states,
            "c2_num_states": c.c2_num_states,
            "num_iters": c.num_iters,
            "c2_num_iters": c.c2_num_iters,
            "c31_iters": c.c31_iters,
            "c32_iters": c.c32_iters,
            "prior_weight": ad.prior_weight,
            "synthesis": m.synthesis,
            "smooth_hz": m.smooth_hz,
            "seed": seed,
            "test_fraction": test_fraction,
            "video_size": size,
        },
        "code_version": code_version(),
        "timings_s": {k: round(v, 2) for k, v in timings.items()},
    }
    study = write_study(out, stimuli, segment_info=info, meta=meta, overwrite=overwrite, move=True)
    for p in scratch.glob("*"):
        p.unlink()
    scratch.rmdir()
    return study
