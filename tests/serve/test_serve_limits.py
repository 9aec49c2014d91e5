"""``hmjax serve`` under bad input and abuse, on a real loopback server: every bad message
gets its close code and reason (or HTTP status), the server stays healthy, and a stream
running beside them is unaffected (its frames equal a stream alone)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import threading
import time

import numpy as np
import pytest
from helpers.serve_fixtures import connect, drain, frames_of, http, running_server, serve_model  # noqa: F401
from websockets.exceptions import ConnectionClosed, InvalidStatus

from hmjax.data.tts.voices import resolve_voice
from hmjax.live.stream import HeadMotionStream
from hmjax.live.stream.speak import spoken_audio
from hmjax.serve import Limits, ServeConfig, ServeError

LIMITS = Limits(
    max_streams=4, idle_s=1.0, max_text_chars=60, max_message_bytes=64 << 10, max_body_bytes=2048
)
TOKEN = "s3cret-token-for-tests"
RATE = 16000


@pytest.fixture(scope="module")
def server(serve_model):  # noqa: F811
    with running_server(serve_model, limits=LIMITS, warm_lags=(0.2,)) as s:
        yield s


@pytest.fixture(scope="module")
def pcm():
    """A TTS sentence at 16 kHz as int16."""
    import librosa

    samples, rate = spoken_audio("Hello there, how are you doing today?", resolve_voice("female"))
    x = librosa.resample(samples / 32768.0, orig_sr=rate, target_sr=RATE)
    return np.round(np.clip(x, -1, 1 - 2**-15) * 32767).astype(np.int16)


def _closed(server, path: str, first, then=(), **options) -> tuple[list, int, str]:
    """Open ``path``, send ``first`` then each of ``then``; what came back until the close."""
    with connect(server, path, **options) as ws:
        for message in [first, *then]:
            try:
                ws.send(message if isinstance(message, bytes | str) else json.dumps(message))
            except ConnectionClosed:
                break
        return drain(ws, timeout=30)


def _error_then_close(result, code: int, words: str) -> None:
    messages, close_code, reason = result
    assert close_code == code, (close_code, reason, messages)
    assert words in reason, reason
    errors = [m for m in messages if isinstance(m, dict) and "error" in m]
    assert errors and errors[-1]["code"] == code and words in errors[-1]["error"]


def _healthy(server) -> None:
    for _ in range(100):  # a closed stream's slot is released right after its close
        status, health, _ = http(server.url + "/healthz")
        assert status == 200 and health["status"] == "ok"
        if health["streams"] == 0:
            return
        time.sleep(0.05)
    raise AssertionError(f"{health['streams']} streams still counted")


class _Bystander(threading.Thread):
    """A good stream paced over the bad ones; its frames are compared to a stream alone."""

    def __init__(self, server, pcm):
        super().__init__(daemon=True)
        self.server, self.pcm, self.result = server, pcm, None

    def run(self):
        with connect(self.server, "/v1/stream") as ws:
            ws.send(json.dumps({"sample_rate": RATE}))
            ws.recv(timeout=30)
            for i in range(0, len(self.pcm), 320):
                ws.send(self.pcm[i : i + 320].tobytes())
                time.sleep(0.01)
            ws.send(json.dumps({"end": True}))
            self.result = drain(ws)


def _alone(serve_model, pcm):  # noqa: F811
    s = HeadMotionStream(str(serve_model), lag_s=0.2)
    return np.concatenate([*(s.push(pcm[i : i + 320], RATE) for i in range(0, len(pcm), 320)),
                           s.flush()])  # fmt: skip


START = {"sample_rate": RATE}
BAD = [
    # (path, first message, then, close code, words in the reason)
    ("/v1/stream", START, ["hello"], 1003, "expected binary int16 PCM"),
    ("/v1/stream", START, ['{"volume": 2}'], 1003, "expected binary int16 PCM"),
    ("/v1/stream", START, [{"end": False}], 1007, '"end" must be true'),
    ("/v1/stream", START, [{"end": True, "louder": 1}], 1007, "unknown control"),
    ("/v1/stream", START, [{"expressiveness": -1}], 1007, "expressiveness"),
    ("/v1/stream", START, [b"\x00\x01\x02"], 1007, "not a whole number of int16"),
    ("/v1/stream", START, [b"\x00" * (10 << 20)], 1009, "10485760 bytes is over the limit"),
    ("/v1/stream", START, ["x" * (100 << 10)], 1009, "102400 bytes is over the limit"),
    ("/v1/stream", START, [b"\x00\x00" * 400, {"end": True}], 1007, "too short"),
    ("/v1/stream", b"\x00\x00", [], 1003, "first message must be a JSON text"),
    ("/v1/stream", "{oops", [], 1007, "not JSON"),
    ("/v1/stream", "[16000]", [], 1007, "JSON object"),
    ("/v1/stream", {}, [], 1007, "missing field(s) ['sample_rate']"),
    ("/v1/stream", {"sample_rate": 16000.5}, [], 1007, "whole number"),
    ("/v1/stream", {"sample_rate": "16000"}, [], 1007, "whole number"),
    ("/v1/stream", {"sample_rate": 0}, [], 1007, "whole number"),
    ("/v1/stream", {"sample_rate": 4000}, [], 1007, "below the 8000 Hz"),
    ("/v1/stream", {"sample_rate": 10**9}, [], 1007, "over the 192000 Hz"),
    ("/v1/stream", {"sample_rate": True}, [], 1007, "whole number"),
    ("/v1/stream", {"sample_rate": RATE, "lag_s": 0.05}, [], 1007, "lag_s"),
    ("/v1/stream", {"sample_rate": RATE, "lag_s": 5}, [], 1007, "lag_s must be in [0, 2]"),
    ("/v1/stream", {"sample_rate": RATE, "voice": "male"}, [], 1007, "not served here"),
    ("/v1/stream", {"sample_rate": RATE, "voice": "nobody:x"}, [], 1007, "nobody"),
    ("/v1/stream", {"sample_rate": RATE, "gain": 2}, [], 1007, "unknown field(s) ['gain']"),
    ("/v1/stream", {"sample_rate": RATE, "expressiveness": 99}, [], 1007, "expressiveness"),
    ("/v1/speak-stream", {"text": "x" * 61}, [], 1009, "over the limit of 60"),
    ("/v1/speak-stream", {"text": "..."}, [], 1007, "word"),
    ("/v1/speak-stream", {"text": "Hi.", "chunk_ms": 5}, [], 1007, "chunk_ms"),
    ("/v1/speak-stream", {"text": "Hi.", "pace": "yes"}, [], 1007, "pace"),
    ("/v1/speak-stream", {"text": "Hi there.", "x": 1}, [], 1007, "unknown field"),
]


def test_bad_messages_get_their_close_codes_and_others_are_unaffected(server, serve_model, pcm):  # noqa: F811
    bystander = _Bystander(server, pcm)
    bystander.start()
    for path, first, then, code, words in BAD:
        _error_then_close(_closed(server, path, first, then), code, words)
    bystander.join(60)
    _healthy(server)
    messages, code, _ = bystander.result
    assert code == 1000
    np.testing.assert_allclose(frames_of(messages)[1], _alone(serve_model, pcm), atol=6e-5)


def test_speak_stream_rejects_audio_from_the_client(server):
    result = _closed(server, "/v1/speak-stream", {"text": "Hello there, how are you today?",
                                                   "pace": True}, [b"\x00\x00"])  # fmt: skip
    _error_then_close(result, 1003, "takes no audio")
    _healthy(server)


def test_idle_stream_is_closed(server):
    with connect(server, "/v1/stream") as ws:
        ws.send(json.dumps(START))
        ws.recv(timeout=10)
        tick = time.perf_counter()
        _error_then_close(drain(ws, timeout=10), 4408, "idle: no message for 1 s")
        assert time.perf_counter() - tick >= 0.9
    with connect(server, "/v1/stream") as ws:  # silent from the start, too
        _error_then_close(drain(ws, timeout=10), 4408, "idle")
    _healthy(server)


def test_stream_limit_and_the_slot_coming_back(server):
    with contextlib.ExitStack() as stack:
        for _ in range(LIMITS.max_streams):
            ws = stack.enter_context(connect(server, "/v1/stream"))
            ws.send(json.dumps(START))
            assert json.loads(ws.recv(timeout=10))["ready"]
        with connect(server, "/v1/stream") as extra:
            _error_then_close(drain(extra, timeout=10), 1013, "busy: 4 streams are open")
        status, health, _ = http(server.url + "/healthz")
        assert health["streams"] == LIMITS.max_streams
    _healthy(server)
    with connect(server, "/v1/stream") as ws:
        ws.send(json.dumps(START))
        assert json.loads(ws.recv(timeout=10))["ready"]


def test_client_vanishing_mid_stream_frees_its_slot(server, serve_model, pcm):  # noqa: F811
    bystander = _Bystander(server, pcm)
    bystander.start()
    for path, first in [
        ("/v1/stream", START),
        ("/v1/speak-stream", {"text": "Hello, how are you?", "pace": True}),
    ]:  # noqa: E501
        with connect(server, path) as ws:
            ws.send(json.dumps(first))
            ws.recv(timeout=30)
            if path == "/v1/stream":
                ws.send(pcm[: len(pcm) // 2].tobytes())
            ws.socket.shutdown(socket.SHUT_RDWR)  # no close handshake
            ws.socket.close()
    _healthy(server)
    bystander.join(60)
    assert bystander.result[1] == 1000
    np.testing.assert_allclose(
        frames_of(bystander.result[0])[1], _alone(serve_model, pcm), atol=6e-5
    )


def test_http_limits(server):
    status, answer, _ = http(server.url + "/v1/speak", {"text": "y" * 61})
    assert status == 413 and "over the limit of 60" in answer["error"]
    status, answer, _ = http(server.url + "/v1/speak", raw=b'{"text": "' + b"z" * 3000 + b'"}')
    assert status == 413 and "request body over 2048 bytes" in answer["error"]
    status, health, _ = http(server.url + "/healthz")
    assert status == 200


# --- token, origins, CORS


def test_a_non_loopback_host_needs_a_token():
    with pytest.raises(ServeError, match="not a loopback address"):
        ServeConfig(host="0.0.0.0")
    with pytest.raises(ServeError, match="at least 8"):
        ServeConfig(token="short")
    assert ServeConfig(host="0.0.0.0", token=TOKEN).token == TOKEN
    assert ServeConfig(host="::1").host == "::1"


@pytest.fixture(scope="module")
def guarded(serve_model):  # noqa: F811
    with running_server(serve_model, host="0.0.0.0", token=TOKEN, warm_lags=(0.2,),
                        cors=("https://agents.example",)) as s:  # fmt: skip
        yield s


def test_token_is_checked_on_every_request(guarded):
    url = guarded.url
    for headers in ({}, {"Authorization": "Bearer wrong-token-123"}):
        for path in ("/healthz", "/", "/openapi.json", "/static/page.js"):
            status, answer, hdrs = http(url + path, headers=headers)
            assert status == 401 and "unauthorized" in answer["error"], path
            assert hdrs["WWW-Authenticate"] == "Bearer"
        status, answer, _ = http(url + "/v1/speak", {"text": "Hi."}, headers=headers)
        assert status == 401
    assert "needs a token" in http(url + "/healthz")[1]["error"]
    assert (
        "wrong token"
        in http(url + "/healthz", headers={"Authorization": "Bearer nope"})[1]["error"]
    )
    assert http(url + "/healthz", headers={"Authorization": f"Bearer {TOKEN}"})[0] == 200
    assert http(url + f"/healthz?token={TOKEN}")[0] == 200
    # the page with ?token= sets the cookie that its own requests carry
    status, _, hdrs = http(url + f"/?token={TOKEN}")
    cookie = hdrs["Set-Cookie"]
    assert status == 200 and cookie.startswith(f"hmjax_token={TOKEN};")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    assert http(url + "/healthz", headers={"Cookie": f"hmjax_token={TOKEN}"})[0] == 200
    assert http(url + "/healthz", headers={"Cookie": "hmjax_token=stolen-guess"})[0] == 401


def test_token_on_websockets(guarded, pcm):
    for options in ({}, {"additional_headers": {"Authorization": "Bearer wrong-token-123"}}):
        _error_then_close(_closed(guarded, "/v1/stream", START, **options), 1008, "unauthorized")
        _error_then_close(_closed(guarded, "/v1/speak-stream", {"text": "Hi."}, **options),
                          1008, "unauthorized")  # fmt: skip
    for options in (
        {"additional_headers": {"Authorization": f"Bearer {TOKEN}"}},
        {"additional_headers": {"Cookie": f"hmjax_token={TOKEN}"}},
    ):
        messages, code, _ = _closed(guarded, "/v1/stream", START, [pcm.tobytes(), {"end": True}],
                                    **options)  # fmt: skip
        assert code == 1000 and messages[-1]["end"]
    from websockets.sync.client import connect as ws_connect

    url = guarded.url.replace("http", "ws") + f"/v1/stream?token={TOKEN}"
    with ws_connect(url) as ws:
        ws.send(json.dumps(START))
        assert json.loads(ws.recv(timeout=10))["ready"]


def test_foreign_origins_are_refused_unless_allowed(guarded, server):
    auth = {"Authorization": f"Bearer {TOKEN}"}
    status, answer, _ = http(server.url + "/v1/speak", {"text": "Hi."},
                             headers={"Origin": "https://evil.example"})  # fmt: skip
    assert status == 403 and "origin https://evil.example is not allowed" in answer["error"]
    _error_then_close(_closed(server, "/v1/stream", START, origin="https://evil.example"),
                      1008, "origin https://evil.example is not allowed")  # fmt: skip
    # same origin (the page itself) passes
    host = server.url.split("://")[1]
    assert http(server.url + "/healthz", headers={"Origin": f"http://{host}"})[0] == 200
    # --cors: the allowed origin passes and gets the CORS headers; preflight answered
    status, _, hdrs = http(
        guarded.url + "/healthz", headers={**auth, "Origin": "https://agents.example"}
    )
    assert status == 200 and hdrs["Access-Control-Allow-Origin"] == "https://agents.example"
    status, _, hdrs = http(guarded.url + "/v1/speak", method="OPTIONS", headers={
        "Origin": "https://agents.example", "Access-Control-Request-Method": "POST",
        "Access-Control-Request-Headers": "authorization,content-type"})  # fmt: skip
    assert status == 200 and "POST" in hdrs["Access-Control-Allow-Methods"]
    status, answer, _ = http(guarded.url + "/v1/speak", method="OPTIONS", headers={
        "Origin": "https://evil.example", "Access-Control-Request-Method": "POST"})  # fmt: skip
    assert status == 400 and "disallowed cors origin" in answer["error"]  # JSON too
    status, _, hdrs = http(server.url + "/healthz")
    assert "Access-Control-Allow-Origin" not in hdrs  # no CORS unless --cors
    with pytest.raises(InvalidStatus):  # not a WebSocket route
        connect(server, "/healthz")


def test_a_dead_worker_fails_only_its_streams_and_is_replaced(serve_model, pcm):  # noqa: F811
    with running_server(serve_model, workers=2, warm_lags=(0.2,)) as s:
        with connect(s, "/v1/stream") as a, connect(s, "/v1/stream") as b:
            for ws in (a, b):
                ws.send(json.dumps(START))
                ws.recv(timeout=30)
            workers = http(s.url + "/healthz")[1]["workers"]
            assert sorted(w["streams"] for w in workers) == [1, 1]  # one stream each
            victim = workers[0]["pid"]
            os.kill(victim, signal.SIGKILL)
            for ws in (a, b):
                for i in range(0, len(pcm), 320):
                    try:
                        ws.send(pcm[i : i + 320].tobytes())
                    except ConnectionClosed:
                        break
                with contextlib.suppress(ConnectionClosed):
                    ws.send(json.dumps({"end": True}))
            results = [drain(a), drain(b)]
        codes = sorted(r[1] for r in results)
        assert codes == [1000, 1011], [(r[1], r[2]) for r in results]
        failed = next(r for r in results if r[1] == 1011)
        assert "internal error: the worker process died" in failed[2]
        for _ in range(600):  # the replacement loads and compiles the models
            workers = http(s.url + "/healthz")[1]["workers"]
            if all(w["alive"] for w in workers) and victim not in [w["pid"] for w in workers]:
                break
            time.sleep(0.05)
        else:
            raise AssertionError(f"no replacement worker: {workers}")
        messages, code, _ = _closed(s, "/v1/stream", START, [pcm.tobytes(), {"end": True}])
        assert code == 1000
        np.testing.assert_allclose(frames_of(messages)[1], _alone(serve_model, pcm), atol=6e-5)
