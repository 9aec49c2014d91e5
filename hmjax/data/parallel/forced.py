"""Word timing of natural recordings by forced alignment with pocketsphinx (Sec. 4.1).

Used when a corpus has no word segmentation of its own (IEMOCAP's ``.wdseg`` or a
TextGrid word tier take precedence). The pocketsphinx wheel ships a US-English acoustic
model and the CMU dictionary; a word missing from the dictionary gets a pronunciation
from espeak-ng's phonemes mapped to CMU phones, or is reported.
"""

from __future__ import annotations

import re
import threading

import numpy as np

from hmjax.data.parallel.psola import AlignmentError, resample
from hmjax.data.tts import TTSError, Word, check_sentence, espeak

# espeak-ng (en-us) phoneme mnemonics -> CMU/ARPAbet phones of the pocketsphinx model.
ESPEAK_TO_CMU = {
    "p": "P", "b": "B", "t": "T", "d": "D", "k": "K", "g": "G", "f": "F", "v": "V",
    "T": "TH", "D": "DH", "s": "S", "z": "Z", "S": "SH", "Z": "ZH", "h": "HH",
    "tS": "CH", "dZ": "JH", "m": "M", "n": "N", "N": "NG", "l": "L", "r": "R", "w": "W",
    "j": "Y", "t#": "T", "d#": "D", "n-": "N", "l-": "L", "r-": "R", "z#": "Z", "x": "K",
    "W": "W", "C": "HH", "?": "", "@L": "AH L", "@": "AH", "@2": "AH", "@5": "AH",
    "3": "ER", "3:": "ER", "a": "AE", "a#": "AH", "aa": "AE", "A:": "AA", "A@": "AA R",
    "A": "AA", "aI": "AY", "aI@": "AY ER", "aI3": "AY ER", "aU": "AW", "aU@": "AW ER",
    "E": "EH", "E2": "EH", "E@": "EH R", "e@": "EH R", "eI": "EY", "i": "IY", "i:": "IY",
    "i@": "IH R", "i@3": "IH R", "I": "IH", "I2": "IH", "I#": "IH", "0": "AA", "O": "AO",
    "O:": "AO", "O@": "AO R", "o@": "AO R", "OI": "OY", "oU": "OW", "oU#": "OW", "o": "OW",
    "U": "UH", "U@": "UH R", "u:": "UW", "u": "UW", "V": "AH", "0@": "AA R", "IR": "IH R",
    "VR": "AH R", "ju:": "Y UW", "3:r": "ER",
}  # fmt: skip
_STRESS = re.compile(r"^[',%=]+")


def espeak_to_cmu(phonemes: list[str]) -> str:
    """Map espeak phoneme mnemonics (stress marks allowed) to a CMU pronunciation.

    Raises:
        AlignmentError: a phoneme has no CMU equivalent.
    """
    out = []
    for phoneme in phonemes:
        name = _STRESS.sub("", phoneme)
        if name in ESPEAK_TO_CMU:
            mapped = ESPEAK_TO_CMU[name]
        elif name.rstrip("#2") in ESPEAK_TO_CMU:
            mapped = ESPEAK_TO_CMU[name.rstrip("#2")]
        else:
            raise AlignmentError(f"espeak phoneme {phoneme!r} has no CMU equivalent")
        if mapped:
            out.append(mapped)
    return " ".join(out)


class _Aligner:
    """Pronunciations added from espeak, shared by the decoders of this process."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.added: dict[str, str] = {}  # word -> CMU phones given by espeak

    def decoder(self, wide: bool = False):
        """A fresh decoder with the added pronunciations.

        Why fresh: pocketsphinx keeps state across utterances, and a reused decoder was
        seen to fail on a sentence that a fresh one aligns; a fresh one per call makes the
        result independent of what was aligned before (0.1 s each).
        """
        try:
            from pocketsphinx import Decoder
        except ImportError as error:
            raise AlignmentError(
                "forced alignment needs the 'pocketsphinx' package (pip install 'hmjax[tts]')"
            ) from error
        beams = {"beam": 1e-80, "wbeam": 1e-60, "pbeam": 1e-80} if wide else {}
        # Batch CMN: cepstral normalisation from this utterance alone.
        decoder = Decoder(
            samprate=16000, lm=None, bestpath=False, cmn="batch", loglevel="FATAL", **beams
        )
        for word, phones in self.added.items():
            decoder.add_word(word, phones, False)
        return decoder


_ALIGNER = _Aligner()


def _decode(decoder, words: list[str], pcm: np.ndarray):
    """(word, start_s, end_s) segments of an alignment, or None when none was found."""
    try:
        decoder.set_align_text(" ".join(words))
        decoder.start_utt()
        decoder.process_raw(pcm.tobytes(), full_utt=True)
        decoder.end_utt()
    except RuntimeError as error:
        raise AlignmentError(f"forced alignment failed: {error}") from error
    if decoder.hyp() is None:
        return None
    frate = float(decoder.config["frate"])
    return [
        (re.sub(r"\(\d+\)$", "", s.word), s.start_frame / frate, (s.end_frame + 1) / frate)
        for s in decoder.seg()
    ]


def dictionary_word(token: str) -> str:
    """The dictionary spelling of a transcript token (lower case, edge punctuation gone)."""
    return re.sub(r"^[^\w']+|[^\w']+$", "", token.lower())


def force_align(
    waveform: np.ndarray,
    sample_rate: int,
    transcript: str,
    *,
    oov: str = "espeak",
    voice: str = "en-us",
) -> list[Word]:
    """Align a transcript to speech; one (word, start_s, end_s) per transcript word.

    Args:
        waveform: Mono speech.
        sample_rate: Its rate (resampled to 16 kHz for the acoustic model).
        transcript: The words spoken (punctuation is ignored).
        oov: ``"espeak"``: add missing words with espeak's pronunciation; ``"error"``:
            raise for them.
        voice: espeak voice used for out-of-vocabulary pronunciations.

    Raises:
        AlignmentError: an out-of-vocabulary word (``oov="error"`` or no CMU mapping),
            empty transcript, or audio the words cannot be aligned to.
    """
    try:
        tokens = check_sentence(transcript)
    except TTSError as error:
        raise AlignmentError(f"forced alignment: {error}") from error
    words = [dictionary_word(t.word) for t in tokens]
    x = np.asarray(waveform, dtype=np.float32)
    if x.ndim != 1 or x.size == 0:
        raise AlignmentError(f"forced alignment: bad waveform shape {x.shape}")
    pcm = (np.clip(resample(x, sample_rate, 16000), -1, 1) * 32767).astype(np.int16)
    with _ALIGNER.lock:
        decoder = _ALIGNER.decoder()
        unknown = [w for w in dict.fromkeys(words) if decoder.lookup_word(w) is None]
        if oov == "error":
            unknown = [w for w in dict.fromkeys(words) if w in _ALIGNER.added or w in unknown]
        elif oov != "espeak":
            raise AlignmentError(f"oov must be 'espeak' or 'error', got {oov!r}")
        if unknown and oov == "error":
            raise AlignmentError(
                f"forced alignment of {transcript!r}: out-of-vocabulary words {unknown}"
            )
        for word in [w for w in unknown if w not in _ALIGNER.added]:
            try:
                phones = espeak_to_cmu(espeak.phonemes(word, voice))
            except (AlignmentError, TTSError) as error:
                raise AlignmentError(
                    f"forced alignment of {transcript!r}: out-of-vocabulary word {word!r} "
                    f"has no usable pronunciation ({error})"
                ) from error
            if not phones:
                raise AlignmentError(f"out-of-vocabulary word {word!r}: empty pronunciation")
            decoder.add_word(word, phones, True)
            _ALIGNER.added[word] = phones
        segments = _decode(decoder, words, pcm)
        if segments is None:  # pruned away: once more with wide beams
            segments = _decode(_ALIGNER.decoder(wide=True), words, pcm)
        if segments is None:
            raise AlignmentError(
                f"forced alignment of {transcript!r} failed: no alignment of the words to the "
                "speech was found (wrong transcript, or not speech?)"
            )
    spoken = [s for s in segments if not s[0].startswith(("<", "[", "+")) and s[0] != "(NULL)"]
    if [w for w, _, _ in spoken] != words:
        raise AlignmentError(
            f"forced alignment of {transcript!r} failed: the speech does not fit the words "
            f"(got {[w for w, _, _ in spoken]})"
        )
    duration = x.size / sample_rate
    return [
        (token.word, min(start, duration), min(end, duration))
        for token, (_, start, end) in zip(tokens, spoken, strict=True)
    ]
