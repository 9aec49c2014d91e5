"""Read speech audio for feature extraction, with one clear error per bad file.

A WAV whose header declares more sample bytes than the file holds is a truncated copy and
is refused. A placeholder size (0, or 2**31 and above, which streaming writers leave when
they cannot seek back) is not a claim: such a file is read to its end, as libsndfile does.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import soundfile

from hmjax._util.errors import BadInputError

__all__ = ["audio_info", "read_wav"]

# libsndfile's header log: "data : 16000 (should be 956)" when the file ends early.
_WAV_DATA_SIZE = re.compile(r"^data\s*:\s*(\d+)\s*\(should be (\d+)\)", re.MULTILINE)
_PLACEHOLDER_SIZE = 2**31


def audio_info(path: str | Path) -> tuple[int, int]:
    """Return ``(num_samples, sample_rate)`` from the file header, without reading samples.

    Raises:
        BadInputError: the file is missing, unreadable, truncated or holds no samples.
    """
    path = Path(path)
    if not path.is_file():
        raise BadInputError(path, "missing file")
    try:
        info = soundfile.info(str(path))
    except Exception as err:  # libsndfile raises its own types; all mean "unreadable"
        raise BadInputError(path, f"unreadable audio ({_one_line(err, path)})") from err
    if info.frames <= 0:
        raise BadInputError(path, "empty audio (0 samples)")
    sizes = _WAV_DATA_SIZE.search(info.extra_info or "")
    if sizes is not None:
        declared, present = int(sizes.group(1)), int(sizes.group(2))
        if present < declared < _PLACEHOLDER_SIZE:
            raise BadInputError(
                path,
                f"truncated audio: the header declares {declared} bytes of samples, "
                f"the file holds {present}",
            )
    return int(info.frames), int(info.samplerate)


def read_wav(
    path: str | Path,
    *,
    start_s: float = 0.0,
    end_s: float | None = None,
    allow_silent: bool = False,
) -> tuple[np.ndarray, int]:
    """Read an audio file, or the segment ``[start_s, end_s)`` of it, as mono float64 in [-1, 1].

    Multichannel files are averaged to mono (IEMOCAP sentence wavs are already mono).

    Args:
        path: audio file (any format libsndfile reads; wav in the corpora here).
        start_s, end_s: the segment to read (an utterance of a long take); samples
            ``round(start_s * rate)`` to ``round(end_s * rate)``, ``end_s=None``: to the end.
        allow_silent: accept audio whose samples are all zero (off by default: such a
            file has no prosody, so a corpus build reports it).

    Returns:
        ``(waveform, sample_rate)`` with ``waveform`` of shape (num_samples,).

    Raises:
        BadInputError: missing, unreadable, truncated, empty, non-finite or all-zero audio.
    """
    path = Path(path)
    num_samples, rate = audio_info(path)
    start, stop = 0, None
    if start_s or end_s is not None:
        start = int(round(start_s * rate))
        stop = num_samples if end_s is None else min(num_samples, int(round(end_s * rate)))
        if not 0 <= start < stop:
            end = "the end" if end_s is None else f"{end_s:.3f} s"
            raise BadInputError(
                path,
                f"segment {start_s:.3f} s to {end} is not inside the audio "
                f"(0-{num_samples / rate:.3f} s)",
            )
    try:
        data, sample_rate = soundfile.read(
            str(path), start=start, stop=stop, dtype="float64", always_2d=True
        )
    except Exception as err:
        raise BadInputError(path, f"unreadable audio ({_one_line(err, path)})") from err
    if data.shape[0] == 0:
        raise BadInputError(path, "empty audio (0 samples)")
    waveform = data.mean(axis=1)
    if not np.all(np.isfinite(waveform)):
        raise BadInputError(path, "audio holds NaN or infinite samples")
    if not allow_silent and not np.any(waveform):
        raise BadInputError(path, "audio is all zeros (digital silence)")
    return waveform, int(sample_rate)


def _one_line(err: BaseException, path: Path) -> str:
    # libsndfile repeats the path; the report line names it once already.
    text = " ".join(str(err).replace(f"'{path}'", "").replace(str(path), "").split())
    return text.replace("Error opening :", "").strip() or type(err).__name__
