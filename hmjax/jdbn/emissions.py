r"""Gaussian emission log-densities of the jDBN, through Cholesky factors.

For EM over millions of frames the log-density of every frame under every state is one
matrix product: with $x_c = x - c$ for a fixed centre $c$ (the mean of the state means,
which keeps float32 cancellation small) and $m_k = \mu_k - c$,

$$\log \mathcal{N}(x \mid \mu_k, \Sigma_k) = -\tfrac12 x_c^\top P_k x_c + m_k^\top P_k x_c
  - \tfrac12 m_k^\top P_k m_k - \tfrac12 \log |2\pi \Sigma_k|, \quad P_k = \Sigma_k^{-1},$$

which is linear in the features $\phi(x) = [x_c, \mathrm{triu}(x_c x_c^\top)]$. The same
features give the sufficient statistics in :mod:`hmjax.jdbn.em`. $P_k$ and $\log|\Sigma_k|$ come
from the Cholesky factor of $\Sigma_k$.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.linalg import cho_solve

from hmjax.jdbn.params import JDBNParams


def _lead(v, ndim: int):
    """``v`` with leading unit axes up to ``ndim`` axes: explicit broadcasting (the rank
    promotion that strict-promotion tests refuse)."""
    return v.reshape((1,) * (ndim - v.ndim) + v.shape)


def num_features(dim: int) -> int:
    r"""Length of $\phi(x)$ for ``dim``-dimensional data."""
    return dim + dim * (dim + 1) // 2


def quadratic_features(x, center):
    r"""$\phi(x) = [x - c, \mathrm{triu}((x - c)(x - c)^\top)]$ on the last axis."""
    xc = x - _lead(center, x.ndim)
    i, j = np.triu_indices(x.shape[-1])
    return jnp.concatenate([xc, xc[..., i] * xc[..., j]], axis=-1)


def gaussian_coefficients(means, covs, center):
    r"""Weights ``(num_features, K)`` and offsets ``(K,)`` so that $\phi(x) W + b$ is the
    log-density of ``x`` under each of the ``K`` Gaussians."""
    dim = means.shape[-1]
    chol = jnp.linalg.cholesky(covs)
    eye = jnp.broadcast_to(jnp.eye(dim, dtype=covs.dtype), covs.shape)
    prec = cho_solve((chol, True), eye)
    prec = 0.5 * (prec + jnp.swapaxes(prec, -1, -2))
    m = means - center[None, :]
    lin = jnp.einsum("kde,ke->kd", prec, m)
    i, j = np.triu_indices(dim)
    quad = jnp.where(i == j, -0.5, -1.0)[None, :] * prec[:, i, j]
    log_det = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol, axis1=-2, axis2=-1)), axis=-1)
    offset = -0.5 * (jnp.sum(m * lin, -1) + log_det + dim * jnp.log(2.0 * jnp.pi))
    return jnp.concatenate([lin, quad], axis=-1).T, offset


def speech_center(params: JDBNParams):
    return jnp.mean(params.speech_means, axis=0)


def head_center(params: JDBNParams):
    return jnp.mean(params.head_means, axis=0)


def emission_log_probs(params: JDBNParams, speech, head=None):
    """Log-density of each frame under each state: ``(..., T, Ds)`` -> ``(..., T, K)``.

    With ``head=None`` the head term is left out, which is exactly the joint model with
    the (missing) head pose marginalised, since speech and head are independent given the
    state.
    """
    c = speech_center(params)
    w, b = gaussian_coefficients(params.speech_means, params.speech_covs, c)
    out = quadratic_features(speech, c) @ w
    out = out + _lead(b, out.ndim)
    if head is not None:
        c = head_center(params)
        w, b = gaussian_coefficients(params.head_means, params.head_covs, c)
        out = out + quadratic_features(head, c) @ w + _lead(b, out.ndim)
    return out


class Features(NamedTuple):
    r"""Per-frame features of a packed batch, fixed for a whole EM run.

    ``matrix`` has, per frame, the features ``[1, is_start, phi(speech), phi(head)]`` and
    is all zeros on padded frames, so $\sum_t \gamma_t \phi_t^\top$ holds the state
    counts, the initial-state counts and the moments, and $W^\top \phi_t$ the
    log-densities. It is laid out lanes-last for :func:`hmjax.jdbn.inference.hmm_expected_stats`.

    Attributes:
        matrix: ``(lane_length, 2 + num_features(Ds) [+ num_features(Dh)], num_lanes)``.
        speech_center: ``(Ds,)`` mean of the batch's speech frames.
        head_center: ``(Dh,)`` mean of its head frames, or ``None`` (speech only).
    """

    matrix: jax.Array
    speech_center: jax.Array
    head_center: jax.Array | None


COUNT_COLUMN = 0  # the constant 1: its weighted sum is the state counts
START_COLUMN = 1  # 1 on the first frame of a sequence: its weighted sum, the initial counts
FEATURE_OFFSET = 2  # columns before phi(speech)


def _masked_mean(x, mask):
    weights = mask[..., None].astype(x.dtype)
    return jnp.sum(x * weights, axis=(0, 1)) / jnp.maximum(jnp.sum(weights), 1.0)


@jax.jit
def featurize(batch) -> Features:
    """:class:`Features` of a :class:`~hmjax.jdbn.batching.Batch`, about its own data means."""
    dtype = batch.speech.dtype
    c_s = _masked_mean(batch.speech, batch.mask)
    parts = [
        jnp.ones(batch.mask.shape + (1,), dtype),
        batch.starts[..., None].astype(dtype),
        quadratic_features(batch.speech, c_s),
    ]
    c_h = None
    if batch.head is not None:
        c_h = _masked_mean(batch.head, batch.mask)
        parts.append(quadratic_features(batch.head, c_h))
    matrix = jnp.where(batch.mask[..., None], jnp.concatenate(parts, axis=-1), 0.0)
    return Features(jnp.swapaxes(matrix, 1, 2), c_s, c_h)


class FeatureSums(NamedTuple):
    r"""$\sum_t \gamma_t \phi_t^\top$ of :class:`Features`, split into its blocks.

    Attributes:
        state_counts: $\sum_t \gamma_t$, ``(K,)``.
        initial_counts: $\gamma_t$ summed over the first frames of the sequences, ``(K,)``.
        speech: $\sum_t \gamma_t \phi(s_t)^\top$, ``(K, num_features(Ds))``.
        head: $\sum_t \gamma_t \phi(h_t)^\top$, ``(K, num_features(Dh))``, or ``None``
            (speech-only features).
    """

    state_counts: jax.Array
    initial_counts: jax.Array
    speech: jax.Array
    head: jax.Array | None


def split_feature_sums(sums, features: Features) -> FeatureSums:
    """Name the blocks of ``(K, F)`` posterior-weighted sums of ``features.matrix`` rows."""
    split = FEATURE_OFFSET + num_features(features.speech_center.shape[0])
    return FeatureSums(
        state_counts=sums[:, COUNT_COLUMN],
        initial_counts=sums[:, START_COLUMN],
        speech=sums[:, FEATURE_OFFSET:split],
        head=None if features.head_center is None else sums[:, split:],
    )


def feature_coefficients(params: JDBNParams, features: Features):
    r"""Weights ``(F, K)`` such that ``features.matrix @ W`` is $\log b_t(k)$."""
    w, b = gaussian_coefficients(params.speech_means, params.speech_covs, features.speech_center)
    blocks = [b[None, :], jnp.zeros_like(b)[None, :], w]
    if features.head_center is not None:
        w_h, b_h = gaussian_coefficients(params.head_means, params.head_covs, features.head_center)
        blocks[0] = blocks[0] + b_h[None, :]
        blocks.append(w_h)
    return jnp.concatenate(blocks, axis=0)


def gaussian_log_prob(x, mean, cov):
    """Reference log-density of ``x (..., D)`` under one full-covariance Gaussian (Cholesky)."""
    chol = jnp.linalg.cholesky(cov)
    z = jnp.linalg.solve(chol, (x - _lead(mean, x.ndim))[..., None])[..., 0]
    log_det = 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol)))
    return -0.5 * (jnp.sum(z**2, -1) + log_det + x.shape[-1] * jnp.log(2.0 * jnp.pi))
