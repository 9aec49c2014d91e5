"""``hmjax.speak`` (:func:`speak`): text -> TTS speech, head motion (npz + BVH), head video.

::

    paths = hmjax.speak("Any text you like.", "out/", voice="female")

Pipeline, one step each below: check every option and model file; speak the text with
the TTS voice (:mod:`hmjax.data.tts`); load (or train once and cache) the default models
(:mod:`hmjax.live.agent.defaults`); write ``speech.wav`` and read it back, so the motion follows
exactly what is heard; the model's speech features
(:func:`hmjax.live.agent.motion.speech_features`);
the head motion (:func:`hmjax.synthesize`, MMSE, low-passed at 4 Hz, scaled by the
expressiveness: :mod:`hmjax.live.agent.calibration`); the ``.npz`` and BVH
files (:func:`hmjax.render.write_bvh`); the video with the speech
(:func:`hmjax.render.render_video`).

Output folder (one condition): ``speech.wav``, ``head.npz`` (``angles`` (T, 3) float32
degrees (pitch, yaw, roll), ``fps``, ``metadata`` JSON), ``head.bvh``, ``video.mp4``.
With several conditions: ``head_<condition>.npz`` / ``.bvh`` each and one side-by-side
``video.mp4`` (labelled), or ``video_<condition>.mp4`` each with ``separate=True``.
The files are written to a hidden folder inside the output folder and moved into place
at the end: a failure or interruption part-way leaves none of them (nor scratch files).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hmjax._util.files import staged_folder
from hmjax.data.formats.names import safe_name
from hmjax.data.tts import TTSError, synthesize
from hmjax.data.tts.voices import Voice, resolve_voice
from hmjax.live.agent.cache import CONDITIONS
from hmjax.live.agent.defaults import default_model
from hmjax.live.agent.model import SpeakModel, load_speak_model
from hmjax.live.agent.motion import (
    expressive,
    feature_key,
    head_motion,
    save_motion,
    speech_features,
)
from hmjax.live.agent.options import (
    FPS,
    SpeakError,
    check_expressiveness,
    check_names,
    check_options,
    check_out,
    check_text,
)

__all__ = ["SpeakResult", "speak"]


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


@contextmanager
def _timed(seconds: dict[str, float], step: str) -> Iterator[None]:
    tick = time.perf_counter()
    yield
    seconds[step] = time.perf_counter() - tick


def _given_models(models: list, conditions: list) -> tuple[list[SpeakModel], list[str]]:
    """The ``--model`` files, read and checked, and the default-model conditions."""
    if models and conditions:
        raise SpeakError("give --model files or --condition names, not both")
    conditions = conditions or ([] if models else ["C3-1"])
    if not models:
        unknown = [c for c in conditions if c not in CONDITIONS]
        if unknown:
            raise SpeakError(f"unknown condition(s) {unknown}; choose from {CONDITIONS}")
    loaded = [load_speak_model(m) for m in models]
    if loaded:
        voices = sorted({m.voice for m in loaded})
        if len(voices) > 1:
            raise SpeakError(f"the models are adapted to different voices: {voices}")
    return loaded, conditions


def _chosen_voice(voice: str | None, loaded: list[SpeakModel]) -> Voice:
    """``voice``, else the models' voice, else ``female``; it must be the models' voice."""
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
    return chosen


def _spoken(text: str, voice: Voice) -> tuple[np.ndarray, int]:
    try:
        waveform, sample_rate, _ = synthesize(text, voice.name, voice.backend)
    except TTSError as err:
        raise SpeakError(f"TTS ({voice.label}): {err}") from None
    return waveform, sample_rate


def _default_models(voice: Voice, labels, minutes, progress, log) -> list[SpeakModel]:
    options = {"minutes": minutes} if minutes is not None else {}
    paths = [default_model(voice, c, progress=progress, log=log, **options) for c in labels]
    return [load_speak_model(p, what="cached model") for p in paths]


def _write_speech(path: Path, waveform, sample_rate: int) -> tuple[np.ndarray, int]:
    """Write the speech as 16-bit PCM; returns it as read back (what is heard)."""
    import soundfile as sf

    from hmjax.data.features import read_wav

    sf.write(path, np.clip(waveform, -1, 1), sample_rate, subtype="PCM_16")
    return read_wav(path)


def _features(waveform, sample_rate: int, models: list[SpeakModel]) -> dict[str, np.ndarray]:
    """Feature key -> speech; models of one voice share features unless their options differ."""
    speech: dict[str, np.ndarray] = {}
    for m in models:
        if feature_key(m) not in speech:
            speech[feature_key(m)] = speech_features(waveform, sample_rate, m)
    return speech


def _motion_files(
    stage: Path, models, angles, *, text, voice: Voice, smooth_hz, expressiveness, bvh: bool
):
    """``.npz`` (and ``.bvh``) of each condition's angles: ``(motion, bvh_files)``."""
    from hmjax.render import write_bvh

    single = len(models) == 1
    motion, bvh_files = {}, {}
    for m in models:
        stem = "head" if single else f"head_{safe_name(m.condition)}"
        meta = {
            "text": text,
            "voice": voice.label,
            "condition": m.condition,
            "model": str(m.path),
            "angles": ["pitch", "yaw", "roll"],
            "units": "degrees",
            "fps": FPS,
            "smooth_hz": smooth_hz,
            "expressiveness": expressiveness,
            "corpus": m.metadata.get("corpus"),
        }
        motion[m.condition] = save_motion(stage / f"{stem}.npz", angles[m.condition], meta)
        if bvh:
            bvh_files[m.condition] = write_bvh(stage / f"{stem}.bvh", angles[m.condition], FPS)
    return motion, bvh_files


def _videos(stage, angles, labels, wav, *, separate: bool, size: int, video_fps: float):
    """One video (one panel, or side by side) or one per condition with ``separate``."""
    from hmjax.render import render_video

    if len(labels) == 1 or not separate:
        single = len(labels) == 1
        path = render_video(
            stage / "video.mp4",
            [angles[c] for c in labels],
            FPS,
            wav,
            labels=None if single else labels,
            size=size,
            video_fps=video_fps,
        )
        return {labels[0] if single else "side-by-side": path}
    return {
        c: render_video(
            stage / f"video_{safe_name(c)}.mp4", angles[c], FPS, wav, size=size, video_fps=video_fps
        )
        for c in labels
    }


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
    expressiveness: float = 1.0,
    progress: bool = True,
    log=print,
) -> SpeakResult:
    """Speak ``text`` with a TTS voice and write its head motion and video to ``out_dir``.

    Every argument, the model files and the output folder are checked before any work
    (TTS, training). The files are written to a hidden folder inside ``out_dir`` and moved
    into place at the end (:func:`hmjax._util.files.staged_folder`): a failure or interruption
    part-way leaves none of this run's files.

    Args:
        text: the sentence(s).
        out_dir: output folder (created).
        voice: ``female``, ``male`` or ``BACKEND:VOICE``
        (:func:`hmjax.data.tts.voices.resolve_voice`);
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
            :data:`hmjax.live.agent.cache.DEFAULT_MINUTES`; at most a day).
        expressiveness: gain on the motion's deviation from the model's neutral pose, in
            ``[0, 10]``: 0 a still head, 1 the amplitude of the training corpus' head
            motion (:mod:`hmjax.live.agent.calibration`; MMSE alone shrinks it; a model whose
            corpus is not at hand keeps its raw amplitude), above 1 exaggerated.
        progress: progress bars while a default model trains.
        log: where progress messages go (``print``; ``None``: silent).

    Returns:
        :class:`SpeakResult` with the paths written.

    Raises:
        SpeakError: a bad option value, empty/word-less text, unknown voice, wrong model
            file, unwritable output folder, or a TTS failure.
        hmjax.render.RenderError: ffmpeg missing or failing.
    """
    from hmjax.render import ffmpeg_exe

    log = log or (lambda *_: None)
    started = time.perf_counter()
    seconds: dict[str, float] = {}
    # 1. every check before any work
    smooth_hz = check_options(size, video_fps, smooth_hz, minutes)
    expressiveness = check_expressiveness(expressiveness)
    models, conditions = check_names(models, "models"), check_names(conditions, "conditions")
    if not isinstance(out_dir, str | os.PathLike):
        raise SpeakError(f"the output folder must be a path, got {out_dir!r}")
    if voice is not None and not isinstance(voice, str):
        raise SpeakError(f"voice must be a name, got {voice!r}")
    text = check_text(text)
    loaded, conditions = _given_models(models, conditions)
    chosen = _chosen_voice(voice, loaded)
    labels = [m.condition for m in loaded] if loaded else list(dict.fromkeys(conditions))
    if len(set(labels)) != len(labels):
        raise SpeakError(f"two models have the same condition label: {labels}")
    if video:
        ffmpeg_exe()  # fail before the slow steps
    out_dir = check_out(Path(out_dir))
    with staged_folder(out_dir) as stage:
        # 2. speech, models, features, motion, files
        with _timed(seconds, "tts"):
            waveform, sample_rate = _spoken(text, chosen)
        with _timed(seconds, "model"):
            if not loaded:
                loaded = _default_models(chosen, labels, minutes, progress, log)
        wav = stage / "speech.wav"
        waveform, sample_rate = _write_speech(wav, waveform, sample_rate)
        with _timed(seconds, "features"):
            speech = _features(waveform, sample_rate, loaded)
        with _timed(seconds, "synthesis"):
            angles = {
                m.condition: expressive(
                    m, head_motion(m, speech[feature_key(m)], smooth_hz), smooth_hz, expressiveness
                )
                for m in loaded
            }
        with _timed(seconds, "bvh"):
            motion, bvh_files = _motion_files(
                stage,
                loaded,
                angles,
                text=text,
                voice=chosen,
                smooth_hz=smooth_hz,
                expressiveness=expressiveness,
                bvh=bvh,
            )
        with _timed(seconds, "video"):
            videos = {}
            if video:
                videos = _videos(
                    stage, angles, labels, wav, separate=separate, size=size, video_fps=video_fps
                )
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
