"""What ``hmjax serve`` refuses, and how each refusal answers: the WebSocket close code
(``code``) and the HTTP status (``status``) of every client error.

The close codes and when they are used are listed in :mod:`hmjax.serve.session`.
"""

from __future__ import annotations

from hmjax._util.errors import BadInputError
from hmjax.live.agent.options import SpeakError
from hmjax.live.stream import StreamError

__all__ = [
    "CLIENT_ERRORS",
    "Idle",
    "RequestError",
    "TimedOut",
    "TooBig",
    "Unsupported",
    "UnsupportedMedia",
    "WorkerError",
    "http_status",
    "reason",
]

NORMAL, UNSUPPORTED, INVALID, POLICY = 1000, 1003, 1007, 1008
TOO_BIG, INTERNAL, TRY_AGAIN, IDLE = 1009, 1011, 1013, 4408
MAX_REASON_BYTES = 123


class RequestError(ValueError):
    """A request the server cannot use: close 1007; HTTP 422, or 400 when ``malformed``
    (not a JSON object at all)."""

    code = INVALID

    def __init__(self, message: str, malformed: bool = False):
        super().__init__(message)
        self.malformed = malformed

    @property
    def status(self) -> int:
        if self.code == TRY_AGAIN:
            return 503
        return 400 if self.malformed else 422


class TooBig(RequestError):
    """A message, body or text over its limit (1009, HTTP 413)."""

    code, status = TOO_BIG, 413


class Unsupported(RequestError):
    """A message of the wrong kind (1003)."""

    code = UNSUPPORTED


class UnsupportedMedia(RequestError):
    """An HTTP body that is not ``application/json`` (HTTP 415)."""

    status = 415


class TimedOut(RequestError):
    """A request body that did not arrive by its deadline (HTTP 408)."""

    status = 408


class Idle(RequestError):
    """No message from the client for ``idle_s`` (4408)."""

    code = IDLE


class WorkerError(RuntimeError):
    """A compute worker failed (an internal error) or died (1011)."""


#: What a client may do wrong: its message goes back to it.
CLIENT_ERRORS = (SpeakError, StreamError, BadInputError, RequestError)


def http_status(err: Exception) -> int:
    """The HTTP status of a client error (422 for the library's own input errors)."""
    return err.status if isinstance(err, RequestError) else 422


def reason(message: str) -> str:
    """``message`` cut to fit a close frame's reason (123 bytes of UTF-8)."""
    data = message.encode()
    if len(data) <= MAX_REASON_BYTES:
        return message
    return data[: MAX_REASON_BYTES - 3].decode(errors="ignore") + "..."
