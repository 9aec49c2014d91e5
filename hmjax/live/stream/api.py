r"""``HeadMotionStream``: head motion for speech as it plays, with a bounded lag.

::

    from hmjax.live.stream import HeadMotionStream
    s = HeadMotionStream(model="default", voice="female", lag_s=0.2, expressiveness=1.0)
    for chunk in audio_chunks:                 # mono, any length, any sample rate
        angles = s.push(chunk, sample_rate)    # (n, 3) degrees (pitch, yaw, roll), 120 fps
    angles = s.flush()                         # the rest

Pipeline per push: the audio's Praat prosody on fixed analysis windows
(:class:`hmjax.data.features.streaming.StreamingProsody`), normalised with the model's voice
statistics; fixed-lag MMSE in the jDBN (:class:`~hmjax.live.stream.smoother.FixedLagSmoother`);
the synthesis low-pass run causally (:class:`~hmjax.live.stream.filter.CausalLowpass`) and
shifted back by its delay; the expressiveness gain about the neutral pose.

**Lag.** Frame $t$ (time $t / 120$ s) is returned by the push after which the audio
reaches $t / 120 + \text{lag\_s}$, at the latest. The lag pays, in order, for the
prosody's look-ahead (``feature_lookahead_s``: Praat's windows, the F0 gap fill, the
derivatives; 0.141 s, shortened to as little as 0.094 s when ``lag_s`` is shorter), the
filter's delay (``filter_delay_frames``, up to 7 frames at 4 Hz; what the lag cannot pay is
left uncompensated, so the motion then trails the speech by the rest) and the smoother's
look-ahead (``lag_frames``). ``lag_s`` below 0.094 s is refused.

**Chunks.** The output does not depend on how the audio is cut: every analysis window
sits on a fixed grid of the stream's time, so 10 ms and 1 s chunks give the same frames.
After ``flush`` the stream has returned ``frame_count(samples, rate)`` frames (a frame
for every instant $t / 120$ inside the audio, as offline) and is closed.

**Bad chunks** (NaN or infinite samples, a non-numeric dtype, not 1-D, no samples, a
sample rate other than the first push's, a push after ``flush``) raise
:class:`StreamError` before anything is consumed: the stream stays usable as if the
chunk had not been sent. An error inside the analysis itself closes the stream.

**Expressiveness** scales the motion's deviation from the neutral pose; 0 is a still
head, 1 the training corpus' amplitude (:mod:`hmjax.live.agent.calibration`), above 1
exaggerated. It may be changed between pushes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hmjax._util.checks import check_number
from hmjax._util.errors import BadInputError
from hmjax.data.features import FeatureConfig, SpeechNormaliser
from hmjax.data.features.prosody import ProsodyConfig, check_rate, float_samples
from hmjax.data.features.streaming import StreamingProsody
from hmjax.data.tts import TTSError
from hmjax.data.tts.voices import resolve_voice, voice_gender
from hmjax.jdbn.params import JDBNParams
from hmjax.jdbn.synthesis import neutral_pose
from hmjax.live.agent.calibration import cached_gain
from hmjax.live.agent.defaults import default_model
from hmjax.live.agent.model import SpeakModel, load_speak_model
from hmjax.live.agent.options import FPS, MAX_EXPRESSIVENESS, SpeakError
from hmjax.live.stream.filter import CausalLowpass
from hmjax.live.stream.smoother import FixedLagSmoother

__all__ = ["HeadMotionStream", "MotionPipeline", "StreamError", "stream_gain"]

_NOMINAL_RATE = 16000  # the prosody's rate until the first push (its look-ahead is the same)
#: Pitch frames of look-ahead of the unvoiced-F0 bridge when the lag allows (0.141 s of
#: prosody look-ahead in all; 0 frames: 0.094 s, the least).
F0_GAP_FRAMES = 3


class StreamError(ValueError):
    """A bad chunk or option for :class:`HeadMotionStream`; the message says what."""


class MotionPipeline:
    r"""Normalised speech frames in, head frames out: fixed-lag MMSE, then the causal
    low-pass with its delay taken back (frame $t$ is the filter's output $t + d$; the end
    is padded with the last pose), before any gain. Frame ``t`` comes out once speech frame
    ``t + lag_frames + delay_frames`` is in.

    Args:
        params: the model.
        lag_frames: the smoother's look-ahead.
        smooth_hz: cutoff of the causal low-pass; ``None``: none.
        delay_frames: frames of the filter's delay to take back (at most its delay).
    """

    def __init__(
        self,
        params: JDBNParams,
        lag_frames: int,
        smooth_hz: float | None = 4.0,
        delay_frames: int | None = None,
    ):
        self.smoother = FixedLagSmoother(params, lag_frames)
        self.lowpass = CausalLowpass(smooth_hz, FPS) if smooth_hz else None
        full = self.lowpass.delay_frames if self.lowpass else 0
        self.delay_frames = full if delay_frames is None else min(int(delay_frames), full)
        self._to_drop = self.delay_frames
        self._last: np.ndarray | None = None

    def _out(self, head: np.ndarray) -> np.ndarray:
        if len(head):
            self._last = head[-1]
        y = self.lowpass.push(head) if self.lowpass else np.asarray(head, np.float64)
        drop = min(self._to_drop, len(y))
        self._to_drop -= drop
        return y[drop:]

    def push(self, speech: np.ndarray) -> np.ndarray:
        """``(n, Ds)`` frames in; the ``(m, Dh)`` float64 frames now due."""
        return self._out(self.smoother.push(speech))

    def flush(self) -> np.ndarray:
        """The remaining frames: as many in all as speech frames were pushed."""
        y = self._out(self.smoother.flush())
        if self.lowpass is None or self._last is None or self.delay_frames == 0:
            return y
        tail = self.lowpass.push(np.repeat(self._last[None], self.delay_frames, 0))
        drop = min(self._to_drop, len(tail))
        return np.concatenate([y, tail[drop:]])


def stream_gain(
    params: JDBNParams,
    speech,
    head,
    lag_frames: int,
    smooth_hz: float | None = 4.0,
    delay_frames: int | None = None,
) -> np.ndarray:
    r"""Per-axis gain $\operatorname{std}(h) / \operatorname{std}(\hat h)$ of the stream's
    motion (:class:`MotionPipeline` over each utterance of ``speech``) against the recorded
    ``head``; an axis that does not move gets 1."""
    synth = []
    for x in speech:
        p = MotionPipeline(params, lag_frames, smooth_hz, delay_frames)
        synth.append(np.concatenate([p.push(x), p.flush()]))
    spread = np.concatenate(synth).std(0)
    target = np.concatenate([np.asarray(h, np.float64) for h in head]).std(0)
    still = spread <= 1e-9 * np.maximum(target, 1.0)
    return np.where(still, 1.0, target / np.where(still, 1.0, spread))


def _number(value, name: str, low: float, high: float = math.inf) -> float:
    return float(check_number(value, name, low, high, error=StreamError))


def _samples(chunk) -> np.ndarray:
    """``chunk`` as float64 samples (integer PCM scaled; silence allowed), or StreamError."""
    try:
        x = np.asarray(chunk)
    except Exception as err:  # ragged lists and the like
        raise StreamError(f"the chunk is not an array of samples ({err})") from None
    if x.size == 0:
        raise StreamError("empty chunk (0 samples)")
    try:
        return float_samples(x, None, allow_silent=True)
    except BadInputError as err:
        raise StreamError(f"bad chunk: {err.reason}") from None


class HeadMotionStream:
    r"""Head motion for speech pushed in chunks (see the module docstring).

    Args:
        model: ``"default"`` (the cached default model of ``voice``, as ``hmjax speak``;
            trained on first use), a speak model file, a
            :class:`~hmjax.live.agent.model.SpeakModel`, or :class:`~hmjax.jdbn.params.JDBNParams`
            with ``normaliser`` and ``voice_group``.
        voice: the TTS voice of the default model (``female``, ``male``,
            ``BACKEND:VOICE``); with a model file, if given, it must be the model's voice.
        lag_s: the latency bound in seconds (at least ``feature_lookahead_s``).
        expressiveness: motion gain, in ``[0, 10]``; 1 is calibrated.
        smooth_hz: cutoff of the causal low-pass (4 Hz, as ``hmjax speak``); ``None``: none.
        calibration: ``"auto"`` (the model's training corpus, when at hand), ``None``
            (gain 1: the raw MMSE amplitude), a per-axis gain, or ``(speech, head)``
            lists of normalised speech and recorded motion to calibrate on.
        normaliser, voice_group: the :class:`~hmjax.data.features.SpeechNormaliser` and its
            group for a bare ``JDBNParams`` model.
        prosody: Praat settings for a bare ``JDBNParams`` model (default the paper's).
        lookahead: look-ahead options of the streaming prosody
            (:class:`~hmjax.data.features.streaming.StreamingProsody`: ``f0_gap_frames``,
            ``right_frames``, ``context_frames``); more look-ahead tracks offline features
            more closely, at the cost of lag. By default the F0 gap bridge looks 3 frames
            ahead (0.141 s of prosody look-ahead), fewer when ``lag_s`` is shorter (down
            to 0 frames, 0.094 s, the least ``lag_s``).
        progress, log: progress bars and messages while a default model trains.

    Attributes:
        lag_frames: the smoother's look-ahead in frames.
        filter_delay_frames: frames of the filter's delay taken back.
        feature_lookahead_s: the prosody's look-ahead (the same at every sample rate).
        gain: the per-axis calibration gain; ``calibrated``: whether it was measured.
        neutral: the pose expressiveness scales about.
    """

    def __init__(
        self,
        model="default",
        voice: str | None = None,
        lag_s: float = 0.2,
        expressiveness: float = 1.0,
        *,
        smooth_hz: float | None = 4.0,
        calibration="auto",
        normaliser=None,
        voice_group: str | None = None,
        prosody: ProsodyConfig | None = None,
        lookahead: dict | None = None,
        progress: bool = False,
        log=None,
    ):
        self.lag_s = _number(lag_s, "lag_s", 0.0, 60.0)
        if smooth_hz is not None:
            smooth_hz = _number(smooth_hz, "smooth_hz", 0.0, FPS / 2)
            if smooth_hz == FPS / 2:
                raise StreamError(f"smooth_hz must be below {FPS / 2:g} Hz (Nyquist)")
        self.smooth_hz = smooth_hz or None  # 0: no smoothing
        self.expressiveness = expressiveness
        self.speak_model = self._speak_model(model, voice, progress, log)
        if self.speak_model is not None:
            self.params = self.speak_model.params
            self._init_from_metadata(self.speak_model)
        elif isinstance(model, JDBNParams):
            if normaliser is None or voice_group is None:
                raise StreamError("a JDBNParams model needs normaliser= and voice_group=")
            if voice_group not in normaliser.groups:
                raise StreamError(f"the normaliser has no group {voice_group!r}")
            self.params = model
            self._normaliser, self._group = normaliser, voice_group
            self._prosody = prosody or ProsodyConfig()
        else:
            raise StreamError(
                f"model must be 'default', a model file, a SpeakModel or JDBNParams, got {model!r}"
            )
        self.neutral = neutral_pose(self.params)
        self.head_dim = int(self.params.head_means.shape[-1])
        self._calibration = calibration
        self._lookahead = dict(lookahead or {})
        unknown = set(self._lookahead) - {"f0_gap_frames", "right_frames", "context_frames"}
        if unknown:
            raise StreamError(f"unknown lookahead option(s) {sorted(unknown)}")
        self.sample_rate: int | None = None
        self.samples_in = 0
        self.frames_out = 0
        self.closed = False
        self._setup(_NOMINAL_RATE)  # compiles the smoother now, not in the first push

    # --- set-up

    @staticmethod
    def _speak_model(model, voice, progress, log) -> SpeakModel | None:
        if isinstance(model, SpeakModel):
            return model
        if isinstance(model, str) and model == "default":
            try:
                chosen = resolve_voice(voice if voice is not None else "female")
            except TTSError as err:
                raise StreamError(str(err)) from None
            path = default_model(chosen, progress=progress, log=log or (lambda *_: None))
            return load_speak_model(path, what="cached model")
        if isinstance(model, str | Path):
            try:
                loaded = load_speak_model(model)
            except SpeakError as err:
                raise StreamError(str(err)) from None
            if voice is not None:
                try:
                    label = resolve_voice(voice).label
                except TTSError as err:
                    raise StreamError(str(err)) from None
                if label != loaded.voice:
                    raise StreamError(
                        f"model {loaded.path} is adapted to voice {loaded.voice}, not {label}"
                    )
            return loaded
        return None

    def _init_from_metadata(self, model: SpeakModel) -> None:
        meta = model.metadata
        config = FeatureConfig.from_dict(meta.get("features") or {})
        backend, _, name = model.voice.partition(":")
        options = config.prosody_options(meta["voice_group"], voice_gender(backend, name))
        self._prosody = ProsodyConfig(**options)
        self._normaliser = SpeechNormaliser.from_dict(meta["normalization"])
        self._group = meta["voice_group"]

    def _new_prosody(self, rate: int):
        """The streaming prosody; unless ``lookahead`` fixes it, the F0 gap bridge gets
        :data:`F0_GAP_FRAMES` frames, or fewer when ``lag_s`` cannot pay for them."""
        placeholder = float(self._normaliser.offsets[self._group][0])  # the voice's mean F0
        options = dict(self._lookahead)
        gaps = [options.pop("f0_gap_frames")] if "f0_gap_frames" in options else None
        try:
            for gap in gaps or range(F0_GAP_FRAMES, -1, -1):
                prosody = StreamingProsody(
                    rate, self._prosody, FPS, f0_gap_frames=gap, f0_placeholder=placeholder,
                    **options,
                )  # fmt: skip
                if prosody.lookahead_s <= self.lag_s + 1e-12:
                    break
        except (TypeError, ValueError) as err:
            raise StreamError(f"lookahead: {err}") from None
        return prosody

    def _setup(self, rate: int) -> None:
        """Prosody for ``rate``, the lag split, the pipeline and the gain."""
        prosody = self._new_prosody(rate)
        budget = math.floor((self.lag_s - prosody.lookahead_s) * FPS + 1e-9)
        if budget < 0:
            raise StreamError(
                f"lag_s={self.lag_s:g} s is below the {prosody.lookahead_s:.4f} s that the "
                "prosody analysis looks ahead; use a larger lag_s"
            )
        full = CausalLowpass(self.smooth_hz, FPS).delay_frames if self.smooth_hz else 0
        delay = min(full, budget)
        self._prosody_stream = prosody
        self.feature_lookahead_s = float(prosody.lookahead_s)
        self.filter_delay_frames = delay
        self.lag_frames = budget - delay
        self._pipeline = MotionPipeline(self.params, self.lag_frames, self.smooth_hz, delay)
        self._pipeline.smoother.compile()
        self.gain, self.calibrated = self._gain()

    def _gain(self) -> tuple[np.ndarray, bool]:
        c = self._calibration
        ones = np.ones(self.head_dim)
        compute = lambda speech, head: stream_gain(  # noqa: E731
            self.params, speech, head, self.lag_frames, self.smooth_hz, self.filter_delay_frames
        )
        if c is None:
            return ones, False
        if isinstance(c, str):
            if c != "auto":
                raise StreamError(f"calibration must be 'auto', None, gains or data, got {c!r}")
            if self.speak_model is None:
                return ones, False
            settings = {
                "synthesis": "stream",
                "lag_frames": self.lag_frames,
                "delay_frames": self.filter_delay_frames,
                "smooth_hz": self.smooth_hz,
            }
            gain = cached_gain(self.speak_model, settings, compute)
            return (ones, False) if gain is None else (gain, True)
        if isinstance(c, tuple) and len(c) == 2 and not np.isscalar(c[0]):
            return compute(*c), True
        gain = np.broadcast_to(np.asarray(c, np.float64), (self.head_dim,)).copy()
        if not np.all(np.isfinite(gain)) or np.any(gain < 0):
            raise StreamError(f"calibration gains must be finite and >= 0, got {c!r}")
        return gain, True

    # --- options

    @property
    def expressiveness(self) -> float:
        return self._expressiveness

    @expressiveness.setter
    def expressiveness(self, value) -> None:
        self._expressiveness = _number(value, "expressiveness", 0.0, MAX_EXPRESSIVENESS)

    # --- streaming

    def _scaled(self, head: np.ndarray) -> np.ndarray:
        g = self._expressiveness * self.gain
        out = (self.neutral + g * (head - self.neutral)).astype(np.float32)
        self.frames_out += len(out)
        return out

    def _check_open(self) -> None:
        if self.closed:
            raise StreamError("the stream is closed (flushed or failed); start a new one")

    def push(self, chunk, sample_rate) -> np.ndarray:
        """Push mono samples (float in [-1, 1] or integer PCM) at ``sample_rate`` Hz.

        Returns:
            ``(n, 3)`` float32 angles in degrees (pitch, yaw, roll) of the next frames at
            120 fps (possibly none).

        Raises:
            StreamError: a bad chunk or rate (nothing consumed; the stream stays usable),
                or a closed stream.
        """
        self._check_open()
        try:
            rate = check_rate(sample_rate, self._prosody)
        except BadInputError as err:
            raise StreamError(err.reason) from None
        if self.sample_rate is not None and rate != self.sample_rate:
            raise StreamError(
                f"sample rate changed from {self.sample_rate} to {rate} Hz mid-stream; "
                "resample the audio or start a new stream"
            )
        x = _samples(chunk)
        if self.sample_rate is None:
            if rate != _NOMINAL_RATE:  # the same look-ahead, so the same lag split and gain
                self._prosody_stream = self._new_prosody(rate)
            self.sample_rate = rate
        try:
            speech = self._prosody_stream.push(x)
            self.samples_in += len(x)
            return self._scaled(self._pipeline.push(self._normalised(speech)))
        except Exception:
            self.closed = True
            raise

    def flush(self) -> np.ndarray:
        """The remaining frames; the stream is closed afterwards.

        Raises:
            StreamError: the stream is closed already.
            hmjax._util.errors.BadInputError: less audio than Praat can analyse.
        """
        self._check_open()
        self.closed = True
        if self.sample_rate is None:
            return np.zeros((0, self.head_dim), np.float32)
        speech = self._prosody_stream.flush()
        head = [self._pipeline.push(self._normalised(speech)), self._pipeline.flush()]
        return self._scaled(np.concatenate(head))

    def _normalised(self, speech: np.ndarray) -> np.ndarray:
        return self._normaliser.apply(speech, self._group) if len(speech) else speech

    @property
    def latency_s(self) -> float:
        """The lag in use: prosody look-ahead plus the smoother's and the filter's frames."""
        return self.feature_lookahead_s + (self.lag_frames + self.filter_delay_frames) / FPS
