"""Live head motion: speech pushed in chunks, head frames out with a bounded lag.

:class:`HeadMotionStream` (:mod:`hmjax.live.stream.api`) is the entry point; it chains the
streaming prosody (:mod:`hmjax.data.features.streaming`), the fixed-lag smoother
(:mod:`hmjax.live.stream.smoother`) and the causal low-pass (:mod:`hmjax.live.stream.filter`).
"""

from hmjax.live.stream.api import HeadMotionStream, MotionPipeline, StreamError, stream_gain
from hmjax.live.stream.filter import CausalLowpass
from hmjax.live.stream.smoother import FixedLagSmoother, fixed_lag_mmse

__all__ = [
    "CausalLowpass",
    "FixedLagSmoother",
    "HeadMotionStream",
    "MotionPipeline",
    "StreamError",
    "fixed_lag_mmse",
    "stream_gain",
]
