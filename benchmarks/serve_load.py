"""Load on ``hmjax serve`` over loopback (``make bench-serve``): streams, memory, speak rate.

Starts ``hmjax serve --port 0`` as a subprocess (the default female model, trained and
cached on first use, which can take minutes on a fresh machine; or ``--model PATH``), waits
for ``GET /healthz``, then from one asyncio client process:

- a 2 s warm-up stream, then two identical rounds of ``--streams`` (16) concurrent
  ``WS /v1/stream`` sessions, each sending ``--seconds`` (30) of TTS speech as int16 PCM in
  ``--chunk-ms`` (20) chunks at real-time pace, like a microphone: a stream's audio clock
  starts at ``start`` (its wall time, ``time.perf_counter``), chunk ``k`` covers audio
  ``[k c, (k + 1) c)`` and is sent at ``start + (k + 1) c``; the streams' starts are
  spread over the first chunk interval by seeded random phases. A reader task per stream
  timestamps each frames message on arrival while the writer keeps pacing.
- latency, server side: each stream's ``compute_ms`` from its ``end`` message (a PCM
  message's arrival to its frames' departure): the median of the streams' p50s, the
  largest p99 and max;
- lateness, end to end: frame ``t`` (at ``t / 120`` s of the audio) is due at
  ``start + t / 120 + lag_s``, when a microphone has captured the audio it waits for;
  lateness = its arrival - that. Pooled over the frames of every stream whose due audio
  lies inside the stream (``t / 120 + lag_s <= duration``; the rest come with the final
  flush, early by design). It includes the chunk granularity: frames wait for the chunk
  that completes their audio, up to ``chunk_ms`` after they are due. The median lateness
  of the frames due in each stream's last second shows a backlog (a server that cannot
  keep up falls further behind as the stream goes on); the client's own pacing delay
  (a chunk's send time - its due time) is printed beside it;
- frames dropped: per stream ``frame_count(samples, rate)`` expected against the rows
  received, every message's ``t0`` continuing the previous one (gaps, overlaps), and the
  close code (1000 or the stream failed);
- the server's RSS and peak RSS (``/proc/PID/status``, the server and its worker
  processes summed) after the warm-up and after each
  round (memory flat: the second round does not grow RSS by more than a few MiB), and
  the CPU seconds (``/proc``) during each round over its wall time, in cores: the server
  with its workers, the server's main thread (the event loop), the client, and every
  other process of the machine (``/proc/stat``), which tells a saturated machine from a
  server that cannot use it;
- ``POST /v1/speak`` of a 10-word sentence, sequential for ``--speak-seconds`` (15):
  requests per second and p50/p99 latency; then ``--speak-clients`` (4) concurrent clients.

- response, client side (the issue's latency, measured from outside): a PCM chunk's
  departure from the client to the arrival of the frames it lets out (frame ``t`` comes
  out once the audio reaches ``t / 120 + latency_s``; the chunk that brings it there is
  known). It is the server's arrival-to-departure time plus two loopback hops, and
  every frame after the first counts, so it is stricter than ``compute_ms``.

Goals (the issue's): p99 response < 50 ms (frames leave within 50 ms of the chunk that
lets them out, so within ``lag_s`` + 50 ms of their speech plus the chunking), 0 frames dropped,
memory flat (second round RSS growth < ``--flat-mib``). Reported MET / NOT MET from the
numbers; nothing is asserted on timing.

    python benchmarks/serve_load.py [--streams 16] [--seconds 30] [--workers N] [--quick]
        [--json PATH]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import platform
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

FPS = 120
PARAGRAPH = (
    "Good morning, and thank you all for coming today. I would like to talk about the "
    "plans we have for the next few months. First, we will move the office to the new "
    "building near the river. The rooms are larger, and there is a small garden behind "
    "the kitchen. Second, we are hiring three more people for the design team. If you know "
    "someone who might be interested, please tell them to write to me. Finally, I want to "
    "say that I am really proud of what we did last year. It was not always easy, but we "
    "learned a lot, and I think we are ready for what comes next. Are there any questions?"
)
#: Exactly 10 words.
SENTENCE = "Please take the second door on the left, then wait."
URL_LINE = re.compile(r"hmjax serve: (http://\S+?)/? \(voices")


# --- the server process


class ServerProcess:
    """``hmjax serve`` in a subprocess: its URL, /proc readings, and a clean stop."""

    def __init__(self, args):
        command = [sys.executable, "-m", "hmjax.cli", "serve", "--port", "0", "--quiet"]
        for path in args.model or ():
            command += ["--model", path]
        if args.workers is not None:
            command += ["--workers", str(args.workers)]
        self.command = command
        self.log = tempfile.NamedTemporaryFile("w+", prefix="hmjax-serve-load-", suffix=".log")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=self.log, text=True, env=env
        )
        self.pid = self.proc.pid
        self.lines: list[str] = []
        self.url: str | None = None
        self._found = threading.Event()
        threading.Thread(target=self._drain, daemon=True).start()

    def _drain(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())
            match = URL_LINE.search(line)
            if match and self.url is None:
                self.url = match.group(1)
                self._found.set()
        self._found.set()

    def wait_ready(self, timeout: float) -> str:
        deadline = time.monotonic() + timeout
        if not self._found.wait(timeout) or self.url is None:
            raise RuntimeError(f"the server did not start: {self.tail()}")
        while time.monotonic() < deadline:
            try:
                with urllib.request.urlopen(self.url + "/healthz", timeout=5) as r:
                    if json.load(r).get("status") == "ok":
                        return self.url
            except (urllib.error.URLError, OSError):
                pass
            if self.proc.poll() is not None:
                break
            time.sleep(0.2)
        raise RuntimeError(f"/healthz did not answer: {self.tail()}")

    def tail(self, lines: int = 15) -> str:
        self.log.flush()
        self.log.seek(0)
        err = self.log.read().splitlines()[-lines:]
        return "\n".join(["stdout:", *self.lines[-lines:], "stderr:", *err])

    def pids(self) -> list[int]:
        """The server and its worker processes (its children)."""
        try:
            with open(f"/proc/{self.pid}/task/{self.pid}/children") as f:
                return [self.pid, *map(int, f.read().split())]
        except OSError:
            return [self.pid]

    def memory(self) -> dict:
        """VmRSS, VmHWM (MiB) and Threads from ``/proc/PID/status``, summed over the
        server and its workers (``processes``: how many)."""
        out = {"VmRSS": 0.0, "VmHWM": 0.0, "Threads": 0, "processes": 0}
        for pid in self.pids():
            try:
                with open(f"/proc/{pid}/status") as f:
                    lines = f.readlines()
            except OSError:  # a worker that just exited
                continue
            out["processes"] += 1
            for line in lines:
                key, _, value = line.partition(":")
                if key in ("VmRSS", "VmHWM"):
                    out[key] += int(value.split()[0]) / 1024
                elif key == "Threads":
                    out[key] += int(value)
        return out

    def cpu_seconds(self) -> float:
        """utime + stime (all threads) of the server and its workers, ``/proc/PID/stat``."""
        total = 0.0
        for pid in self.pids():
            try:
                with open(f"/proc/{pid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        return total

    def thread_cpu_seconds(self) -> tuple[float, float]:
        """CPU seconds of the main thread (the event loop) and of all the other threads."""
        main = other = 0.0
        for tid in os.listdir(f"/proc/{self.pid}/task"):
            try:
                with open(f"/proc/{self.pid}/task/{tid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:  # the thread ended
                continue
            used = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
            if int(tid) == self.pid:
                main += used
            else:
                other += used
        return main, other

    def stop(self) -> int | None:
        """SIGTERM, then wait (SIGKILL after 20 s); the exit status (None: killed)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                return self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                return None
        return self.proc.returncode


# --- streams


@dataclass
class StreamResult:
    """What one client stream saw."""

    start: float = 0.0
    latency_s: float = float("nan")
    arrivals: list[tuple[float, float, int]] = field(default_factory=list)  # (time, t0, n)
    send_delay: list[float] = field(default_factory=list)
    sent: list[float] = field(default_factory=list)  # when each chunk went out
    step: int = 0
    end: dict | None = None
    close_code: int | None = None
    close_reason: str = ""
    error: str = ""


async def _stream(url, pcm, rate, chunk, lag, start_at, websockets) -> StreamResult:
    """One ``WS /v1/stream`` session paced from ``start_at`` (see the module docstring)."""
    res = StreamResult()
    ws_url = url.replace("http://", "ws://") + "/v1/stream"
    try:
        async with websockets.connect(
            ws_url, compression=None, proxy=None, max_size=None, ping_interval=None
        ) as ws:
            await ws.send(json.dumps({"sample_rate": rate, "lag_s": lag}))
            ready = json.loads(await ws.recv())
            if not ready.get("ready"):
                res.error = f"no ready: {ready}"
                return res
            res.latency_s = ready.get("latency_s", float("nan"))

            async def read():
                async for message in ws:
                    now = time.perf_counter()
                    value = json.loads(message)
                    if "angles" in value:
                        res.arrivals.append((now, value["t0"], len(value["angles"])))
                    elif value.get("end"):
                        res.end = value
                    elif "error" in value:
                        res.error = str(value)

            reader = asyncio.create_task(read())
            step = int(round(chunk * rate))
            res.start, res.step = start_at, step
            for begin in range(0, len(pcm), step):
                piece = pcm[begin : begin + step]
                due = start_at + (begin + len(piece)) / rate
                wait = due - time.perf_counter()
                if wait > 0:
                    await asyncio.sleep(wait)
                res.send_delay.append(time.perf_counter() - due)
                res.sent.append(time.perf_counter())
                await ws.send(piece.astype("<i2").tobytes())
            await ws.send(json.dumps({"end": True}))
            await reader
            res.close_code, res.close_reason = ws.close_code, ws.close_reason or ""
    except Exception as err:  # noqa: BLE001 - a failed stream is a result
        res.error = res.error or f"{type(err).__name__}: {err}"
        res.close_code = getattr(getattr(err, "rcvd", None), "code", res.close_code)
    return res


async def _round(url, pcm, rate, args, rng, websockets) -> list[StreamResult]:
    """``args.streams`` concurrent streams, starting within one chunk of each other."""
    chunk = args.chunk_ms / 1000
    base = time.perf_counter() + 0.5  # room to connect every stream first
    phases = rng.uniform(0.0, chunk, args.streams)
    tasks = [_stream(url, pcm, rate, chunk, args.lag, base + phase, websockets) for phase in phases]
    return await asyncio.gather(*tasks)


class RoundStats:
    """The numbers of one round (or of several, pooled)."""

    def __init__(self, results: list[StreamResult], pcm_len, rate, lag, duration):
        from hmjax.data.features.prosody import frame_count

        expected = frame_count(pcm_len, rate)
        self.streams = len(results)
        self.failed = [
            (r.close_code, r.close_reason or r.error)
            for r in results
            if r.close_code != 1000 or r.error or r.end is None
        ]
        late, sends, tail, response = [], [], [], []
        self.dropped = self.gaps = self.overlaps = self.extra = 0
        self.end_mismatch = 0
        p50s, p99s, maxes = [], [], []
        for r in results:
            got = 0
            for arrived, t0, n in r.arrivals:
                if t0 > got / FPS + 1e-6:
                    self.gaps += 1
                elif t0 < got / FPS - 1e-6:
                    self.overlaps += 1
                t = np.arange(got, got + n)
                due = t / FPS + lag <= duration + 1e-9
                ms = (arrived - (r.start + t[due] / FPS + lag)) * 1e3
                late.append(ms)
                tail.append(ms[t[due] / FPS + lag > duration - 1.0])  # the stream's last second
                # the chunk whose arrival let frame t out: the first that brings the audio
                # to t / 120 + latency_s (frames after the last chunk come with the flush)
                need = (t / FPS + r.latency_s) * rate
                k = np.array([math.ceil(x / r.step - 1e-9) - 1 for x in need])
                k = np.maximum(k, 0)
                inside = k < len(r.sent)
                response.append((arrived - np.asarray(r.sent)[k[inside]]) * 1e3)
                got += n
            self.dropped += max(0, expected - got)
            self.extra += max(0, got - expected)
            sends.extend(r.send_delay)
            if r.end is not None:
                if r.end.get("frames") != got or r.end.get("samples") != pcm_len:
                    self.end_mismatch += 1
                ms = r.end.get("compute_ms") or {}
                if ms.get("p50") is not None:
                    p50s.append(ms["p50"])
                    p99s.append(ms["p99"])
                    maxes.append(ms["max"])
        self.expected_per_stream = expected
        self.late = np.concatenate(late) if late else np.zeros(0)
        #: a PCM chunk's departure from the client to the arrival of the frames it let out
        self.response = np.concatenate(response) if response else np.zeros(0)
        #: lateness of the frames due in each stream's last second: a backlog shows here
        self.late_last_s = np.concatenate(tail) if tail else np.zeros(0)
        self.send_ms = np.asarray(sends) * 1e3
        self.compute = (
            (float(np.median(p50s)), float(np.median(p99s)), max(p99s), max(maxes))
            if p50s
            else (float("nan"),) * 4
        )
        self.latency_s = float(np.nanmax([r.latency_s for r in results]))

    def last_second_p50(self) -> float:
        return float(np.median(self.late_last_s)) if len(self.late_last_s) else float("nan")

    def response_ms(self) -> tuple[float, float, float]:
        r = self.response
        if not len(r):
            return (float("nan"),) * 3
        return float(np.median(r)), float(np.percentile(r, 99)), float(r.max())

    def lateness(self) -> tuple[float, float, float]:
        if not len(self.late):
            return (float("nan"),) * 3
        late = self.late
        return float(np.median(late)), float(np.percentile(late, 99)), float(late.max())

    def as_dict(self) -> dict:
        p50, p99, worst = self.lateness()
        c = self.compute
        return {
            "streams": self.streams,
            "failed": [list(f) for f in self.failed],
            "frames_expected_per_stream": self.expected_per_stream,
            "frames_dropped": self.dropped,
            "frames_extra": self.extra,
            "gaps": self.gaps,
            "overlaps": self.overlaps,
            "end_mismatch": self.end_mismatch,
            "response_ms": dict(zip(("p50", "p99", "max"), self.response_ms(), strict=True)),
            "lateness_ms": {
                "p50": p50,
                "p99": p99,
                "max": worst,
                "frames": len(self.late),
                "last_second_p50": self.last_second_p50(),
            },
            "client_send_delay_ms": {
                "p50": float(np.median(self.send_ms)) if len(self.send_ms) else None,
                "p99": float(np.percentile(self.send_ms, 99)) if len(self.send_ms) else None,
                "max": float(self.send_ms.max()) if len(self.send_ms) else None,
            },
            "compute_ms": {
                "median_p50": c[0],
                "median_p99": c[1],
                "max_p99": c[2],
                "max": c[3],
            },
            "latency_s": self.latency_s,
        }


class Round(NamedTuple):
    """One round of load: the streams' results and the CPU seconds used during it."""

    results: list[StreamResult]
    wall_s: float
    server_cpu_s: float
    loop_cpu_s: float  # the server's main thread: the event loop
    client_cpu_s: float
    other_cpu_s: float  # every other process of the machine
    open_after: int | None  # streams /healthz counts open after the round


# --- POST /v1/speak


def _speak_once(url: str, text: str) -> tuple[float, int]:
    body = json.dumps({"text": text}).encode()
    request = urllib.request.Request(
        url + "/v1/speak", body, {"Content-Type": "application/json"}, method="POST"
    )
    tick = time.perf_counter()
    try:
        with urllib.request.urlopen(request, timeout=60) as r:
            r.read()
            status = r.status
    except urllib.error.HTTPError as err:
        status = err.code
    return time.perf_counter() - tick, status


def _speak_load(url: str, text: str, seconds: float, clients: int) -> dict:
    """``clients`` threads POSTing ``text`` back to back for ``seconds``."""
    stop = time.perf_counter() + seconds

    def client():
        out = []
        while time.perf_counter() < stop:
            out.append(_speak_once(url, text))
        return out

    tick = time.perf_counter()
    with ThreadPoolExecutor(clients) as pool:
        runs = [f.result() for f in [pool.submit(client) for _ in range(clients)]]
    wall = time.perf_counter() - tick
    done = [t for run in runs for t, status in run if status == 200]
    bad = sum(status != 200 for run in runs for _, status in run)
    ms = np.asarray(done) * 1e3
    return {
        "clients": clients,
        "requests": len(done),
        "not_ok": bad,
        "wall_s": wall,
        "per_s": len(done) / wall,
        "p50_ms": float(np.median(ms)) if len(ms) else None,
        "p99_ms": float(np.percentile(ms, 99)) if len(ms) else None,
    }


# --- the run


def _busy_seconds() -> float:
    """CPU seconds all processes of the machine used so far (``/proc/stat``, not idle)."""
    with open("/proc/stat") as f:
        ticks = [int(x) for x in f.readline().split()[1:]]
    idle = ticks[3] + (ticks[4] if len(ticks) > 4 else 0)
    return (sum(ticks[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def _machine() -> str:
    name = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as f:
            names = [ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")]
        name = names[0] if names else name
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    python = platform.python_version()
    return f"{name}; {cores} cores usable ({os.cpu_count()} online); Python {python}"


def _speech(seconds: float):
    from hmjax.data.tts.voices import resolve_voice
    from hmjax.live.stream.speak import spoken_audio

    voice = resolve_voice("female")
    pcm, rate = spoken_audio(PARAGRAPH, voice)
    pieces = [pcm] * int(np.ceil(seconds * rate / len(pcm)))
    pcm = np.concatenate(pieces)[: int(round(seconds * rate))]
    return pcm, rate


async def _load(server: ServerProcess, pcm, rate, warm_pcm, args) -> dict:
    import websockets.asyncio.client as websockets

    rng = np.random.default_rng(args.seed)
    chunk = args.chunk_ms / 1000
    warm = await _stream(
        server.url, warm_pcm, rate, chunk, args.lag, time.perf_counter() + 0.1, websockets
    )
    if warm.close_code != 1000:
        raise RuntimeError(f"the warm-up stream failed: {warm.close_code} {warm.error}")
    memory = [server.memory()]
    cpu0, busy0, tick = server.cpu_seconds(), _busy_seconds(), time.perf_counter()
    await asyncio.sleep(args.idle_seconds)  # what the server and the machine use when idle
    wall = time.perf_counter() - tick
    idle_server = (server.cpu_seconds() - cpu0) / wall
    idle_machine = (_busy_seconds() - busy0) / wall
    rounds = []
    for _ in range(args.rounds):
        cpu0, client0, tick = server.cpu_seconds(), time.process_time(), time.perf_counter()
        busy0, (loop0, _) = _busy_seconds(), server.thread_cpu_seconds()
        results = await _round(server.url, pcm, rate, args, rng, websockets)
        loop = server.thread_cpu_seconds()[0] - loop0
        wall = time.perf_counter() - tick
        cpu = server.cpu_seconds() - cpu0
        client = time.process_time() - client0
        others = max(0.0, _busy_seconds() - busy0 - cpu - client)  # clock-tick jitter
        memory.append(server.memory())
        with urllib.request.urlopen(server.url + "/healthz", timeout=5) as r:
            open_after = json.load(r).get("streams")
        rounds.append(Round(results, wall, cpu, loop, client, others, open_after))
    return {"memory": memory, "rounds": rounds, "idle_cores": (idle_server, idle_machine)}


def _fmt(x, spec=".1f"):
    return "-" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, spec)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--streams", type=int, default=16, help="concurrent streams (16)")
    parser.add_argument("--seconds", type=float, default=30.0, help="speech per stream (30)")
    parser.add_argument("--chunk-ms", type=float, default=20.0, help="PCM chunk (20 ms)")
    parser.add_argument("--lag", type=float, default=0.2, help="lag_s of the streams (0.2)")
    parser.add_argument("--rounds", type=int, default=2, help="rounds of load (2)")
    parser.add_argument("--speak-seconds", type=float, default=15.0, help="per speak test (15)")
    parser.add_argument("--speak-clients", type=int, default=4, help="concurrent (4)")
    parser.add_argument("--model", action="append", default=None, metavar="PATH",
                        help="serve this model (default: the default female model)")  # fmt: skip
    parser.add_argument("--workers", type=int, default=None, help="server compute processes")
    parser.add_argument("--seed", type=int, default=0, help="stream phases")
    parser.add_argument("--idle-seconds", type=float, default=3.0, help="idle CPU reading (3)")
    parser.add_argument("--flat-mib", type=float, default=8.0, help="flat memory bound (8)")
    parser.add_argument("--goal-ms", type=float, default=50.0, help="p99 lateness goal (50)")
    parser.add_argument("--start-timeout", type=float, default=1800.0,
                        help="seconds for the server to start (first use trains)")  # fmt: skip
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds for the load")
    parser.add_argument("--quick", action="store_true", help="4 streams x 8 s, speak 5 s")
    parser.add_argument("--json", default=None, metavar="PATH", help="write the numbers")
    args = parser.parse_args(argv)
    if args.quick:
        args.streams, args.seconds, args.speak_seconds = 4, 8.0, 5.0
    assert len(SENTENCE.split()) == 10

    pcm, rate = _speech(args.seconds)
    warm_pcm = pcm[: 2 * rate]
    duration = len(pcm) / rate
    print(
        f"starting hmjax serve (the default model trains on first use: that can take "
        f"minutes on a fresh machine); {duration:.1f} s of speech at {rate} Hz",
        file=sys.stderr,
    )
    server = ServerProcess(args)
    status = None
    try:
        tick = time.perf_counter()
        server.wait_ready(args.start_timeout)
        started = time.perf_counter() - tick
        mem_start = server.memory()
        load = asyncio.run(asyncio.wait_for(_load(server, pcm, rate, warm_pcm, args), args.timeout))
        _speak_once(server.url, SENTENCE)  # warm-up
        speaks = []
        for clients in (1, args.speak_clients):
            cpu0 = server.cpu_seconds()
            s = _speak_load(server.url, SENTENCE, args.speak_seconds, clients)
            speaks.append({**s, "server_cores": (server.cpu_seconds() - cpu0) / s["wall_s"]})
        mem_end = server.memory()
    except BaseException:
        print(server.tail(), file=sys.stderr)
        raise
    finally:
        status = server.stop()

    done: list[Round] = load["rounds"]
    stats = [RoundStats(r.results, len(pcm), rate, args.lag, duration) for r in done]
    pooled = RoundStats([x for r in done for x in r.results], len(pcm), rate, args.lag, duration)
    memory = load["memory"]

    print(f"\n# hmjax serve under load (loopback), {_machine()}")
    print(
        f"server: `{' '.join(server.command[1:])}` (pid {server.pid}), up in {started:.1f} s; "
        f"{args.streams} streams x {duration:.1f} s of speech at {rate} Hz in {args.chunk_ms:g} "
        f"ms chunks, real-time pace, lag_s {args.lag:g} (server latency_s "
        f"{pooled.latency_s:.3f}); {args.rounds} rounds; client and server share the machine"
    )
    idle_server, idle_machine = load["idle_cores"]
    print(
        f"idle for {args.idle_seconds:g} s before the rounds: server {idle_server:.2f} cores, "
        f"every process of the machine {idle_machine:.2f} cores; load average "
        f"{' '.join(open('/proc/loadavg').read().split()[:3])} at the end"
    )
    print("\n## Streams (per round, then pooled)")
    print(
        "| round | chunk -> its frames p50 / p99 / max (ms) | "
        "frames late p50 / p99 / max (ms) | late in the last second p50 | "
        "server compute_ms p50 / p99 (median) / "
        "p99 (max) / max | client send delay p99 / max (ms) | dropped | gaps / overlaps | "
        "failed | CPU cores: server (its event loop) / client / other processes | "
        "server CPU per PCM message | wall | open after |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for i, st in enumerate([*stats, pooled]):
        label = str(i + 1) if i < len(done) else "all"
        r = done[i] if i < len(done) else None
        p50, p99, worst = st.lateness()
        q50, q99, qmax = st.response_ms()
        c = st.compute
        send = st.send_ms
        cores = per_message = wall = "-"
        if r:
            cores = (
                f"{r.server_cpu_s / r.wall_s:.2f} ({r.loop_cpu_s / r.wall_s:.2f}) / "
                f"{r.client_cpu_s / r.wall_s:.2f} / {r.other_cpu_s / r.wall_s:.2f}"
            )
            messages = sum(len(x.send_delay) for x in r.results)
            per_message = f"{1e3 * r.server_cpu_s / max(messages, 1):.2f} ms"
            wall = f"{r.wall_s:.1f} s"
        print(
            f"| {label} | {_fmt(q50)} / {_fmt(q99)} / {_fmt(qmax)} | "
            f"{_fmt(p50)} / {_fmt(p99)} / {_fmt(worst)} | "
            f"{_fmt(st.last_second_p50())} ms | {_fmt(c[0], '.2f')} / "
            f"{_fmt(c[1], '.2f')} / {_fmt(c[2], '.2f')} / {_fmt(c[3], '.2f')} | "
            f"{_fmt(float(np.percentile(send, 99)) if len(send) else None)} / "
            f"{_fmt(float(send.max()) if len(send) else None)} | {st.dropped} | "
            f"{st.gaps} / {st.overlaps} | {len(st.failed)} | {cores} | {per_message} | {wall} | "
            f"{_fmt(r.open_after if r else None, 'd')} |"
        )
    for st in stats:
        for code, why in st.failed[:5]:
            print(f"failed stream: code {code}: {why}")
    print(
        f"lateness = arrival - (stream start + t/120 + lag_s), over {len(pooled.late)} frames; "
        f"it includes up to one chunk ({args.chunk_ms:g} ms) of waiting for the chunk that "
        f"completes a frame's audio; frames expected per stream {pooled.expected_per_stream}"
    )

    print("\n## Server memory (MiB)")
    print("| when | RSS | peak RSS (VmHWM, summed) | threads | processes |")
    print("|---|---|---|---|---|")
    labels = [
        "started",
        "after warm-up stream",
        *[f"after round {i + 1}" for i in range(len(done))],
    ]
    labels.append("after speak tests")
    for label, m in zip(labels, [mem_start, *memory, mem_end], strict=True):
        print(
            f"| {label} | {m['VmRSS']:.1f} | {m['VmHWM']:.1f} | {m['Threads']} | {m['processes']} |"
        )
    deltas = [memory[i + 1]["VmRSS"] - memory[i]["VmRSS"] for i in range(len(done))]
    print("RSS growth per round: " + ", ".join(f"{d:+.1f} MiB" for d in deltas))

    print(f"\n## POST /v1/speak, {len(SENTENCE.split())} words: {SENTENCE!r}")
    print("| clients | requests | per second | p50 | p99 | not 200 | server CPU (cores) |")
    print("|---|---|---|---|---|---|---|")
    for s in speaks:
        print(
            f"| {s['clients']} | {s['requests']} | {s['per_s']:.2f} | "
            f"{_fmt(s['p50_ms'], '.0f')} ms | {_fmt(s['p99_ms'], '.0f')} ms | {s['not_ok']} | "
            f"{s['server_cores']:.2f} |"
        )

    p99 = pooled.response_ms()[1]
    goals = {
        f"p99 from a chunk to its frames < {args.goal_ms:g} ms (beyond lag_s)": bool(
            p99 < args.goal_ms
        ),
        "0 frames dropped, no gaps, no failed streams": pooled.dropped == 0
        and pooled.gaps == 0
        and pooled.overlaps == 0
        and not pooled.failed
        and pooled.end_mismatch == 0,
        f"memory flat (last round RSS growth < {args.flat_mib:g} MiB)": bool(
            len(deltas) < 2 or deltas[-1] < args.flat_mib
        ),
        "server exited 0": status == 0,
    }
    print("\n## Goals")
    for what, met in goals.items():
        print(f"- {what}: {'MET' if met else 'NOT MET'}")

    if args.json:
        out = {
            "machine": _machine(),
            "command": server.command[1:],
            "args": vars(args),
            "sample_rate": rate,
            "duration_s": duration,
            "startup_s": started,
            "idle_cores": {"server": idle_server, "machine": idle_machine},
            "rounds": [
                {**st.as_dict(), **{k: v for k, v in r._asdict().items() if k != "results"}}
                for st, r in zip(stats, done, strict=True)
            ],
            "pooled": pooled.as_dict(),
            "memory_mib": dict(zip(labels, [mem_start, *memory, mem_end], strict=True)),
            "rss_growth_mib": deltas,
            "speak": speaks,
            "server_exit": status,
            "goals": goals,
        }
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2, default=float)
        print(f"numbers written to {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
