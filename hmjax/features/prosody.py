"""Praat prosody (F0 and intensity) on the 120 fps head-motion frame grid.

Sec. 3.2 of Sadoughi & Busso (2016): F0 and intensity from Praat, 40 ms windows every
1/60 s, unvoiced F0 interpolated, resampled to the 120 fps motion-capture rate, plus first
and second derivatives, giving the 6-d speech vector [F0, I, dF0, dI, ddF0, ddI].

Frame ``t`` of every output is the instant ``t / fps`` seconds after the first audio
sample, the same instant as head-motion frame ``t`` (head readers use the same grid).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import parselmouth

from hmjax.features.errors import BadInputError

__all__ = [
    "SPEECH_FEATURES",
    "ProsodyConfig",
    "frame_count",
    "frame_times",
    "prosody",
]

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
        if not 0 < self.pitch_floor < self.pitch_ceiling:
            raise ValueError(
                f"need 0 < pitch_floor < pitch_ceiling, got {self.pitch_floor}, "
                f"{self.pitch_ceiling}"
            )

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


def prosody(
    waveform: np.ndarray,
    sample_rate: float,
    num_frames: int | None = None,
    fps: float = 120.0,
    **praat_options: Any,
) -> dict[str, np.ndarray]:
    """Prosodic speech features on the ``fps`` frame grid (Sec. 3.2, Sadoughi & Busso 2016).

    Args:
        waveform: mono audio, shape (num_samples,); float in [-1, 1] or integer PCM.
        sample_rate: Hz.
        num_frames: length T of the output grid; by default the frames inside the audio.
            Pass the head-motion length to get frame-by-frame aligned streams (frames past
            the last Praat frame hold the edge value; derivatives there are zero).
        fps: grid rate (120 fps, the motion-capture rate).
        **praat_options: fields of :class:`ProsodyConfig`, e.g. ``pitch_ceiling=300``.

    Returns:
        dict with ``"speech"`` (T, 6) float64 ``[F0, I, dF0, dI, ddF0, ddI]`` (F0 in Hz or
        semitones, I in dB, derivatives per second and per second squared), ``"voiced"``
        (T,) bool, ``"f0_hz"`` (T,) interpolated F0 in Hz, ``"intensity_db"`` (T,), and
        ``"times"`` (T,) seconds.

    Raises:
        BadInputError: empty, non-finite or silent audio, or audio with no voiced frame.
        ValueError: bad options.
    """
    config = ProsodyConfig(**praat_options)
    x = _as_float_waveform(waveform)
    duration = x.size / float(sample_rate)
    if num_frames is None:
        num_frames = frame_count(x.size, sample_rate, fps)
    if num_frames <= 0:
        raise BadInputError(None, f"audio too short for one frame ({duration:.3f} s)")
    sound = parselmouth.Sound(x, sampling_frequency=float(sample_rate))

    # Praat needs a few windows of signal; report rather than letting Praat throw.
    min_duration = 3.0 / config.pitch_floor + config.time_step
    if duration < min_duration:
        raise BadInputError(
            None, f"audio too short for Praat ({duration:.3f} s < {min_duration:.3f} s)"
        )

    # Sec. 3.2: autocorrelation F0, 40 ms window (3 periods of a 75 Hz floor), 60 fps hop.
    pitch = sound.to_pitch_ac(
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
    pitch_times = np.asarray(pitch.xs(), dtype=np.float64)
    f0_native = np.asarray(pitch.selected_array["frequency"], dtype=np.float64)
    voiced_native = f0_native > 0  # Praat marks unvoiced frames with 0 Hz
    if not voiced_native.any():
        raise BadInputError(None, "no voiced frame (no F0 found)")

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


def _derivatives(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """First and second time derivatives by central differences (one-sided at the ends)."""
    if x.size < 2:
        zeros = np.zeros_like(x)
        return zeros, zeros
    d1 = np.gradient(x, dt)
    return d1, np.gradient(d1, dt)


def _as_float_waveform(waveform: np.ndarray) -> np.ndarray:
    x = np.asarray(waveform)
    if x.ndim != 1:
        raise ValueError(f"waveform must be 1-D (mono), got shape {x.shape}")
    if np.issubdtype(x.dtype, np.integer):
        # Integer PCM: scale to [-1, 1) so Praat's dB scale matches float input.
        x = x.astype(np.float64) / float(np.iinfo(x.dtype).max + 1)
    else:
        x = x.astype(np.float64)
    if x.size == 0:
        raise BadInputError(None, "empty audio (0 samples)")
    if not np.all(np.isfinite(x)):
        raise BadInputError(None, "audio holds NaN or infinite samples")
    if not np.any(x):
        raise BadInputError(None, "audio is all zeros (digital silence)")
    return x
