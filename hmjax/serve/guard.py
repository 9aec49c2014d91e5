"""Who may talk to ``hmjax serve``: the Host, token and Origin checks that run before any
route (plain ASGI middleware over every request and WebSocket).

- **Host** (DNS rebinding): a web page of ``evil.example`` whose name the attacker points
  at 127.0.0.1 reaches a loopback server from the user's browser as same-origin, with
  ``Host: evil.example:PORT``. Only the names this server answers to pass: the address it
  is bound to, the address the connection arrived on, ``localhost``, ``127.0.0.1``,
  ``[::1]`` and ``--allow-host`` names (any port: a forwarded port keeps working). Others:
  HTTP 421, close 1008.
- **Token** (when the server has one): ``Authorization: Bearer``, ``?token=`` or the
  page's cookie, compared in constant time. Missing or wrong: HTTP 401, close 1008.
- **Origin** (other web sites driving the server through the user's browser; WebSockets
  have no CORS): a request that carries an ``Origin`` passes only if it is this server
  itself (``http://`` + one of the names above + ``:PORT``, the port it listens on) or an
  origin given with ``--cors``. The request's own Host header never decides it. Others:
  HTTP 403, close 1008. Clients that are not browsers send no Origin.
"""

from __future__ import annotations

import ipaddress
import json
import secrets
from http.cookies import SimpleCookie
from urllib.parse import parse_qs, urlsplit

from starlette.responses import JSONResponse

from hmjax.serve.errors import POLICY, reason

__all__ = ["COOKIE", "LOCAL_NAMES", "Guard", "host_name"]

#: The cookie that carries the token for the page's own requests.
COOKIE = "hmjax_token"
#: Names a server answers to wherever it is bound.
LOCAL_NAMES = ("localhost", "127.0.0.1", "::1")
WILDCARDS = ("0.0.0.0", "::")


def host_name(host: str) -> str:
    """A host name or address as compared here: lower case, no brackets, an IP address in
    its canonical form (``[::0001]`` -> ``::1``)."""
    name = host.strip().lower().removeprefix("[").removesuffix("]")
    try:
        return str(ipaddress.ip_address(name))
    except ValueError:
        return name.rstrip(".")


def _split_host(value: str) -> str | None:
    """The name of a ``Host`` header (``name``, ``name:port``, ``[v6]:port``)."""
    if value.startswith("["):
        end = value.find("]")
        return None if end < 0 else host_name(value[: end + 1])
    return host_name(value.rsplit(":", 1)[0] if value.count(":") == 1 else value)


class Guard:
    """The checks above; ``app`` runs only for requests that pass.

    Args:
        app: the ASGI app.
        bound_host: the address the server listens on.
        port: the port it listens on.
        allow_hosts: more names it answers to (``--allow-host``).
        token: the shared secret (``None``: none needed).
        cors: origins allowed besides the server itself (``*``: any).
    """

    def __init__(self, app, bound_host: str, port: int, allow_hosts=(), token=None, cors=()):
        self.app, self.port, self.token, self.cors = app, port, token, tuple(cors)
        names = {*LOCAL_NAMES, *(host_name(h) for h in allow_hosts)}
        self.wildcard = host_name(bound_host) in WILDCARDS
        if not self.wildcard:
            names.add(host_name(bound_host))
        self.names = frozenset(names)

    def _names(self, scope) -> frozenset[str]:
        """The names, with the address this connection arrived on (the concrete address
        of a server bound to every interface)."""
        server = scope.get("server")
        return self.names | {host_name(server[0])} if self.wildcard and server else self.names

    def _problem(self, scope, headers: dict) -> tuple[str, int] | None:
        """What is wrong with the request and its HTTP status, or ``None``."""
        names = self._names(scope)
        host = headers.get(b"host", b"").decode("latin-1")
        if _split_host(host) not in names:
            shown = f"Host {host!r}" if host else "no Host header"
            return f"misdirected: {shown} is not a name of this server (see --allow-host)", 421
        if self.token is not None:
            given = _token_of(scope, headers)
            if given is None:
                return (
                    "unauthorized: this server needs a token (Authorization: Bearer TOKEN, "
                    "?token=TOKEN or the page's cookie)",
                    401,
                )
            if not secrets.compare_digest(given.encode(), self.token.encode()):
                return "unauthorized: wrong token", 401
        origin = headers.get(b"origin", b"").decode("latin-1")
        if origin and not self._origin_allowed(origin, names):
            return f"forbidden: origin {origin} is not allowed (see --cors)", 403
        return None

    def _origin_allowed(self, origin: str, names: frozenset[str]) -> bool:
        if "*" in self.cors or origin in self.cors:
            return True
        try:
            parts = urlsplit(origin)
            port = parts.port or 80
        except ValueError:
            return False
        own = parts.scheme == "http" and parts.hostname is not None and port == self.port
        return own and host_name(parts.hostname) in names and origin == _origin(parts)

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        headers = dict(scope.get("headers") or [])
        found = self._problem(scope, headers)
        if found is None:
            if self.token is not None and scope["type"] == "http" and scope["path"] == "/":
                if "token" in parse_qs(scope.get("query_string", b"").decode("latin-1")):
                    send = _with_cookie(send, self.token)
            return await self.app(scope, receive, send)
        problem, status = found
        if scope["type"] == "http":
            headers = {"WWW-Authenticate": "Bearer"} if status == 401 else {}
            return await JSONResponse({"error": problem}, status, headers)(scope, receive, send)
        await receive()  # websocket.connect
        await send({"type": "websocket.accept"})
        message = json.dumps({"error": problem, "code": POLICY})
        await send({"type": "websocket.send", "text": message})
        await send({"type": "websocket.close", "code": POLICY, "reason": reason(problem)})


def _origin(parts) -> str:
    """An origin in its serialised form (what a browser sends) from its parts."""
    return f"{parts.scheme}://{parts.netloc}".lower()


def _token_of(scope, headers: dict) -> str | None:
    """The token a request carries: header, then query, then cookie."""
    auth = headers.get(b"authorization", b"").decode("latin-1")
    if auth[:7].lower() == "bearer ":
        return auth[7:].strip()
    query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
    if query.get("token"):
        return query["token"][-1]
    cookie = SimpleCookie()
    try:
        cookie.load(headers.get(b"cookie", b"").decode("latin-1"))
    except Exception:
        return None
    return cookie[COOKIE].value if COOKIE in cookie else None


def _with_cookie(send, token: str):
    """``send`` that adds the token cookie to the response (the page's own requests)."""
    cookie = f"{COOKIE}={token}; HttpOnly; SameSite=Strict; Path=/".encode()

    async def wrapped(message):
        if message["type"] == "http.response.start":
            message = {**message, "headers": [*message.get("headers", []), (b"set-cookie", cookie)]}
        await send(message)

    return wrapped
