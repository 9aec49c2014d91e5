"""Prosodic feature extraction speed, in multiples of real time per core.

Times :func:`hmjax.data.features.prosody` (Praat F0 + intensity, 120 fps, derivatives) with wav
reading, as CPU time of this process (one core), on a 30 s synthetic voice-like signal
and on the real clips in ``../shared/data/real-clips`` when present; prints the ratio
against real time beside librosa's pYIN F0 tracker measured on the same audio (a common
peer, far slower). Goal: at least 100x real time per core.

    python benchmarks/feature_speed.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import soundfile as sf

from hmjax.data.features import prosody, read_wav

CLIPS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real-clips"


def synthetic_voice(duration_s=30.0, sr=16000, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration_s * sr)) / sr
    f0 = 140 * (1 + 0.1 * np.sin(2 * np.pi * 0.3 * t))
    phase = 2 * np.pi * np.cumsum(f0) / sr
    x = sum(np.sin(k * phase) / k for k in range(1, 12))
    envelope = (np.sin(2 * np.pi * 0.8 * t) > -0.3).astype(float)  # voiced/unvoiced runs
    return (0.3 * x * envelope + 0.003 * rng.normal(size=t.size)).astype(np.float32), sr


def cpu_seconds(fn, *args):
    start = time.process_time()
    fn(*args)
    return time.process_time() - start


def main():
    with tempfile.TemporaryDirectory() as tmp:
        x, sr = synthetic_voice()
        path = Path(tmp) / "voice.wav"
        sf.write(path, x, sr)
        files = [path] + (sorted(CLIPS.glob("*.wav")) if CLIPS.is_dir() else [])
        audio_s = sum(sf.info(f).duration for f in files)
        ours = sum(cpu_seconds(lambda f: prosody(*read_wav(f)), f) for f in files)
        print(
            f"hmjax prosody: {audio_s:.0f} s of audio in {ours:.2f} CPU s = "
            f"{audio_s / ours:.0f}x real time per core (goal 100x)"
        )
        try:
            import librosa

            y, sr = read_wav(files[0])
            peer = cpu_seconds(
                lambda: librosa.pyin(y[: 10 * sr], fmin=75, fmax=500, sr=sr, hop_length=sr // 120)
            )
            print(
                f"librosa pYIN F0 alone: {10 / peer:.1f}x real time per core; hmjax is "
                f"{(audio_s / ours) / (10 / peer):.0f}x faster"
            )
        except ImportError:
            pass


if __name__ == "__main__":
    main()
