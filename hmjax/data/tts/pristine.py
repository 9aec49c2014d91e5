"""espeak-ng synthesis from a pristine engine, in a fresh interpreter per sentence.

espeak-ng's output depends on what the process synthesised before (sample counts drift
from call to call even with its random seeds reset), so files that must be a function of
a seed alone (the SIMULATED demo corpus) speak every sentence from the same engine state:
a new ``python -m hmjax.data.tts.pristine`` process (fork and exec at once, never a bare fork
of a caller that may run JAX) initialises the engine, resets its seeds, speaks one
sentence and writes back a JSON header and raw little-endian float32 samples (no pickle).
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from hmjax.data.tts._text import TTSError, Word

TIMEOUT_S = 60.0


def synthesize(text: str, voice: str, **options) -> tuple[np.ndarray, int, list[Word]]:
    """SSML ``text`` spoken by a fresh espeak-ng (see :func:`hmjax.data.tts.espeak.synthesize`).

    Raises:
        TTSError: the synthesis failed or the worker process did not answer.
    """
    request = json.dumps({"text": text, "voice": voice, "options": options}).encode()
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "hmjax.data.tts.pristine"],
            input=request,
            capture_output=True,
            timeout=TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        raise TTSError(f"espeak: no answer within {TIMEOUT_S:.0f} s for {text!r}") from None
    data = proc.stdout
    if proc.returncode != 0 or len(data) < 8:
        stderr = proc.stderr.decode("utf-8", "replace").strip()[-500:]
        raise TTSError(f"espeak: worker failed (status {proc.returncode}) for {text!r}: {stderr}")
    size = int.from_bytes(data[:8], "little")
    header = json.loads(data[8 : 8 + size])
    if "error" in header:
        raise TTSError(header["error"])
    words = [(w, float(a), float(b)) for w, a, b in header["words"]]
    return np.frombuffer(data[8 + size :], "<f4").copy(), int(header["sample_rate"]), words


def _serve_one() -> None:
    from hmjax.data.tts import espeak

    request = json.loads(sys.stdin.buffer.read())
    espeak.reset_seeds(1)
    try:
        wave, sr, words = espeak.synthesize(
            request["text"], request["voice"], ssml=True, **request["options"]
        )
        header, samples = {"sample_rate": sr, "words": words}, np.asarray(wave, "<f4").tobytes()
    except TTSError as error:
        header, samples = {"error": str(error)}, b""
    meta = json.dumps(header).encode()
    sys.stdout.buffer.write(len(meta).to_bytes(8, "little") + meta + samples)
    sys.stdout.buffer.flush()


if __name__ == "__main__":
    _serve_one()
