"""Audio reading: one clear error per bad file (bad input), mono float64 otherwise."""

from __future__ import annotations

import re
import struct

import numpy as np
import pytest
import soundfile
from helpers.corpus_fixtures import SR, harmonic, write_wav

from hmjax.data.features import BadInputError, audio_info, read_wav


@pytest.fixture
def wav_bytes(tmp_path):
    """The bytes of a 0.5 s 16-bit mono wav (44-byte header, 16000 bytes of samples)."""
    return write_wav(tmp_path / "ok.wav", harmonic(150.0, 0.5)[0]).read_bytes()


def _patched(raw: bytes, offset: int, fmt: str, value: int) -> bytes:
    out = bytearray(raw)
    out[offset : offset + struct.calcsize(fmt)] = struct.pack(fmt, value)
    return bytes(out)


def test_reads_mono_float64(tmp_path):
    x = harmonic(150.0, 0.5)[0]
    waveform, rate = read_wav(write_wav(tmp_path / "a.wav", np.stack([x, x], axis=1)))
    assert waveform.shape == (x.size,) and waveform.dtype == np.float64 and rate == SR
    assert audio_info(tmp_path / "a.wav") == (x.size, SR)


# ---- bad input -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda raw: raw[:1000], "truncated audio: the header declares 16000 bytes of samples, "),
        (lambda raw: _patched(raw, 40, "<I", 10**9), "truncated audio: the header declares"),
        (lambda raw: raw[:44], "empty audio (0 samples)"),
        (lambda raw: _patched(raw, 40, "<I", 0), "empty audio (0 samples)"),
        (lambda raw: raw[:30], "unreadable audio"),
        (lambda raw: b"", "unreadable audio"),
        (lambda raw: bytes(range(256)) * 20, "unreadable audio"),
        (lambda raw: b"RIFF\x00\x00 this is not a wave file at all", "unreadable audio"),
        (lambda raw: _patched(raw, 24, "<I", 0), "unreadable audio"),  # 0 Hz
        (lambda raw: _patched(raw, 22, "<H", 0), "unreadable audio"),  # 0 channels
    ],
    ids=[
        "truncated",
        "declares 1e9 bytes",
        "header only",
        "data size 0",
        "30 bytes",
        "0 bytes",
        "random bytes",
        "not wave",
        "rate 0",
        "0 channels",
    ],
)
def test_bad_wav_files_name_the_file(tmp_path, wav_bytes, make, message):
    path = tmp_path / "bad.wav"
    path.write_bytes(make(wav_bytes))
    with pytest.raises(BadInputError, match=re.escape(message)) as err:
        read_wav(path)
    assert err.value.path == path and isinstance(err.value, ValueError)


def test_bad_wav_samples(tmp_path):
    x = harmonic(150.0, 0.5)[0]
    soundfile.write(str(tmp_path / "nan.wav"), np.r_[x, np.nan], SR, subtype="FLOAT")
    with pytest.raises(BadInputError, match="NaN or infinite"):
        read_wav(tmp_path / "nan.wav")
    with pytest.raises(BadInputError, match="all zeros"):
        read_wav(write_wav(tmp_path / "zero.wav", np.zeros(SR)))
    assert not read_wav(tmp_path / "zero.wav", allow_silent=True)[0].any()
    with pytest.raises(BadInputError, match="missing file"):
        read_wav(tmp_path)  # a directory
    with pytest.raises(BadInputError, match="missing file"):
        read_wav(tmp_path / "absent.wav")


def test_wav_documented_finite_results(tmp_path, wav_bytes):
    # A streaming writer's placeholder size (it could not seek back): read to the end.
    path = tmp_path / "stream.wav"
    path.write_bytes(_patched(_patched(wav_bytes, 4, "<I", 0xFFFFFFFF), 40, "<I", 0xFFFFFFFF))
    waveform, rate = read_wav(path)
    assert waveform.shape == (8000,) and rate == SR
    # Extreme float samples and a header rate Praat cannot use are read as they are; the
    # check before F0 analysis (hmjax.data.features.prosody.check_audio) refuses them.
    x = harmonic(150.0, 0.5)[0]
    soundfile.write(str(tmp_path / "big.wav"), x * 1e30, SR, subtype="FLOAT")
    assert np.isfinite(read_wav(tmp_path / "big.wav")[0]).all()
    path.write_bytes(_patched(_patched(wav_bytes, 24, "<I", 1), 28, "<I", 2))
    assert read_wav(path)[1] == 1
    assert read_wav(write_wav(tmp_path / "one.wav", np.array([0.1])))[0].shape == (1,)
