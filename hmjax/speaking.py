"""``hmjax speak``: text -> TTS speech, head motion (npz + BVH) and a head video (mp4).

::

    hmjax speak "Any text you like." --voice female --out out/
    paths = hmjax.speak("Any text you like.", "out/", voice="female")

Pipeline: synthesise the sentence with the TTS voice (:mod:`hmjax.tts`), fill its digital
silences with a -60 dBFS noise floor (as the parallel corpus does, so pauses look like the
training data), measure the Praat prosody of Sec. 3.2 (:func:`hmjax.features.prosody`),
normalise it with the voice's statistics stored in the model file (Sec. 4.1), infer the
head motion (:func:`hmjax.synthesize`, MMSE, low-passed at 4 Hz) and write it as ``.npz`` and BVH
(:func:`hmjax.render.write_bvh`), then render the video with the speech
(:func:`hmjax.render.render_video`).

Models: ``--model PATH`` (repeatable: one panel each) takes model files whose metadata
names the voice and holds its normalisation (:func:`hmjax.modelcache.speak_metadata`).
Without it, ``--condition`` (default ``C3-1``: M1 MAP-adapted on the voice's parallel
corpus, means only) picks the default models of :mod:`hmjax.modelcache`, trained once per
voice on the SIMULATED corpus and cached.

Output folder (one condition): ``speech.wav``, ``head.npz`` (``angles`` (T, 3) float32
degrees (pitch, yaw, roll), ``fps``, ``metadata`` JSON), ``head.bvh``, ``video.mp4``.
With several conditions: ``head_<condition>.npz`` / ``.bvh`` each and one side-by-side
``video.mp4`` (labelled), or ``video_<condition>.mp4`` each with ``separate=True``.
Every option is checked before any work, and the files appear together at the end: a
failure, Ctrl-C or SIGTERM part-way leaves none of them (nor scratch files).
"""

from __future__ import annotations

import argparse
import json
import numbers
import os
import re
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["SpeakError", "SpeakResult", "add_arguments", "load_speak_model", "run", "speak"]

FPS = 120.0


class SpeakError(ValueError):
    """Bad input to ``hmjax speak``: text, voice, model file or output folder."""


@dataclass
class SpeakResult:
    """What :func:`speak` wrote.

    Attributes:
        wav: the TTS speech.
        motion: condition -> ``.npz`` head motion.
        bvh: condition -> ``.bvh`` head motion (empty with ``bvh=False``).
        video: condition -> ``.mp4`` (one entry ``"side-by-side"`` for a combined clip;
            empty with ``video=False``).
        voice: ``backend:voice``.
        models: condition -> model file used.
        seconds: time per step (tts, model, features, synthesis, bvh, video, total).
    """

    wav: Path
    motion: dict[str, Path]
    bvh: dict[str, Path]
    video: dict[str, Path]
    voice: str
    models: dict[str, Path]
    seconds: dict[str, float] = field(default_factory=dict)


@dataclass
class _Model:
    path: Path
    condition: str
    voice: str
    params: object
    metadata: dict


def load_speak_model(path: str | Path, *, what: str = "--model") -> _Model:
    """Read a model file and check it can drive ``hmjax speak``.

    ``what`` names the file's origin in messages (``--model``, ``cached model``).

    Raises:
        SpeakError: no such file, not a readable hmjax model (the reason from
            :func:`hmjax.load`), or one without the voice and its speech normalisation in
            its metadata, or not 6-d speech / 3-d head.
    """
    import hmjax
    from hmjax.features import SpeechNormaliser
    from hmjax.io import ModelFileError

    path = Path(path)
    try:
        params, meta = hmjax.load(path)
    except FileNotFoundError:
        raise SpeakError(f"{what} {path}: no such file") from None
    except ModelFileError as err:
        raise SpeakError(f"{what} {path}: {err.problem}") from None
    if params.speech_means.shape[1] != 6 or params.head_means.shape[1] != 3:
        raise SpeakError(
            f"{what} {path}: a model of {params.speech_means.shape[1]}-d speech and "
            f"{params.head_means.shape[1]}-d head; hmjax speak needs prosody (6) -> angles (3)"
        )
    voice, group = meta.get("voice"), meta.get("voice_group")
    norm = meta.get("normalization")
    why = None
    if not voice or not group:
        why = "its metadata names no TTS voice ('voice', 'voice_group')"
    elif not isinstance(norm, dict):
        why = "its metadata has no speech normalisation ('normalization')"
    else:
        try:
            normaliser = SpeechNormaliser.from_dict(norm)
        except (ValueError, KeyError, TypeError) as err:
            why = f"its 'normalization' is not a speech normaliser ({err})"
        else:
            if group not in normaliser.groups:
                why = f"its normalisation has no statistics for voice group {group!r}"
    if why:
        raise SpeakError(
            f"{what} {path}: an hmjax model, but not one for `hmjax speak`: {why}. Use a "
            "model made by hmjax.modelcache (the default without --model), or save yours "
            "with hmjax.modelcache.speak_metadata(...) as metadata"
        )
    condition = str(meta.get("condition") or path.stem)
    return _Model(path, condition, str(voice), params, meta)


def _check_text(text) -> str:
    from hmjax.tts import TTSError
    from hmjax.tts._text import check_sentence

    try:
        check_sentence(text)
    except TTSError as err:
        raise SpeakError(f"text: {err}") from None
    return text.strip()


def _check_out(out_dir: Path) -> Path:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out_dir, prefix=".hmjax-speak-", suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise SpeakError(f"cannot write to the output folder {out_dir}: {err}") from None
    return out_dir


def _features(waveform, sample_rate, model: _Model) -> np.ndarray:
    from hmjax.features import FeatureConfig, SpeechNormaliser, prosody
    from hmjax.parallel.builder import voice_gender
    from hmjax.parallel.silence import fill_silence

    meta = model.metadata
    config = FeatureConfig.from_dict(meta.get("features") or {})
    backend, _, name = model.voice.partition(":")
    options = config.prosody_options(meta["voice_group"], voice_gender(backend, name))
    filled = fill_silence(np.asarray(waveform, np.float32), sample_rate, seed=0)
    speech = prosody(filled, sample_rate, None, config.fps, **options)["speech"]
    normaliser = SpeechNormaliser.from_dict(meta["normalization"])
    return normaliser.apply(speech, meta["voice_group"])


def _feature_key(model: _Model) -> str:
    meta = model.metadata
    return json.dumps([meta.get("features"), meta["normalization"]], sort_keys=True)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", name)


def _save_motion(path: Path, angles: np.ndarray, metadata: dict) -> Path:
    from hmjax.files import atomic_file

    with atomic_file(path) as f:
        angles = np.asarray(angles, np.float32)
        np.savez(f, angles=angles, fps=np.float64(FPS), metadata=np.array(json.dumps(metadata)))
    return path


MAX_SIZE = 4096  # pixels per panel
MAX_MINUTES = 24 * 60.0  # a day of simulated audio for a default model


def _number(value, name: str, *, integer: bool = False):
    """``value`` if it is a real (whole) number, not a bool or a string; else SpeakError."""
    kinds = numbers.Integral if integer else numbers.Real
    if isinstance(value, bool) or not isinstance(value, kinds):
        kind = "a whole number" if integer else "a number"
        raise SpeakError(f"{name} must be {kind}, got {value!r}")
    return value


def _check_options(size, video_fps, smooth_hz, minutes) -> float | None:
    """Refuse bad values of the numeric options before any work; returns the smoothing
    cutoff (``None``: no smoothing)."""
    size = _number(size, "size (--size)", integer=True)
    if not 16 <= size <= MAX_SIZE or size % 2:
        raise SpeakError(f"size (--size) must be even pixels in 16..{MAX_SIZE}, got {size}")
    video_fps = _number(video_fps, "video_fps (--fps)")
    if not 0 < video_fps <= FPS:  # also refuses NaN
        raise SpeakError(
            f"video_fps (--fps) must be in (0, {FPS:g}] (the motion's rate), got {video_fps}"
        )
    if smooth_hz is not None:
        smooth_hz = _number(smooth_hz, "smooth_hz (--smooth-hz)")
        if not (smooth_hz == 0 or 0 < smooth_hz < FPS / 2):
            raise SpeakError(
                f"smooth_hz (--smooth-hz) must be 0 (none) or in (0, {FPS / 2:g}) Hz (below "
                f"Nyquist at {FPS:g} fps), got {smooth_hz}"
            )
    if minutes is not None:
        minutes = _number(minutes, "minutes (--minutes)")
        if not 0 < minutes <= MAX_MINUTES:
            raise SpeakError(f"minutes (--minutes) must be in (0, {MAX_MINUTES:g}], got {minutes}")
    return float(smooth_hz) if smooth_hz else None


def _names(values, name: str) -> list:
    """A list of paths or names; a lone string (whose letters would be iterated) refused."""
    if values is None:
        return []
    if isinstance(values, str | os.PathLike) or not isinstance(values, Sequence):
        raise SpeakError(f"{name} must be a list, got {values!r}")
    return list(values)


def speak(
    text: str,
    out_dir: str | Path,
    *,
    voice: str | None = None,
    models: Sequence[str | Path] = (),
    conditions: Sequence[str] | None = None,
    separate: bool = False,
    video: bool = True,
    bvh: bool = True,
    size: int = 480,
    video_fps: float = 30.0,
    smooth_hz: float | None = 4.0,
    minutes: float | None = None,
    progress: bool = True,
    log=print,
) -> SpeakResult:
    """Speak ``text`` with a TTS voice and write its head motion and video to ``out_dir``.

    Every argument, the model files and the output folder are checked before any work
    (TTS, training). The files are written to a hidden folder inside ``out_dir`` and moved
    into place at the end (:func:`hmjax.files.staged_folder`): a failure or interruption
    part-way leaves none of this run's files.

    Args:
        text: the sentence(s).
        out_dir: output folder (created).
        voice: ``female``, ``male`` or ``BACKEND:VOICE`` (:func:`hmjax.tts.voices.resolve_voice`);
            default the models' voice, else ``female``.
        models: model files (one panel each); empty: the cached default models of
            ``conditions`` (trained on first use; rebuilt if unreadable).
        conditions: default-model conditions (``C1``, ``C2``, ``C3-1``, ``C3-2``; default
            ``("C3-1",)``); with several, one labelled side-by-side video.
        separate: one video per condition instead of side by side.
        video, bvh: write the mp4 / the BVH files.
        size, video_fps: video panel size (even pixels, 16 to 4096) and frame rate (at
            most the motion's 120 fps).
        smooth_hz: zero-phase low-pass of the synthesized angles (MMSE jumps when the
            posterior switches state; 4 Hz keeps nods and turns), below 60 Hz; ``None`` or
            0: raw output.
        minutes: size of the simulated corpus of a default model (default
            :data:`hmjax.modelcache.DEFAULT_MINUTES`; at most a day).
        progress: progress bars while a default model trains.
        log: where progress messages go (``print``; ``None``: silent).

    Returns:
        :class:`SpeakResult` with the paths written.

    Raises:
        SpeakError: a bad option value, empty/word-less text, unknown voice, wrong model
            file, unwritable output folder, or a TTS failure.
        hmjax.render.RenderError: ffmpeg missing or failing.
    """
    import jax

    import hmjax
    from hmjax import modelcache
    from hmjax.files import staged_folder
    from hmjax.render import ffmpeg_exe, render_video, write_bvh
    from hmjax.tts import TTSError, synthesize
    from hmjax.tts.voices import resolve_voice

    log = log or (lambda *_: None)
    started = time.perf_counter()
    seconds: dict[str, float] = {}
    smooth_hz = _check_options(size, video_fps, smooth_hz, minutes)
    models, conditions = _names(models, "models"), _names(conditions, "conditions")
    if not isinstance(out_dir, str | os.PathLike):
        raise SpeakError(f"the output folder must be a path, got {out_dir!r}")
    if voice is not None and not isinstance(voice, str):
        raise SpeakError(f"voice must be a name, got {voice!r}")
    text = _check_text(text)
    if models and conditions:
        raise SpeakError("give --model files or --condition names, not both")
    conditions = conditions or ([] if models else ["C3-1"])
    if not models:
        unknown = [c for c in conditions if c not in modelcache.CONDITIONS]
        if unknown:
            raise SpeakError(f"unknown condition(s) {unknown}; choose from {modelcache.CONDITIONS}")
    loaded = [load_speak_model(m) for m in models]
    if loaded:
        voices = sorted({m.voice for m in loaded})
        if len(voices) > 1:
            raise SpeakError(f"the models are adapted to different voices: {voices}")
    try:
        default = loaded[0].voice if loaded else "female"
        chosen = resolve_voice(voice if voice is not None else default)
    except TTSError as err:
        raise SpeakError(str(err)) from None
    if loaded and loaded[0].voice != chosen.label:
        raise SpeakError(
            f"--model {loaded[0].path} is adapted to voice {loaded[0].voice}, not "
            f"{chosen.label}; pass --voice {loaded[0].voice} or a model of that voice"
        )
    labels = [m.condition for m in loaded] if loaded else list(dict.fromkeys(conditions))
    if len(set(labels)) != len(labels):
        raise SpeakError(f"two models have the same condition label: {labels}")
    if video:
        ffmpeg_exe()  # fail before the slow steps
    out_dir = _check_out(Path(out_dir))
    with staged_folder(out_dir) as stage:
        tick = time.perf_counter()
        try:
            waveform, sample_rate, _ = synthesize(text, chosen.name, chosen.backend)
        except TTSError as err:
            raise SpeakError(f"TTS ({chosen.label}): {err}") from None
        seconds["tts"] = time.perf_counter() - tick
        tick = time.perf_counter()
        if not loaded:
            options = {"minutes": minutes} if minutes is not None else {}
            for condition in labels:
                path = modelcache.default_model(
                    chosen, condition, progress=progress, log=log, **options
                )
                loaded.append(load_speak_model(path, what="cached model"))
        seconds["model"] = time.perf_counter() - tick
        import soundfile as sf

        from hmjax.features import read_wav

        wav = stage / "speech.wav"
        sf.write(wav, np.clip(waveform, -1, 1), sample_rate, subtype="PCM_16")
        waveform, sample_rate = read_wav(wav)  # the motion follows exactly what is heard
        tick = time.perf_counter()
        speech = {}
        for m in loaded:  # models of one voice share features unless their options differ
            if _feature_key(m) not in speech:
                speech[_feature_key(m)] = _features(waveform, sample_rate, m)
        seconds["features"] = time.perf_counter() - tick
        tick = time.perf_counter()
        angles = {}
        for m in loaded:
            method = (m.metadata.get("synthesis") or {}).get("method", "mmse")
            key = jax.random.key(0) if method == "sample" else None
            angles[m.condition] = hmjax.synthesize(
                m.params, [speech[_feature_key(m)]], method, key, smooth_hz=smooth_hz
            )[0]
        seconds["synthesis"] = time.perf_counter() - tick
        single = len(loaded) == 1
        stem = lambda c: "head" if single else f"head_{_safe(c)}"
        motion, bvh_files, videos = {}, {}, {}
        tick = time.perf_counter()
        for m in loaded:
            meta = {
                "text": text,
                "voice": chosen.label,
                "condition": m.condition,
                "model": str(m.path),
                "angles": ["pitch", "yaw", "roll"],
                "units": "degrees",
                "fps": FPS,
                "smooth_hz": smooth_hz,
                "corpus": m.metadata.get("corpus"),
            }
            motion[m.condition] = _save_motion(
                stage / f"{stem(m.condition)}.npz", angles[m.condition], meta
            )
            if bvh:
                bvh_files[m.condition] = write_bvh(
                    stage / f"{stem(m.condition)}.bvh", angles[m.condition], FPS
                )
        seconds["bvh"] = time.perf_counter() - tick
        tick = time.perf_counter()
        if video:
            if single or not separate:
                videos["side-by-side" if not single else labels[0]] = render_video(
                    stage / "video.mp4",
                    [angles[c] for c in labels],
                    FPS,
                    wav,
                    labels=None if single else labels,
                    size=size,
                    video_fps=video_fps,
                )
            else:
                for c in labels:
                    videos[c] = render_video(
                        stage / f"video_{_safe(c)}.mp4",
                        angles[c],
                        FPS,
                        wav,
                        size=size,
                        video_fps=video_fps,
                    )
        seconds["video"] = time.perf_counter() - tick
    seconds["total"] = time.perf_counter() - started
    final = lambda files: {k: out_dir / p.name for k, p in files.items()}
    return SpeakResult(
        out_dir / wav.name,
        final(motion),
        final(bvh_files),
        final(videos),
        chosen.label,
        {m.condition: m.path for m in loaded},
        seconds,
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax speak``."""
    from hmjax.modelcache import CONDITIONS, DEFAULT_MINUTES
    from hmjax.tts.voices import EXAMPLES

    parser.description = (
        "Speak TEXT with a TTS voice and write speech.wav, head motion (head.npz, head.bvh) "
        "and video.mp4. Without --model, uses a model adapted to that voice (C3-1), trained "
        "once on the SIMULATED corpus and cached in $HMJAX_CACHE_DIR, $XDG_CACHE_HOME/hmjax "
        "or ~/.cache/hmjax."
    )
    parser.add_argument("text", help="the sentence to speak")
    parser.add_argument(
        "--voice",
        default=None,
        help="female (espeak:en-us+f3, the default), male (espeak:en-us), or BACKEND:VOICE: "
        + ", ".join(EXAMPLES)
        + " (festival needs the Debian packages, marytts a running server)",
    )
    parser.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="PATH",
        help="model file (hmjax.save with speak metadata); repeat for side-by-side panels",
    )
    parser.add_argument(
        "--condition",
        action="append",
        default=None,
        choices=CONDITIONS,
        help="default model(s) to use without --model (C3-1); repeat for side by side",
    )
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--separate", action="store_true", help="one video per condition")
    parser.add_argument("--no-video", action="store_true", help="skip the mp4")
    parser.add_argument("--size", type=int, default=480, help="video panel size in pixels (480)")
    parser.add_argument("--fps", type=float, default=30.0, help="video frame rate (30)")
    parser.add_argument(
        "--smooth-hz",
        type=float,
        default=4.0,
        help="low-pass cutoff of the synthesized motion in Hz (4; 0: none)",
    )
    parser.add_argument(
        "--minutes",
        type=float,
        default=None,
        help=f"simulated corpus minutes of a default model ({DEFAULT_MINUTES:g})",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


class _Terminated(SystemExit):
    """SIGTERM, raised in the main thread so that every ``finally`` (the staging folder's
    removal, a temporary file's) runs before the process exits."""


@contextmanager
def _exit_on_sigterm() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set in the main thread
        return

    def handler(signum, frame):
        raise _Terminated(128 + signum)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run(args: argparse.Namespace) -> int:
    """Run ``hmjax speak``; 0 on success, 2 on bad input or a missing tool, 143 on SIGTERM
    (nothing of the run left in the output folder)."""
    from hmjax.render import RenderError

    try:
        with _exit_on_sigterm():
            result = speak(
                args.text,
                args.out,
                voice=args.voice,
                models=args.model,
                conditions=args.condition,
                separate=args.separate,
                video=not args.no_video,
                size=args.size,
                video_fps=args.fps,
                smooth_hz=args.smooth_hz,
                minutes=args.minutes,
                progress=not args.quiet,
            )
    except (SpeakError, RenderError) as err:
        print(f"hmjax speak: error: {err}", file=sys.stderr)
        return 2
    except _Terminated as stop:
        print("hmjax speak: terminated by SIGTERM", file=sys.stderr)
        return stop.code
    files = [result.wav, *result.motion.values(), *result.bvh.values(), *result.video.values()]
    print(f"hmjax speak: {result.voice}, {', '.join(result.models)}: wrote")
    for path in files:
        print(f"  {path}")
    timing = ", ".join(f"{k} {v:.1f} s" for k, v in result.seconds.items())
    print(f"  ({timing})")
    return 0
