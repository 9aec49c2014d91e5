"""Live head motion: speech pushed in chunks, head frames out with a bounded lag.

:class:`HeadMotionStream` (:mod:`hmjax.stream.api`) is the entry point; it chains the
streaming prosody (:mod:`hmjax.features.streaming`), the fixed-lag smoother
(:mod:`hmjax.stream.smoother`) and the causal low-pass (:mod:`hmjax.stream.filter`).
"""

from hmjax.stream.api import HeadMotionStream, MotionPipeline, StreamError, stream_gain
from hmjax.stream.filter import CausalLowpass
from hmjax.stream.smoother import FixedLagSmoother, fixed_lag_mmse

__all__ = [
    "CausalLowpass",
    "FixedLagSmoother",
    "HeadMotionStream",
    "MotionPipeline",
    "StreamError",
    "fixed_lag_mmse",
    "stream_gain",
]
