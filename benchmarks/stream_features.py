"""Streaming prosody: per-push cost and agreement with the offline recipe.

Prints (no asserts):

- median / p99 time of one :meth:`StreamingProsody.push` of 20 ms on an espeak sentence
  looped to 60 s;
- per feature, correlation and RMS difference / offline std between streamed features and
  ``prosody(fill_silence(x, sr, seed=0))`` over frames away from the first/last 0.2 s, on
  espeak sentences (voices ``en-us+f3`` and ``en-us``) and on the real clips in
  ``../shared/data/real-clips`` (skipped when absent), for several ``f0_gap_frames``
  with and without the running peak.

Run: ``.venv/bin/python benchmarks/stream_features.py``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from hmjax.data.features import SPEECH_FEATURES, prosody, read_wav
from hmjax.data.features.streaming import StreamingProsody
from hmjax.data.parallel.silence import fill_silence

SENTENCES = [
    "Well, I think we should go there tomorrow.",
    "Hello there, how are you doing today?",
    "I really do not know what you mean by that.",
    "She sold the old house near the river last summer.",
    "Could you please tell me where the station is?",
]
VOICES = ["en-us+f3", "en-us"]
CLIPS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real-clips"
GAPS = [0, 2, 3, 6]
EDGE_S = 0.2


def streamed(x: np.ndarray, sr: int, chunk_s: float = 0.02, **options) -> np.ndarray:
    """Features of ``x`` pushed in ``chunk_s`` chunks, then flushed."""
    stream = StreamingProsody(sr, **options)
    step = max(1, int(round(chunk_s * sr)))
    rows = [stream.push(x[i : i + step]) for i in range(0, x.size, step)]
    return np.concatenate([*rows, stream.flush()])


def timing(x: np.ndarray, sr: int) -> None:
    """Median and p99 of one 20 ms push over 60 s of audio."""
    looped = np.tile(x, int(np.ceil(60.0 * sr / x.size)))[: int(60.0 * sr)]
    stream = StreamingProsody(sr)
    step = int(round(0.02 * sr))
    times = []
    for i in range(0, looped.size, step):
        t0 = time.perf_counter()
        stream.push(looped[i : i + step])
        times.append(time.perf_counter() - t0)
    stream.flush()
    ms = 1e3 * np.asarray(times)
    print(
        f"push of 20 ms ({len(ms)} pushes, 60 s): median {np.median(ms):.3f} ms, "
        f"p99 {np.percentile(ms, 99):.3f} ms, mean {ms.mean():.3f} ms"
    )


def clips() -> list[tuple[str, np.ndarray, int]]:
    """(name, waveform float64, rate) of the TTS sentences and the real clips."""
    from hmjax.data.tts import synthesize

    out = []
    for voice in VOICES:
        for i, text in enumerate(SENTENCES):
            x, sr, _ = synthesize(text, voice)
            out.append((f"{voice}#{i}", np.asarray(x, np.float64), sr))
    for path in sorted(CLIPS.glob("*.wav")) if CLIPS.is_dir() else []:
        x, sr = read_wav(path)
        out.append((path.stem, np.asarray(x, np.float64), int(sr)))
    return out


def agreement(items, **options) -> tuple[np.ndarray, np.ndarray]:
    """Per feature, mean over clips of correlation and RMS difference / offline std."""
    corr, rel = [], []
    for _, x, sr in items:
        off = prosody(fill_silence(x, sr, seed=0), sr)["speech"]
        on = streamed(x, sr, **options)
        edge = int(round(EDGE_S * 120))
        a, b = on[edge:-edge], off[edge:-edge]
        corr.append([np.corrcoef(a[:, f], b[:, f])[0, 1] for f in range(6)])
        rel.append(np.sqrt(np.mean((a - b) ** 2, axis=0)) / b.std(axis=0))
    return np.mean(corr, axis=0), np.mean(rel, axis=0)


def main() -> None:
    items = clips()
    timing(items[0][1], items[0][2])
    groups = {
        "tts": [c for c in items if "#" in c[0]],
        "real": [c for c in items if "#" not in c[0]],
    }
    header = "  ".join(f"{n:>12s}" for n in SPEECH_FEATURES)
    for name, group in groups.items():
        if not group:
            print(f"{name}: no clips")
            continue
        print(f"\n{name}: {len(group)} clips; corr / rms-diff over offline std")
        print(f"{'G':>2s} {'peak':>5s} {'look':>6s}  {header}")
        for peak in (True, False):
            for gap in GAPS:
                look = StreamingProsody(16000, f0_gap_frames=gap).lookahead_s
                corr, rel = agreement(group, f0_gap_frames=gap, running_peak=peak)
                cells = "  ".join(f"{c:5.3f}/{r:5.3f}" for c, r in zip(corr, rel, strict=True))
                print(f"{gap:2d} {str(peak):>5s} {look:6.3f}  {cells}")


if __name__ == "__main__":
    main()
