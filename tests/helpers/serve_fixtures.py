"""A real ``hmjax serve`` on a free loopback port, serving a small TTS model, and clients."""

from __future__ import annotations

import json
from contextlib import contextmanager
from pathlib import Path

import pytest

from helpers.optional_tools import require_tts_wheels
from helpers.speak_fixtures import train_female_model
from helpers.study_fixtures import request
from hmjax.serve import ServeConfig, Server


@pytest.fixture(scope="session")
def serve_model(tmp_path_factory) -> Path:
    """A 4-state speak model of the ``female`` voice (espeak:en-us+f3)."""
    require_tts_wheels()
    return train_female_model(tmp_path_factory.mktemp("serve-model") / "C-test.npz")


@contextmanager
def running_server(model: Path, **options):
    """A :class:`hmjax.serve.Server` of ``model`` on 127.0.0.1 (``options``: more
    :class:`~hmjax.serve.ServeConfig` fields); ``.url`` is ``http://127.0.0.1:PORT``."""
    config = ServeConfig(port=0, voices=(), models=(str(model),), **options)
    with Server(config) as server:
        yield server


def http(url: str, body=None, **options):
    """One request (:func:`study_fixtures.request`, with a longer timeout for TTS)."""
    return request(url, body, **{"timeout": 60, **options})


def ws_url(server, path: str) -> str:
    return server.url.replace("http://", "ws://", 1) + path


def connect(server, path: str, **options):
    """A sync ``websockets`` client of ``path`` on ``server`` (no message size limit)."""
    from websockets.sync.client import connect as ws_connect

    return ws_connect(ws_url(server, path), max_size=None, open_timeout=30, **options)


def drain(ws, timeout: float = 60) -> tuple[list, int | None, str]:
    """Every message until the server closes: ``(messages, close code, close reason)``;
    JSON text is parsed, binary kept as bytes."""
    from websockets.exceptions import ConnectionClosed

    messages = []
    try:
        while True:
            m = ws.recv(timeout=timeout)
            messages.append(json.loads(m) if isinstance(m, str) else m)
    except ConnectionClosed:
        pass
    return messages, ws.close_code, ws.close_reason


def frames_of(messages) -> tuple[list[float], list[list[float]]]:
    """``(t0 of each frames message, all angle rows)``."""
    t0 = [m["t0"] for m in messages if isinstance(m, dict) and "angles" in m]
    rows = [r for m in messages if isinstance(m, dict) and "angles" in m for r in m["angles"]]
    return t0, rows
