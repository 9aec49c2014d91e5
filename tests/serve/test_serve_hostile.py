"""``hmjax serve`` against hostile clients, on a real loopback server: slow headers and
bodies, workers killed while they start, DNS rebinding and foreign origins, JSON built to
break a parser, text that is not Unicode, wrong media types. Every loop is bounded in
count and time; all traffic goes to 127.0.0.1."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import select
import signal
import socket
import time
from http.client import HTTPConnection

import pytest
from helpers.serve_fixtures import connect, drain, http, running_server, serve_model  # noqa: F401
from websockets.sync.client import connect as ws_connect

from hmjax.serve import Limits

LIMITS = Limits(header_s=1.5, body_s=2.0, max_body_bytes=256 << 10)
TEXT = "Hello there."
START = {"sample_rate": 16000}


@pytest.fixture(scope="module")
def server(serve_model):  # noqa: F811
    with running_server(serve_model, limits=LIMITS, warm_lags=(0.2,),
                        allow_hosts=("agent.lan",)) as s:  # fmt: skip
        status, _, _ = http(s.url + "/v1/speak", {"text": TEXT})  # compiles this length
        assert status == 200
        yield s


@pytest.fixture
def records():
    """Log records of the service and of uvicorn (which does not propagate to root)."""
    seen: list[logging.LogRecord] = []
    handler = logging.Handler(logging.DEBUG)
    handler.emit = seen.append
    loggers = [logging.getLogger(n) for n in ("hmjax.serve", "uvicorn.error", "asyncio")]
    for logger in loggers:
        logger.addHandler(handler)
    yield seen
    for logger in loggers:
        logger.removeHandler(handler)


def _raw(server, data: bytes = b"") -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", server.port), timeout=10)
    if data:
        sock.sendall(data)
    return sock


def _answer(sock: socket.socket, timeout: float = 15) -> tuple[int | None, dict | None]:
    """The server's ``(status, JSON body)`` once it has closed the connection."""
    sock.settimeout(timeout)
    data = b""
    with contextlib.suppress(ConnectionResetError):
        while piece := sock.recv(65536):
            data += piece
    sock.close()
    if not data:
        return None, None
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    headers = dict(line.split(": ", 1) for line in lines[1:])
    assert headers.get("content-type") == "application/json", head
    return int(lines[0].split()[1]), json.loads(body)


def _trickle(sock: socket.socket, data: bytes, every_s: float) -> int:
    """Send ``data`` a byte at a time, one per ``every_s``, until the server answers;
    the bytes sent."""
    for i, byte in enumerate(data):
        readable, _, _ = select.select([sock], [], [], every_s)
        if readable:
            return i
        sock.sendall(bytes([byte]))
    return len(data)


def _post_head(server, length: int = 100) -> bytes:
    return (
        f"POST /v1/speak HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n"
        f"Content-Type: application/json\r\nContent-Length: {length}\r\n\r\n"
    ).encode()


# --- 1. deadlines


def test_slow_bodies_hold_no_speak_slot_and_get_408(server):
    slow = [_raw(server, _post_head(server)) for _ in range(8)]  # 4 speak slots, 8 clients
    time.sleep(0.3)
    tick = time.perf_counter()
    status, body, _ = http(server.url + "/v1/speak", {"text": TEXT})
    took = time.perf_counter() - tick
    assert status == 200 and body["frames"] > 0
    assert took < 1.0, f"a normal speak beside 8 slow bodies took {took:.2f} s"
    for sock in slow:
        status, answer = _answer(sock)
        assert status == 408 and "body did not arrive within 2 s" in answer["error"]
    # one byte a second: cut off at the deadline, not served for as long as it trickles
    sock = _raw(server, _post_head(server, 40))
    tick = time.perf_counter()
    sent = _trickle(sock, b'{"text": "' + b"a" * 26 + b'"}', 0.5)
    status, answer = _answer(sock)
    assert status == 408 and sent < 40
    assert LIMITS.body_s - 0.1 < time.perf_counter() - tick < LIMITS.body_s + 2


def test_slow_headers_get_408_and_the_connection_closes(server):
    tick = time.perf_counter()
    silent = _raw(server)
    status, answer = _answer(silent)
    assert status == 408 and "headers did not arrive within 1.5 s" in answer["error"]
    assert LIMITS.header_s - 0.1 < time.perf_counter() - tick < LIMITS.header_s + 2
    for request in (f"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n\r\n",
                    "GET /v1/stream HTTP/1.1\r\nUpgrade: websocket\r\n\r\n"):  # fmt: skip
        sock = _raw(server)
        tick = time.perf_counter()
        sent = _trickle(sock, request.encode(), 0.2)
        status, answer = _answer(sock)
        assert status == 408 and sent < len(request)
        assert time.perf_counter() - tick < LIMITS.header_s + 2
    # a kept-alive connection gets the deadline again for its next request
    kept = HTTPConnection("127.0.0.1", server.port, timeout=10)
    kept.request("GET", "/healthz")
    response = kept.getresponse()
    assert response.status == 200 and json.loads(response.read())["status"] == "ok"
    kept.sock.sendall(b"GET /healthz HTTP/1.1\r\n")
    assert _answer(kept.sock)[0] == 408
    assert http(server.url + "/healthz")[0] == 200


# --- 2. worker supervision


def _health(server) -> tuple[int, dict]:
    status, body, _ = http(server.url + "/healthz")
    return status, body


def _wait(server, condition, what: str, limit_s: float = 120) -> dict:
    """Poll ``/healthz`` (every 10 ms, at most ``limit_s``) until ``condition(status, body)``."""
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        status, body = _health(server)
        if condition(status, body):
            return body
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}: {body}")


@pytest.mark.slow
def test_workers_that_die_while_starting_are_started_again(serve_model, records):  # noqa: F811
    with running_server(serve_model, workers=2, warm_lags=(0.2,), restart_s=(0.2, 1.0)) as s:
        body = _wait(s, lambda st, b: st == 200, "the pool")
        first = body["workers"][0]["pid"]
        os.kill(first, signal.SIGKILL)
        body = _wait(s, lambda st, b: b["workers"][0]["state"] == "starting"
                     and b["workers"][0]["pid"] not in (None, first), "a replacement")  # fmt: skip
        replacement = body["workers"][0]["pid"]
        os.kill(replacement, signal.SIGKILL)  # while it loads the models
        status, body = _health(s)
        assert status == 503 and body["status"] == "degraded"
        body = _wait(s, lambda st, b: st == 200, "the pool back to full size")
        assert body["status"] == "ok" and all(w["state"] == "ready" for w in body["workers"])
        assert body["workers"][0]["pid"] not in (first, replacement) and body["restarts"] >= 2
        messages = [r.getMessage() for r in records]
        assert any("could not load the models" in m and "trying again in" in m for m in messages)

        # both at once: nothing left to serve, then everything back
        for w in body["workers"]:
            os.kill(w["pid"], signal.SIGKILL)
        _wait(s, lambda st, b: not any(w["alive"] for w in b["workers"]), "both gone", 10)
        status, answer, headers = http(s.url + "/v1/speak", {"text": TEXT})
        if not any(w["alive"] for w in _health(s)[1]["workers"]):  # still none: deterministic
            assert status == 503 and "restarting" in answer["error"]
            assert headers["Retry-After"] == "1"
        body = _wait(s, lambda st, b: st == 200, "both workers back")
        assert all(w["state"] == "ready" for w in body["workers"])
        with connect(s, "/v1/stream") as ws:
            ws.send(json.dumps(START))
            assert json.loads(ws.recv(timeout=30))["ready"]
        assert http(s.url + "/v1/speak", {"text": TEXT})[0] == 200
    assert not [r for r in records if r.name == "asyncio" and r.levelno >= logging.ERROR]


# --- 3. hosts and origins


def test_dns_rebinding_and_foreign_origins_are_refused(server):
    port = server.port
    evil = {"Host": f"evil.example:{port}", "Origin": f"http://evil.example:{port}"}
    for method, path, body in (("POST", "/v1/speak", {"text": TEXT}), ("GET", "/healthz", None),
                               ("GET", "/", None), ("GET", "/static/page.js", None)):  # fmt: skip
        status, answer, _ = http(server.url + path, body, method=method, headers=evil)
        assert status == 421, (path, status)
        assert (
            "Host 'evil.example:" in answer["error"]
            and "not a name of this server" in answer["error"]
        )
    sock = socket.create_connection(("127.0.0.1", port))
    with ws_connect(f"ws://evil.example:{port}/v1/stream", sock=sock,
                    origin=f"http://evil.example:{port}") as ws:  # fmt: skip
        messages, code, reason = drain(ws, timeout=10)
    assert code == 1008 and "misdirected" in reason and messages[0]["code"] == 1008

    # the names a loopback server answers to, on any port (a forwarded one), with no Origin
    for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}", "localhost:9999",
                 f"agent.lan:{port}", f"LOCALHOST.:{port}"):  # fmt: skip
        assert http(server.url + "/healthz", headers={"Host": host})[0] == 200, host
    # origins: this server itself (scheme, name and port), never just "same as Host"
    own = [f"http://127.0.0.1:{port}", f"http://localhost:{port}", f"http://agent.lan:{port}",
           f"http://[::1]:{port}"]  # fmt: skip
    for origin in own:
        status, _, _ = http(server.url + "/healthz", headers={"Origin": origin})
        assert status == 200, origin
    foreign = [f"https://127.0.0.1:{port}", f"http://127.0.0.1:{port + 1}", "http://127.0.0.1",
               f"ws://127.0.0.1:{port}", "null", f"http://evil.example:{port}",
               f"http://127.0.0.1.evil.example:{port}", "http://localhost:9999"]  # fmt: skip
    for origin in foreign:  # the last one even with its own (allowed, forwarded) Host
        host = {"Host": "localhost:9999"} if "9999" in origin else {}
        status, answer, _ = http(server.url + "/healthz", headers={"Origin": origin, **host})
        assert status == 403 and f"origin {origin} is not allowed" in answer["error"], origin
    with connect(server, "/v1/stream", origin=f"https://127.0.0.1:{port}") as ws:
        messages, code, reason = drain(ws, timeout=10)
    assert code == 1008 and "is not allowed" in reason


# --- 4. one JSON decoder at every door


def _ws_error(server, path: str, first: str) -> tuple[int, str]:
    with connect(server, path) as ws:
        ws.send(first)
        messages, code, reason = drain(ws, timeout=30)
    assert messages and messages[-1]["code"] == code, messages
    return code, messages[-1]["error"]


HUGE = '{"sample_rate": 1' + "0" * 400 + "}"
DEEP = "[" * 100_000 + "]" * 100_000  # 200 kB, under the message limit


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (HUGE, "sample_rate: the integer 100000000000...000000 (401 characters) is out of range"),
        (DEEP, "nests arrays or objects deeper than 32 levels"),
        ('{"sample_rate": 16000, "expressiveness": NaN}', "expressiveness: NaN is not a JSON"),
        ('{"sample_rate": 1e999}', "sample_rate: the number 1e999 overflows"),
        ('{"sample_rate": 16000, "sample_rate": 8000}', "'sample_rate' appears twice"),
    ],
)
def test_json_past_the_limits_is_refused_with_one_log_line(server, records, text, words):
    code, message = _ws_error(server, "/v1/stream", text)
    assert code == 1007 and words in message
    status, answer, _ = http(server.url + "/v1/speak", raw=text.encode())
    assert status == 400 and words in answer["error"]
    with connect(server, "/v1/stream") as ws:  # as a control message, too
        ws.send(json.dumps(START))
        ws.recv(timeout=30)
        ws.send(text if text[0] == "{" else '{"end": ' + text + "}")
        messages, code, reason = drain(ws, timeout=30)
    assert code == 1007 and (words in messages[-1]["error"] or "deeper" in messages[-1]["error"])
    time.sleep(0.2)
    service = [r for r in records if r.name in ("hmjax.serve", "uvicorn.error")]
    assert len(service) == 3, [r.getMessage() for r in service]
    assert all(r.levelno == logging.WARNING and r.exc_info is None for r in service)
    assert not any("Traceback" in r.getMessage() for r in service)
    assert _health(server)[0] == 200


def test_text_that_is_not_unicode_is_422_and_1007_naming_the_field(server):
    body = '{"text": "hello \\ud800 world"}'
    status, answer, _ = http(server.url + "/v1/speak", raw=body.encode())
    words = "text: a lone surrogate (\\ud800) at character 6 is not Unicode text"
    assert status == 422 and answer["error"] == words
    assert _ws_error(server, "/v1/speak-stream", body) == (1007, words)
    status, answer, _ = http(server.url + "/v1/speak", raw=b'{"text": "caf\xe9"}')  # latin-1
    assert status == 400 and "not UTF-8" in answer["error"]
    status, body, _ = http(server.url + "/v1/speak", raw=b'{"text": "Hi \\ud83d\\ude00."}')
    assert status == 200  # a surrogate pair is an ordinary character


# --- 5. media type, one message per field, JSON everywhere


def test_the_media_type_is_checked_exactly(server):
    body = json.dumps({"text": TEXT}).encode()
    for kind in ("application/jsonfoo", "application/json-seq", "text/json", "",
                 "application/json; charset=latin-1", "multipart/form-data"):  # fmt: skip
        status, answer, _ = http(server.url + "/v1/speak", raw=body, headers={"Content-Type": kind})
        assert status == 415 and "application/json" in answer["error"], kind
    for kind in ("application/json", "Application/JSON", "application/json; charset=UTF-8",
                 'application/json;charset="utf-8"'):  # fmt: skip
        status, _, _ = http(server.url + "/v1/speak", raw=body, headers={"Content-Type": kind})
        assert status == 200, kind


@pytest.mark.parametrize(
    "fields",
    [
        {"expressiveness": float("nan")},
        {"expressiveness": -1},
        {"expressiveness": 99},
        {"expressiveness": "loud"},
        {"expressiveness": True},
        {"voice": "male"},
        {"voice": 7},
        {"volume": 3},
        {"text": 42},
        {"text": "   ..."},
        {"text": "x" * 3000},
    ],
    ids=str,
)
def test_one_message_per_field_at_every_door(server, fields):
    request = json.dumps({"text": TEXT, **fields})  # NaN is written as NaN
    status, answer, _ = http(server.url + "/v1/speak", raw=request.encode())
    assert status in (400, 413, 422), answer
    code, message = _ws_error(server, "/v1/speak-stream", request)
    allowed = "; allowed"  # the allowed fields of an unknown one differ by door
    assert message.split(allowed)[0] == answer["error"].split(allowed)[0] and code in (1007, 1009)
    named = next(iter(fields)) if "volume" not in fields else "unknown field"
    assert named in message and "--" not in message  # the API's name, not a CLI flag's


def test_every_error_body_is_json(server):
    for path, method in (("/static/nothing.js", "GET"), ("/nowhere", "GET"),
                         ("/static/../app.py", "GET"), ("/v1/speak", "GET"),
                         ("/healthz", "POST")):  # fmt: skip
        status, answer, headers = http(server.url + path, method=method)
        assert status in (404, 405) and headers["Content-Type"] == "application/json", path
        assert path.split("/")[-1] in answer["error"] or "not found" in answer["error"]
