"""``hmjax serve`` end to end on a real loopback server: every endpoint against the library
computing the same thing in-process, the OpenAPI document against the real responses, the
CLI as a process."""

from __future__ import annotations

import base64
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf
from helpers.serve_fixtures import connect, drain, frames_of, http, running_server, serve_model  # noqa: F401
from jsonschema import Draft202012Validator

from hmjax.data.features.prosody import frame_count
from hmjax.data.tts.voices import resolve_voice
from hmjax.jdbn.synthesis import neutral_pose
from hmjax.live.agent import load_speak_model
from hmjax.live.agent.motion import expressive, head_motion, speech_features
from hmjax.live.stream import HeadMotionStream
from hmjax.live.stream.speak import spoken_audio

TEXT = "Could you please tell me where the station is?"
ROUNDING = 5e-5 + 1e-6  # angles travel rounded to 1e-4 degrees


@pytest.fixture(scope="module")
def server(serve_model):  # noqa: F811
    with running_server(serve_model, warm_lags=(0.2,)) as s:
        yield s


@pytest.fixture(scope="module")
def speech():
    """One TTS utterance as int16 PCM (espeak's output varies between calls: made once)."""
    return spoken_audio(TEXT, resolve_voice("female"))


def _reference(model_path, pcm, rate, chunk: int, lag_s=0.2, expressiveness=1.0):
    s = HeadMotionStream(str(model_path), lag_s=lag_s, expressiveness=expressiveness)
    out = [s.push(pcm[i : i + chunk], rate) for i in range(0, len(pcm), chunk)]
    return np.concatenate([*out, s.flush()])


def _stream(server, pcm, rate, chunk: int, *, lag_s=0.2, controls=None, **start):
    """Stream ``pcm`` over ``/v1/stream``; ``controls``: {chunk index: control message}."""
    with connect(server, "/v1/stream") as ws:
        ws.send(json.dumps({"sample_rate": rate, "lag_s": lag_s, **start}))
        ready = json.loads(ws.recv(timeout=60))
        for k, i in enumerate(range(0, len(pcm), chunk)):
            if controls and k in controls:
                ws.send(json.dumps(controls[k]))
            ws.send(pcm[i : i + chunk].astype("<i2").tobytes())
        ws.send(json.dumps({"end": True}))
        messages, code, reason = drain(ws)
    return ready, messages, code, reason


def _schema(spec: dict, name: str):
    return Draft202012Validator({**spec, "$ref": f"#/components/schemas/{name}"})


def test_healthz_lists_the_model_and_matches_the_openapi_document(server, serve_model):  # noqa: F811
    status, health, _ = http(server.url + "/healthz")
    assert status == 200 and health["status"] == "ok"
    assert [m["voice"] for m in health["models"]] == ["espeak:en-us+f3"]
    assert health["models"][0]["aliases"] == ["female"]
    assert health["models"][0]["name"] == serve_model.name
    assert health["default_voice"] == "espeak:en-us+f3" and health["streams"] == 0
    status, spec, _ = http(server.url + "/openapi.json")
    assert status == 200 and spec["openapi"].startswith("3.1")
    assert set(spec["paths"]) == {"/healthz", "/v1/speak", "/openapi.json"}
    _schema(spec, "Health").validate(health)
    with pytest.raises(Exception, match="status"):
        _schema(spec, "Health").validate({**health, "status": "starting"})


def test_speak_returns_the_offline_motion_of_the_audio_it_returns(server, serve_model):  # noqa: F811
    status, body, _ = http(server.url + "/v1/speak", {"text": TEXT, "expressiveness": 1.5})
    assert status == 200, body
    status, spec, _ = http(server.url + "/openapi.json")
    _schema(spec, "SpeakResponse").validate(body)
    pcm, rate = sf.read(io.BytesIO(base64.b64decode(body["audio_wav_base64"])), dtype="int16")
    info = sf.info(io.BytesIO(base64.b64decode(body["audio_wav_base64"])))
    assert info.subtype == "PCM_16" and info.channels == 1 and rate == body["sample_rate"]
    assert body["duration_s"] == pytest.approx(len(pcm) / rate)
    model = load_speak_model(serve_model)
    speech_ = speech_features(pcm / 32768.0, rate, model)
    expected = expressive(model, head_motion(model, speech_, 4.0), 4.0, 1.5)
    angles = np.asarray(body["angles"])
    assert angles.shape == expected.shape == (body["frames"], 3)
    assert len(angles) == len(speech_)
    np.testing.assert_allclose(angles, expected, atol=ROUNDING)
    assert angles.std(0).min() > 0.01  # it moves

    status, still, _ = http(server.url + "/v1/speak", {"text": TEXT, "expressiveness": 0})
    assert status == 200
    np.testing.assert_allclose(
        still["angles"], np.broadcast_to(neutral_pose(model.params), (still["frames"], 3)),
        atol=ROUNDING,
    )  # fmt: skip


def test_speak_errors_are_json_and_match_the_document(server):
    status, spec, _ = http(server.url + "/openapi.json")
    cases = [
        ({"text": TEXT, "voice": "male"}, 422, "not served here"),
        ({"text": TEXT, "volume": 3}, 422, "unknown field"),
        ({"voice": "female"}, 422, "missing field"),
        ({"text": TEXT, "expressiveness": 11}, 422, "expressiveness"),
        ({"text": TEXT, "expressiveness": "loud"}, 422, "expressiveness"),
        ({"text": "   ...  "}, 422, "word"),
        ({"text": 42}, 422, "text must be a string"),
    ]
    for body, code, words in cases:
        status, answer, _ = http(server.url + "/v1/speak", body)
        assert status == code and words in answer["error"], (body, status, answer)
        _schema(spec, "Error").validate(answer)
        assert str(status) in spec["paths"]["/v1/speak"]["post"]["responses"]
    status, answer, _ = http(server.url + "/v1/speak", raw=b"{not json")
    assert status == 400 and "not JSON" in answer["error"]
    status, answer, _ = http(server.url + "/v1/speak", raw=b"[1, 2]")
    assert status == 400 and "object" in answer["error"]
    status, answer, _ = http(
        server.url + "/v1/speak", raw=b'{"text": "hi"}', headers={"Content-Type": "text/plain"}
    )
    assert status == 415 and "application/json" in answer["error"]
    status, _, _ = http(server.url + "/v1/speak")  # GET
    assert status == 405


@pytest.mark.parametrize("chunk_s", [0.02, 0.0137, 1.0])
def test_stream_equals_the_library_stream_for_any_chunking(server, serve_model, speech, chunk_s):  # noqa: F811
    pcm, rate = speech
    chunk = round(chunk_s * rate)
    ready, messages, code, reason = _stream(server, pcm, rate, chunk)
    assert code == 1000, reason
    assert ready["ready"] and ready["sample_rate"] == rate and ready["fps"] == 120
    assert ready["latency_s"] <= 0.2 and ready["voice"] == "espeak:en-us+f3"
    t0, rows = frames_of(messages)
    # messages follow each other without gaps or overlaps
    sizes = [len(m["angles"]) for m in messages if "angles" in m]
    assert t0 == pytest.approx(np.concatenate([[0], np.cumsum(sizes)[:-1]]) / 120, abs=1e-6)
    assert len(rows) == frame_count(len(pcm), rate)
    end = messages[-1]
    assert end["end"] is True and end["frames"] == len(rows) and end["samples"] == len(pcm)
    assert end["compute_ms"]["count"] == -(-len(pcm) // chunk)
    expected = _reference(serve_model, pcm, rate, round(0.02 * rate))
    np.testing.assert_allclose(rows, expected, atol=ROUNDING)


def test_stream_expressiveness_control_applies_to_the_following_frames(server, speech):
    pcm, rate = speech
    chunk = round(0.02 * rate)
    ready, messages, code, _ = _stream(
        server, pcm, rate, chunk, controls={60: {"expressiveness": 0}}
    )
    assert code == 1000
    free, rows = _stream(server, pcm, rate, chunk)[1], frames_of(messages)[1]
    free_rows = frames_of(free)[1]
    # frames out before the control are as without it; the last ones are the neutral pose
    before = next(i for i, m in enumerate(messages) if "angles" in m and m["t0"] > 0)
    assert before < 60
    n = sum(len(m["angles"]) for m in messages[:before])
    np.testing.assert_allclose(rows[:n], free_rows[:n], atol=ROUNDING)
    np.testing.assert_allclose(rows[-100:], np.broadcast_to(ready["neutral"], (100, 3)), atol=1e-4)
    assert np.abs(np.asarray(free_rows[-100:]) - ready["neutral"]).max() > 0.01


def test_speak_stream_interleaves_audio_and_the_frames_of_that_audio(server, serve_model):  # noqa: F811
    with connect(server, "/v1/speak-stream") as ws:
        ws.send(json.dumps({"text": TEXT, "chunk_ms": 50, "lag_s": 0.2}))
        messages, code, reason = drain(ws)
    assert code == 1000, reason
    ready, end = messages[0], messages[-1]
    assert ready["ready"] and ready["text"] == TEXT
    audio = [m for m in messages if isinstance(m, bytes)]
    pcm = np.frombuffer(b"".join(audio), "<i2")
    rate = ready["sample_rate"]
    assert len(pcm) == ready["samples"] == end["samples"]
    assert ready["duration_s"] == pytest.approx(len(pcm) / rate)
    step = round(0.05 * rate)
    assert [len(a) // 2 for a in audio[:-1]] == [step] * (len(audio) - 1)
    t0, rows = frames_of(messages)
    assert len(rows) == end["frames"] == frame_count(len(pcm), rate)
    # frames start arriving before the audio has all been sent
    kinds = [
        "audio" if isinstance(m, bytes) else "frames"
        for m in messages
        if not isinstance(m, dict) or "angles" in m
    ]
    assert kinds.index("frames") < len(kinds) - 1 - kinds[::-1].index("audio")
    np.testing.assert_allclose(rows, _reference(serve_model, pcm, rate, step), atol=ROUNDING)


def test_speak_stream_paced_takes_the_audio_duration(server):
    with connect(server, "/v1/speak-stream") as ws:
        ws.send(json.dumps({"text": "Hello there.", "pace": True, "chunk_ms": 20}))
        ready = json.loads(ws.recv(timeout=60))
        tick = time.perf_counter()
        messages, code, _ = drain(ws)
        elapsed = time.perf_counter() - tick
    assert code == 1000 and messages[-1]["end"]
    assert elapsed >= ready["duration_s"] - 0.03  # never faster than real time


def test_concurrent_streams_do_not_disturb_each_other(server, serve_model, speech):  # noqa: F811
    pcm, rate = speech
    chunk = round(0.02 * rate)
    results = [None] * 3

    def run(k):
        lag = (0.2, 0.3, 0.2)[k]
        results[k] = _stream(server, pcm, rate, chunk, lag_s=lag)

    threads = [threading.Thread(target=run, args=(k,)) for k in range(3)]
    [t.start() for t in threads]
    [t.join(120) for t in threads]
    for k, lag in enumerate((0.2, 0.3, 0.2)):
        assert results[k][2] == 1000
        expected = _reference(serve_model, pcm, rate, chunk, lag_s=lag)
        np.testing.assert_allclose(frames_of(results[k][1])[1], expected, atol=ROUNDING)


def test_page_and_static_files_are_served(server):
    status, page, headers = http(server.url + "/")
    assert status == 200 and headers["Content-Type"].startswith("text/html")
    assert b"<html" in page.lower()
    status, _, _ = http(server.url + "/static/../app.py")
    assert status == 404
    status, _, _ = http(server.url + "/static/no-such-file.js")
    assert status == 404


def _cli(*args, env=None):
    return subprocess.Popen(
        [sys.executable, "-m", "hmjax.cli", "serve", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip


@pytest.mark.slow
def test_cli_serves_until_sigterm(serve_model):  # noqa: F811
    proc = _cli("--model", str(serve_model), "--port", "0", "--quiet")
    try:
        url = None
        for line in proc.stdout:
            if line.startswith("hmjax serve: http://"):
                url = line.split()[2].rstrip("/")
                break
        assert url is not None, proc.stderr.read()
        status, health, _ = http(url + "/healthz")
        assert status == 200 and health["models"][0]["name"] == serve_model.name
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0
    finally:
        proc.kill()
        proc.wait()


def test_cli_refuses_a_non_loopback_host_without_a_token(serve_model):  # noqa: F811
    env = {k: v for k, v in os.environ.items() if k != "HMJAX_TOKEN"}
    proc = _cli("--model", str(serve_model), "--host", "0.0.0.0", env=env)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert "not a loopback address" in err and "--token" in err


def test_readme_python_client_streams_a_wav(server, speech, tmp_path):
    """The README's client, run as written, against the server."""
    readme = (Path(__file__).parents[2] / "README.md").read_text()
    code = readme.split("```python\n# client.py:", 1)[1].split("```", 1)[0]
    pcm, rate = speech
    wav = tmp_path / "speech.wav"
    sf.write(wav, pcm, rate, subtype="PCM_16")
    done = subprocess.run(
        [sys.executable, "-c", "# client.py:" + code, server.url, str(wav)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert (
        lines[0].startswith("ready:") and lines[-1] == f"done: {frame_count(len(pcm), rate)} frames"
    )
    times = [float(x.split()[0]) for x in lines[1:-1]]
    assert len(times) == frame_count(len(pcm), rate)
    np.testing.assert_allclose(times, np.arange(len(times)) / 120, atol=1e-3)


def test_cli_names_a_bad_model_file(tmp_path):
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"not a model")
    for path in (bad, tmp_path / "missing.npz"):
        proc = _cli("--model", str(path), "--port", "0", "--quiet")
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 2, err
        assert "hmjax serve: error:" in err and path.name in err
