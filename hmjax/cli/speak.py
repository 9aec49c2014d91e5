"""``hmjax speak "TEXT" --out DIR``: speech, head motion (npz + BVH) and a head video.

Options are parsed here; the work is :func:`hmjax.live.agent.speak`. SIGTERM is turned into an
exception in the main thread, so the staged output is removed before the process exits.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from hmjax.data.tts.voices import EXAMPLES
from hmjax.live.agent import CONDITIONS, DEFAULT_MINUTES, SpeakError, speak

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax speak``."""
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
    parser.add_argument(
        "--out", type=Path, default=None, help="output folder (required unless --stream)"
    )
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
    parser.add_argument(
        "--expressiveness",
        type=float,
        default=1.0,
        help="motion gain about the neutral pose: 0 still, 1 the training corpus' amplitude "
        "(calibrated), above 1 exaggerated (1)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    live = parser.add_argument_group(
        "streaming",
        "--stream prints the head frames as JSON lines while the speech plays: "
        '{"t0": seconds, "fps": 120, "angles": [[pitch, yaw, roll], ...]} (degrees); '
        "with --out it also writes speech.wav and head.npz",
    )
    live.add_argument("--stream", action="store_true", help="stream frames to stdout")
    live.add_argument(
        "--lag", type=float, default=0.2, help="latency bound in seconds (0.2; at least 0.094)"
    )
    live.add_argument("--chunk-ms", type=float, default=20.0, help="audio chunk in ms (20)")
    live.add_argument(
        "--no-pace", action="store_true", help="push chunks as fast as possible, not in real time"
    )


class _Terminated(SystemExit):
    """SIGTERM, raised in the main thread so that every ``finally`` (the staging folder's
    removal, a temporary file's) runs before the process exits."""


@contextmanager
def _exit_on_sigterm() -> Iterator[list[int]]:
    """Turn SIGTERM into :class:`_Terminated`; yields the list of signals received.

    Python ignores an exception raised where it cannot propagate (a garbage-collection
    callback, a ``__del__``), so a signal can arrive and the run still finish: the list
    tells the caller to undo it.
    """
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield received  # signal handlers can only be set in the main thread
        return

    def handler(signum, frame):
        received.append(signum)
        raise _Terminated(128 + signum)

    def unraisable(info):  # the swallowed _Terminated is in `received`: no traceback
        if not isinstance(info.exc_value, _Terminated):
            previous_hook(info)

    previous = signal.signal(signal.SIGTERM, handler)
    previous_hook, sys.unraisablehook = sys.unraisablehook, unraisable
    try:
        yield received
    finally:
        signal.signal(signal.SIGTERM, previous)
        sys.unraisablehook = previous_hook


def _remove(files: list[Path], out: Path) -> None:
    """Delete ``files`` and the folders under ``out`` that they leave empty."""
    out = out.resolve()
    for path in (Path(f).resolve() for f in files):
        path.unlink(missing_ok=True)
        parent = path.parent
        while parent != out and out in parent.parents and not any(parent.iterdir()):
            parent.rmdir()
            parent = parent.parent


def run(args: argparse.Namespace) -> int:
    """Run ``hmjax speak``; 0 on success, 2 on bad input or a missing tool, 143 on SIGTERM
    (nothing of the run left in the output folder)."""
    from hmjax.render import RenderError  # imports the renderer: not for --help

    if args.stream:
        return _run_stream(args)
    if args.out is None:
        print("hmjax speak: error: --out is required (unless --stream)", file=sys.stderr)
        return 2
    try:
        with _exit_on_sigterm() as received:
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
                expressiveness=args.expressiveness,
                progress=not args.quiet,
            )
    except (SpeakError, RenderError) as err:
        print(f"hmjax speak: error: {err}", file=sys.stderr)
        return 2
    except _Terminated as stop:
        print("hmjax speak: terminated by SIGTERM", file=sys.stderr)
        return stop.code
    files = [result.wav, *result.motion.values(), *result.bvh.values(), *result.video.values()]
    if received:  # the signal's exception was swallowed (see _exit_on_sigterm): undo the run
        _remove(files, Path(args.out))
        print("hmjax speak: terminated by SIGTERM", file=sys.stderr)
        return 128 + received[0]
    print(f"hmjax speak: {result.voice}, {', '.join(result.models)}: wrote")
    for path in files:
        print(f"  {path}")
    timing = ", ".join(f"{k} {v:.1f} s" for k, v in result.seconds.items())
    print(f"  ({timing})")
    return 0


def _run_stream(args: argparse.Namespace) -> int:
    """``hmjax speak --stream``: JSON lines of head frames on stdout as the speech plays."""
    import json

    import numpy as np

    from hmjax.data.tts import TTSError
    from hmjax.data.tts.voices import resolve_voice
    from hmjax.live.agent.motion import save_motion
    from hmjax.live.stream import HeadMotionStream, StreamError
    from hmjax.live.stream.speak import speak_stream

    if len(args.model) > 1 or args.condition or args.separate:
        print(
            "hmjax speak: error: --stream takes one --model (or the default model)", file=sys.stderr
        )
        return 2
    smooth = args.smooth_hz or None
    try:
        stream = HeadMotionStream(
            args.model[0] if args.model else "default",
            args.voice,
            args.lag,
            args.expressiveness,
            smooth_hz=smooth,
            progress=not args.quiet,
            log=lambda message: print(message, file=sys.stderr),
        )
        voice = resolve_voice(args.voice or stream.speak_model.voice)
        chunks = speak_stream(
            args.text, stream, voice, chunk_s=args.chunk_ms / 1000.0, pace=not args.no_pace
        )
        audio, angles = [], []
        for chunk in chunks:
            audio.append(chunk.samples)
            angles.append(chunk.angles)
            if len(chunk.angles):
                angles_out = np.round(chunk.angles.astype(np.float64), 4).tolist()
                line = {"t0": round(chunk.t0, 6), "fps": 120, "angles": angles_out}
                print(json.dumps(line, separators=(",", ":")), flush=True)
    except (SpeakError, StreamError, TTSError) as err:
        print(f"hmjax speak: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away (| head): not an error of ours
        sys.stderr.close()
        return 0
    if args.out is not None:
        import soundfile as sf

        args.out.mkdir(parents=True, exist_ok=True)
        sf.write(args.out / "speech.wav", np.concatenate(audio), chunk.sample_rate, "PCM_16")
        meta = {"text": args.text, "voice": voice.label, "lag_s": args.lag, "stream": True}
        save_motion(args.out / "head.npz", np.concatenate(angles), meta)
        print(
            f"hmjax speak: wrote {args.out / 'speech.wav'} and {args.out / 'head.npz'}",
            file=sys.stderr,
        )
    return 0
