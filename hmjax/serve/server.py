"""Running the service: :func:`serve` (the command, until interrupted) and :class:`Server`
(in a background thread, for notebooks, tests and benchmarks).

::

    from hmjax.serve import ServeConfig, Server
    with Server(ServeConfig(port=0)) as server:   # models loaded and warm
        print(server.url)                          # http://127.0.0.1:PORT

uvicorn serves the app with its ``websockets-sansio`` protocol on an asyncio loop, and its
httptools HTTP/1.1 protocol with a deadline for each request's headers
(:class:`HeaderDeadline`; the body's deadline is the app's).
"""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import threading

import uvicorn
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from hmjax.serve.app import make_app
from hmjax.serve.config import ServeConfig, ServeError
from hmjax.serve.models import ModelRegistry

__all__ = ["HeaderDeadline", "Server", "serve"]

#: The protocol layer's own message limit. The app refuses messages over the config's
#: ``max_message_bytes`` with its reason after reading them whole, so that the client has
#: finished sending and reads the close frame (closing mid-message resets the
#: connection, and the client never sees the code); messages over this are cut off
#: unread, with 1009 and the protocol's reason.
PROTOCOL_MAX_BYTES = 16 << 20


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host.strip("[]"), port))
    except OSError as err:
        sock.close()
        raise ServeError(f"cannot listen on {host}:{port}: {err.strerror or err}") from None
    return sock


class _Uvicorn(uvicorn.Server):
    """uvicorn, stopped by SIGINT or SIGTERM without re-raising the signal afterwards (a
    stop that was asked for is a clean exit)."""

    @contextlib.contextmanager
    def capture_signals(self):
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        signals = (signal.SIGINT, signal.SIGTERM)
        previous = {s: signal.signal(s, self.handle_exit) for s in signals}
        try:
            yield
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)


class HeaderDeadline(HttpToolsProtocol):
    """uvicorn's HTTP/1.1 protocol with a deadline for each request's headers: ``header_s``
    seconds from the connection, or from the first byte of the next request on a kept-alive
    connection; then a JSON 408 and the connection closes. (uvicorn closes idle kept-alive
    connections, but has no setting for headers that trickle in.)"""

    header_s = 10.0
    _header_timer = None

    def connection_made(self, transport) -> None:
        super().connection_made(transport)
        self._arm()

    def on_message_begin(self) -> None:
        super().on_message_begin()
        if self._header_timer is None:
            self._arm()

    def on_headers_complete(self) -> None:
        self._disarm()
        super().on_headers_complete()

    def connection_lost(self, exc) -> None:
        self._disarm()
        super().connection_lost(exc)

    def _arm(self) -> None:
        self._header_timer = self.loop.call_later(self.header_s, self._expired)

    def _disarm(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _expired(self) -> None:
        self._header_timer = None
        if self.transport.is_closing():
            return
        if self.cycle is None or self.cycle.response_complete:  # not mid-response
            message = f"request timeout: the headers did not arrive within {self.header_s:g} s"
            body = json.dumps({"error": message}).encode()
            self.transport.write(
                b"HTTP/1.1 408 Request Timeout\r\ncontent-type: application/json\r\n"
                b"content-length: %d\r\nconnection: close\r\n\r\n%s" % (len(body), body)
            )
        self.transport.close()


def _uvicorn(app, config: ServeConfig, log_level: str = "warning") -> uvicorn.Server:
    http = type("HeaderDeadline", (HeaderDeadline,), {"header_s": config.limits.header_s})
    return _Uvicorn(
        uvicorn.Config(
            app,
            http=http,
            ws="websockets-sansio",
            loop="asyncio",  # uvloop forks its subprocesses (JAX warns of deadlocks)
            ws_max_size=max(PROTOCOL_MAX_BYTES, 2 * config.limits.max_message_bytes),
            ws_per_message_deflate=False,
            log_level=log_level,
            access_log=False,
            lifespan="on",
            timeout_graceful_shutdown=5,
        )
    )


class Server:
    """The service on a background thread; models are loaded (and warmed) first.

    Args:
        config: :class:`ServeConfig` (``port=0``: a free port).
        registry: models already loaded (default: ``config``'s voices and model files).
        progress, log: while default models train.
    """

    def __init__(self, config: ServeConfig, registry: ModelRegistry | None = None, *,
                 progress: bool = False, log=None, log_level: str = "warning"):  # fmt: skip
        self.config = config
        self._socket = _bind(config.host, config.port)  # before the slow part: fail early
        self.port = self._socket.getsockname()[1]
        try:
            self.registry = registry or ModelRegistry(
                config.voices, config.models, progress=progress, log=log
            )
        except BaseException:
            self._socket.close()
            raise
        self.app = make_app(self.registry, config, port=self.port)
        self._server = _uvicorn(self.app, config, log_level)
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host = self.config.host
        host = f"[{host}]" if ":" in host else ("127.0.0.1" if host == "0.0.0.0" else host)
        return f"http://{host}:{self.port}"

    def _listen(self) -> list[socket.socket]:
        self._socket.listen(2048)
        return [self._socket]

    def start(self) -> Server:
        self._thread = threading.Thread(
            target=self._server.run, kwargs={"sockets": self._listen()}, daemon=True
        )
        self._thread.start()
        while not self._server.started:
            if not self._thread.is_alive():
                self._socket.close()
                error = self.app.state.service.startup_error
                if isinstance(error, ServeError):
                    raise ServeError(str(error))
                raise ServeError(f"the server stopped while starting: {error!r}")
            self._thread.join(0.01)
        return self

    @property
    def warm_s(self) -> float:
        """Seconds the workers took to load and compile the models."""
        return self.app.state.service.pool.warm_s

    def stop(self) -> None:
        self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(10)
        self._socket.close()

    def __enter__(self) -> Server:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def serve(config: ServeConfig, *, progress: bool = True, log=None) -> int:
    """Load and warm the models, then serve until SIGINT or SIGTERM; the exit status.
    ``log``: where the start-up lines go (default stdout, flushed)."""
    log = log or (lambda message: print(message, flush=True))
    server = Server(config, progress=progress, log=log, log_level="info")
    service = server.app.state.service

    def announce():
        log(f"hmjax serve: {config.workers} worker(s) warm in {service.pool.warm_s:.1f} s")
        log(f"hmjax serve: {server.url}/ (voices: {', '.join(server.registry.voices())})")
        if config.token is not None:
            log(f"hmjax serve: the page: {server.url}/?token=<your token>")

    service.on_ready = announce
    try:
        server._server.run(sockets=server._listen())
    finally:
        server._socket.close()
    if service.startup_error is not None:
        raise ServeError(str(service.startup_error))
    return 0
