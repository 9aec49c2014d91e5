r"""Head motion from speech alone: the jDBN's missing head node, inferred.

At synthesis time the head pose is unobserved, so the state posterior comes from the
speech-only forward-backward (the head term of the emission is left out, which
marginalises it exactly). Three ways to turn it into angles:

- ``"mmse"`` (default): $\hat h_t = \sum_k p(z_t = k \mid s_{1:T})\,\mu^h_k$, the expected
  value of the missing head node;
- ``"viterbi"``: the head means along the most likely state path;
- ``"sample"``: a state path drawn by forward filtering, backward sampling, then
  $h_t \sim \mathcal{N}(\mu^h_{z_t}, \Sigma^h_{z_t})$;
- ``"mmse_residual"``: MMSE plus a smooth residual with the posterior's spread,
  $h_t = m_t + \operatorname{chol}(V_t)\,\varepsilon_t$, where $m_t$ and $V_t$ are the mean
  and covariance of $p(h_t \mid s_{1:T}) = \sum_k \gamma_{tk}\,
  \mathcal{N}(\mu^h_k, \Sigma^h_k)$ and $\varepsilon$ is low-passed white noise of unit
  variance (variance preserving, unlike MMSE, and smooth, unlike sampling).

An optional zero-phase low-pass filter (Butterworth, run forwards and backwards) removes
the step changes of the discrete paths. MMSE averages over states and so shrinks the
motion's amplitude towards the mean; a per-axis ``gain`` about a ``neutral`` pose
(:func:`neutral_pose`, :func:`calibrate_gain`) restores the training corpus' amplitude.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from scipy.signal import butter, filtfilt

from hmjax.jdbn.batching import check_sequences, unpack
from hmjax.jdbn.decode import mode_batch, prepare, sample_batch, smooth_batch
from hmjax.jdbn.params import JDBNParams

METHODS = ("mmse", "viterbi", "sample", "mmse_residual")
KEYED_METHODS = ("sample", "mmse_residual")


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


@jax.jit
def _posterior_moments(params: JDBNParams, batch):
    r"""Mean $m_t$ and covariance $V_t$ of the head given speech, per frame of every lane.

    $m_t = \sum_k \gamma_{tk} \mu_k$,
    $V_t = \sum_k \gamma_{tk} [\Sigma_k + (\mu_k - m_t)(\mu_k - m_t)^\top]$, the moments of
    the mixture $\sum_k \gamma_{tk} \mathcal{N}(\mu_k, \Sigma_k)$. Computed as
    $\sum_k \gamma_{tk} (\Sigma_k + c_k c_k^\top) - (m_t - \bar\mu)(m_t - \bar\mu)^\top$
    with $c_k = \mu_k - \bar\mu$ about the mean state $\bar\mu$: equal when
    $\sum_k \gamma_{tk} = 1$, no per-state intermediate of every frame, and centred so that
    float32 loses only the state spread's digits, not the pose's. Padded frames get the
    identity so their Cholesky factor stays finite.
    """
    probs = smooth_batch(params, batch).smoothed_probs  # (L, B, K)
    mean = probs @ params.head_means
    centred = params.head_means - jnp.mean(params.head_means, axis=0, keepdims=True)
    second = params.head_covs + centred[:, :, None] * centred[:, None, :]  # (K, Dh, Dh)
    offset = probs @ centred  # m_t - mean state
    cov = jnp.einsum("lbk,kij->lbij", probs, second) - offset[..., :, None] * offset[..., None, :]
    cov = 0.5 * (cov + jnp.swapaxes(cov, -1, -2))
    eye = jnp.broadcast_to(jnp.eye(params.head_dim, dtype=cov.dtype), cov.shape)
    cov = jnp.where(batch.mask[:, :, None, None], cov, eye)
    return mean, cov


_cholesky = jax.jit(jnp.linalg.cholesky)


def lowpass(x: np.ndarray, cutoff_hz: float, fps: float = 120.0, order: int = 2) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (``filtfilt``; short inputs padded less)."""
    if not 0 < cutoff_hz < fps / 2:
        raise ValueError(f"cutoff {cutoff_hz} Hz must lie in (0, {fps / 2}) Hz at {fps} fps")
    b, a = butter(order, cutoff_hz / (fps / 2))
    if len(x) < 2:
        return np.array(x, copy=True)
    padlen = min(3 * max(len(a), len(b)), len(x) - 1)
    return filtfilt(b, a, x, axis=0, padlen=padlen)


def warmup_frames(cutoff_hz: float, fps: float = 120.0) -> int:
    r"""Run-in frames that let :func:`lowpass` forget its start on white noise.

    $2 / f_c$ seconds (two periods of the cutoff): the order-2 Butterworth's transient
    decays with time constant $\sqrt2 / (2\pi f_c) \approx 0.23 / f_c$, so after $2 / f_c$
    it is below $10^{-3}$ of its start.
    """
    if not 0 < cutoff_hz < fps / 2:
        raise ValueError(f"cutoff {cutoff_hz} Hz must lie in (0, {fps / 2}) Hz at {fps} fps")
    return int(np.ceil(2.0 * fps / cutoff_hz))


def smooth_noise(white: np.ndarray, cutoff_hz: float, fps: float = 120.0, warmup: int = 0):
    """Unit-variance, temporally smooth noise from white noise ``(warmup + T + warmup, D)``.

    Low-passed at ``cutoff_hz`` (:func:`lowpass`, zero phase); the first and last ``warmup``
    frames are dropped (started on white noise, the filter's edge frames are several times
    larger than the rest; :func:`warmup_frames`); then each column is divided by its root
    mean square, so every axis has unit variance about zero over the ``T`` frames kept (the
    filtered noise has zero mean by construction; it is not recentred, which would remove
    the slow drift of a short sequence). An all-zero column stays zero.

    Returns:
        ``(T, D)`` float64 noise.
    """
    x = lowpass(np.asarray(white, np.float64), cutoff_hz, fps)
    x = x[warmup : len(x) - warmup]
    rms = np.sqrt(np.mean(x**2, axis=0))
    return x / np.where(rms > 0, rms, 1.0)


def residual_noise(
    key: jax.Array, lengths: Sequence[int], dim: int, cutoff_hz: float, fps: float = 120.0
) -> list[np.ndarray]:
    """Independent smooth unit-variance noise, one ``(T_i, dim)`` array per length.

    One float32 draw of ``jax.random.normal`` from ``key`` covers every sequence and its
    run-in frames (:func:`smooth_noise`), so the result depends only on ``key``, the
    lengths (in order) and the filter, not on the batch layout or on x64 mode.
    """
    warmup = warmup_frames(cutoff_hz, fps)
    sizes = [int(n) + 2 * warmup for n in lengths]
    white = np.asarray(jax.random.normal(key, (sum(sizes), dim), jnp.float32), np.float64)
    pieces = np.split(white, np.cumsum(sizes)[:-1])
    return [smooth_noise(w, cutoff_hz, fps, warmup) for w in pieces]


def head_posterior_moments(
    params: JDBNParams, speech: Sequence
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    r"""Mean and covariance of the head pose given speech, frame by frame.

    With the speech-only posteriors $\gamma_{tk}$, $p(h_t \mid s_{1:T}) =
    \sum_k \gamma_{tk} \mathcal{N}(\mu^h_k, \Sigma^h_k)$, a mixture with mean
    $m_t = \sum_k \gamma_{tk} \mu^h_k$ (the MMSE estimate) and covariance
    $V_t = \sum_k \gamma_{tk} [\Sigma^h_k + (\mu^h_k - m_t)(\mu^h_k - m_t)^\top]$.

    Returns:
        ``(means, covs)``: one ``(T_i, Dh)`` and one ``(T_i, Dh, Dh)`` array per utterance.
    """
    batch, layout = prepare(params, speech)
    mean, cov = _posterior_moments(params, batch)
    return unpack(mean, layout), unpack(cov, layout)


def neutral_pose(params: JDBNParams) -> np.ndarray:
    r"""The model's neutral head pose: the head mean under the chain's long-run state mix.

    $\bar h = \sum_k \pi_k \mu^h_k$ with $\pi$ the stationary distribution, $\pi A = \pi$:
    the left eigenvector of the transition matrix for eigenvalue 1, normalised to sum to
    one. When that is not unique (a reducible chain has several) or not a valid
    distribution, $\pi$ is where the chain settles from ``initial_probs``: power iteration
    $p_0 B^n$ on the lazy chain $B = (I + A)/2$ (same stationary distributions, never
    periodic; $n = 2^{40}$ by repeated squaring). Should that not give a distribution
    either, $\pi$ is ``initial_probs`` itself.

    Returns:
        ``(Dh,)`` float64 pose, in the head units of the training data.
    """
    a = np.asarray(params.transition_matrix, np.float64)
    p0 = np.asarray(params.initial_probs, np.float64)
    means = np.asarray(params.head_means, np.float64)
    return _stationary(a, p0) @ means


def _stationary(a: np.ndarray, p0: np.ndarray) -> np.ndarray:
    def valid(p):
        return bool(np.all(np.isfinite(p)) and p.min() > -1e-6 and abs(p.sum() - 1) < 1e-6)

    a = a / a.sum(1, keepdims=True)  # rows of a float32 model sum to 1 only to ~1e-7
    try:
        values, vectors = np.linalg.eig(a.T)
    except np.linalg.LinAlgError:
        values, vectors = np.zeros(0), None
    unit = np.flatnonzero(np.abs(values - 1) < 1e-6)
    if len(unit) == 1:
        v = np.real(vectors[:, unit[0]])
        pi = v / v.sum() if v.sum() != 0 else v
        if valid(pi):
            pi = np.clip(pi, 0, None)
            return pi / pi.sum()
    # Power iteration from initial_probs on the lazy chain (I + A) / 2, which has the same
    # stationary distributions but no periodicity: 2**40 steps by repeated squaring.
    lazy = 0.5 * (np.eye(len(a)) + a)
    for _ in range(40):
        lazy = lazy @ lazy
    pi = p0 @ lazy
    if valid(pi):
        return pi / pi.sum()
    return p0 / p0.sum()


def _per_axis(value, dim: int, name: str) -> np.ndarray:
    x = np.asarray(value, np.float64)
    if x.shape not in ((), (dim,)) or not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be a finite scalar or ({dim},) array, got {value!r}")
    return np.broadcast_to(x, (dim,))


def apply_gain(heads: Sequence, gain, neutral) -> list[np.ndarray]:
    r"""$h \leftarrow n + g\,(h - n)$ per axis; axes with gain 1 are returned unchanged.

    Args:
        heads: ``(T_i, Dh)`` arrays.
        gain: per-axis gain, ``(Dh,)`` or a scalar.
        neutral: the pose the gain scales about, ``(Dh,)`` or a scalar.

    Returns:
        New arrays, in the dtype of each input.
    """
    out = []
    for h in heads:
        h = np.asarray(h)
        dim = h.shape[-1]
        g, n = _per_axis(gain, dim, "gain"), _per_axis(neutral, dim, "neutral")
        scaled = (n + g * (h - n)).astype(h.dtype, copy=False)
        out.append(np.where(g == 1, h, scaled))
    return out


def synthesize(
    params: JDBNParams,
    speech: Sequence,
    method: str = "mmse",
    key: jax.Array | None = None,
    *,
    smooth_hz: float | None = None,
    fps: float = 120.0,
    gain=None,
    neutral=None,
    residual_hz: float = 1.0,
) -> list[np.ndarray]:
    r"""Synthesize head rotations from speech features.

    Args:
        params: a trained model.
        speech: per-utterance ``(T_i, Ds)`` speech features, normalised like the training data.
        method: ``"mmse"``, ``"viterbi"``, ``"sample"`` or ``"mmse_residual"``.
        key: PRNG key, required for ``"sample"`` and ``"mmse_residual"``.
        smooth_hz: if given, low-pass the result at this cutoff (zero phase).
        fps: frame rate of the features (for the filters).
        gain: optional per-axis gain (``(Dh,)`` or scalar), applied after smoothing:
            $h \leftarrow n + g\,(h - n)$. :func:`calibrate_gain` finds the gain that gives
            the training corpus' amplitude (MMSE shrinks it).
        neutral: the pose ``gain`` scales about (``(Dh,)`` or scalar); defaults to
            :func:`neutral_pose`. Only used with ``gain``.
        residual_hz: cutoff of the residual noise of ``"mmse_residual"`` (its smoothness).

    Returns:
        One ``(T_i, Dh)`` numpy array per utterance, in the head units of the training data.
    """
    if method not in METHODS:
        raise ValueError(f"unknown synthesis method {method!r}; choose one of {METHODS}")
    if method in KEYED_METHODS and key is None:
        raise ValueError(
            f'method="{method}" needs a PRNG key: synthesize(..., key=jax.random.key(0))'
        )
    batch, layout = prepare(params, speech)
    if method == "mmse":
        heads = unpack(_mmse(params, batch), layout)
    elif method == "viterbi":
        heads = unpack(_viterbi(params, batch), layout)
    elif method == "sample":
        heads = unpack(_sample(key, params, batch), layout)
    else:
        mean, cov = _posterior_moments(params, batch)
        means, chols = unpack(mean, layout), unpack(_cholesky(cov), layout)
        noise = residual_noise(key, layout.length, params.head_dim, residual_hz, fps)
        heads = [
            (m + np.einsum("tij,tj->ti", c, e)).astype(m.dtype)
            for m, c, e in zip(means, chols, noise, strict=True)
        ]
    if smooth_hz is not None:
        heads = [lowpass(h, smooth_hz, fps) for h in heads]
    if gain is not None:
        heads = apply_gain(heads, gain, neutral_pose(params) if neutral is None else neutral)
    return heads


def _leading(seqs: list, max_frames: int | None) -> int:
    """How many leading sequences fit in ``max_frames`` frames (at least one)."""
    if max_frames is None:
        return len(seqs)
    total = np.cumsum([len(x) for x in seqs])
    return max(1, int(np.searchsorted(total, max_frames, side="right")))


def calibrate_gain(
    params: JDBNParams,
    speech: Sequence,
    head: Sequence,
    method: str = "mmse",
    key: jax.Array | None = None,
    smooth_hz: float | None = None,
    max_frames: int | None = None,
    *,
    fps: float = 120.0,
    residual_hz: float = 1.0,
) -> np.ndarray:
    r"""Per-axis gain that gives synthesized motion the amplitude of the original.

    $g_d = \operatorname{std}(h_d) / \operatorname{std}(\hat h_d)$, the standard deviations
    of the original head ``head`` and of its synthesis from ``speech`` (``method``, ``key``,
    ``smooth_hz`` as in :func:`synthesize`, no gain), each over all frames pooled, about its
    pooled mean. MMSE averages the state means under the posterior and so shrinks the
    motion towards the mean pose (the more uncertain the states, the more);
    ``synthesize(..., gain=g)`` on held-out speech undoes that on average, giving the
    training corpus' head amplitude. An axis whose synthesis does not move (standard
    deviation numerically zero: at most 64 machine epsilons of its magnitude) gets gain 1.

    Args:
        params: a trained model.
        speech: per-utterance ``(T_i, Ds)`` speech features.
        head: the matching original ``(T_i, Dh)`` head motion.
        method: synthesis method (:data:`METHODS`).
        key: PRNG key for the keyed methods.
        smooth_hz: low-pass cutoff of the synthesis, as it will be used.
        max_frames: if given, use only the whole leading utterances whose lengths add up to
            at most this many frames (always at least the first).
        fps: frame rate (for the filters).
        residual_hz: residual cutoff of ``"mmse_residual"``.

    Returns:
        ``(Dh,)`` float64 gains.
    """
    speech_seqs, head_seqs = check_sequences(speech, head)
    n = _leading(speech_seqs, max_frames)
    speech_seqs, head_seqs = speech_seqs[:n], head_seqs[:n]
    synth = synthesize(
        params,
        speech_seqs,
        method,
        key,
        smooth_hz=smooth_hz,
        fps=fps,
        residual_hz=residual_hz,
    )
    synth_frames = np.concatenate(synth).astype(np.float64)
    target = np.concatenate(head_seqs).std(axis=0)
    spread = synth_frames.std(axis=0)
    eps = np.finfo(np.asarray(synth[0]).dtype).eps
    scale = np.abs(synth_frames).max(axis=0)
    still = spread <= 64 * eps * np.maximum(scale, np.finfo(np.float64).tiny)
    return np.where(still, 1.0, target / np.where(still, 1.0, spread))
