r"""Incremental Praat prosody: the 6-d speech vector of :func:`hmjax.data.features.prosody.prosody`
for audio that arrives in chunks, frame by frame, with bounded look-ahead.

The output does not depend on how the audio was cut into chunks (bit for bit): every Praat
frame is computed by its own call on a segment of audio fixed by the frame's index alone,
on fixed absolute grids

$$\tau^p_j = W_p/2 + \varphi + j\,\Delta t, \qquad \tau^i_j = W_i/2 + \varphi + j\,\Delta t,$$

with $\Delta t$ the Praat hop, $W_p = 3 / f_\text{floor}$ the pitch window,
$W_i = 6.4 / f_\text{min}$ the physical intensity window and $\varphi = \Delta t / 4$ (offline
Praat centres its frames, so its offset lies in $[0, \Delta t / 2)$ and depends on the
duration). Pitch frame $j$ is analysed together with $c$ frames of left context and $r$ of
right context (Praat's voicing path is a Viterbi search over frames); intensity is local.

Differences from the offline recipe (``prosody(fill_silence(x, sr, seed=0))``):

- the grid offset $\varphi$ (offline varies with the duration), so values differ by the
  interpolation over at most $\Delta t / 4$;
- unvoiced F0 is bridged with at most ``f0_gap_frames`` pitch frames of look-ahead (gaps
  within reach are interpolated as offline; longer gaps hold the last value, then ramp to
  the next voiced value once it comes within reach);
- Praat's silence and voicing decisions use the peak of all audio up to the segment's end
  (offline: the peak of the whole utterance);
- digital silence gets white noise whose value depends only on the absolute sample index;
- Praat's F0 path search sees only $r$ frames after each frame (offline: the whole
  utterance), so an ambiguous octave or voicing decision can come out differently.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import parselmouth

from hmjax._util.errors import BadInputError
from hmjax.data.features.prosody import (
    MIN_SAMPLE_RATE,
    ProsodyConfig,
    frame_count,
    min_duration_s,
    praat_pitch,
)

__all__ = ["StreamingProsody"]

#: |x| below this is digital silence (as hmjax.data.parallel.silence.fill_silence).
SILENCE_THRESHOLD = 1e-4
#: Shortest quiet run that is filled, seconds.
SILENCE_MIN_RUN_S = 0.010
#: Raised-cosine ramp where a filled run touches speech, seconds.
SILENCE_RAMP_S = 0.002
#: RMS of the fill: max(-60 dBFS, 4 x threshold), as fill_silence without a reference.
SILENCE_NOISE_RMS = max(10 ** (-60 / 20), 4 * SILENCE_THRESHOLD)
#: Samples per block of the index-addressed noise.
NOISE_BLOCK = 4096


class _Ramp(NamedTuple):
    """A gap being bridged: linear from ``value`` at frame ``start`` to voiced frame ``end``."""

    start: int
    value: float
    end: int


class _Track:
    """Values on one Praat grid; their np.gradient derivatives, frame by frame."""

    def __init__(self, dt: float):
        self.dt = dt
        self.values: list[float] = []
        self.base = 0  # absolute index of values[0]
        self.total: int | None = None  # frame count, once the stream has ended

    @property
    def count(self) -> int:
        return self.base + len(self.values)

    def append(self, value: float) -> None:
        self.values.append(value)

    def trim(self, keep_from: int) -> None:
        drop = min(keep_from - self.base, len(self.values))
        if drop > 0:
            del self.values[:drop]
            self.base += drop

    def _d1(self, k: int) -> float:
        f, n, b = self.values, self.total, self.base
        if n == 1:
            return 0.0
        if k == 0:
            return (f[1 - b] - f[0 - b]) / self.dt
        if n is not None and k == n - 1:
            return (f[k - b] - f[k - 1 - b]) / self.dt
        return (f[k + 1 - b] - f[k - 1 - b]) / (2.0 * self.dt)

    def ready(self, k: int) -> bool:
        """Whether :meth:`triple` ``(k)`` can be computed (values up to k + 2 are known)."""
        if self.total is not None:
            return k < self.total
        return k + 2 < self.count

    def triple(self, k: int) -> tuple[float, float, float]:
        """Value, first and second derivative of frame k (np.gradient semantics)."""
        n = self.total
        if n == 1:
            return self.values[k - self.base], 0.0, 0.0
        if k == 0:
            d2 = (self._d1(1) - self._d1(0)) / self.dt
        elif n is not None and k == n - 1:
            d2 = (self._d1(k) - self._d1(k - 1)) / self.dt
        else:
            d2 = (self._d1(k + 1) - self._d1(k - 1)) / (2.0 * self.dt)
        return self.values[k - self.base], self._d1(k), d2


class StreamingProsody:
    r"""Praat prosody ``[F0, I, dF0, dI, ddF0, ddI]`` of a live stream on the ``fps`` grid.

    Push chunks of any length; each call returns the next frames of the grid ``t / fps``
    that can be computed. The frames are identical however the audio was cut into chunks.
    After :meth:`push`, every frame with ``t / fps + lookahead_s <= samples_in / sample_rate``
    has been returned; :meth:`flush` returns the rest, ``frame_count(samples_in,
    sample_rate, fps)`` rows in all.

    Args:
        sample_rate: Hz (whole number).
        config: Praat settings (the defaults of :class:`ProsodyConfig` if None).
        fps: output frame rate.
        f0_gap_frames: look-ahead $G$ of the unvoiced-F0 bridge, in pitch frames; each
            frame adds ``config.time_step`` to :attr:`lookahead_s`.
        context_frames: left context $c$ (pitch frames) of each pitch analysis.
        right_frames: right context $r$ (pitch frames) of each pitch analysis: Praat picks
            each frame's F0 candidate by a path search over the whole segment, so frames
            after it steer the choice (offline, the whole utterance does); each frame adds
            ``config.time_step`` to :attr:`lookahead_s`.
        f0_placeholder: F0 (in ``config.f0_unit``) held before the first voiced frame when
            that frame is out of reach, e.g. the voice's mean F0; default the middle of
            the pitch range.
        running_peak: give each pitch segment the peak of all audio so far (one sample set
            to it at the segment's first sample, outside every analysis window), as
            offline Praat uses the whole sound's peak for its voicing decisions.
    """

    def __init__(
        self,
        sample_rate: int,
        config: ProsodyConfig | None = None,
        fps: float = 120.0,
        *,
        f0_gap_frames: int = 3,
        context_frames: int = 9,
        right_frames: int = 1,
        f0_placeholder: float | None = None,
        running_peak: bool = True,
    ):
        if f0_gap_frames < 0 or context_frames < 0 or right_frames < 0:
            raise ValueError("f0_gap_frames, context_frames and right_frames must be >= 0")
        self.config = config or ProsodyConfig()
        self.sample_rate = int(sample_rate)
        self.fps = float(fps)
        self.gap = int(f0_gap_frames)
        self.context = int(context_frames)
        self.running_peak = bool(running_peak)
        self.right = int(right_frames)
        cfg, sr = self.config, self.sample_rate
        self.dt = cfg.time_step
        self.win_p = 3.0 / cfg.pitch_floor
        self.win_i = 6.4 / cfg.intensity_minimum_pitch
        self.phase = self.dt / 4.0
        self.delta = self.dt / 2.0
        self.tau0_p = self.win_p / 2 + self.phase
        self.tau0_i = self.win_i / 2 + self.phase
        hz = 0.5 * (cfg.pitch_floor + cfg.pitch_ceiling) if f0_placeholder is None else None
        self.placeholder = self._unit(hz) if hz is not None else float(f0_placeholder)
        self._min_run = int(round(SILENCE_MIN_RUN_S * sr))
        self._ramp = max(1, int(round(SILENCE_RAMP_S * sr)))
        self._noise: dict[int, np.ndarray] = {}
        # Audio still needed, from absolute sample _buf_start; running peak and the start
        # of the quiet run each sample belongs to (for silence runs entering a segment).
        self._buf = np.zeros(0)
        self._peak = np.zeros(0)
        self._run_start = np.zeros(0, dtype=np.int64)
        self._buf_start = 0
        self._samples_in = 0
        # Pitch: raw F0 (model unit, NaN unvoiced) from _raw_base; next frame to analyse.
        self._raw: list[float] = []
        self._raw_base = 0
        self._p_next = 0
        self._i_next = 0
        self._last: float | None = None
        self._bridge: _Ramp | None = None
        self._f0 = _Track(self.dt)
        self._int = _Track(self.dt)
        self._frames_out = 0
        self._closed = False

    # ------------------------------------------------------------------ public
    @property
    def samples_in(self) -> int:
        """Samples pushed so far."""
        return self._samples_in

    @property
    def frames_out(self) -> int:
        """Frames returned so far."""
        return self._frames_out

    @property
    def lookahead_s(self) -> float:
        r"""Worst-case delay (s) between a frame's time and the audio it needs.

        Frame $t$ at $s = t / \text{fps}$, with $\tau_k \le s < \tau_{k+1}$, interpolates
        Praat frames $k, k+1$; the second derivative at $k+1$ needs values to $k+3$; F0 at
        $k+3$ needs raw pitch to $k+3+G$, analysed with $r$ frames of right context, whose
        window ends $W_p/2$ past its centre, plus the segment margin $\delta/2$ and one
        sample of rounding at the lowest rate Praat is given (so the bound is the same at
        every rate). Intensity: $k+3$ and $W_i/2$.
        """
        pitch = (3 + self.right + self.gap) * self.dt + self.win_p / 2
        intensity = 3 * self.dt + self.win_i / 2
        return max(pitch, intensity) + self.delta / 2 + 1.0 / MIN_SAMPLE_RATE

    def push(self, samples: np.ndarray) -> np.ndarray:
        """Add audio; the new frames, (n, 6) float64 ``[F0, I, dF0, dI, ddF0, ddI]``."""
        if self._closed:
            raise RuntimeError("push after flush")
        x = np.asarray(samples, dtype=np.float64)
        if x.ndim != 1:
            raise ValueError(f"samples must be 1-D, got shape {x.shape}")
        self._append(x)
        self._analyse(final=False)
        return self._emit(frame_count(self._samples_in, self.sample_rate, self.fps))

    def flush(self) -> np.ndarray:
        """End the stream; the remaining frames up to ``frame_count(samples_in, ...)``."""
        if self._closed:
            raise RuntimeError("flush after flush")
        self._closed = True
        duration = self._samples_in / self.sample_rate
        if duration < min_duration_s(self.config):
            raise BadInputError(
                None,
                f"audio too short for Praat ({duration:.3f} s < "
                f"{min_duration_s(self.config):.3f} s)",
            )
        self._analyse(final=True)
        if self._f0.count == 0 or self._int.count == 0:
            raise BadInputError(
                None,
                f"audio too short for Praat intensity ({duration:.3f} s < "
                f"{self.win_i + self.delta:.3f} s)",
            )
        self._f0.total = self._f0.count
        self._int.total = self._int.count
        return self._emit(frame_count(self._samples_in, self.sample_rate, self.fps))

    # ------------------------------------------------------------------ audio
    def _append(self, x: np.ndarray) -> None:
        start = self._samples_in
        pos = np.arange(start, start + x.size, dtype=np.int64)
        quiet = np.abs(x) < SILENCE_THRESHOLD
        carry = self._run_start[-1] if self._run_start.size else 0
        run_start = np.maximum(np.maximum.accumulate(np.where(quiet, 0, pos + 1)), carry)
        peak0 = self._peak[-1] if self._peak.size else 0.0
        peak = np.maximum(np.maximum.accumulate(np.abs(x)), peak0) if x.size else x
        self._buf = np.concatenate([self._buf, x])
        self._peak = np.concatenate([self._peak, peak])
        self._run_start = np.concatenate([self._run_start, run_start])
        self._samples_in += x.size

    def _trim(self) -> None:
        lo = max(0, self._p_next - self.context)
        keep = min(self._pitch_segment(lo, lo)[0], self._intensity_segment(self._i_next)[0])
        drop = keep - self._buf_start
        if drop > 0:
            self._buf = self._buf[drop:]
            self._peak = self._peak[drop:]
            self._run_start = self._run_start[drop:]
            self._buf_start = keep

    def _noise_block(self, block: int) -> np.ndarray:
        if block not in self._noise:
            if len(self._noise) >= 4:
                self._noise.pop(next(iter(self._noise)))
            rng = np.random.default_rng((0, block))
            self._noise[block] = rng.standard_normal(NOISE_BLOCK) * SILENCE_NOISE_RMS
        return self._noise[block]

    def _noise_at(self, a: int, b: int) -> np.ndarray:
        """Noise of absolute samples [a, b): a function of the sample index only."""
        out = np.empty(b - a)
        pos = a
        while pos < b:
            block, offset = divmod(pos, NOISE_BLOCK)
            n = min(b - pos, NOISE_BLOCK - offset)
            out[pos - a : pos - a + n] = self._noise_block(block)[offset : offset + n]
            pos += n
        return out

    def _segment(self, a: int, b: int) -> np.ndarray:
        """Samples [a, b) with digital silence filled (cf. hmjax.data.parallel.silence)."""
        x = self._buf[a - self._buf_start : b - self._buf_start].copy()
        quiet = np.abs(x) < SILENCE_THRESHOLD
        if not quiet.any():
            return x
        edges = np.diff(np.concatenate([[0], quiet.astype(np.int8), [0]]))
        for s_loc, e_loc in zip(
            np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True
        ):
            start = int(self._run_start[a + s_loc - self._buf_start])  # true run start
            end = a + int(e_loc)
            open_right = e_loc == x.size  # the run may go on: its length is unknown yet
            length = end - start
            if length < self._min_run and not open_right:
                continue
            piece = self._noise_at(a + int(s_loc), end)
            r = min(self._ramp, length // 4)
            if r > 0:
                fade = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, r))
                if start > 0:  # ramp in where the run follows speech
                    lo, hi = max(start, a + s_loc), min(start + r, end)
                    if lo < hi:
                        piece[lo - a - s_loc : hi - a - s_loc] *= fade[lo - start : hi - start]
                if not open_right:  # ramp out into the speech that follows
                    lo = max(end - r, a + s_loc)
                    piece[lo - a - s_loc :] *= fade[::-1][lo - (end - r) :]
            x[s_loc:e_loc] += piece
        return x

    # ------------------------------------------------------------------ Praat
    def _unit(self, hz: float) -> float:
        if self.config.f0_unit == "semitones":
            return 12.0 * math.log2(hz / self.config.semitone_reference_hz)
        return hz

    def _pitch_segment(self, lo: int, hi: int) -> tuple[int, int]:
        """Absolute samples [a, b) whose centred Praat pitch frames are lo .. hi."""
        sr = self.sample_rate
        a = int(round((self.tau0_p + lo * self.dt - self.win_p / 2 - self.delta / 2) * sr))
        n = int(round((self.win_p + (hi - lo) * self.dt + self.delta) * sr))
        return a, a + n

    def _intensity_segment(self, j: int) -> tuple[int, int]:
        sr = self.sample_rate
        a = int(round((self.tau0_i + j * self.dt - self.win_i / 2 - self.delta / 2) * sr))
        return a, a + int(round((self.win_i + self.delta) * sr))

    def _pitch_frame(self, j: int, hi: int) -> float:
        """Raw F0 of pitch frame j (model unit; NaN when unvoiced), context to ``hi``."""
        lo = max(0, j - self.context)
        a, b = self._pitch_segment(lo, hi)
        x = self._segment(a, b)
        if self.running_peak:
            x[0] = self._peak[b - 1 - self._buf_start]
        sound = parselmouth.Sound(
            x, sampling_frequency=float(self.sample_rate), start_time=a / self.sample_rate
        )
        pitch = praat_pitch(sound, self.config)
        times = np.asarray(pitch.xs())
        k = int(np.argmin(np.abs(times - (self.tau0_p + j * self.dt))))
        hz = float(pitch.selected_array["frequency"][k])
        return self._unit(hz) if hz > 0 else math.nan

    def _intensity_frame(self, j: int) -> float:
        a, b = self._intensity_segment(j)
        sound = parselmouth.Sound(
            self._segment(a, b),
            sampling_frequency=float(self.sample_rate),
            start_time=a / self.sample_rate,
        )
        intensity = sound.to_intensity(
            minimum_pitch=self.config.intensity_minimum_pitch,
            time_step=self.config.time_step,
            subtract_mean=self.config.subtract_mean,
        )
        times = np.asarray(intensity.xs())
        k = int(np.argmin(np.abs(times - (self.tau0_i + j * self.dt))))
        return max(float(intensity.values[0, k]), self.config.intensity_floor_db)

    def _analyse(self, final: bool) -> None:
        n = self._samples_in
        while True:  # pitch frames with right_frames of right context
            j = self._p_next
            if self._pitch_segment(max(0, j - self.context), j + self.right)[1] > n:
                break
            self._raw.append(self._pitch_frame(j, j + self.right))
            self._p_next += 1
        while final:  # at the end: frames whose own window fits, without right context
            j = self._p_next
            if self._pitch_segment(max(0, j - self.context), j)[1] > n:
                break
            self._raw.append(self._pitch_frame(j, j))
            self._p_next += 1
        while self._intensity_segment(self._i_next)[1] <= n:
            self._int.append(self._intensity_frame(self._i_next))
            self._i_next += 1
        self._bridge_f0(final)
        self._trim()

    # ------------------------------------------------------------------ F0 gaps
    def _bridge_f0(self, final: bool) -> None:
        """Finalise F0 of the pitch frames whose look-ahead (G frames) is analysed."""
        while True:
            k = self._f0.count
            last_raw = self._p_next - 1
            if k > last_raw or (not final and k + self.gap > last_raw):
                break
            raw = self._raw
            value = raw[k - self._raw_base]
            if math.isnan(value):
                reach = min(k + self.gap, last_raw)
                m = next(
                    (i for i in range(k + 1, reach + 1) if not math.isnan(raw[i - self._raw_base])),
                    None,
                )
                if m is None:  # gap end out of reach: hold
                    value = self.placeholder if self._last is None else self._last
                elif self._last is None:  # leading gap within reach: offline holds
                    value = raw[m - self._raw_base]
                else:
                    if self._bridge is None or self._bridge.end != m:
                        self._bridge = _Ramp(k - 1, self._last, m)
                    ramp, target = self._bridge, raw[m - self._raw_base]
                    value = ramp.value + (target - ramp.value) * (k - ramp.start) / (m - ramp.start)
            else:
                self._bridge = None
            self._f0.append(value)
            self._last = value
        drop = self._f0.count - self._raw_base
        if drop > 0:
            del self._raw[:drop]
            self._raw_base += drop

    # ------------------------------------------------------------------ output
    def _sample(self, track: _Track, tau0: float, s: float) -> tuple[float, float, float] | None:
        """np.interp of a track's value and derivatives at time s (None: not ready)."""
        u = (s - tau0) / self.dt
        if u < 0:  # before the first frame: held value, zero derivatives
            return (track.values[0 - track.base], 0.0, 0.0) if track.count > 0 else None
        n = track.total
        if n is not None and u >= n - 1:
            v = track.values[n - 1 - track.base]
            return track.triple(n - 1) if u == n - 1 else (v, 0.0, 0.0)
        k = int(math.floor(u))
        if not track.ready(k + 1):
            return None
        lo, hi = track.triple(k), track.triple(k + 1)
        w = (s - (tau0 + k * self.dt)) / self.dt
        return tuple(a + (b - a) * w for a, b in zip(lo, hi, strict=True))

    def _emit(self, limit: int) -> np.ndarray:
        rows = []
        while self._frames_out < limit:
            s = self._frames_out / self.fps
            p = self._sample(self._f0, self.tau0_p, s)
            i = self._sample(self._int, self.tau0_i, s) if p is not None else None
            if i is None:
                break
            rows.append((p[0], i[0], p[1], i[1], p[2], i[2]))
            self._frames_out += 1
        # Keep the values the next frame's derivatives need (two frames back).
        s = self._frames_out / self.fps
        for track, tau0 in ((self._f0, self.tau0_p), (self._int, self.tau0_i)):
            track.trim(max(0, int(math.floor((s - tau0) / self.dt)) - 2))
        return np.asarray(rows, dtype=np.float64).reshape(-1, 6)
