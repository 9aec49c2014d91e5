"""The WebSocket protocol of ``hmjax serve``: messages, close codes, one session's life.

``WS /v1/stream`` (the client's audio in):

1. client: ``{"sample_rate": 16000, "voice": "female", "lag_s": 0.2, "expressiveness": 1.0}``
   (only ``sample_rate`` is required);
2. server: ``{"ready": true, "voice", "sample_rate", "fps": 120, "lag_s", "latency_s",
   "neutral", "expressiveness", "calibrated"}``;
3. client: binary messages of little-endian int16 mono PCM, any length; server: a frames
   message ``{"t0", "fps": 120, "angles": [[pitch, yaw, roll], ...]}`` (degrees, rounded to
   1e-4) for each that completes frames; frame ``j`` is at ``t0 + j / fps`` s of the audio,
   and messages follow each other without gaps. The client may also send
   ``{"expressiveness": x}``, applied to the frames that follow;
4. client: ``{"end": true}``; server: the last frames, ``{"end": true, "frames", "samples",
   "duration_s", "compute_ms"}`` and close 1000. ``compute_ms`` (``count``, ``p50``,
   ``p99``, ``max``): from each PCM message's arrival to the departure of the frames it
   let out, waiting included.

``WS /v1/speak-stream`` (text in): the client sends ``{"text", "voice", "expressiveness",
"lag_s", "chunk_ms": 100, "pace": false}`` (only ``text`` is required); the server answers
``ready`` (with ``samples``, ``duration_s`` and ``text``), then for each ``chunk_ms`` of the
TTS audio a binary message of its int16 PCM followed by the frames it completes, then
``end`` and close 1000. ``pace: true`` sends the audio at real-time pace.

Errors: the server sends ``{"error": message, "code": code}``, then closes with ``code``
and the message (cut to the protocol's 123 bytes) as the reason:

=====  =====================================================================
1000   done (after ``end``)
1003   a message of the wrong kind: binary where JSON is expected, or text that is
       not a control message where PCM is expected
1007   a bad value: malformed JSON or JSON past the decoder's limits
       (:mod:`hmjax.serve.client_json`), an unknown field, a sample rate, lag, voice,
       expressiveness or text that cannot be used, PCM of an odd number of bytes
1008   a Host this server does not answer to, a missing or wrong token, an origin not
       allowed (:mod:`hmjax.serve.guard`)
1009   a message over ``max_message_bytes`` or a text over ``max_text_chars``
1011   an internal error (logged by the server)
1013   ``max_streams`` streams are open, or no compute worker is running: try again later
4408   no message for ``idle_s`` seconds
=====  =====================================================================
"""

from __future__ import annotations

import asyncio
import json
import logging
import time
import traceback

import numpy as np
from starlette.websockets import WebSocketDisconnect, WebSocketState

from hmjax.live.agent.options import FPS
from hmjax.serve.client_json import loads, peer
from hmjax.serve.errors import (
    CLIENT_ERRORS,
    INTERNAL,
    INVALID,
    NORMAL,
    TRY_AGAIN,
    Idle,
    RequestError,
    TooBig,
    Unsupported,
    WorkerError,
    reason,
)

log = logging.getLogger("hmjax.serve")

#: Highest sample rate a stream takes (its analysis windows grow with the rate).
MAX_SAMPLE_RATE = 192_000

SPEAK_FIELDS = {"text", "voice", "expressiveness"}
STREAM_FIELDS = {"sample_rate", "voice", "lag_s", "expressiveness"}
SPEAK_STREAM_FIELDS = {"text", "voice", "lag_s", "expressiveness", "chunk_ms", "pace"}
CONTROL_FIELDS = {"end", "expressiveness"}


class _Gone(Exception):
    """The client went away."""


def frames_message(t0: float, angles: np.ndarray) -> dict:
    """A frames message: ``{"t0", "fps", "angles"}``, angles rounded to 1e-4 degrees."""
    return {"t0": round(float(t0), 6), "fps": FPS, "angles": np.round(angles, 4).tolist()}


def error(code: int, message: str) -> dict:
    return {"error": message, "code": code}


def ready(served, info: dict, **extra) -> dict:
    """The ``ready`` message of a stream (``info``: what the worker said of it)."""
    message = {
        "ready": True,
        "voice": served.voice.label,
        "fps": FPS,
        "lag_s": info["lag_s"],
        "latency_s": round(info["latency_s"], 6),
        "neutral": np.round(info["neutral"], 4).tolist(),
        "expressiveness": info["expressiveness"],
        "calibrated": info["calibrated"],
    }
    message.update(extra)
    if "samples" in message:
        message["duration_s"] = message["samples"] / message["sample_rate"]
    return message


class Session:
    """One WebSocket's life: its stream slot, reads with the limits, writes, closing.

    Use :func:`run`; handlers raise the errors above and :func:`run` closes with their code.
    """

    def __init__(self, ws, service):
        self.ws, self.service, self.limits = ws, service, service.limits
        self.failed: BaseException | None = None
        self.compute_ms: list[float] = []
        self.source = f"WS {ws.url.path} from {peer(ws.client)}"

    async def receive(self, idle: bool = True) -> dict:
        """The next message as ``{"bytes": ...}`` or ``{"text": ...}``."""
        try:
            if idle:
                message = await asyncio.wait_for(self.ws.receive(), self.limits.idle_s)
            else:
                message = await self.ws.receive()
        except TimeoutError:
            raise Idle(f"idle: no message for {self.limits.idle_s:g} s") from None
        except (WebSocketDisconnect, RuntimeError):
            raise _Gone from None
        if message["type"] == "websocket.disconnect":
            raise _Gone
        data = message.get("bytes")
        if data is None:
            text = message.get("text") or ""
            size = len(text.encode())
        else:
            size = len(data)
        if size > self.limits.max_message_bytes:
            limit = self.limits.max_message_bytes
            raise TooBig(f"a message of {size} bytes is over the limit of {limit} bytes")
        return {"bytes": data} if data is not None else {"text": text}

    async def first_json(self) -> dict:
        message = await self.receive()
        if "bytes" in message:
            raise Unsupported("the first message must be a JSON text message (the request)")
        value = loads(message["text"], "the request", self.source)
        if not isinstance(value, dict):
            raise RequestError("the first message must be a JSON object", malformed=True)
        return value

    def control(self, text: str) -> dict:
        """A control message (``{"end": true}``, ``{"expressiveness": x}``): 1003 for text
        that is not a JSON object, 1007 for an object that is not JSON we take."""
        value = loads(text, "a control message", self.source) if text.lstrip()[:1] == "{" else None
        if not isinstance(value, dict) or not set(value) & CONTROL_FIELDS:
            raise Unsupported(
                'expected binary int16 PCM or a JSON control ({"end": true} or '
                '{"expressiveness": x}), got a text message'
            )
        unknown = sorted(set(value) - CONTROL_FIELDS)
        if unknown:
            raise RequestError(f"unknown control field(s) {unknown}")
        if "end" in value and value["end"] is not True:
            raise RequestError(f'"end" must be true, got {value["end"]!r}')
        return value

    @staticmethod
    def pcm(data: bytes) -> np.ndarray:
        if len(data) % 2:
            raise RequestError(
                f"a PCM message of {len(data)} bytes is not a whole number of int16 samples"
            )
        return np.frombuffer(data, "<i2")

    def check_alive(self) -> None:
        if self.failed is not None:
            raise self.failed

    async def send(self, message: dict) -> None:
        try:
            await self.ws.send_text(json.dumps(message))
        except (WebSocketDisconnect, RuntimeError, OSError):
            raise _Gone from None

    async def send_bytes(self, data: bytes) -> None:
        try:
            await self.ws.send_bytes(data)
        except (WebSocketDisconnect, RuntimeError, OSError):
            raise _Gone from None

    async def frames(self, t0: float, angles: np.ndarray, arrived=()) -> None:
        """Send a frames message (if any frames); ``arrived``: when the PCM messages they
        answer came in, for ``compute_ms``."""
        if len(angles):
            await self.send(frames_message(t0, angles))
        now = time.perf_counter()
        self.compute_ms.extend(1e3 * (now - t) for t in arrived)

    async def end(self, stream) -> None:
        ms = np.asarray(self.compute_ms or [np.nan])
        message = {
            "end": True,
            "frames": stream.frames_out,
            "samples": stream.samples_in,
            "duration_s": stream.samples_in / stream.sample_rate if stream.sample_rate else 0.0,
            "compute_ms": {
                "count": len(self.compute_ms),
                "p50": _ms(np.percentile(ms, 50)),
                "p99": _ms(np.percentile(ms, 99)),
                "max": _ms(ms.max()),
            },
        }
        await self.send(message)
        await self.close(NORMAL)

    async def close(self, code: int, message: str = "") -> None:
        if self.ws.client_state != WebSocketState.CONNECTED:
            return
        try:
            if message:
                await self.ws.send_text(json.dumps(error(code, message)))
            await self.ws.close(code, reason(message))
        except (WebSocketDisconnect, RuntimeError, OSError):
            pass


def _ms(value: float) -> float | None:
    return None if not np.isfinite(value) else round(float(value), 3)


async def run(ws, service, handler) -> None:
    """Accept ``ws``, take a stream slot, run ``handler(session)`` and close with the code
    of what happened: 1000 after a clean end, an error's code otherwise."""
    await ws.accept()
    limit = service.limits.max_streams
    session = Session(ws, service)
    if service.streams >= limit:
        await session.close(TRY_AGAIN, f"busy: {limit} streams are open; try again later")
        return
    service.streams += 1
    try:
        await handler(session)
    except _Gone:
        pass
    except CLIENT_ERRORS as err:
        await session.close(getattr(err, "code", INVALID), str(err))
    except WorkerError as err:
        log.error("worker error in %s: %s", ws.url.path, err)
        await session.close(INTERNAL, f"internal error: {err}")
    except Exception as err:
        log.error("internal error in %s: %s", ws.url.path, "".join(traceback.format_exception(err)))
        await session.close(INTERNAL, f"internal error: {type(err).__name__}")
    finally:
        service.streams -= 1
