"""Helpers of the study tests: short real mp4s, a study laid out by hmjax's own writer,
a server on a free port in a thread, and JSON requests."""

from __future__ import annotations

import contextlib
import json
import threading
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np

from hmjax.study.layout import write_study
from hmjax.study.serve import make_server


def write_mp4(path: Path, seconds: float = 1.0, shade: int = 0, fps: int = 30) -> Path:
    """A real H.264 mp4 (64x48, yuv420p) of ``seconds``, frames brightening from ``shade``.

    Encoded by the wheel's ffmpeg in a plain exec'd subprocess (``imageio_ffmpeg``'s
    writer passes a ``preexec_fn``, which forks this JAX process).
    """
    import subprocess

    import imageio_ffmpeg

    path.parent.mkdir(parents=True, exist_ok=True)
    frames = b"".join(
        np.full((48, 64, 3), (shade + 4 * i) % 256, np.uint8).tobytes()
        for i in range(int(round(seconds * fps)))
    )
    command = [imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-y", "-f", "rawvideo"]
    command += ["-pix_fmt", "rgb24", "-s", "64x48", "-r", str(fps), "-i", "-"]
    command += ["-c:v", "libx264", "-pix_fmt", "yuv420p", str(path)]
    subprocess.run(command, input=frames, check=True, capture_output=True)
    return path


def clips(folder: Path, conditions=("C1", "C2", "C3-1"), seconds: float = 1.0) -> dict:
    """One short mp4 per condition (distinct shades), to reuse across segments."""
    return {
        c: write_mp4(folder / f"clip{k}.mp4", seconds, 40 * k) for k, c in enumerate(conditions)
    }


def tiny_study(root: Path, sources: dict, segments: int = 4):
    """A study of ``segments`` x the conditions of ``sources`` (condition -> mp4), laid out
    by ``write_study`` (which copies every clip under its own random name)."""
    stimuli = {f"seg{s + 1:02d}": dict(sources) for s in range(segments)}
    info = {seg: {"utterances": [f"{seg}-a", f"{seg}-b"]} for seg in stimuli}
    return write_study(root, stimuli, segment_info=info, meta={"corpus": "simulated"})


@contextlib.contextmanager
def serving(study_dir: Path, ratings: Path, per_rater: int, seed: int | None = 0, **options):
    """A running study server on a free 127.0.0.1 port (``options``: more arguments of
    ``make_server``); shut down on exit."""
    server = make_server(study_dir, ratings, per_rater, port=0, seed=seed, quiet=True, **options)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield server
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=10)


def request(url: str, body=None, *, raw: bytes | None = None, method: str | None = None,
            headers: dict | None = None, timeout: float = 10):  # fmt: skip
    """``(status, parsed JSON or bytes, headers)`` of one request (errors included); a body
    is sent as JSON unless ``headers`` name another Content-Type."""
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    req = urllib.request.Request(url, data=data, method=method, headers=headers or {})
    if data is not None and not req.has_header("Content-type"):
        req.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(req, timeout=timeout) as response:
            status, payload, hdrs = response.status, response.read(), response.headers
    except urllib.error.HTTPError as err:
        status, payload, hdrs = err.code, err.read(), err.headers
    if hdrs.get("Content-Type", "").startswith("application/json"):
        return status, json.loads(payload), hdrs
    return status, payload, hdrs


CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--autoplay-policy=no-user-gesture-required",
]


@contextlib.contextmanager
def chromium():
    """Debian's Chromium driven by Playwright (never a downloaded browser); skips the test
    with the reason when either is missing."""

    import pytest

    from helpers.optional_tools import need

    exe = need("chromium")
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="the playwright package is not installed (dev extra)"
    )
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


PLAY_JS = """([i, rate, muted]) => new Promise((resolve, reject) => {
    const v = document.querySelectorAll('video')[i];
    v.addEventListener('ended', () => resolve(v.duration), {once: true});
    v.addEventListener('error', () => reject(new Error('video error ' + v.error.code)),
                       {once: true});
    v.muted = muted; v.playbackRate = rate;
    v.play().catch(reject);
})"""


def play(page, index: int, rate: float = 1.0, muted: bool = True) -> float:
    """Play the index-th video of the page (muted by default) to its end; its duration."""
    return page.evaluate(PLAY_JS, [index, rate, muted])


def lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


SPEAKERS = (("S1F", "Session1", "F"), ("S1M", "Session1", "M"),
            ("S2F", "Session2", "F"), ("S2M", "Session2", "M"))  # fmt: skip
VOICES = (("tts-f", "F", 1.15), ("tts-m", "M", 0.8))  # name, gender, F0 factor


def _speech(rng, seconds: float, f0: float, sr: int = 16000) -> np.ndarray:
    """A voiced 5-harmonic signal with a wandering F0 and a syllable-like envelope."""
    t = np.arange(int(seconds * sr)) / sr
    contour = f0 * (1 + 0.15 * np.sin(2 * np.pi * rng.uniform(0.3, 1.2) * t + rng.uniform(0, 6)))
    phase = 2 * np.pi * np.cumsum(contour) / sr
    envelope = 0.55 + 0.45 * np.sin(2 * np.pi * rng.uniform(2.0, 4.0) * t) ** 2
    x = sum(0.25 / k * np.sin(k * phase) for k in range(1, 6)) * envelope
    return x + rng.normal(0, 1e-3, t.size)


def write_folder_corpus(root: Path, per_speaker: int = 4, seconds: float = 1.4) -> Path:
    """A folder corpus (4 speakers in 2 sessions) and its parallel corpus with two voices
    (``ROOT/parallel/tts-f``, ``tts-m``), with smooth head motion at 120 fps; written in the
    layout ``hmjax.data.corpus.load_folder`` and the parallel builder use."""
    import soundfile

    rng = np.random.default_rng(11)
    root.mkdir(parents=True)
    rows = ["name,speaker,session,gender,emotion"]
    voice_rows = {v: ["name,speaker,session,gender,emotion,source_speaker"] for v, _, _ in VOICES}
    index = 0
    for speaker, session, gender in SPEAKERS:
        f0 = 210.0 if gender == "F" else 120.0
        for _ in range(per_speaker):
            name = f"{speaker}_neu_{index:05d}"
            index += 1
            length = seconds + rng.uniform(-0.2, 0.2)
            soundfile.write(root / f"{name}.wav", _speech(rng, length, f0), 16000)
            frames = int(np.ceil(length * 120))
            t = np.arange(frames) / 120
            head = np.stack(
                [4 * np.sin(2 * np.pi * rng.uniform(0.3, 1) * t + k) for k in range(3)], 1
            )
            table = np.column_stack([t, head, np.ones(frames)])
            header = "time_s,pitch_deg,yaw_deg,roll_deg,face_found"
            for folder in [root] + [root / "parallel" / v for v, _, _ in VOICES]:
                folder.mkdir(parents=True, exist_ok=True)
                np.savetxt(folder / f"{name}.headpose.csv", table, delimiter=",", header=header,
                           comments="", fmt=["%.6f", "%.4f", "%.4f", "%.4f", "%d"])  # fmt: skip
            rows.append(f"{name},{speaker},{session},{gender},neu")
            for voice, vgender, factor in VOICES:
                wave = _speech(rng, length, 165.0 * factor)
                soundfile.write(root / "parallel" / voice / f"{name}.wav", wave, 16000)
                voice_rows[voice].append(f"{name},{voice},{session},{vgender},neu,{speaker}")
    (root / "speakers.csv").write_text("\n".join(rows) + "\n")
    for voice, lines_ in voice_rows.items():
        (root / "parallel" / voice / "speakers.csv").write_text("\n".join(lines_) + "\n")
    return root
