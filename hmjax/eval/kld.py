r"""KL divergence between the head poses of two motions (Sec. 5.2), pure numpy.

$\mathrm{KL}(p_{orig} \| q_{synth})$ between the distributions of head poses (frames
pooled over utterances): closed form between Gaussians fitted to each
(:func:`kld_gaussian`), and the $k$-nearest-neighbour estimator of Wang, Kulkarni & Verdú
(2009) without the Gaussian assumption (:func:`kld_knn`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from hmjax.eval.frames import pool_frames

__all__ = ["KnnReference", "gaussian_kl", "kld_gaussian", "kld_knn", "knn_reference", "ridged"]


def gaussian_kl(mean_p, cov_p, mean_q, cov_q) -> float:
    r"""$\mathrm{KL}(\mathcal{N}_p \| \mathcal{N}_q)$ in nats, through Cholesky factors.

    $\tfrac12[\mathrm{tr}(\Sigma_q^{-1}\Sigma_p) + (\mu_q - \mu_p)^\top \Sigma_q^{-1}
    (\mu_q - \mu_p) - d + \log|\Sigma_q| - \log|\Sigma_p|]$.
    """
    mean_p, mean_q = np.asarray(mean_p, np.float64), np.asarray(mean_q, np.float64)
    cov_p, cov_q = np.atleast_2d(cov_p).astype(np.float64), np.atleast_2d(cov_q).astype(float)
    d = mean_p.shape[0]
    lq = np.linalg.cholesky(cov_q)
    lp = np.linalg.cholesky(cov_p)
    a = np.linalg.solve(lq, lp)
    diff = np.linalg.solve(lq, mean_q - mean_p)
    logdet = 2.0 * (np.log(np.diag(lq)).sum() - np.log(np.diag(lp)).sum())
    return float(0.5 * (np.sum(a**2) + diff @ diff - d + logdet))


def kld_gaussian(original: Sequence, synthesized: Sequence, *, ridge: float = 1e-6) -> float:
    r"""$\mathrm{KL}(p_{orig} \| q_{synth})$ of Gaussians fitted to the pooled frames.

    ``ridge`` times the mean variance of each side is added to its covariance, so that a
    synthesized motion with (near) zero variance along a direction gives a large finite
    value instead of an error.
    """
    p, q = pool_frames(original), pool_frames(synthesized)
    fit = lambda x: ridged(x.mean(0), np.cov(x, rowvar=False), ridge)
    return gaussian_kl(*fit(p), *fit(q))


def ridged(mean, cov, ridge: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """``(mean, cov + ridge * mean variance * I)``: the Gaussian :func:`kld_gaussian` fits."""
    cov = np.atleast_2d(cov)
    scale = max(float(np.trace(cov)) / cov.shape[0], 1e-12)
    return np.asarray(mean), cov + ridge * scale * np.eye(cov.shape[0])


class KnnReference(NamedTuple):
    """Original frames of :func:`kld_knn`, subsampled and jittered once, with each frame's
    distance ``rho`` to its ``k``-th neighbour among the others (see :func:`knn_reference`)."""

    points: np.ndarray
    rho: np.ndarray
    k: int
    max_points: int | None
    jitter: float


def _subsample(x: np.ndarray, max_points, rng) -> np.ndarray:
    if max_points is not None and len(x) > max_points:
        return x[rng.choice(len(x), max_points, replace=False)]
    return x


def knn_reference(
    original: Sequence,
    *,
    k: int = 5,
    max_points: int | None = 20000,
    rng: np.random.Generator | None = None,
) -> KnnReference:
    """The original-side half of :func:`kld_knn`, to score many synthesized motions."""
    rng = np.random.default_rng(0) if rng is None else rng
    p = _subsample(pool_frames(original), max_points, rng)
    if len(p) <= k:
        raise ValueError(f"kNN KL needs more than k={k} frames per side, got {len(p)}")
    jitter = 1e-9 * max(float(np.std(p)), 1e-12)
    p = p + rng.normal(scale=jitter, size=p.shape)
    rho = cKDTree(p).query(p, k=k + 1)[0][:, k]
    return KnnReference(p, rho, k, max_points, jitter)


def kld_knn(
    original: Sequence,
    synthesized: Sequence,
    *,
    k: int = 5,
    max_points: int | None = 20000,
    rng: np.random.Generator | None = None,
    reference: KnnReference | None = None,
) -> float:
    r"""$k$-NN estimate of $\mathrm{KL}(p_{orig} \| q_{synth})$ (Wang, Kulkarni & Verdú 2009).

    $\hat D = \frac{d}{n}\sum_i \log\frac{\nu_k(i)}{\rho_k(i)} + \log\frac{m}{n - 1}$, where
    $\rho_k(i)$ is the distance from original frame $i$ to its $k$-th neighbour among the
    other $n - 1$ original frames and $\nu_k(i)$ to its $k$-th neighbour among the $m$
    synthesized frames. Consecutive frames are nearly identical, so the pooled frames are
    subsampled at random to ``max_points`` per side (``rng``; default seed 0); duplicated
    points are separated by a tiny jitter relative to the data scale. ``reference``: the
    original side prepared once by :func:`knn_reference` (``original``, ``k`` and
    ``max_points`` are then taken from it).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    if reference is None:
        reference = knn_reference(original, k=k, max_points=max_points, rng=rng)
    p, k = reference.points, reference.k
    q = _subsample(pool_frames(synthesized), reference.max_points, rng)
    n, m, d = len(p), len(q), p.shape[1]
    if m < k:
        raise ValueError(f"kNN KL needs more than k={k} frames per side, got {n} and {m}")
    q = q + rng.normal(scale=reference.jitter, size=q.shape)
    nu = cKDTree(q).query(p, k=k)[0]
    nu = nu[:, k - 1] if nu.ndim == 2 else nu
    # Same k on both sides: the digamma terms of the general estimator cancel.
    return float(d * np.mean(np.log(nu / reference.rho)) + np.log(m / (n - 1)))
