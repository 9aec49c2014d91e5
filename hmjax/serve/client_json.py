"""JSON from clients: the one decoder of every door of ``hmjax serve`` (``POST`` bodies,
the first message and the controls of both WebSockets).

``json.loads`` alone trusts its input too far: it recurses once per nesting level, so
``[`` × 100000 raises ``RecursionError``; it turns a 400-digit literal into an ``int`` that
overflows later, takes ``NaN`` and ``Infinity``, lets a repeated key silently win, and
decodes ``"\ud800"`` into a string that cannot be encoded again. Here each of these is a
:class:`~hmjax.serve.errors.RequestError` that names the problem, refused before any
work (and logged in one line, never a traceback):

- malformed JSON, nesting deeper than :data:`MAX_DEPTH`, a number literal longer than
  :data:`MAX_NUMBER_CHARS` or an integer beyond :data:`MAX_INTEGER`, a float that
  overflows, ``NaN``/``Infinity``, a repeated key: ``malformed`` (HTTP 400, close 1007);
- a string that is not Unicode text (a lone surrogate escape): HTTP 422, close 1007,
  naming the field.
"""

from __future__ import annotations

import json
import logging
import math
import re

import numpy as np

from hmjax.serve.errors import RequestError

__all__ = ["MAX_DEPTH", "MAX_INTEGER", "MAX_NUMBER_CHARS", "loads", "peer"]

log = logging.getLogger("hmjax.serve")

#: Deepest nesting of arrays and objects a message may have (the API's own is 2).
MAX_DEPTH = 32
#: Longest number literal, in characters.
MAX_NUMBER_CHARS = 32
#: Largest integer magnitude: the integers every JSON client reads exactly (RFC 8259, 6).
MAX_INTEGER = 2**53 - 1

_STRINGS = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"', re.S)
_NOT_BRACKETS = re.compile(r"[^\[\]{}]+")
_OPEN = np.frombuffer(b"[{", np.uint8)
#: The only way to a string that is not Unicode text: a surrogate escape (a decoded UTF-8
#: text holds none), checked only then.
_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89a-fA-F]")


class _Refused(Exception):
    """Raised inside the parser's hooks; becomes a malformed RequestError."""


class _Bad:
    """A number the parser's hooks refused, left in place so the walk can name its field."""

    def __init__(self, problem: str):
        self.problem = problem


def _too_deep(text: str) -> bool:
    """Whether ``text``'s arrays and objects nest deeper than :data:`MAX_DEPTH` (brackets
    inside strings skipped); linear time, no recursion."""
    brackets = _NOT_BRACKETS.sub("", _STRINGS.sub("", text))
    if len(brackets) <= MAX_DEPTH:
        return False
    codes = np.frombuffer(brackets.encode("ascii"), np.uint8)
    return int(np.cumsum(np.where(np.isin(codes, _OPEN), 1, -1)).max()) > MAX_DEPTH


def _short(literal: str) -> str:
    if len(literal) <= 24:
        return literal
    return f"{literal[:12]}...{literal[-6:]} ({len(literal)} characters)"


class _Hooks:
    """The parser's hooks for one message; ``bad``: whether a number was refused."""

    def __init__(self):
        self.bad = False

    def _refuse(self, problem: str) -> _Bad:
        self.bad = True
        return _Bad(problem)

    def integer(self, literal: str):
        if len(literal) > MAX_NUMBER_CHARS or abs(value := int(literal)) > MAX_INTEGER:
            return self._refuse(f"the integer {_short(literal)} is out of range (|n| <= 2**53 - 1)")
        return value

    def float(self, literal: str):
        if len(literal) > MAX_NUMBER_CHARS:
            return self._refuse(
                f"the number {_short(literal)} is longer than {MAX_NUMBER_CHARS} characters"
            )
        value = float(literal)
        return value if math.isfinite(value) else self._refuse(f"the number {literal} overflows")

    def constant(self, name: str):
        return self._refuse(f"{name} is not a JSON number")

    @staticmethod
    def object(pairs: list[tuple[str, object]]) -> dict:
        value = dict(pairs)
        if len(value) < len(pairs):
            seen: set[str] = set()
            repeated = next(k for k, _ in pairs if k in seen or seen.add(k))
            raise _Refused(f"the key {repeated!r} appears twice in one object")
        return value


def _first_problem(value) -> tuple[str, str, bool] | None:
    """``(field, problem, malformed)`` of the first refused number or string that is not
    Unicode text (a lone surrogate) in ``value``, else ``None``; iterative."""
    stack = [(value, "")]
    while stack:
        item, path = stack.pop()
        if isinstance(item, dict):
            for key, child in reversed(item.items()):
                stack.append((child, f"{path}.{key}" if path else key))
                stack.append((key, path))
        elif isinstance(item, list):
            stack.extend((child, f"{path}[{i}]") for i, child in reversed(list(enumerate(item))))
        elif isinstance(item, _Bad):
            return path, item.problem, True
        elif isinstance(item, str):
            try:
                item.encode("utf-8")
            except UnicodeEncodeError as err:
                code = ord(item[err.start])
                problem = (
                    f"a lone surrogate (\\u{code:04x}) at character {err.start} is not Unicode text"
                )
                return path, problem, False
    return None


def peer(client) -> str:
    """``host:port`` of an ASGI ``client`` address, for the log."""
    return f"{client[0]}:{client[1]}" if client else "an unknown address"


def loads(data: str | bytes, what: str, source: str = "a client") -> object:
    """``data`` (a WebSocket text message, or an HTTP body as UTF-8 bytes) parsed.

    Args:
        what: what ``data`` is, for the message ("the request", "a control message").
        source: who sent it, for the log line ("POST /v1/speak from 127.0.0.1:5000").

    Raises:
        hmjax.serve.errors.RequestError: see the module's docstring. A refused number or
            string is named by its field (``expressiveness: NaN is not a JSON number``), so
            that the same request gets the same message at every door.
    """
    try:
        problem, malformed = None, True
        text = data.decode("utf-8") if isinstance(data, bytes) else data
        if _too_deep(text):
            problem = f"{what} nests arrays or objects deeper than {MAX_DEPTH} levels"
        else:
            hooks = _Hooks()
            value = json.loads(
                text,
                parse_int=hooks.integer,
                parse_float=hooks.float,
                parse_constant=hooks.constant,
                object_pairs_hook=hooks.object,
            )
            if (hooks.bad or _SURROGATE_ESCAPE.search(text)) and (found := _first_problem(value)):
                field, problem, malformed = found
                problem = f"{field or what}: {problem}"
    except UnicodeDecodeError as err:
        problem = f"{what} is not UTF-8 text (byte {err.start})"
    except _Refused as err:
        problem = f"{what} is not JSON we take: {err}"
    except ValueError as err:
        problem = f"{what} is not JSON ({err})"
    if problem is None:
        return value
    log.warning("refused %s: %s", source, problem)
    raise RequestError(problem, malformed=malformed)
