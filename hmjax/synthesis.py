r"""Head motion from speech alone: the jDBN's missing head node, inferred.

At synthesis time the head pose is unobserved, so the state posterior comes from the
speech-only forward-backward (the head term of the emission is left out, which
marginalises it exactly). Three ways to turn it into angles:

- ``"mmse"`` (default): $\hat h_t = \sum_k p(z_t = k \mid s_{1:T})\,\mu^h_k$, the expected
  value of the missing head node;
- ``"viterbi"``: the head means along the most likely state path;
- ``"sample"``: a state path drawn by forward filtering, backward sampling, then
  $h_t \sim \mathcal{N}(\mu^h_{z_t}, \Sigma^h_{z_t})$.

An optional zero-phase low-pass filter (Butterworth, run forwards and backwards) removes
the step changes of the discrete paths.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from scipy.signal import butter, filtfilt

from hmjax.batching import unpack
from hmjax.decode import mode_batch, prepare, sample_batch, smooth_batch
from hmjax.params import JDBNParams

METHODS = ("mmse", "viterbi", "sample")


@jax.jit
def _mmse(params: JDBNParams, batch):
    return smooth_batch(params, batch).smoothed_probs @ params.head_means


@jax.jit
def _viterbi(params: JDBNParams, batch):
    return params.head_means[mode_batch(params, batch)]


@jax.jit
def _sample(key, params: JDBNParams, batch):
    key_path, key_noise = jax.random.split(key)
    states = sample_batch(key_path, params, batch)
    chol = jnp.linalg.cholesky(params.head_covs)
    noise = jax.random.normal(key_noise, states.shape + (params.head_dim,), params.head_means.dtype)
    return params.head_means[states] + jnp.einsum("blij,blj->bli", chol[states], noise)


def lowpass(x: np.ndarray, cutoff_hz: float, fps: float = 120.0, order: int = 2) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (``filtfilt``; short inputs padded less)."""
    if not 0 < cutoff_hz < fps / 2:
        raise ValueError(f"cutoff {cutoff_hz} Hz must lie in (0, {fps / 2}) Hz at {fps} fps")
    b, a = butter(order, cutoff_hz / (fps / 2))
    if len(x) < 2:
        return np.array(x, copy=True)
    padlen = min(3 * max(len(a), len(b)), len(x) - 1)
    return filtfilt(b, a, x, axis=0, padlen=padlen)


def synthesize(
    params: JDBNParams,
    speech: Sequence,
    method: str = "mmse",
    key: jax.Array | None = None,
    *,
    smooth_hz: float | None = None,
    fps: float = 120.0,
) -> list[np.ndarray]:
    """Synthesize head rotations from speech features.

    Args:
        params: a trained model.
        speech: per-utterance ``(T_i, Ds)`` speech features, normalised like the training data.
        method: ``"mmse"``, ``"viterbi"`` or ``"sample"``.
        key: PRNG key, required for ``"sample"``.
        smooth_hz: if given, low-pass the result at this cutoff (zero phase).
        fps: frame rate of the features (for the filter).

    Returns:
        One ``(T_i, Dh)`` numpy array per utterance, in the head units of the training data.
    """
    if method not in METHODS:
        raise ValueError(f"unknown synthesis method {method!r}; choose one of {METHODS}")
    if method == "sample" and key is None:
        raise ValueError('method="sample" needs a PRNG key: synthesize(..., key=jax.random.key(0))')
    batch, layout = prepare(params, speech)
    if method == "mmse":
        out = _mmse(params, batch)
    elif method == "viterbi":
        out = _viterbi(params, batch)
    else:
        out = _sample(key, params, batch)
    heads = unpack(out, layout)
    if smooth_hz is not None:
        heads = [lowpass(h, smooth_hz, fps) for h in heads]
    return heads
