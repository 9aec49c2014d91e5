"""Words of a video's speech with their times: from its subtitles or transcript, else ASR.

- ``NAME.srt`` / ``NAME.vtt``: each cue's text is force-aligned within the cue's time
  span (:func:`hmjax.data.parallel.forced.force_align`); a cue that does not align is reported
  and its span is kept out of the corpus (its speech has no word times).
- ``NAME.txt``: the whole text is aligned to the whole audio.
- none: speech recognition with pocketsphinx's bundled US-English model and language
  model; the hypothesis is then force-aligned like a transcript (falling back to the
  recogniser's own word times when that fails). Each word keeps the recogniser's
  posterior probability as its confidence.

Transcript files are looked up under ``transcripts_dir`` first, then beside the video, in
the order of :data:`hmjax.data.formats.subtitles.SUBTITLE_SUFFIXES`.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from hmjax._util.errors import BadInputError
from hmjax.data.formats.subtitles import SUBTITLE_SUFFIXES, read_plain_transcript, read_subtitles
from hmjax.data.parallel.forced import force_align
from hmjax.data.parallel.psola import AlignmentError

__all__ = [
    "TimedWord",
    "Transcription",
    "chunk_bounds",
    "find_transcript",
    "recognise",
    "transcribe",
]


class TimedWord(NamedTuple):
    """A word, ``[start_s, end_s)`` seconds of the video, its ASR confidence (None: given)."""

    word: str
    start_s: float
    end_s: float
    confidence: float | None = None


class Transcription(NamedTuple):
    """The words of a video and where they come from.

    Attributes:
        words: in time order.
        source: ``"file"`` (subtitles or transcript) or ``"asr"``.
        path: the transcript file (None for ASR).
        unaligned: ``(start_s, end_s)`` spans of speech without word times (cues that did
            not align), to keep out of the corpus.
        problems: one report line per such cue or fallback.
    """

    words: tuple[TimedWord, ...]
    source: str
    path: Path | None
    unaligned: tuple[tuple[float, float], ...]
    problems: tuple[str, ...]


def find_transcript(video: str | Path, transcripts_dir: str | Path | None = None) -> Path | None:
    """``NAME.srt|.vtt|.txt`` for ``video``: under ``transcripts_dir`` first, then beside it."""
    video = Path(video)
    folders = ([Path(transcripts_dir)] if transcripts_dir is not None else []) + [video.parent]
    for folder in folders:
        for suffix in SUBTITLE_SUFFIXES:
            path = folder / f"{video.stem}{suffix}"
            if path.is_file():
                return path
    return None


def transcribe(
    waveform: np.ndarray, sample_rate: int, transcript: str | Path | None
) -> Transcription:
    """Timed words of ``waveform`` from the ``transcript`` file (None: speech recognition).

    Raises:
        BadInputError: an unreadable transcript file, a plain transcript that does not
            align to the audio.
        ImportError: pocketsphinx is missing.
    """
    duration = len(waveform) / sample_rate
    if transcript is None:
        return recognise(waveform, sample_rate)
    path = Path(transcript)
    if path.suffix.lower() == ".txt":
        text = read_plain_transcript(path)
        try:
            aligned = force_align(waveform, sample_rate, text)
        except AlignmentError as err:
            raise BadInputError(path, f"transcript does not align to the audio ({err})") from err
        return Transcription(tuple(TimedWord(w, s, e) for w, s, e in aligned), "file", path, (), ())
    words: list[TimedWord] = []
    unaligned: list[tuple[float, float]] = []
    problems: list[str] = []
    for cue in read_subtitles(path):
        start, end = max(0.0, cue.start_s), min(duration, cue.end_s)
        a, b = int(round(start * sample_rate)), int(round(end * sample_rate))
        if b - a < sample_rate // 10:
            problems.append(f"cue {cue.start_s:.2f}-{cue.end_s:.2f} s outside the audio: left out")
            continue
        try:
            aligned = force_align(waveform[a:b], sample_rate, cue.text)
        except AlignmentError as err:
            unaligned.append((start, end))
            problems.append(f"cue {start:.2f}-{end:.2f} s does not align ({err}): left out")
            continue
        words += [TimedWord(w, start + s, start + e) for w, s, e in aligned]
    words.sort(key=lambda w: (w.start_s, w.end_s))
    return Transcription(tuple(words), "file", path, tuple(unaligned), tuple(problems))


def chunk_bounds(
    waveform: np.ndarray, sample_rate: int, max_s: float = 30.0, min_pause_s: float = 0.3
) -> list[tuple[int, int]]:
    """``[a, b)`` sample ranges of at most ``max_s`` seconds that cover the audio, cut in
    the middle of its quietest pauses.

    A 10 ms frame is quiet when its RMS is below a tenth of the 90th percentile frame's
    (-20 dB); a run of quiet frames of at least ``min_pause_s`` is a pause. A piece longer
    than ``max_s`` is cut at the last pause that keeps it under ``max_s``, else at
    ``max_s`` exactly.
    """
    x = np.asarray(waveform, np.float64)
    hop = max(1, int(sample_rate * 0.01))
    n = len(x) // hop
    if len(x) <= max_s * sample_rate or n == 0:
        return [(0, len(x))]
    rms = np.sqrt(np.mean(x[: n * hop].reshape(n, hop) ** 2, axis=1))
    quiet = rms < 0.1 * max(float(np.percentile(rms, 90)), 1e-12)
    mids = []  # sample positions of the middles of the pauses
    run = 0
    for i, q in enumerate(np.append(quiet, False)):
        if q:
            run += 1
            continue
        if run * hop >= min_pause_s * sample_rate:
            mids.append((i - run / 2) * hop)
        run = 0
    bounds = []
    start, limit = 0, int(max_s * sample_rate)
    while len(x) - start > limit:
        inside = [m for m in mids if start < m <= start + limit]
        end = int(inside[-1]) if inside else start + limit
        bounds.append((start, end))
        start = end
    bounds.append((start, len(x)))
    return bounds


def recognise(waveform: np.ndarray, sample_rate: int, max_chunk_s: float = 30.0) -> Transcription:
    """Speech recognition with pocketsphinx's bundled English model (see module docstring).

    Long audio is recognised and aligned in pieces of at most ``max_chunk_s`` seconds cut
    at pauses (:func:`chunk_bounds`): one decoder pass and one alignment per piece.

    Raises:
        ImportError: pocketsphinx is missing.
    """
    try:
        from pocketsphinx import Decoder
    except ImportError as err:
        raise ImportError(
            "speech recognition needs the 'pocketsphinx' package (pip install 'hmjax[tts]')"
        ) from err
    from hmjax.data.parallel.psola import resample

    x = np.asarray(waveform, np.float64)
    words: list[TimedWord] = []
    problems: list[str] = []
    for a, b in chunk_bounds(x, sample_rate, max_chunk_s):
        piece = x[a:b]
        offset = a / sample_rate
        pcm = (np.clip(resample(piece, sample_rate, 16000), -1, 1) * 32767).astype(np.int16)
        decoder = Decoder(samprate=16000, loglevel="FATAL", bestpath=True)
        decoder.start_utt()
        decoder.process_raw(pcm.tobytes(), full_utt=True)
        decoder.end_utt()
        frate = float(decoder.config["frate"])
        heard = [
            TimedWord(
                s.word.split("(")[0], s.start_frame / frate, (s.end_frame + 1) / frate, s.prob
            )
            for s in (decoder.seg() if decoder.hyp() is not None else [])
            if not s.word.startswith(("<", "[", "+")) and s.word != "(NULL)"
        ]
        if not heard:
            continue
        try:
            aligned = force_align(piece, sample_rate, " ".join(w.word for w in heard))
        except AlignmentError as err:
            aligned = None
            problems.append(
                f"{offset:.2f}-{b / sample_rate:.2f} s: recognised words kept with the "
                f"recogniser's times ({err})"
            )
        if aligned is not None and len(aligned) == len(heard):
            heard = [
                TimedWord(h.word, s, e, h.confidence)
                for h, (_, s, e) in zip(heard, aligned, strict=True)
            ]
        words += [w._replace(start_s=w.start_s + offset, end_s=w.end_s + offset) for w in heard]
    return Transcription(tuple(words), "asr", None, (), tuple(problems))
