"""One SIMULATED utterance: sentence, espeak-ng speech, room noise, prosody, head motion, files.

:func:`generate_utterance` is the worker of :func:`hmjax.data.simulated.generate_demo_corpus`
(a module-level function of one picklable :class:`~hmjax.data.simulated.recipe.UtteranceJob`).
Utterance ``k`` draws from ``numpy.random.default_rng([seed, k])`` and its sentence is
spoken by a fresh espeak-ng process (:mod:`hmjax.data.tts.pristine`), so its files are a
function of the seed alone, whatever process builds it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmjax._util.errors import BadInputError
from hmjax.data.features.prosody import frame_count, prosody
from hmjax.data.formats.headpose_csv import write_headpose_csv
from hmjax.data.formats.textgrid import write_word_tier
from hmjax.data.simulated.grammar import sentence
from hmjax.data.simulated.headmodel import FPS, simulate_head
from hmjax.data.simulated.recipe import EMOTIONS, MAX_S, MIN_S, UtteranceJob
from hmjax.data.simulated.ssml import sentence_ssml
from hmjax.data.tts import TTSError, pristine

__all__ = ["ATTEMPTS", "generate_utterance", "room_noise"]

ATTEMPTS = 6  # sentences tried before an utterance is reported as failed


def room_noise(rng: np.random.Generator, n: int, sr: int) -> np.ndarray:
    """Low room noise: brownish rumble plus a white hiss, about -58 dBFS RMS."""
    from scipy.signal import lfilter

    rumble = lfilter([1.0], [1.0, -0.97], rng.standard_normal(n))
    rumble *= 10 ** (-60 / 20) / max(float(np.std(rumble)), 1e-12)
    hiss = rng.standard_normal(n) * 10 ** (-66 / 20)
    return rumble + hiss


def generate_utterance(job: UtteranceJob) -> dict:
    """Worker: synthesise, add noise, measure prosody, simulate and write the head motion.

    Writes ``NAME.wav``, ``NAME.headpose.csv``, ``NAME.TextGrid`` and ``NAME.txt`` into
    ``job.out_dir``. Returns the manifest row, or ``{"id", "error"}`` (and writes nothing)
    when no attempt gave a usable utterance (the corpus goes on without it).
    """
    import soundfile as sf

    rng = np.random.default_rng([job.seed, job.index])
    spk, emo = job.speaker, EMOTIONS[job.emotion]
    words_per_s = spk.rate / 60.0 * emo.rate_pct / 100.0
    target = job.target_s
    error = "no attempt"
    for _ in range(ATTEMPTS):
        phrases = sentence(rng, max(2, int(round(target * words_per_s * 0.5))))
        said = sentence_ssml(phrases, emo, rng)
        try:
            wave, sr, words = pristine.synthesize(
                said.ssml, spk.voice, pitch=spk.pitch, range=spk.range, rate=spk.rate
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
        audio = audio + room_noise(rng, audio.size, sr)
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
    write_headpose_csv(out / f"{job.id}.headpose.csv", head, FPS, decimals=4)
    shift = pad0 / sr
    write_word_tier(
        out / f"{job.id}.TextGrid",
        [(w, round(s + shift, 4), round(e + shift, 4)) for w, s, e in words],
        pcm.size / sr,
    )
    (out / f"{job.id}.txt").write_text(said.text + "\n")
    speed = np.linalg.norm(np.diff(head, axis=0), axis=1) * FPS
    return {
        "id": job.id,
        "speaker": spk.speaker,
        "emotion": job.emotion,
        "duration_s": round(pcm.size / sr, 4),
        "num_frames": int(num_frames),
        "text": said.text,
        "ssml": said.ssml,
        "emphasised": said.emphasised,
        "breaks_ms": said.breaks_ms,
        "head_std_deg": [round(float(v), 4) for v in head.std(axis=0)],
        "head_peak_speed_deg_s": round(float(speed.max()), 3),
    }
