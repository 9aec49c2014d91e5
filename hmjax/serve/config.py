"""What ``hmjax serve`` binds to, who may call it, and its limits (:class:`ServeConfig`).

Checked before anything loads: a host other than a loopback address needs a token, since
the service would otherwise answer anyone on the network.
"""

from __future__ import annotations

import ipaddress
import math
import os
import re
from dataclasses import asdict, dataclass, field

__all__ = ["Limits", "ServeConfig", "ServeError", "is_loopback"]

MAX_PORT = 65535


class ServeError(ValueError):
    """A bad option of ``hmjax serve``; the message says which and why."""


@dataclass(frozen=True)
class Limits:
    """What one client may ask of the server.

    Attributes:
        max_message_bytes: largest WebSocket message a client may send (a larger one closes
            the socket with 1009). 1 MiB holds 10 s of 48 kHz int16 audio.
        max_body_bytes: largest HTTP request body (larger: 413).
        max_text_chars: longest text to speak (longer: 413, or 1009 on a WebSocket).
        max_streams: WebSocket streams open at once, both kinds together (more: 1013).
        max_speak_requests: ``POST /v1/speak`` requests worked on at once (more: 503).
        idle_s: seconds a stream may wait for the client's next message (then 4408).
        max_lag_s: largest ``lag_s`` a stream may ask for.
        header_s: seconds a client has, from the connection (or the first byte of its next
            request), to send a request's headers; then the connection closes after a 408.
        body_s: seconds a client has, once its headers are in, to send the request's body
            (then 408). A ``/v1/speak`` takes its slot only once the body is in.
    """

    max_message_bytes: int = 1 << 20
    max_body_bytes: int = 64 << 10
    max_text_chars: int = 2000
    max_streams: int = 32
    max_speak_requests: int = 4
    idle_s: float = 30.0
    max_lag_s: float = 2.0
    header_s: float = 10.0
    body_s: float = 10.0

    def __post_init__(self):
        for name, value in asdict(self).items():
            integer = not name.endswith("_s")
            bad = isinstance(value, bool) or not isinstance(value, int | float)
            if not bad and integer:
                bad = not isinstance(value, int)
            if bad or not (value > 0 and math.isfinite(value)):
                kind = "a positive integer" if integer else "a positive number of seconds"
                raise ServeError(f"{name} must be {kind}, got {value!r}")

    def as_dict(self) -> dict:
        return asdict(self)


_HOST_NAME = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?\.?")


def _is_ip(host: str) -> bool:
    try:
        ipaddress.ip_address(host.removeprefix("[").removesuffix("]"))
    except ValueError:
        return False
    return True


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or ``localhost``) reaches this machine only."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True)
class ServeConfig:
    """Options of ``hmjax serve``.

    Attributes:
        host, port: where to listen (``port`` 0: a free port).
        voices: the voices to serve with their default models (``female``, ``male``,
            ``BACKEND:VOICE``); the first is the default voice. Empty with ``models``: the
            models' voices only.
        models: speak model files (``hmjax corpus train``); each serves its own voice in
            place of that voice's default model.
        token: the shared secret every request must carry (required off loopback).
        cors: origins allowed to call from a browser page served elsewhere; none by default.
        allow_hosts: host names the server answers to besides the address it is bound to,
            ``localhost``, ``127.0.0.1`` and ``[::1]`` (:mod:`hmjax.serve.guard`).
        limits: :class:`Limits`.
        warm_lags: ``lag_s`` values whose smoother is compiled and calibrated at start-up.
        workers: compute processes (TTS, feature analysis, smoothing); each holds the
            models and serves its share of the streams. Default: the CPU count, at most 8.
        restart_s: ``(first, longest)`` wait before starting a worker again after a
            replacement failed to start; the wait doubles up to ``longest``.
    """

    host: str = "127.0.0.1"
    port: int = 8765
    voices: tuple[str, ...] = ("female",)
    models: tuple[str, ...] = ()
    token: str | None = None
    cors: tuple[str, ...] = ()
    allow_hosts: tuple[str, ...] = ()
    limits: Limits = field(default_factory=Limits)
    warm_lags: tuple[float, ...] = (0.1, 0.2)
    workers: int = field(default_factory=lambda: max(1, min(8, os.cpu_count() or 1)))
    restart_s: tuple[float, float] = (1.0, 30.0)

    def __post_init__(self):
        if not isinstance(self.host, str) or not self.host:
            raise ServeError(f"host must be an address, got {self.host!r}")
        if isinstance(self.port, bool) or not isinstance(self.port, int):
            raise ServeError(f"port must be an integer, got {self.port!r}")
        if not 0 <= self.port <= MAX_PORT:
            raise ServeError(f"port must be in [0, {MAX_PORT}], got {self.port}")
        if self.token is not None:
            if not isinstance(self.token, str) or len(self.token) < 8:
                raise ServeError("token must be a string of at least 8 characters")
            if any(c.isspace() or not c.isprintable() for c in self.token):
                raise ServeError("token must not contain spaces or control characters")
        if self.token is None and not is_loopback(self.host):
            raise ServeError(
                f"--host {self.host} is not a loopback address: anyone who can reach it could "
                "use the service, so give --token SECRET (sent as 'Authorization: Bearer "
                "SECRET', ?token=SECRET or the page's cookie)"
            )
        if not self.voices and not self.models:
            raise ServeError("give at least one --voice or --model")
        for origin in self.cors:
            if origin != "*" and not origin.startswith(("http://", "https://")):
                raise ServeError(f"--cors takes origins like https://example.org, got {origin!r}")
        for name in self.allow_hosts:
            if not (isinstance(name, str) and (_HOST_NAME.fullmatch(name) or _is_ip(name))):
                raise ServeError(
                    f"--allow-host takes a host name or address without a port, got {name!r}"
                )
        first, longest = self.restart_s
        if not 0 < first <= longest:
            raise ServeError(f"restart_s must be (first, longest) with 0 < first <= longest, "
                             f"got {self.restart_s!r}")  # fmt: skip
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1:
            raise ServeError(f"workers must be a positive integer, got {self.workers!r}")
        for lag in self.warm_lags:
            if not 0 < lag <= self.limits.max_lag_s:
                raise ServeError(f"warm lag {lag} is outside (0, {self.limits.max_lag_s}]")
