"""A compute process of ``hmjax serve``: ``python -m hmjax.serve.worker``.

Praat (parselmouth) holds Python's GIL while it analyses, so threads of one process cannot
use more than one core; the server runs the analysis and the smoother in worker
processes, each with its own copy of the models, and keeps only the network in its event
loop. A worker answers one request at a time, in order, over its stdin and stdout.

Messages are frames of :mod:`hmjax.serve.wire` (a JSON header and a binary payload). The
first request is ``{"models": [files], "warm_lags": [...]}``; the
answer ``{"ready": true, "warm_s"}`` comes once the models are loaded and compiled. Then
each request ``{"id", "op", ...}`` gets ``{"id", ...}`` with the result, or ``{"id",
"error", "code"}`` for a client's mistake, or ``{"id", "internal"}``. Ops:

- ``open {sid, voice, lag_s, expressiveness}`` -> the stream's ``lag_s``, ``latency_s``,
  ``neutral``, ``expressiveness``, ``calibrated``;
- ``push {sid, rate}`` + int16 PCM -> float32 ``(n, 3)`` angles; ``flush {sid}`` (closes);
- ``set {sid, expressiveness}``; ``close {sid}``;
- ``tts {voice, text}`` -> ``{rate}`` + int16 PCM;
- ``speak {voice, text, expressiveness}`` -> ``{rate, samples}`` + int16 PCM then float32
  angles.

The worker's stdout is the protocol: whatever else prints goes to stderr. It exits at the
end of its stdin.
"""

from __future__ import annotations

import os
import sys
import traceback

import numpy as np

from hmjax.live.stream.speak import spoken_audio
from hmjax.serve.errors import CLIENT_ERRORS, INVALID
from hmjax.serve.models import ModelRegistry, speak_arrays
from hmjax.serve.wire import frame, read_frame


class _Ops:
    def __init__(self, registry):
        self.registry = registry
        self.streams = {}

    def open(self, sid, voice, lag_s, expressiveness):
        s = self.registry.open_stream(self.registry.resolve(voice), lag_s, expressiveness)
        self.streams[sid] = s
        info = {
            "lag_s": s.lag_s,
            "latency_s": s.latency_s,
            "neutral": np.asarray(s.neutral, float).tolist(),
            "expressiveness": s.expressiveness,
            "calibrated": bool(s.calibrated),
        }
        return info, b""

    def push(self, sid, rate, payload):
        angles = self.streams[sid].push(np.frombuffer(payload, "<i2"), rate)
        return {}, angles.astype("<f4").tobytes()

    def flush(self, sid):
        return {}, self.streams.pop(sid).flush().astype("<f4").tobytes()

    def set(self, sid, expressiveness):
        self.streams[sid].expressiveness = expressiveness
        return {}, b""

    def close(self, sid):
        self.streams.pop(sid, None)
        return {}, b""

    def tts(self, voice, text):
        pcm, rate = spoken_audio(text, self.registry.resolve(voice).voice)
        return {"rate": rate}, pcm.astype("<i2").tobytes()

    def speak(self, voice, text, expressiveness):
        pcm, rate, angles = speak_arrays(self.registry.resolve(voice), text, expressiveness)
        data = pcm.astype("<i2").tobytes() + angles.astype("<f4").tobytes()
        return {"rate": rate, "samples": len(pcm)}, data


def main() -> int:
    requests = sys.stdin.buffer
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # stray prints must not reach the protocol
    sys.stdout = sys.stderr
    first = read_frame(requests)
    if first is None:
        return 0
    try:
        registry = ModelRegistry((), first[0]["models"], progress=False, log=None)
        warm_s = registry.warm(first[0]["warm_lags"])
    except Exception as err:  # noqa: BLE001 - reported to the server, which stops
        answers.write(frame({"failed": f"{type(err).__name__}: {err}"}))
        answers.flush()
        return 1
    answers.write(frame({"ready": True, "warm_s": warm_s, "pid": os.getpid()}))
    answers.flush()
    ops = _Ops(registry)
    while (request := read_frame(requests)) is not None:
        header, payload = request
        rid, op = header.pop("id"), header.pop("op")
        try:
            if payload:
                header["payload"] = payload
            result, data = getattr(ops, op)(**header)
            answer = frame({"id": rid, **result}, data)
        except CLIENT_ERRORS as err:
            answer = frame({"id": rid, "error": str(err), "code": getattr(err, "code", INVALID)})
        except Exception as err:  # noqa: BLE001 - the server logs it and closes with 1011
            traceback.print_exc()
            answer = frame({"id": rid, "internal": f"{type(err).__name__}: {err}"})
        answers.write(answer)
        answers.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
