"""MaryTTS 5.2.1 (the paper's OpenMARY, Sec. 4.1) through its HTTP API.

The client talks to a running server given by its base URL (``http://127.0.0.1:59125``).
Audio comes from ``OUTPUT_TYPE=AUDIO``; word timing from ``REALISED_ACOUSTPARAMS``
MaryXML, where each token ``<t>`` holds its phones ``<ph d=ms>`` and each ``<boundary
duration=ms>`` is a pause. The ``end=`` attributes of the phones skip the pauses, so the
timeline is rebuilt by summing durations. One sentence per request: MaryTTS's timings of
multi-sentence input do not match its audio.

`start_server` runs a server from the jars that ``tools/marytts/fetch.sh`` downloads (a
setup step, never done by library code).
"""

from __future__ import annotations

import io
import os
import subprocess
import time
import urllib.error
import urllib.parse
import urllib.request
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import soundfile as sf

from hmjax.data.tts._text import TTSError, Word, check_sentence, check_words, tokenize

DEFAULT_URL = "http://127.0.0.1:59125"
DEFAULT_PORT = 59125
VOICES = {"en-us": "cmu-slt-hsmm", "en-us+f3": "cmu-slt-hsmm", "female": "cmu-slt-hsmm"}
_NS = "{http://mary.dfki.de/2002/MaryXML}"


def _request(base_url: str, params: dict, timeout_s: float) -> bytes:
    # POST: long sentences would overflow a GET query string.
    url = base_url.rstrip("/") + "/process"
    data = urllib.parse.urlencode(params).encode("utf-8")
    try:
        request = urllib.request.Request(url, data=data, method="POST")
        with urllib.request.urlopen(request, timeout=timeout_s) as response:
            return response.read()
    except urllib.error.HTTPError as error:
        body = error.read().decode("utf-8", "replace")
        detail = body.split("<pre>")[-1].split("\n")[0][:200] if "<pre>" in body else body[:200]
        raise TTSError(
            f"marytts at {base_url}: {error.code} for {params.get('INPUT_TEXT')!r}: {detail}"
        ) from error
    except (urllib.error.URLError, OSError, ValueError) as error:
        reason = getattr(error, "reason", error)
        raise TTSError(f"marytts: cannot reach server at {base_url!r}: {reason}") from error


def _params(text: str, voice: str, output_type: str) -> dict:
    params = {
        "INPUT_TEXT": text,
        "INPUT_TYPE": "TEXT",
        "OUTPUT_TYPE": output_type,
        "LOCALE": "en_US",
        "VOICE": VOICES.get(voice, voice),
    }
    if output_type == "AUDIO":
        params["AUDIO"] = "WAVE_FILE"
    return params


def token_times(maryxml: bytes) -> list[tuple[str, float, float]]:
    """(token text, start_s, end_s) of each ``<t>``, from summed phone and pause durations.

    An ``<mtu orig="42">`` (a number or abbreviation Mary expanded into several ``<t>``)
    is reported as one token named by its ``orig`` text.
    """
    clock = 0.0
    out: list[tuple[str, float, float]] = []

    def walk(element) -> None:
        nonlocal clock
        tag = element.tag.removeprefix(_NS)
        if tag == "boundary":
            clock += float(element.get("duration", 0)) / 1000.0
        elif tag == "t":
            duration = sum(float(ph.get("d", 0)) for ph in element.iter(_NS + "ph")) / 1000.0
            text = "".join(element.itertext()).split()
            out.append((text[0] if text else "", clock, clock + duration))
            clock += duration
        elif tag == "mtu":
            first = len(out)
            for child in element:
                walk(child)
            inner = [(s, e) for _, s, e in out[first:] if e > s]
            start, end = (inner[0][0], inner[-1][1]) if inner else (clock, clock)
            del out[first:]
            out.append((element.get("orig", ""), start, end))
        else:
            for child in element:
                walk(child)

    walk(ET.fromstring(maryxml))
    return out


def _map_tokens(text: str, mary_tokens) -> list[Word]:
    # Mary splits "it's" and expands "42" into several <t>; consume letters in order.
    import re

    strip = re.compile(r"[^\w]", re.UNICODE)
    queue = [(strip.sub("", n).lower(), s, e) for n, s, e in mary_tokens]
    queue = [q for q in queue if q[0]]
    words, position, previous_end = [], 0, 0.0
    for token in tokenize(text):
        want = strip.sub("", token.word).lower()
        got, spans = "", []
        while position < len(queue) and len(got) < len(want):
            got += queue[position][0]
            spans.append(queue[position][1:])
            position += 1
        if got != want:
            # Expansions ("42" -> "forty two") do not spell the token: fall back to counts.
            raise TTSError(f"marytts: cannot match token {token.word!r} of {text!r} ({got!r})")
        timed = [(s, e) for s, e in spans if e > s]
        start, end = (timed[0][0], timed[-1][1]) if timed else (previous_end, previous_end)
        words.append((token.word, start, end))
        previous_end = end
    return words


def synthesize(
    text: str, voice: str = "en-us", base_url: str = DEFAULT_URL, timeout_s: float = 60.0
) -> tuple[np.ndarray, int, list[Word]]:
    """Synthesise one sentence with a MaryTTS server.

    Args:
        text: One sentence.
        voice: ``"cmu-slt-hsmm"`` (female; the only voice the fetched server serves);
            ``"en-us"``, ``"en-us+f3"`` and ``"female"`` are aliases for it.
        base_url: The server, e.g. ``"http://127.0.0.1:59125"``.
        timeout_s: Per-request timeout.

    Raises:
        TTSError: server unreachable or erroring, empty or word-less sentence.
    """
    check_sentence(text)
    xml = _request(base_url, _params(text, voice, "REALISED_ACOUSTPARAMS"), timeout_s)
    wav = _request(base_url, _params(text, voice, "AUDIO"), timeout_s)
    try:
        audio, rate = sf.read(io.BytesIO(wav), dtype="float32")
    except (RuntimeError, sf.LibsndfileError) as error:
        raise TTSError(f"marytts at {base_url}: audio for {text!r} is not a wav") from error
    if audio.ndim > 1:
        audio = audio.mean(axis=1)
    try:
        words = _map_tokens(text, token_times(xml))
    except ET.ParseError as error:
        raise TTSError(f"marytts at {base_url}: bad MaryXML for {text!r}: {error}") from error
    return audio, int(rate), check_words(text, words, audio.size / rate, "marytts")


def default_lib_dir() -> Path:
    """Where ``tools/marytts/fetch.sh`` puts the jars (``$HMJAX_MARYTTS_LIB`` overrides)."""
    env = os.environ.get("HMJAX_MARYTTS_LIB")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3] / ".cache" / "marytts" / "lib"


def server_available(lib_dir: Path | None = None) -> str | None:
    """None when a server can be started here, else the reason it cannot."""
    import shutil

    lib_dir = Path(lib_dir) if lib_dir else default_lib_dir()
    if shutil.which("java") is None:
        return "java is not installed (Debian: apt-get install default-jre-headless)"
    if not list(lib_dir.glob("marytts-runtime-*.jar")):
        return f"MaryTTS jars not found in {lib_dir} (run tools/marytts/fetch.sh)"
    return None


def start_server(
    lib_dir: Path | None = None, port: int = DEFAULT_PORT, timeout_s: float = 60.0
) -> subprocess.Popen:
    """Start ``marytts.server.Mary`` on 127.0.0.1:port and wait until it answers.

    Returns:
        The server process; stop it with `stop_server` (by its PID).
    """
    lib_dir = Path(lib_dir) if lib_dir else default_lib_dir()
    reason = server_available(lib_dir)
    if reason:
        raise TTSError(reason)
    command = [
        "java",
        "-Xmx1g",
        f"-Dsocket.port={port}",
        "-Dserver=http",
        "-cp",
        str(lib_dir / "*"),
        "marytts.server.Mary",
    ]
    log = open(os.devnull, "wb")  # noqa: SIM115 - owned by the child for its lifetime
    # Mary writes log/server.log under its working directory: keep it in the jar cache.
    proc = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, cwd=lib_dir.parent)
    base_url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise TTSError(f"marytts server exited with status {proc.returncode} (port {port})")
        try:
            with urllib.request.urlopen(base_url + "/version", timeout=1.0) as response:
                if response.status == 200:
                    return proc
        except (urllib.error.URLError, OSError):
            time.sleep(0.1)
    stop_server(proc)
    raise TTSError(f"marytts server did not answer on port {port} within {timeout_s:.0f} s")


def stop_server(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """Stop a server started by `start_server` (terminate its PID, kill if it lingers)."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
