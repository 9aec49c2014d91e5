"""The page of ``hmjax serve`` in a real headless Chromium (Debian's, driven by Playwright)
against a real server: the voices come from ``/healthz``, Speak streams audio that Web
Audio plays on one contiguous timeline, the three.js head turns with the streamed frames
in step with the audio clock (within 50 ms), with hmjax's rotation convention, and an
error from the server is shown and leaves the page usable.

Evidence is taken outside the page's own bookkeeping where it can be: an init script
records every ``AudioBufferSourceNode.start`` (when, offset, the buffer's length and
energy) and keeps the ``AudioContext``; Playwright records every WebSocket frame the page
sends and receives, so the frames the head is compared with are the server's, off the wire.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers.serve_fixtures import running_server, serve_model  # noqa: F401 (a fixture)
from helpers.study_fixtures import chromium, request

from hmjax.render.raster import rotation_matrices
from hmjax.serve import Limits

pytestmark = pytest.mark.slow

SENTENCE = (
    "Good morning! Let me tell you a short story about a curious little fox, "
    "who lived at the edge of a quiet forest and loved to listen to the wind."
)
MAX_TEXT_CHARS = 300
SYNC_TOLERANCE_S = 0.05
DISTINCT_DEG = 0.1  # a pose pins down its time if poses 50+ ms away all differ this much

INIT_JS = """(() => {
  const starts = [];
  window.__audioStarts = starts;
  const start = AudioBufferSourceNode.prototype.start;
  AudioBufferSourceNode.prototype.start = function (when = 0, offset = 0, duration) {
    const b = this.buffer;
    let energy = 0;
    if (b) for (const x of b.getChannelData(0)) energy += x * x;
    starts.push({when, offset, length: b ? b.length : 0, rate: b ? b.sampleRate : 0, energy,
                 now: this.context.currentTime});
    return start.apply(this, arguments);
  };
  const Base = window.AudioContext;
  window.AudioContext = class extends Base {
    constructor(...args) { super(...args); window.__audioContext = this; }
  };
})()"""

# One sample, taken in the animation frame right after the page's own (callbacks run in
# the order they were asked for, and the page asks for its next one inside its own), so
# the bone holds the pose the page computed for this frame's audio clock.
SAMPLE_JS = """(expr) => new Promise(resolve => {
  if (expr !== null) {
    const e = document.getElementById('expr');
    e.value = String(expr);
    e.dispatchEvent(new Event('input'));
  }
  requestAnimationFrame(() => {
  const h = window.hmjaxPage, c = window.__audioContext, st = window.__audioStarts;
  const before = c ? c.currentTime : null, playhead = h.playhead();
  resolve({playhead, rotation: h.headRotation(), matrix: h.headMatrix(),
           before, now: c ? c.currentTime : null, latency: c ? (c.outputLatency || 0) : 0,
           start: st.length ? st[0].when - st[0].offset : null, running: c && c.state,
           expr: Number(document.getElementById('expr').value), state: h.state,
           duration: h.ready && h.ready.duration_s});
  });
})"""


class Wire:
    """What the page sent and received on its WebSockets, in order."""

    def __init__(self, page):
        self.sent, self.texts, self.audio, self.closed = [], [], [], []
        page.on("websocket", self._attach)

    def _attach(self, ws):
        ws.on("framesent", lambda payload: self.sent.append(payload))
        ws.on("framereceived", self._received)
        ws.on("close", lambda _ws: self.closed.append(True))

    def _received(self, payload):
        if isinstance(payload, bytes | bytearray):
            self.audio.append(bytes(payload))
        else:
            self.texts.append(json.loads(payload))

    def messages(self, key: str) -> list[dict]:
        return [m for m in self.texts if key in m]

    def frames(self) -> np.ndarray:
        """(N, 4) rows of [t, pitch, yaw, roll] from the frame messages."""
        rows = []
        for m in self.messages("angles"):
            a = np.asarray(m["angles"], np.float64).reshape(-1, 3)
            t = m["t0"] + np.arange(len(a)) / m["fps"]
            rows.append(np.column_stack([t, a]))
        return np.concatenate(rows) if rows else np.zeros((0, 4))

    def clear(self):
        self.sent.clear(), self.texts.clear(), self.audio.clear(), self.closed.clear()


def _trajectory(frames: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(len(t), 3) linear interpolation of the frames' angles at times ``t``."""
    return np.stack([np.interp(t, frames[:, 0], frames[:, k]) for k in (1, 2, 3)], axis=1)


GRID = np.arange(-500, 501) / 1000.0  # +-0.5 s in 1 ms steps
CLOCK_TICK_S = 0.015  # the audio clock may tick between the page's read and the test's


def _rescaled(frames, factor, neutral) -> np.ndarray:
    """Frames [t, pitch, yaw, roll] with the angles rescaled by ``factor`` about neutral."""
    return np.column_stack([frames[:, 0], neutral + factor * (frames[:, 1:] - neutral)])


def _nearest_time(frames, rotation, centre) -> tuple[float, float]:
    """The time within +-0.5 s of ``centre`` whose linearly interpolated pose is nearest
    ``rotation`` (least squares, exact: projected onto each segment between two frames),
    and that distance in degrees."""
    keep = np.abs(frames[:, 0] - centre) <= 0.5 + 1 / 60
    t, a = frames[keep, 0], frames[keep, 1:]
    d = a[1:] - a[:-1]
    r = np.asarray(rotation) - a[:-1]
    u = np.clip((r * d).sum(1) / np.maximum((d * d).sum(1), 1e-18), 0.0, 1.0)
    distance = np.linalg.norm(r - u[:, None] * d, axis=1)
    k = int(np.argmin(distance))
    return float(t[k] + u[k] * (t[k + 1] - t[k])), float(distance[k])


def _distinct(frames, centre) -> bool:
    """Whether every pose within a clock tick of ``centre`` differs by DISTINCT_DEG from
    every pose more than SYNC_TOLERANCE_S + a tick away (so the pose pins down its time;
    a property of the received motion alone, not of what the page shows)."""
    poses = _trajectory(frames, centre + GRID)
    near = poses[np.abs(GRID) <= CLOCK_TICK_S]
    far = poses[np.abs(GRID) > SYNC_TOLERANCE_S + CLOCK_TICK_S]
    gaps = np.linalg.norm(near[:, None, :] - far[None, :, :], axis=2)
    return bool(gaps.min() > DISTINCT_DEG)


@pytest.fixture(scope="module")
def server(serve_model):  # noqa: F811 (the fixture imported above)
    with running_server(serve_model, limits=Limits(max_text_chars=MAX_TEXT_CHARS)) as s:
        yield s


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


def test_page_speaks_in_sync_and_recovers_from_an_error(server, browser):
    status, health, _ = request(server.url + "/healthz")
    assert status == 200
    page = browser.new_page(viewport={"width": 640, "height": 480})  # software WebGL: small
    errors = []
    page.on("pageerror", lambda err: errors.append(str(err)))
    page.add_init_script(INIT_JS)
    wire = Wire(page)
    page.goto(server.url + "/")
    page.wait_for_function("window.hmjaxPage && window.hmjaxPage.state === 'idle'")

    # The voices are the server's models, the default one selected.
    options = page.eval_on_selector_all("#voice option", "os => os.map(o => o.value)")
    assert options == [m["voice"] for m in health["models"]]
    assert page.input_value("#voice") == health["default_voice"]
    assert page.input_value("#expr") == "1"

    # At rest the head is straight ahead, and nothing moves it.
    page.wait_for_timeout(300)
    for _ in range(3):
        assert page.evaluate(SAMPLE_JS, None)["rotation"] == pytest.approx([0, 0, 0], abs=1e-9)
        page.wait_for_timeout(100)

    page.fill("#text", SENTENCE)
    page.click("#speak")
    # Sample (playhead, pose) pairs from the click to the end of the speech; from half-way
    # on at expressiveness 2 (the page rescales the received frames about neutral).
    samples, switched = [], False
    for _ in range(2000):
        last = samples[-1] if samples else {"playhead": None, "duration": None}
        switch = not switched and last["duration"] and last["playhead"] > last["duration"] / 2
        sample = page.evaluate(SAMPLE_JS, 2 if switch else None)
        switched |= bool(switch)
        samples.append(sample)
        if sample["state"] in ("done", "error"):
            break
    sent = json.loads(wire.sent[0])
    assert sent == {"text": SENTENCE, "voice": health["default_voice"],
                    "expressiveness": 1, "chunk_ms": 100}  # fmt: skip
    ready = page.evaluate("window.hmjaxPage.ready")
    assert ready == wire.messages("ready")[0]
    neutral = np.asarray(ready["neutral"], np.float64)
    duration = ready["duration_s"]

    page.wait_for_function("window.hmjaxPage.state === 'done'", timeout=20000)
    hook = page.evaluate(
        """() => { const h = window.hmjaxPage; return {frames: h.frames, end: h.end,
             start: h.audioStartAt, stop: h.audioEndAt, first: h.firstFrameAt,
             messages: h.frameMessages, close: h.closeCode}; }"""
    )
    starts = page.evaluate("window.__audioStarts")
    assert not errors

    # Every message arrived and the page kept every frame, as sent.
    end = wire.messages("end")[0]
    frames = wire.frames()
    assert hook["end"] == end
    assert len(frames) == end["frames"] == len(hook["frames"])
    assert hook["messages"] == len(wire.messages("angles"))
    np.testing.assert_allclose(np.asarray(hook["frames"]), frames, atol=1e-9)
    assert hook["close"] == 1000

    # Audio: every byte scheduled, decoded right, back to back on one timeline from start.
    pcm = np.frombuffer(b"".join(wire.audio), "<i2").astype(np.float64) / 32768
    assert len(pcm) == end["samples"] == sum(s["length"] for s in starts)
    assert {s["rate"] for s in starts} == {ready["sample_rate"]}
    energy = sum(s["energy"] for s in starts)
    assert energy == pytest.approx(float((pcm**2).sum()), rel=1e-4)
    offsets = np.cumsum([0] + [s["length"] for s in starts[:-1]]) / ready["sample_rate"]
    begins = np.array([s["when"] - s["offset"] for s in starts])
    np.testing.assert_allclose(begins - offsets, begins[0], atol=1e-6)
    assert begins[0] == pytest.approx(hook["start"], abs=1e-9)
    assert hook["stop"] - hook["start"] == pytest.approx(duration, abs=0.1)
    assert hook["stop"] - hook["start"] == pytest.approx(end["duration_s"], abs=0.1)
    assert hook["first"] < hook["stop"]  # the head moved while the audio still played

    # The audio clock ran: the context is running and its time advanced during playback.
    during = [s for s in samples if 0 < s["playhead"] < duration]
    assert len(during) >= 10
    assert all(s["running"] == "running" for s in during)
    times = [s["now"] for s in during]
    assert times[-1] - times[0] > duration / 2 and np.all(np.diff(times) >= 0)

    # The page's playhead is the audio clock minus the start and the output latency (the
    # clock may tick between the reads around it); the checks below use the test's own.
    for s in samples:
        if s["start"] is None:
            assert s["playhead"] == -np.inf  # no audio yet
            continue
        s["clock"] = s["now"] - s["start"] - s["latency"]
        assert s["before"] - s["start"] - s["latency"] - 1e-9 <= s["playhead"] <= s["clock"] + 1e-9

    # The bone's rotation is hmjax's Rz(roll) Ry(yaw) Rx(pitch), read back from three.js.
    for s in samples:
        np.testing.assert_allclose(
            np.asarray(s["matrix"]), rotation_matrices(np.asarray(s["rotation"]))[0], atol=1e-5
        )

    # The head moved during playback and held the neutral pose before it.
    rotations = np.array([s["rotation"] for s in during])
    assert np.ptp(rotations, axis=0).max() > 0.1
    # (eased from rest: on the segment from (0, 0, 0) to the neutral pose).
    before = [s for s in samples if s["playhead"] < frames[0, 0]]
    assert before
    for s in before:
        r = np.asarray(s["rotation"])
        alpha = float(r @ neutral / max(neutral @ neutral, 1e-12))
        np.testing.assert_allclose(r, alpha * neutral, atol=1e-6)
        assert -1e-6 <= alpha <= 1 + 1e-6

    # Sync: the time whose received pose the head shows is the audio's playhead.
    informative, deltas = 0, []
    for s in during:
        t = s["clock"]
        if not frames[0, 0] + 0.05 < t < frames[-1, 0] - 0.05:
            continue
        scaled = _rescaled(frames, s["expr"] / sent["expressiveness"], neutral)
        if not _distinct(scaled, t):
            continue
        informative += 1
        best, distance = _nearest_time(scaled, s["rotation"], t)
        assert distance < 0.01  # the pose shown lies on the received trajectory
        deltas.append(best - t)
    deltas = np.abs(deltas)
    print(f"sync: {informative} samples, max |dt| = {deltas.max() * 1000:.1f} ms")
    assert informative >= 5
    assert np.mean(deltas <= SYNC_TOLERANCE_S) >= 0.9
    assert switched and any(s["expr"] == 2 for s in during)

    # After the speech the head eases back to the neutral pose.
    page.wait_for_timeout(700)
    assert page.evaluate(SAMPLE_JS, None)["rotation"] == pytest.approx(neutral, abs=1e-3)

    # A text over the server's limit: the server's message and close code are shown.
    wire.clear()
    assert health["limits"]["max_text_chars"] == MAX_TEXT_CHARS
    page.fill("#text", "la " * (MAX_TEXT_CHARS // 3 + 10))
    page.click("#speak")
    page.wait_for_function("window.hmjaxPage.state === 'error'", timeout=20000)
    page.wait_for_function("window.hmjaxPage.closeCode !== null")
    error = wire.messages("error")[0]
    status_text = page.text_content("#status")
    assert error["error"] in status_text and str(error["code"]) in status_text
    assert page.evaluate("window.hmjaxPage.closeCode") == error["code"]
    assert "error" == page.get_attribute("#status", "data-state")
    assert page.is_enabled("#speak")

    # ... and the page still speaks.
    wire.clear()
    page.fill("#text", "Thank you.")
    page.click("#speak")
    page.wait_for_function("window.hmjaxPage.state === 'done'", timeout=20000)
    assert len(page.evaluate("window.hmjaxPage.frames")) == wire.messages("end")[0]["frames"]
    assert not errors
    page.close()


def test_page_works_behind_a_token(serve_model, browser):  # noqa: F811
    """With ``--token``: the page at ``/?token=`` sets its cookie, its script, the voices
    and the stream then pass the check; without the token everything is refused."""
    token = "page-test-token-123"
    with running_server(serve_model, token=token, warm_lags=(0.2,)) as s:
        page = browser.new_page(viewport={"width": 480, "height": 360})
        assert page.goto(s.url + "/").status == 401
        assert page.goto(s.url + "/static/page.js").status == 401
        errors = []
        page.on("pageerror", lambda err: errors.append(str(err)))
        assert page.goto(f"{s.url}/?token={token}").status == 200
        page.wait_for_function("window.hmjaxPage && window.hmjaxPage.state === 'idle'")
        options = page.eval_on_selector_all("#voice option", "os => os.map(o => o.value)")
        assert options == ["espeak:en-us+f3"]
        page.fill("#text", "Thank you.")
        page.click("#speak")
        page.wait_for_function("window.hmjaxPage.state === 'done'", timeout=30000)
        assert page.evaluate("window.hmjaxPage.closeCode") == 1000
        assert page.evaluate("window.hmjaxPage.end.frames") > 0
        assert not errors
