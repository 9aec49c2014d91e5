"""Live streaming speed, lag and memory (``make bench-stream``), beside offline ``hmjax speak``.

On one core (CPU affinity and XLA's thread pool pinned before JAX starts), with the default
female model (trained and cached on first use, as ``hmjax speak``):

- per-push compute for 20 ms chunks of TTS speech: median, p99 and the slowest push, and
  the real-time factors they imply; the JIT cache of the smoother step before and after
  the pushes (compiled once per stream shape, never per push);
- first frame: the audio time at which the first frame came out, against ``lag_s``;
- the lag table: RMS distance (degrees) of the streamed motion to offline MMSE, for the
  smoother alone on the offline features (smoother lag 0 = pure filtering, 0.1, 0.2,
  0.5 s) and for the whole stream from audio (total lag ``lag_s``), no smoothing and no
  gain on either side, then with the 4 Hz filters (zero-phase offline, causal streamed);
- memory: resident set size over a 10-minute stream (``--minutes``);
- offline ``hmjax speak`` on the same sentence: the command (cold, with JAX start-up) and
  the in-process call (warm).

    python benchmarks/stream_speed.py [--minutes 10] [--skip-cli]
"""

from __future__ import annotations

import os

if __name__ == "__main__":  # one core, before JAX and its thread pools start
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false"
    ).strip()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SENTENCES = [
    "Well, I think we should go there tomorrow.",
    "Could you please tell me where the station is?",
    "I really do not know what you mean by that, to be honest.",
    "She sold the old house near the river last summer.",
    "That is a wonderful idea, let us try it right away!",
    "Honestly, I was not expecting so many people to come tonight.",
]
CHUNK_S = 0.02


def _rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _chunks(pcm: np.ndarray, rate: int):
    step = int(round(CHUNK_S * rate))
    return [pcm[i : i + step] for i in range(0, len(pcm), step)]


def _timed_stream(make, pcm, rate):
    """Push ``pcm`` in 20 ms chunks: per-push seconds, frames and audio time at the first."""
    s = make()
    times, first_at, frames = [], None, []
    pushed = 0
    for chunk in _chunks(pcm, rate):
        tick = time.perf_counter()
        out = s.push(chunk, rate)
        times.append(time.perf_counter() - tick)
        pushed += len(chunk)
        if len(out) and first_at is None:
            first_at = pushed / rate
        frames.append(out)
    frames.append(s.flush())
    return np.array(times), first_at, np.concatenate(frames), s


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="long stream (10)")
    parser.add_argument("--lag", type=float, default=0.2, help="lag_s of the timed streams")
    parser.add_argument("--skip-cli", action="store_true", help="skip the cold `hmjax speak`")
    args = parser.parse_args(argv)

    from hmjax.data.features import frame_count
    from hmjax.data.features.streaming import StreamingProsody
    from hmjax.data.tts.voices import resolve_voice
    from hmjax.jdbn.synthesis import synthesize
    from hmjax.live.agent.defaults import default_model
    from hmjax.live.agent.model import load_speak_model
    from hmjax.live.agent.motion import speech_features
    from hmjax.live.stream import HeadMotionStream, fixed_lag_mmse
    from hmjax.live.stream.smoother import lag_step
    from hmjax.live.stream.speak import spoken_audio

    voice = resolve_voice("female")
    model = load_speak_model(default_model(voice, log=lambda m: print(m, file=sys.stderr)))
    audio = [spoken_audio(text, voice) for text in SENTENCES]
    rate = audio[0][1]
    print(f"one core; model {model.path.name} ({model.voice}); 20 ms chunks at {rate} Hz")

    tick = time.perf_counter()
    warm = HeadMotionStream(model, lag_s=args.lag)
    print(
        f"stream set-up (model, calibration, compile): {time.perf_counter() - tick:.2f} s; "
        f"lag_s {args.lag:g} = prosody look-ahead {warm.feature_lookahead_s * 1000:.0f} ms "
        f"+ filter delay {warm.filter_delay_frames} frames + smoother {warm.lag_frames} frames"
    )
    make = lambda: HeadMotionStream(model, lag_s=args.lag)  # noqa: E731
    cache_before = lag_step._cache_size()
    all_times, first = [], []
    for pcm, r in audio:
        times, first_at, _, _ = _timed_stream(make, pcm, r)
        all_times.append(times)
        first.append(first_at)
    times = np.concatenate(all_times) * 1000
    p50, p99, worst = np.median(times), np.percentile(times, 99), times.max()
    print("\n## Per push (20 ms of audio), one core")
    print("| median | p99 | max | real time / p99 | real time / mean |")
    print("|---|---|---|---|---|")
    print(
        f"| {p50:.2f} ms | {p99:.2f} ms | {worst:.2f} ms | {20 / p99:.0f}x | "
        f"{20 / times.mean():.0f}x |"
    )
    print(
        f"smoother compilations during {len(times)} pushes: "
        f"{lag_step._cache_size() - cache_before} (cache {cache_before} before)"
    )
    print(
        f"first frame out after {1000 * np.mean(first):.0f} ms of audio on average "
        f"(max {1000 * np.max(first):.0f} ms; lag_s {1000 * args.lag:.0f} ms + one chunk "
        f"{1000 * CHUNK_S:.0f} ms = bound)"
    )

    print("\n## Distance to offline MMSE (degrees RMS, mean over the sentences' frames)")
    print(
        "| lag | smoother only, offline features | whole stream from audio, raw | "
        "whole stream, 4 Hz filters |"
    )
    print("|---|---|---|---|")
    offline_speech = []
    for pcm, r in audio:
        offline_speech.append(speech_features(pcm.astype(np.float64) / 32768.0, r, model))
    raw_offline = synthesize(model.params, offline_speech, "mmse")
    smooth_offline = synthesize(model.params, offline_speech, "mmse", smooth_hz=4.0)
    rms = lambda a, b: float(np.sqrt(np.mean((np.concatenate(a) - np.concatenate(b)) ** 2)))  # noqa: E731
    minimum = StreamingProsody(rate, f0_gap_frames=0).lookahead_s  # the least lag_s
    for lag_s in (0.0, 0.1, 0.2, 0.5):
        frames = int(round(lag_s * 120))
        only = rms(fixed_lag_mmse(model.params, offline_speech, frames), raw_offline)
        total = max(lag_s, minimum)
        streams = {}
        for smooth in (None, 4.0):
            outs = []
            for pcm, r in audio:
                s = HeadMotionStream(model, lag_s=total, smooth_hz=smooth, calibration=None)
                outs.append(np.concatenate([s.push(pcm, r), s.flush()]))
            streams[smooth] = outs
        label = f"{lag_s:g} s" + (
            f" (stream: {total:.3f} s, the minimum)" if lag_s < minimum else ""
        )
        print(
            f"| {label} | {only:.3f} | {rms(streams[None], raw_offline):.3f} | "
            f"{rms(streams[4.0], smooth_offline):.3f} |"
        )
    extra = {"right_frames": 6, "f0_gap_frames": 6}
    streams = {}
    for smooth in (None, 4.0):
        outs = []
        for pcm, r in audio:
            s = HeadMotionStream(model, lag_s=0.4, smooth_hz=smooth, calibration=None,
                                 lookahead=extra)  # fmt: skip
            outs.append(np.concatenate([s.push(pcm, r), s.flush()]))
        streams[smooth] = outs
    print(
        f"| 0.4 s, lookahead {extra} ({s.feature_lookahead_s:.3f} s) | | "
        f"{rms(streams[None], raw_offline):.3f} | {rms(streams[4.0], smooth_offline):.3f} |"
    )
    # Yardstick: offline synthesis of the same audio started 3 ms later (Praat's frames
    # then sit 3 ms elsewhere), resampled back onto the original frame times.
    shifted = {None: [], 4.0: []}
    for pcm, r in audio:
        k = int(round(0.003 * r))
        x = speech_features(pcm[k:].astype(np.float64) / 32768.0, r, model)
        times = np.arange(frame_count(len(pcm), r)) / 120.0 - k / r
        for smooth in (None, 4.0):
            y = synthesize(model.params, [x], "mmse", smooth_hz=smooth)[0]
            grid = np.arange(len(y)) / 120.0
            shifted[smooth].append(np.stack([np.interp(times, grid, c) for c in y.T], 1))
    print(
        f"| offline, audio 3 ms later (yardstick) | | {rms(shifted[None], raw_offline):.3f} | "
        f"{rms(shifted[4.0], smooth_offline):.3f} |"
    )
    spread = float(np.concatenate(raw_offline).std(0).mean())
    print(f"(offline MMSE std per axis, mean: {spread:.3f} degrees)")

    print(f"\n## Memory over a {args.minutes:g}-minute stream")
    long_pcm = np.concatenate([pcm for pcm, _ in audio])
    s = make()
    pushed, marks, minute = 0, [], 0
    total_samples = int(args.minutes * 60 * rate)
    rss0 = _rss_mib()
    while pushed < total_samples:
        for chunk in _chunks(long_pcm, rate):
            s.push(chunk, rate)
            pushed += len(chunk)
            if pushed >= (minute + 1) * 60 * rate:
                minute += 1
                marks.append((minute, _rss_mib()))
            if pushed >= total_samples:
                break
    s.flush()
    shown = [m for m in marks if m[0] in (1, 2, 5, 10) or m == marks[-1]]
    print("| minute | RSS |")
    print("|---|---|")
    print(f"| 0 | {rss0:.1f} MiB |")
    for m, rss in shown:
        print(f"| {m} | {rss:.1f} MiB |")
    print(f"frames out: {s.frames_out} ({s.frames_out / 120 / 60:.2f} min)")

    print("\n## Offline `hmjax speak` on the first sentence (3 s of speech)")
    from hmjax.live.agent import speak

    with tempfile.TemporaryDirectory() as tmp:
        speak(SENTENCES[0], Path(tmp) / "warm-up", video=False, bvh=False, progress=False, log=None)
        result = speak(SENTENCES[0], Path(tmp) / "a", video=False, progress=False, log=None)
        steps = ", ".join(f"{k} {v:.2f} s" for k, v in result.seconds.items())
        print(f"in-process, warm: {steps}")
        if not args.skip_cli:
            exe = Path(sys.executable).with_name("hmjax")
            tick = time.perf_counter()
            subprocess.run(
                [str(exe), "speak", SENTENCES[0], "--out", str(Path(tmp) / "b"), "--no-video",
                 "--quiet"], check=True, capture_output=True,
            )  # fmt: skip
            print(f"`hmjax speak --no-video` command, cold: {time.perf_counter() - tick:.2f} s")
    seconds = len(audio[0][0]) / rate
    stream_total = float(np.sum(all_times[0]))
    print(
        f"stream, same sentence ({seconds:.2f} s of audio): {1000 * stream_total:.0f} ms of "
        f"compute over {len(all_times[0])} pushes; first frame {1000 * first[0]:.0f} ms into "
        "the audio"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
