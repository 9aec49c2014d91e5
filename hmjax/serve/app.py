"""The ASGI application of ``hmjax serve`` (Starlette): routes, auth, limits, sessions.

Routes: ``GET /`` (the page), ``/static/...``, ``GET /healthz``, ``GET /openapi.json``,
``POST /v1/speak``, ``WS /v1/stream`` (the client's PCM in, head frames out) and
``WS /v1/speak-stream`` (text in, TTS audio and head frames out). The wire protocol and
the close codes are in :mod:`hmjax.serve.session`.

Compute (TTS, Praat, the smoother) runs in worker processes (:mod:`hmjax.serve.pool`),
so the event loop only moves messages; each stream's steps run one after another, in
order, in the worker that holds it. Who may call is decided before any route, by
:mod:`hmjax.serve.guard`; every message from a client is parsed by
:mod:`hmjax.serve.client_json`; every error answers JSON (``{"error"}``), the not-found and
wrong-method answers of the router and the static files included.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import io
import itertools
import time
from email.message import Message
from pathlib import Path

import numpy as np
import soundfile as sf
from starlette.applications import Starlette
from starlette.exceptions import HTTPException
from starlette.middleware import Middleware
from starlette.middleware.cors import CORSMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket

from hmjax._util.checks import check_number
from hmjax._util.errors import BadInputError
from hmjax.data.features.prosody import check_rate
from hmjax.live.agent.options import FPS, MAX_EXPRESSIVENESS
from hmjax.serve import session as p
from hmjax.serve.client_json import loads, peer
from hmjax.serve.config import ServeConfig
from hmjax.serve.errors import (
    CLIENT_ERRORS,
    RequestError,
    TimedOut,
    TooBig,
    Unsupported,
    UnsupportedMedia,
    WorkerError,
    http_status,
)
from hmjax.serve.guard import Guard
from hmjax.serve.models import ModelRegistry, Served
from hmjax.serve.openapi import openapi_spec
from hmjax.serve.pool import Worker, WorkerPool, angles

__all__ = ["make_app"]

STATIC = Path(__file__).with_name("static")


# --- request values


def _fields(message: dict, allowed: set[str], required: set[str] = frozenset()) -> dict:
    unknown = sorted(set(message) - allowed)
    if unknown:
        raise RequestError(f"unknown field(s) {unknown}; allowed: {sorted(allowed)}")
    missing = sorted(required - set(message))
    if missing:
        raise RequestError(f"missing field(s) {missing}")
    return message


def _number(message: dict, name: str, default: float, low: float, high: float) -> float:
    return float(check_number(message.get(name, default), name, low, high, error=RequestError))


def _text(message: dict, limit: int) -> str:
    text = message.get("text")
    if not isinstance(text, str):
        raise RequestError(f"text must be a string, got {type(text).__name__}")
    if len(text) > limit:
        raise TooBig(f"text of {len(text)} characters is over the limit of {limit}")
    return text


def _wav_base64(pcm: np.ndarray, rate: int) -> str:
    buffer = io.BytesIO()
    sf.write(buffer, pcm, rate, format="WAV", subtype="PCM_16")
    return base64.b64encode(buffer.getvalue()).decode("ascii")


# --- the application


class RemoteStream:
    """A :class:`~hmjax.live.stream.HeadMotionStream` living in a worker process: the calls and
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
            with contextlib.suppress(RequestError, WorkerError):
                await self.worker.call("close", sid=self.sid)


class Service:
    """The routes' shared state: models, limits, the worker processes, counters."""

    def __init__(self, registry: ModelRegistry, config: ServeConfig):
        self.registry, self.limits = registry, config.limits
        self.pool = WorkerPool(
            registry.model_files(), config.warm_lags, config.workers, config.restart_s
        )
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
        """``ok`` (200) while every worker is ready, ``degraded`` (503) while any is
        missing (dead, starting again, or waiting to)."""
        complete = self.pool.complete
        body = {
            "status": "ok" if complete else "degraded",
            "models": self.registry.describe(),
            "default_voice": self.registry.default_voice,
            "streams": self.streams,
            "workers": self.pool.describe(),
            "restarts": self.pool.restarts,
            "limits": self.limits.as_dict(),
        }
        return JSONResponse(body, 200 if complete else 503)

    async def openapi(self, request: Request) -> Response:
        return JSONResponse(openapi_spec(self.limits, self.registry.voices()))

    async def _json_body(self, request: Request) -> dict:
        """The body, read within ``body_s`` and ``max_body_bytes``, as a JSON object."""
        media = Message()
        media["content-type"] = request.headers.get("content-type", "")
        if media.get_content_type() != "application/json" or media.get_content_charset(
            "utf-8"
        ) not in ("utf-8", "utf8"):
            raise UnsupportedMedia("send the request as Content-Type: application/json (UTF-8)")
        limit = self.limits.max_body_bytes
        declared = request.headers.get("content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > limit):
            raise TooBig(f"request body over {limit} bytes")
        body = bytearray()
        try:
            async with asyncio.timeout(self.limits.body_s):
                async for piece in request.stream():
                    body += piece
                    if len(body) > limit:
                        raise TooBig(f"request body over {limit} bytes")
        except TimeoutError:
            raise TimedOut(
                f"request timeout: the body did not arrive within {self.limits.body_s:g} s"
            ) from None
        source = f"POST {request.url.path} from {peer(request.client)}"
        message = loads(bytes(body), "the request", source)
        if not isinstance(message, dict):
            raise RequestError("the body must be a JSON object", True)
        return message

    async def speak(self, request: Request) -> Response:
        """``POST /v1/speak``; a slot of ``max_speak_requests`` is taken only once the
        body is in and valid, so slow or bad clients hold none."""
        try:
            message = _fields(await self._json_body(request), p.SPEAK_FIELDS, {"text"})
            text = _text(message, self.limits.max_text_chars)
            served = self.registry.resolve(message.get("voice"))
            e = _expressiveness(message)
            if self.speaking >= self.limits.max_speak_requests:
                busy = f"busy: {self.speaking} speak requests in progress; retry shortly"
                return JSONResponse({"error": busy}, 503, {"Retry-After": "1"})
            self.speaking += 1
            try:
                header, data = await self.pool.pick().call(
                    "speak", voice=served.voice.label, text=text, expressiveness=e
                )
            finally:
                self.speaking -= 1
        except CLIENT_ERRORS as err:
            return _error_response(err)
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
        """``WS /v1/stream``: see :mod:`hmjax.serve.session`."""
        await p.run(ws, self, self._stream)

    async def speak_stream(self, ws: WebSocket) -> None:
        """``WS /v1/speak-stream``: see :mod:`hmjax.serve.session`."""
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
            raise RequestError(f"pace must be true or false, got {pace!r}")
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
                    raise Unsupported("this stream takes no audio: send JSON controls only")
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
    :data:`~hmjax.serve.session.MAX_SAMPLE_RATE`."""
    try:
        rate = check_rate(value)
    except BadInputError as err:
        raise RequestError(err.reason) from None
    if rate > p.MAX_SAMPLE_RATE:
        raise RequestError(
            f"sample rate {rate} Hz is over the {p.MAX_SAMPLE_RATE} Hz this server takes"
        )
    return rate


def _error_response(err: Exception) -> JSONResponse:
    """A client error as its JSON answer (Retry-After on 503, connection closed on 408)."""
    status = http_status(err)
    headers = {"Retry-After": "1"} if status == 503 else {}
    if status == 408:
        headers["Connection"] = "close"  # the rest of the body may still be on its way
    return JSONResponse({"error": str(err)}, status, headers)


async def _http_error(request: Request, err: HTTPException) -> Response:
    """The router's and the static files' errors (404, 405) as ``{"error"}``."""
    message = f"{err.detail.lower()}: {request.method} {request.url.path}"
    return JSONResponse({"error": message}, err.status_code, err.headers)


async def _internal_error(request: Request, err: Exception) -> Response:
    """A bug, as JSON 500 (the traceback goes to the log)."""
    return JSONResponse({"error": f"internal error: {type(err).__name__}"}, 500)


class _CORS(CORSMiddleware):
    """Starlette's CORS middleware with a refused preflight answered as ``{"error"}``."""

    def preflight_response(self, request_headers) -> Response:
        response = super().preflight_response(request_headers)
        if response.status_code != 400:
            return response
        headers = {k: v for k, v in response.headers.items() if k.lower().startswith("access-")}
        message = "forbidden: " + response.body.decode().lower() + " (see --cors)"
        return JSONResponse({"error": message}, 400, headers)


def make_app(registry: ModelRegistry, config: ServeConfig, port: int | None = None) -> Starlette:
    """The Starlette app serving ``registry`` under ``config``'s hosts, token, origins and
    limits; ``port``: the one it listens on (default ``config.port``)."""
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
    guard = Middleware(
        Guard,
        bound_host=config.host,
        port=config.port if port is None else port,
        allow_hosts=config.allow_hosts,
        token=config.token,
        cors=config.cors,
    )
    middleware = [guard]
    if config.cors:
        middleware.insert(
            0,
            Middleware(
                _CORS,
                allow_origins=list(config.cors),
                allow_methods=["GET", "POST"],
                allow_headers=["Authorization", "Content-Type"],
            ),
        )
    handlers = {HTTPException: _http_error, Exception: _internal_error}
    app = Starlette(
        routes=routes, middleware=middleware, lifespan=service.lifespan, exception_handlers=handlers
    )
    app.state.service = service
    return app
