"""Praat prosody (F0 and intensity) on the 120 fps head-motion frame grid.

Sec. 3.2 of Sadoughi & Busso (2016): F0 and intensity from Praat, 40 ms windows every
1/60 s, unvoiced F0 interpolated, resampled to the 120 fps motion-capture rate, plus first
and second derivatives, giving the 6-d speech vector [F0, I, dF0, dI, ddF0, ddI].

Frame ``t`` of every output is the instant ``t / fps`` seconds after the first audio
sample, the same instant as head-motion frame ``t`` (head readers use the same grid).

What audio Praat can analyse is decided once, in :func:`check_audio`, used by
:func:`prosody` and by the corpus readers (so ``hmjax corpus info`` reports the same
utterances that feature extraction would refuse):

- a sample rate that is a whole number of Hz, at least :data:`MIN_SAMPLE_RATE` (8 kHz,
  the telephone band: the 40 ms window then holds 320 samples, and F0 up to the 500 Hz
  ceiling with its first harmonics lies below the Nyquist frequency) and above twice the
  pitch ceiling;
- a 1-D real numeric waveform (float in [-1, 1], or integer PCM), finite, not all zeros
  (digital silence has no prosody: an error, not a zero contour), with float samples
  within +-2**31 (anything larger is not audio, not even unscaled 32-bit PCM);
- at least :func:`min_duration_s` seconds: three periods of the pitch floor (Praat's
  pitch window) plus one hop, and the intensity window (6.4 periods of its minimum
  pitch): 0.080 s with the defaults.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import parselmouth

from hmjax._util.errors import BadInputError

__all__ = [
    "MIN_SAMPLE_RATE",
    "SPEECH_FEATURES",
    "ProsodyConfig",
    "check_audio",
    "check_rate",
    "float_samples",
    "frame_count",
    "frame_times",
    "min_duration_s",
    "praat_pitch",
    "prosody",
]

#: Lowest sample rate (Hz) accepted for F0 analysis (see the module docstring).
MIN_SAMPLE_RATE = 8000
#: Highest frame-grid rate (fps); head-motion capture runs at 25-240 fps.
MAX_FPS = 1000.0
#: ``num_frames`` may run past the audio by at most this (held values are not prosody).
MAX_PAD_S = 1.0
#: Largest float sample magnitude accepted (the range of 32-bit integer PCM).
MAX_ABS_SAMPLE = 2.0**31

#: Names of the six speech features, in column order.
SPEECH_FEATURES: tuple[str, ...] = (
    "f0",
    "intensity",
    "d_f0",
    "d_intensity",
    "dd_f0",
    "dd_intensity",
)


@dataclass(frozen=True)
class ProsodyConfig:
    """Praat analysis settings; the defaults are the paper's (Sec. 3.2).

    Attributes:
        time_step: Praat frame hop in seconds (1/60 s: 60 fps).
        pitch_floor: Hz. Praat's autocorrelation window is 3 periods of the floor, so
            75 Hz gives the paper's 40 ms window.
        pitch_ceiling: Hz (500 by default; corpus extraction allows per-speaker or
            per-gender overrides).
        max_number_of_candidates, very_accurate, silence_threshold, voicing_threshold,
            octave_cost, octave_jump_cost, voiced_unvoiced_cost: Praat's "To Pitch (ac)"
            settings, Praat's defaults (``very_accurate`` off keeps the 40 ms window).
        intensity_minimum_pitch: Hz. Praat's intensity window has an effective duration of
            3.2 / minimum pitch, so 80 Hz gives 40 ms.
        subtract_mean: Praat's "subtract mean pressure" for intensity.
        intensity_floor_db: intensity is clipped from below here. Praat reports -300 dB for
            digital silence; such outliers would dominate the derivatives and the variance.
            0 dB is below the RMS of one 16-bit quantisation step.
        f0_unit: ``"hz"`` or ``"semitones"`` (re ``semitone_reference_hz``) for the F0
            column of the speech vector; ``f0_hz`` is always in Hz.
        semitone_reference_hz: reference of the semitone scale.
    """

    time_step: float = 1.0 / 60.0
    pitch_floor: float = 75.0
    pitch_ceiling: float = 500.0
    max_number_of_candidates: int = 15
    very_accurate: bool = False
    silence_threshold: float = 0.03
    voicing_threshold: float = 0.45
    octave_cost: float = 0.01
    octave_jump_cost: float = 0.35
    voiced_unvoiced_cost: float = 0.14
    intensity_minimum_pitch: float = 80.0
    subtract_mean: bool = True
    intensity_floor_db: float = 0.0
    f0_unit: Literal["hz", "semitones"] = "hz"
    semitone_reference_hz: float = 100.0

    def __post_init__(self):
        if self.f0_unit not in ("hz", "semitones"):
            raise ValueError(f"f0_unit must be 'hz' or 'semitones', got {self.f0_unit!r}")
        if not 0 < self.pitch_floor < self.pitch_ceiling < math.inf:
            raise ValueError(
                f"need 0 < pitch_floor < pitch_ceiling, got {self.pitch_floor}, "
                f"{self.pitch_ceiling}"
            )
        if not 0 < self.time_step < math.inf:
            raise ValueError(f"time_step must be positive seconds, got {self.time_step}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable dict (used for cache keys and model metadata)."""
        return dataclasses.asdict(self)


def frame_count(num_samples: int, sample_rate: float, fps: float = 120.0) -> int:
    """Number of grid frames ``t / fps`` that fall inside the audio (``t / fps < duration``)."""
    # Tolerance absorbs float error when the duration is an exact multiple of 1/fps.
    return max(0, math.ceil(num_samples * fps / sample_rate - 1e-9))


def frame_times(num_frames: int, fps: float = 120.0) -> np.ndarray:
    """Times in seconds of the frame grid: ``t / fps`` for ``t = 0 .. num_frames - 1``."""
    return np.arange(num_frames, dtype=np.float64) / fps


def min_duration_s(config: ProsodyConfig | None = None) -> float:
    """Shortest audio Praat analyses: three periods of the pitch floor plus one hop (F0),
    and no less than the intensity window, 6.4 periods of its minimum pitch (plus 1 us:
    Praat's own quotient rounds up)."""
    config = config or ProsodyConfig()
    pitch = 3.0 / config.pitch_floor + config.time_step
    return max(pitch, 6.4 / config.intensity_minimum_pitch + 1e-6)


def check_audio(
    waveform: np.ndarray,
    sample_rate: float,
    config: ProsodyConfig | None = None,
    source: str | Path | None = None,
) -> tuple[np.ndarray, int]:
    """The waveform as float64 (PCM scaled to [-1, 1)) and the rate as an int, if analysable.

    The one check of analysable audio (see the module docstring), shared by
    :func:`prosody` and the corpus readers.

    Args:
        waveform: mono audio, shape (num_samples,); float in [-1, 1] or integer PCM
            (unsigned PCM is centred on its midpoint).
        sample_rate: Hz.
        config: Praat settings (the pitch floor and ceiling set the limits).
        source: the file (or a description) named in the error.

    Raises:
        BadInputError: naming ``source`` and the problem.
    """
    config = config or ProsodyConfig()
    rate = check_rate(sample_rate, config, source)
    x = float_samples(waveform, source)
    duration = x.size / rate
    if duration < min_duration_s(config):
        raise BadInputError(
            source,
            f"audio too short for Praat ({duration:.3f} s < {min_duration_s(config):.3f} s)",
        )
    return x, rate


def check_rate(
    sample_rate: float, config: ProsodyConfig | None = None, source: str | Path | None = None
) -> int:
    """``sample_rate`` as an int if F0 analysis can use it (see the module docstring), else
    BadInputError naming ``source``."""
    config = config or ProsodyConfig()
    rate = _whole(sample_rate, "sample_rate", source)
    minimum = max(MIN_SAMPLE_RATE, 2.0 * config.pitch_ceiling)
    if rate < minimum:
        raise BadInputError(
            source,
            f"sample rate {rate} Hz is below the {minimum:g} Hz that F0 analysis needs "
            f"(pitch ceiling {config.pitch_ceiling:g} Hz)",
        )
    return rate


def prosody(
    waveform: np.ndarray,
    sample_rate: float,
    num_frames: int | None = None,
    fps: float = 120.0,
    *,
    source: str | Path | None = None,
    **praat_options: Any,
) -> dict[str, np.ndarray]:
    """Prosodic speech features on the ``fps`` frame grid (Sec. 3.2, Sadoughi & Busso 2016).

    Args:
        waveform: mono audio, shape (num_samples,); float in [-1, 1] or integer PCM.
        sample_rate: Hz.
        num_frames: length T of the output grid; by default the frames inside the audio.
            Pass the head-motion length to get frame-by-frame aligned streams (frames past
            the last Praat frame hold the edge value; derivatives there are zero).
            At most :data:`MAX_PAD_S` (1 s) past the audio.
        fps: grid rate (120 fps, the motion-capture rate), at most :data:`MAX_FPS`.
        source: the audio file (or a description) that errors name.
        **praat_options: fields of :class:`ProsodyConfig`, e.g. ``pitch_ceiling=300``.

    Returns:
        dict with ``"speech"`` (T, 6) float64 ``[F0, I, dF0, dI, ddF0, ddI]`` (F0 in Hz or
        semitones, I in dB, derivatives per second and per second squared), ``"voiced"``
        (T,) bool, ``"f0_hz"`` (T,) interpolated F0 in Hz, ``"intensity_db"`` (T,), and
        ``"times"`` (T,) seconds.

    Raises:
        BadInputError: audio that :func:`check_audio` refuses, audio with no voiced frame,
            or a bad ``fps`` / ``num_frames``; the message names ``source``.
        ValueError: bad options.
    """
    config = ProsodyConfig(**praat_options)
    x, sample_rate = check_audio(waveform, sample_rate, config, source)
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not 0 < fps <= MAX_FPS:
        raise BadInputError(source, f"fps must be in (0, {MAX_FPS:g}], got {fps!r}")
    fps = float(fps)
    inside = frame_count(x.size, sample_rate, fps)
    if num_frames is None:
        num_frames = inside
    num_frames = _whole(num_frames, "num_frames", source)
    if num_frames > inside + math.ceil(MAX_PAD_S * fps):
        raise BadInputError(
            source,
            f"num_frames {num_frames} runs more than {MAX_PAD_S:g} s past the audio "
            f"({inside} frames at {fps:g} fps)",
        )
    sound = parselmouth.Sound(x, sampling_frequency=float(sample_rate))

    pitch = praat_pitch(sound, config)
    pitch_times = np.asarray(pitch.xs(), dtype=np.float64)
    f0_native = np.asarray(pitch.selected_array["frequency"], dtype=np.float64)
    voiced_native = f0_native > 0  # Praat marks unvoiced frames with 0 Hz
    if not voiced_native.any():
        raise BadInputError(source, "no voiced frame (no F0 found)")

    # Sec. 3.2: intensity with an effective 40 ms window (3.2 / 80 Hz) at the same hop.
    intensity = sound.to_intensity(
        minimum_pitch=config.intensity_minimum_pitch,
        time_step=config.time_step,
        subtract_mean=config.subtract_mean,
    )
    intensity_times = np.asarray(intensity.xs(), dtype=np.float64)
    intensity_native = np.maximum(
        np.asarray(intensity.values, dtype=np.float64)[0], config.intensity_floor_db
    )

    # Unvoiced frames: linear interpolation across gaps, edges held (np.interp semantics).
    f0_filled_hz = np.interp(pitch_times, pitch_times[voiced_native], f0_native[voiced_native])
    if config.f0_unit == "semitones":
        # Interpolate in the semitone domain so the gap fill is linear in the model's unit.
        st = 12.0 * np.log2(f0_native[voiced_native] / config.semitone_reference_hz)
        f0_model = np.interp(pitch_times, pitch_times[voiced_native], st)
    else:
        f0_model = f0_filled_hz

    # Derivatives on each object's own uniform grid, before resampling: differentiating
    # a linearly upsampled signal would give a staircase slope and spiky curvature.
    d_f0, dd_f0 = _derivatives(f0_model, config.time_step)
    d_i, dd_i = _derivatives(intensity_native, config.time_step)

    # Resample onto the head-motion grid using each Praat object's own frame times
    # (pitch and intensity frames start at different times).
    times = frame_times(num_frames, fps)
    out_f0 = np.interp(times, pitch_times, f0_model)
    out_f0_hz = np.interp(times, pitch_times, f0_filled_hz)
    out_i = np.interp(times, intensity_times, intensity_native)
    speech = np.stack(
        [
            out_f0,
            out_i,
            np.interp(times, pitch_times, d_f0, left=0.0, right=0.0),
            np.interp(times, intensity_times, d_i, left=0.0, right=0.0),
            np.interp(times, pitch_times, dd_f0, left=0.0, right=0.0),
            np.interp(times, intensity_times, dd_i, left=0.0, right=0.0),
        ],
        axis=1,
    )
    # Voiced flag of the nearest Praat pitch frame.
    nearest = np.clip(np.rint((times - pitch_times[0]) / config.time_step), 0, pitch_times.size - 1)
    voiced = voiced_native[nearest.astype(np.int64)]
    return {
        "speech": speech,
        "voiced": voiced,
        "f0_hz": out_f0_hz,
        "intensity_db": out_i,
        "times": times,
    }


def praat_pitch(sound: parselmouth.Sound, config: ProsodyConfig) -> parselmouth.Pitch:
    """Praat's "To Pitch (ac)" of ``sound`` with every setting of ``config``.

    Sec. 3.2: autocorrelation F0, 40 ms window (3 periods of a 75 Hz floor), 60 fps hop.
    """
    return sound.to_pitch_ac(
        time_step=config.time_step,
        pitch_floor=config.pitch_floor,
        max_number_of_candidates=config.max_number_of_candidates,
        very_accurate=config.very_accurate,
        silence_threshold=config.silence_threshold,
        voicing_threshold=config.voicing_threshold,
        octave_cost=config.octave_cost,
        octave_jump_cost=config.octave_jump_cost,
        voiced_unvoiced_cost=config.voiced_unvoiced_cost,
        pitch_ceiling=config.pitch_ceiling,
    )


def _derivatives(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """First and second time derivatives by central differences (one-sided at the ends)."""
    if x.size < 2:
        zeros = np.zeros_like(x)
        return zeros, zeros
    d1 = np.gradient(x, dt)
    return d1, np.gradient(d1, dt)


def _whole(value: Any, name: str, source: str | Path | None) -> int:
    """A positive whole number (int, or an integer-valued float), else BadInputError."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if not ok or not math.isfinite(value) or value <= 0 or value != math.floor(value):
        raise BadInputError(source, f"{name} must be a positive whole number, got {value!r}")
    return int(value)


def float_samples(
    waveform: np.ndarray, source: str | Path | None, *, allow_silent: bool = False
) -> np.ndarray:
    """``waveform`` as finite float64 samples (integer PCM scaled to [-1, 1)), or
    BadInputError naming ``source``; all zeros is refused unless ``allow_silent``."""
    try:
        x = np.asarray(waveform)
    except Exception as err:  # ragged lists and the like
        raise BadInputError(source, f"waveform is not an array ({err})") from None
    if x.ndim != 1:
        raise BadInputError(source, f"waveform must be 1-D (mono), got shape {x.shape}")
    if x.dtype.kind not in "iuf":  # not bool, complex, strings or objects
        raise BadInputError(source, f"waveform must hold real numbers, got dtype {x.dtype}")
    if x.size == 0:
        raise BadInputError(source, "empty audio (0 samples)")
    if np.issubdtype(x.dtype, np.unsignedinteger):
        # Unsigned PCM (8-bit wav): silence is the midpoint.
        half = float(np.iinfo(x.dtype).max // 2 + 1)
        x = (x.astype(np.float64) - half) / half
    elif np.issubdtype(x.dtype, np.integer):
        # Integer PCM: scale to [-1, 1) so Praat's dB scale matches float input.
        x = x.astype(np.float64) / float(np.iinfo(x.dtype).max + 1)
    else:
        x = x.astype(np.float64)
    if not np.all(np.isfinite(x)):
        raise BadInputError(source, "audio holds NaN or infinite samples")
    peak = float(np.abs(x).max())
    if peak > MAX_ABS_SAMPLE:
        raise BadInputError(
            source, f"samples up to {peak:.3g}: not audio (float samples lie in [-1, 1])"
        )
    if peak == 0.0 and not allow_silent:
        raise BadInputError(source, "audio is all zeros (digital silence)")
    return x
