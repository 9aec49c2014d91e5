"""The ASGI application of ``hmjax serve`` (Starlette): routes, auth, limits, sessions.

Routes: ``GET /`` (the page), ``/static/...``, ``GET /healthz``, ``GET /openapi.json``,
``POST /v1/speak``, ``WS /v1/stream`` (the client's PCM in, head frames out) and
``WS /v1/speak-stream`` (text in, TTS audio and head frames out). The wire protocol and
the close codes are in :mod:`hmjax.serve.protocol`.

Compute (TTS, Praat, the smoother) runs in worker processes (:mod:`hmjax.serve.pool`),
so the event loop only moves messages; each stream's steps run one after another, in
order, in the worker that holds it.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import io
import itertools
import json
import math
import numbers
import secrets
import time
from http.cookies import SimpleCookie
from pathlib import Path
from urllib.parse import parse_qs

import numpy as np
import soundfile as sf
from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.middleware.cors import CORSMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket

from hmjax.agent.options import FPS, MAX_EXPRESSIVENESS, check_expressiveness
from hmjax.errors import BadInputError
from hmjax.features.prosody import check_rate
from hmjax.serve import protocol as p
from hmjax.serve.config import ServeConfig
from hmjax.serve.models import ModelRegistry, Served
from hmjax.serve.openapi import openapi_spec
from hmjax.serve.pool import Worker, WorkerPool, angles
from hmjax.serve.protocol import WorkerError

__all__ = ["make_app"]

STATIC = Path(__file__).with_name("static")


# --- auth and origin checks (plain ASGI middleware: every request and WebSocket)


def _token_of(scope) -> tuple[str | None, bool]:
    """The token a request carries (header, query, cookie) and whether it came in the query."""
    headers = dict(scope.get("headers") or [])
    auth = headers.get(b"authorization", b"").decode("latin-1")
    if auth[:7].lower() == "bearer ":
        return auth[7:].strip(), False
    query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
    if query.get("token"):
        return query["token"][-1], True
    cookie = SimpleCookie()
    try:
        cookie.load(headers.get(b"cookie", b"").decode("latin-1"))
    except Exception:
        return None, False
    return (cookie[p.COOKIE].value if p.COOKIE in cookie else None), False


def _origin_allowed(scope, cors: tuple[str, ...]) -> str | None:
    """``None`` if the request's Origin (if any) is this server or an allowed origin, else
    the origin. Non-browser clients send no Origin."""
    headers = dict(scope.get("headers") or [])
    origin = headers.get(b"origin", b"").decode("latin-1")
    if not origin or "*" in cors or origin in cors:
        return None
    host = headers.get(b"host", b"").decode("latin-1")
    return None if origin.split("://", 1)[-1] == host else origin


class _Guard:
    """Token (when the server has one) and Origin checks before any route runs."""

    def __init__(self, app, token: str | None, cors: tuple[str, ...]):
        self.app, self.token, self.cors = app, token, cors

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        problem, status, code = None, 401, p.UNAUTHORIZED
        given, in_query = _token_of(scope)
        if self.token is not None and not (
            given is not None and secrets.compare_digest(given.encode(), self.token.encode())
        ):
            problem = "unauthorized: " + (
                "wrong token"
                if given
                else "this server needs a token (Authorization: Bearer "
                "TOKEN, ?token=TOKEN or the page's cookie)"
            )
        elif (origin := _origin_allowed(scope, self.cors)) is not None:
            problem, status = f"forbidden: origin {origin} is not allowed (see --cors)", 403
        if problem is None:
            if (
                in_query
                and self.token is not None
                and scope["type"] == "http"
                and (scope["path"] == "/")
            ):
                send = _with_cookie(send, self.token)
            return await self.app(scope, receive, send)
        if scope["type"] == "http":
            headers = {"WWW-Authenticate": "Bearer"} if status == 401 else {}
            return await JSONResponse({"error": problem}, status, headers)(scope, receive, send)
        await receive()  # websocket.connect
        await send({"type": "websocket.accept"})
        await send({"type": "websocket.send", "text": json.dumps(p.error(code, problem))})
        await send({"type": "websocket.close", "code": code, "reason": p.reason(problem)})


def _with_cookie(send, token: str):
    """``send`` that adds the token cookie to the response (the page's own requests)."""
    cookie = f"{p.COOKIE}={token}; HttpOnly; SameSite=Strict; Path=/".encode()

    async def wrapped(message):
        if message["type"] == "http.response.start":
            message = {**message, "headers": [*message.get("headers", []), (b"set-cookie", cookie)]}
        await send(message)

    return wrapped


# --- request values


def _fields(message: dict, allowed: set[str], required: set[str] = frozenset()) -> dict:
    unknown = sorted(set(message) - allowed)
    if unknown:
        raise p.RequestError(f"unknown field(s) {unknown}; allowed: {sorted(allowed)}")
    missing = sorted(required - set(message))
    if missing:
        raise p.RequestError(f"missing field(s) {missing}")
    return message


def _number(message: dict, name: str, default: float, low: float, high: float) -> float:
    value = message.get(name, default)
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise p.RequestError(f"{name} must be a number, got {value!r}")
    if not low <= value <= high:
        raise p.RequestError(f"{name} must be in [{low:g}, {high:g}], got {value:g}")
    return float(value)


def _text(message: dict, limit: int) -> str:
    text = message.get("text")
    if not isinstance(text, str):
        raise p.RequestError(f"text must be a string, got {type(text).__name__}")
    if len(text) > limit:
        raise p.TooBig(f"text of {len(text)} characters is over the limit of {limit}")
    return text


def _wav_base64(pcm: np.ndarray, rate: int) -> str:
    buffer = io.BytesIO()
    sf.write(buffer, pcm, rate, format="WAV", subtype="PCM_16")
    return base64.b64encode(buffer.getvalue()).decode("ascii")


# --- the application


class RemoteStream:
    """A :class:`~hmjax.stream.HeadMotionStream` living in a worker process: the calls and
    the counts the messages need."""

    def __init__(self, worker: Worker, sid: int, info: dict, sample_rate: int | None):
        self.worker, self.sid, self.info = worker, sid, info
        self.sample_rate = sample_rate
        self.frames_out = self.samples_in = 0
        self.open = True

    async def push(self, pcm: np.ndarray, last: bool = False) -> np.ndarray:
        _, data = await self.worker.call("push", pcm.tobytes(), sid=self.sid, rate=self.sample_rate)
        out = angles(data)
        self.samples_in += len(pcm)
        self.frames_out += len(out)
        return np.concatenate([out, await self.flush()]) if last else out

    async def flush(self) -> np.ndarray:
        self.open = False
        out = angles((await self.worker.call("flush", sid=self.sid))[1])
        self.frames_out += len(out)
        return out

    async def set_expressiveness(self, value: float) -> None:
        await self.worker.call("set", sid=self.sid, expressiveness=value)

    async def close(self) -> None:
        self.worker.streams -= 1
        if self.open and self.worker.alive:
            self.open = False
            with contextlib.suppress(p.RequestError, WorkerError):
                await self.worker.call("close", sid=self.sid)


class Service:
    """The routes' shared state: models, limits, the worker processes, counters."""

    def __init__(self, registry: ModelRegistry, config: ServeConfig):
        self.registry, self.limits = registry, config.limits
        self.pool = WorkerPool(registry.model_files(), config.warm_lags, config.workers)
        self.streams = 0
        self.speaking = 0
        self._sids = itertools.count()
        self.startup_error: BaseException | None = None
        self.on_ready = None  # called once the workers are warm, before requests come in

    @contextlib.asynccontextmanager
    async def lifespan(self, app):
        try:
            await self.pool.start()
        except BaseException as err:
            self.startup_error = err
            raise
        if self.on_ready is not None:
            self.on_ready()
        try:
            yield
        finally:
            await self.pool.stop()

    def _options(self, start: dict) -> tuple[float, float]:
        """A stream request's ``lag_s`` and ``expressiveness``, checked."""
        return _number(start, "lag_s", 0.2, 0.0, self.limits.max_lag_s), _expressiveness(start)

    async def _open(self, served: Served, options, rate: int | None) -> RemoteStream:
        lag, e = options
        worker = self.pool.pick()
        sid = next(self._sids)
        worker.streams += 1
        try:
            info, _ = await worker.call(
                "open", sid=sid, voice=served.voice.label, lag_s=lag, expressiveness=e
            )
        except BaseException:
            worker.streams -= 1
            raise
        return RemoteStream(worker, sid, info, rate)

    # --- HTTP

    async def index(self, request: Request) -> Response:
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    async def healthz(self, request: Request) -> Response:
        return JSONResponse(
            {
                "status": "ok",
                "models": self.registry.describe(),
                "default_voice": self.registry.default_voice,
                "streams": self.streams,
                "workers": self.pool.describe(),
                "limits": self.limits.as_dict(),
            }
        )

    async def openapi(self, request: Request) -> Response:
        return JSONResponse(openapi_spec(self.limits, self.registry.voices()))

    async def _json_body(self, request: Request) -> dict:
        limit = self.limits.max_body_bytes
        declared = request.headers.get("content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > limit):
            raise p.TooBig(f"request body over {limit} bytes")
        body = bytearray()
        async for piece in request.stream():
            body += piece
            if len(body) > limit:
                raise p.TooBig(f"request body over {limit} bytes")
        if not request.headers.get("content-type", "").startswith("application/json"):
            raise p.RequestError("send the request as Content-Type: application/json", True)
        try:
            message = json.loads(body)
        except ValueError as err:
            raise p.RequestError(f"the body is not JSON ({err})", True) from None
        if not isinstance(message, dict):
            raise p.RequestError("the body must be a JSON object", True)
        return message

    async def speak(self, request: Request) -> Response:
        if self.speaking >= self.limits.max_speak_requests:
            return JSONResponse(
                {"error": f"busy: {self.speaking} speak requests in progress; retry shortly"},
                503,
                {"Retry-After": "1"},
            )
        self.speaking += 1
        try:
            message = _fields(await self._json_body(request), p.SPEAK_FIELDS, {"text"})
            text = _text(message, self.limits.max_text_chars)
            served = self.registry.resolve(message.get("voice"))
            e = check_expressiveness(message.get("expressiveness", 1.0))
            header, data = await self.pool.pick().call(
                "speak", voice=served.voice.label, text=text, expressiveness=e
            )
        except p.TooBig as err:
            return JSONResponse({"error": str(err)}, 413)
        except p.CLIENT_ERRORS as err:
            if getattr(err, "code", None) == p.TRY_AGAIN:
                return JSONResponse({"error": str(err)}, 503, {"Retry-After": "1"})
            status = 400 if isinstance(err, p.RequestError) and err.malformed else 422
            return JSONResponse({"error": str(err)}, status)
        finally:
            self.speaking -= 1
        rate, n = header["rate"], header["samples"]
        pcm = np.frombuffer(data[: 2 * n], "<i2")
        motion = angles(data[2 * n :])
        return JSONResponse(
            {
                "sample_rate": rate,
                "audio_wav_base64": _wav_base64(pcm, rate),
                "fps": FPS,
                "angles": np.round(motion, 4).tolist(),
                "voice": served.voice.label,
                "duration_s": n / rate,
                "frames": len(motion),
                "expressiveness": e,
            }
        )

    # --- WebSockets

    async def stream(self, ws: WebSocket) -> None:
        """``WS /v1/stream``: see :mod:`hmjax.serve.protocol`."""
        await p.run(ws, self, self._stream)

    async def speak_stream(self, ws: WebSocket) -> None:
        """``WS /v1/speak-stream``: see :mod:`hmjax.serve.protocol`."""
        await p.run(ws, self, self._speak_stream)

    async def _stream(self, s: p.Session) -> None:
        start = _fields(await s.first_json(), p.STREAM_FIELDS, {"sample_rate"})
        served = self.registry.resolve(start.get("voice"))
        rate = _sample_rate(start["sample_rate"])
        stream = await self._open(served, self._options(start), rate)
        try:
            await s.send(p.ready(served, stream.info, sample_rate=rate))
            inbox: asyncio.Queue = asyncio.Queue(INBOX)
            reader = asyncio.create_task(_read_into(s, inbox))
            try:
                await self._stream_inbox(s, stream, inbox)
            finally:
                reader.cancel()
        finally:
            await stream.close()

    async def _stream_inbox(self, s: p.Session, stream: RemoteStream, inbox) -> None:
        """Work through the client's messages in order. PCM that queued up while the last
        push ran goes out in one push (the frames do not depend on the chunking), so a
        server that falls behind catches up instead of queueing for ever."""
        held = None  # a message taken while gathering PCM, to handle next
        while True:
            item, arrived = held or await inbox.get()
            held = None
            if isinstance(item, BaseException):
                raise item
            if "bytes" in item:
                pieces, times = [s.pcm(item["bytes"])], [arrived]
                while not inbox.empty():
                    more, when = inbox.get_nowait()
                    if not isinstance(more, dict) or "bytes" not in more:
                        held = more, when
                        break
                    pieces.append(s.pcm(more["bytes"]))
                    times.append(when)
                pcm = np.concatenate(pieces)
                if len(pcm):
                    t0 = stream.frames_out / FPS
                    await s.frames(t0, await stream.push(pcm), times)
                continue
            control = s.control(item["text"])
            if "expressiveness" in control:
                await stream.set_expressiveness(_expressiveness(control))
            if control.get("end") is True:
                t0 = stream.frames_out / FPS
                await s.frames(t0, await stream.flush())
                await s.end(stream)
                return

    async def _speak_stream(self, s: p.Session) -> None:
        start = _fields(await s.first_json(), p.SPEAK_STREAM_FIELDS, {"text"})
        text = _text(start, self.limits.max_text_chars)
        served = self.registry.resolve(start.get("voice"))
        chunk_s = _number(start, "chunk_ms", 100.0, 10.0, 1000.0) / 1000.0
        pace = start.get("pace", False)
        if not isinstance(pace, bool):
            raise p.RequestError(f"pace must be true or false, got {pace!r}")
        options = self._options(start)
        header, data = await self.pool.pick().call("tts", voice=served.voice.label, text=text)
        pcm, rate = np.frombuffer(data, "<i2"), header["rate"]
        stream = await self._open(served, options, rate)
        try:
            extra = {"sample_rate": rate, "samples": len(pcm), "text": text}
            await s.send(p.ready(served, stream.info, **extra))
            controls = asyncio.create_task(self._controls(s, stream))
            try:
                await self._speak_chunks(s, stream, pcm, rate, chunk_s, pace)
            finally:
                controls.cancel()
            await s.end(stream)
        finally:
            await stream.close()

    async def _speak_chunks(self, s, stream, pcm, rate: int, chunk_s: float, pace: bool):
        loop = asyncio.get_running_loop()
        step = max(1, round(chunk_s * rate))
        started = loop.time()
        for begin in range(0, len(pcm), step):
            piece = pcm[begin : begin + step]
            if pace:
                await asyncio.sleep(max(0.0, (begin + len(piece)) / rate - (loop.time() - started)))
            s.check_alive()
            await s.send_bytes(piece.tobytes())
            t0 = stream.frames_out / FPS
            await s.frames(t0, await stream.push(piece, last=begin + step >= len(pcm)))

    async def _controls(self, s, stream) -> None:
        """Control messages during a speak-stream; a disconnect ends the stream."""
        try:
            while True:
                message = await s.receive(idle=False)
                if "bytes" in message:
                    raise p.Unsupported("this stream takes no audio: send JSON controls only")
                control = s.control(message["text"])
                if "expressiveness" in control:
                    await stream.set_expressiveness(_expressiveness(control))
        except asyncio.CancelledError:
            raise
        except BaseException as err:  # noqa: BLE001 - handed to the sending task
            s.failed = err


#: Client messages a stream holds while its last push runs (then the socket waits).
INBOX = 256


async def _read_into(s: p.Session, inbox: asyncio.Queue) -> None:
    """The client's messages, each with its arrival time, into ``inbox``; an error (bad
    message, idle, gone) goes in as the last item, to be raised in order."""
    try:
        while True:
            message = await s.receive()
            await inbox.put((message, time.perf_counter()))
    except asyncio.CancelledError:
        raise
    except BaseException as err:  # noqa: BLE001 - raised by the consumer
        await inbox.put((err, time.perf_counter()))


def _expressiveness(message: dict) -> float:
    return _number(message, "expressiveness", 1.0, 0.0, MAX_EXPRESSIVENESS)


def _sample_rate(value) -> int:
    """A declared sample rate: a whole number of Hz that F0 analysis can use, at most
    :data:`~hmjax.serve.protocol.MAX_SAMPLE_RATE`."""
    try:
        rate = check_rate(value)
    except BadInputError as err:
        raise p.RequestError(err.reason) from None
    if rate > p.MAX_SAMPLE_RATE:
        raise p.RequestError(
            f"sample rate {rate} Hz is over the {p.MAX_SAMPLE_RATE} Hz this server takes"
        )
    return rate


def make_app(registry: ModelRegistry, config: ServeConfig) -> Starlette:
    """The Starlette app serving ``registry`` under ``config``'s token, origins and limits."""
    service = Service(registry, config)
    routes = [
        Route("/", service.index),
        Route("/healthz", service.healthz),
        Route("/openapi.json", service.openapi),
        Route("/v1/speak", service.speak, methods=["POST"]),
        WebSocketRoute("/v1/stream", service.stream),
        WebSocketRoute("/v1/speak-stream", service.speak_stream),
        Mount("/static", StaticFiles(directory=STATIC), name="static"),
    ]
    middleware = [Middleware(_Guard, token=config.token, cors=tuple(config.cors))]
    if config.cors:
        middleware.insert(
            0,
            Middleware(
                CORSMiddleware,
                allow_origins=list(config.cors),
                allow_methods=["GET", "POST"],
                allow_headers=["Authorization", "Content-Type"],
            ),
        )
    app = Starlette(routes=routes, middleware=middleware, lifespan=service.lifespan)
    app.state.service = service
    return app
