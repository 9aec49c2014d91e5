"""The festival speech synthesis system as a subprocess (Sec. 4.1 voices).

Needs the Debian packages ``festival``, ``festvox-kallpc16k`` (male diphone voice) and
``festvox-us-slt-hts`` (female HTS voice, 32 kHz). One festival process synthesises a
whole batch of sentences from a generated Scheme script, since starting festival costs
more than synthesising a sentence. Word times come from each token's Word daughters
(``word_start``/``word_end``); daughters without segments (the ``'s`` of "John's",
punctuation) report 0/0 and are ignored.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import soundfile as sf

from hmjax.data.tts._text import TTSError, Word, check_sentence, check_words, tokenize

VOICES = {
    "kal_diphone": "voice_kal_diphone",
    "cmu_us_slt_arctic_hts": "voice_cmu_us_slt_arctic_hts",
}
ALIASES = {
    "en-us": "kal_diphone",
    "male": "kal_diphone",
    "kal": "kal_diphone",
    "en-us+f3": "cmu_us_slt_arctic_hts",
    "female": "cmu_us_slt_arctic_hts",
    "slt": "cmu_us_slt_arctic_hts",
}
_ALNUM = re.compile(r"[^\w]", re.UNICODE)


def available() -> str | None:
    """Return None when festival can run here, else the reason it cannot."""
    if shutil.which("festival") is None:
        return (
            "festival is not installed (Debian: apt-get install festival festvox-kallpc16k "
            "festvox-us-slt-hts)"
        )
    return None


def _voice_command(voice: str) -> str:
    name = ALIASES.get(voice, voice)
    name = name.removeprefix("voice_")
    if name not in VOICES:
        known = sorted(VOICES) + sorted(ALIASES)
        raise TTSError(f"festival: unknown voice {voice!r}; known: {known}")
    return VOICES[name]


def _scheme_string(text: str) -> str:
    """Quote text as a Scheme string literal (backslashes and double quotes escaped)."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _script(texts: list[str], voice_command: str, folder: Path) -> str:
    lines = [f"({voice_command})"]
    for index, text in enumerate(texts):
        lines.append(
            f"(set! u (utt.synth (Utterance Text {_scheme_string(text)})))\n"
            f'(utt.save.wave u "{folder}/{index}.wav" \'riff)\n'
            f'(format t "S\\t{index}\\n")\n'
            "(set! tok (utt.relation.first u 'Token))\n"
            "(while tok\n"
            '  (format t "T\\t%s\\n" (item.name tok))\n'
            '  (mapcar (lambda (w) (format t "W\\t%f\\t%f\\n"\n'
            '    (item.feat w "word_start") (item.feat w "word_end"))) (item.daughters tok))\n'
            "  (set! tok (item.next tok)))"
        )
    return "\n".join(lines) + "\n"


def _map_tokens(text: str, festival_tokens: list[tuple[str, list[tuple[float, float]]]]):
    """Assign festival's tokens to our word tokens by consuming their letters in order."""
    tokens = tokenize(text)
    words: list[Word] = []
    queue = [(_ALNUM.sub("", name).lower(), spans) for name, spans in festival_tokens]
    queue = [item for item in queue if item[0]]  # punctuation-only tokens
    position = 0
    previous_end = 0.0
    for token in tokens:
        want = _ALNUM.sub("", token.word).lower()
        got, spans = "", []
        while position < len(queue) and len(got) < len(want):
            got += queue[position][0]
            spans += queue[position][1]
            position += 1
        if got != want:
            raise TTSError(f"festival: cannot match token {token.word!r} of {text!r} ({got!r})")
        timed = [(s, e) for s, e in spans if s >= 0 and e > s]  # 0/0, -1: no segments
        if timed:
            start, end = min(s for s, _ in timed), max(e for _, e in timed)
        else:  # a token festival did not voice: zero length at the previous end
            start = end = previous_end
        words.append((token.word, start, end))
        previous_end = end
    return words


def synthesize_many(
    texts: list[str], voice: str = "en-us", timeout_s: float = 600.0
) -> list[tuple[np.ndarray, int, list[Word]] | TTSError]:
    """Synthesise many sentences in one festival process.

    Returns:
        One entry per sentence, in order: the (waveform, sample_rate, words) triple or the
        `TTSError` that sentence raised. A failing sentence does not lose the others: when
        the batch script fails, the sentences are retried one at a time.
    """
    # The caller's errors (voice, sentences) come before the machine's (festival missing),
    # so a bad sentence reads the same everywhere.
    command = _voice_command(voice)
    results: list = [None] * len(texts)
    todo = []
    for index, text in enumerate(texts):
        try:
            check_sentence(text)
            todo.append(index)
        except TTSError as error:
            results[index] = error
    reason = available() if todo else None
    if reason:
        raise TTSError(reason)
    with tempfile.TemporaryDirectory(prefix="hmjax-festival-") as tmp:
        folder = Path(tmp)
        batch = [texts[i] for i in todo]
        parsed = _run(batch, command, folder, timeout_s) if batch else {}
        if parsed is None:  # the batch failed: isolate the bad sentence(s)
            for index in todo:
                one = _run([texts[index]], command, folder, timeout_s)
                results[index] = (
                    _collect(texts[index], one[0], folder / "0.wav")
                    if one and 0 in one
                    else TTSError(f"festival: synthesis of {texts[index]!r} failed")
                )
            return results
        for slot, index in enumerate(todo):
            if slot not in parsed:
                results[index] = TTSError(f"festival: no output for {texts[index]!r}")
                continue
            results[index] = _collect(texts[index], parsed[slot], folder / f"{slot}.wav")
    return results


def _collect(text, festival_tokens, wav_path):
    try:
        audio, rate = sf.read(wav_path, dtype="float32")
    except (OSError, RuntimeError) as error:
        return TTSError(f"festival: no audio for {text!r}: {error}")
    if audio.ndim > 1:
        audio = audio.mean(axis=1)
    try:
        words = _map_tokens(text, festival_tokens)
        return (
            audio.astype(np.float32),
            int(rate),
            check_words(text, words, audio.size / rate, "festival"),
        )
    except TTSError as error:
        return error


def _run(texts, command, folder, timeout_s):
    script = folder / "batch.scm"
    script.write_text(_script(texts, command, folder), encoding="utf-8")
    try:
        proc = subprocess.run(
            ["festival", "-b", str(script)], capture_output=True, timeout=timeout_s, text=True
        )
    except subprocess.TimeoutExpired:
        return None
    parsed: dict[int, list] = {}
    current = None
    for line in proc.stdout.splitlines():
        fields = line.split("\t")
        if fields[0] == "S":
            current = parsed.setdefault(int(fields[1]), [])
        elif fields[0] == "T" and current is not None:
            current.append((fields[1] if len(fields) > 1 else "", []))
        elif fields[0] == "W" and current:
            current[-1][1].append((float(fields[1]), float(fields[2])))
    if proc.returncode != 0 or "SIOD ERROR" in proc.stderr or len(parsed) < len(texts):
        return None
    return parsed


def synthesize(
    text: str, voice: str = "en-us", timeout_s: float = 120.0
) -> tuple[np.ndarray, int, list[Word]]:
    """Synthesise one sentence with festival (use `synthesize_many` for batches).

    Args:
        text: The sentence.
        voice: ``"kal_diphone"`` (male; also ``"en-us"``, ``"male"``) or
            ``"cmu_us_slt_arctic_hts"`` (female; also ``"en-us+f3"``, ``"female"``).
        timeout_s: Limit for the festival process.

    Raises:
        TTSError: festival missing, unknown voice, empty or word-less sentence, failure.
    """
    result = synthesize_many([text], voice, timeout_s)[0]
    if isinstance(result, TTSError):
        raise result
    return result
