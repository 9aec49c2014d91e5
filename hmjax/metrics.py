r"""Objective metrics of synthesized head motion (Sec. 5.1-5.2), pure numpy.

- **CCA**: the first canonical correlation between two multivariate sequences,
  $\rho_1 = \max_{a, b} \mathrm{corr}(Xa, Yb)$, the largest singular value of the
  whitened cross-covariance, with a rank tolerance so constant columns do not make it 1.
  *Turn level*: the mean over utterances of the per-utterance CCA; *global*: one CCA over
  all utterances concatenated. ``CCA_s&h`` pairs the synthesized head with the speech that
  drove it, ``CCA_h`` the synthesized with the original head, the reference CCA the
  original head with the natural speech.
- **Mismatched pairs** (chance baseline): the same metric with each utterance's first
  signal paired with another, randomly chosen utterance's second signal, both cut to the
  shorter length. Short, autocorrelated sequences give a high CCA by chance; a metric is
  only informative by its margin over this baseline.
- **KLD**: $\mathrm{KL}(p_{orig} \| q_{synth})$ between the distributions of head poses
  (frames pooled over utterances): closed form between Gaussians fitted to each, and the
  $k$-nearest-neighbour estimator of Wang, Kulkarni & Verdú (2009) without the Gaussian
  assumption.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

__all__ = [
    "Reference",
    "cca_against",
    "first_cca",
    "KnnReference",
    "Pooled",
    "gaussian_kl",
    "global_cca",
    "kld_gaussian",
    "kld_knn",
    "knn_reference",
    "mismatched_pairs",
    "pool",
    "reference",
    "ridged",
    "ridge_cca",
    "segment_cca",
    "turn_cca",
]


def _whitener(cov: np.ndarray, rtol: float, atol) -> np.ndarray:
    """Batched $C^{-1/2}$ on the numerical range of each ``(n, D, D)`` covariance.

    Eigenvalues count when above ``rtol`` times the largest and above ``atol`` (per
    matrix: rounding left by centring a constant column is not variation).
    """
    eigval, eigvec = np.linalg.eigh(cov)
    top = eigval[:, -1:]
    keep = (eigval > rtol * top) & (eigval > np.reshape(atol, (-1, 1))) & (top > 0)
    inv_sqrt = np.where(keep, 1.0 / np.sqrt(np.where(keep, eigval, 1.0)), 0.0)
    return eigvec * inv_sqrt[:, None, :]


def _cca_from_grams(
    grams: np.ndarray, dx: int, lengths: np.ndarray, rtol: float, scale=None
) -> np.ndarray:
    r"""Largest singular value of $C_{xx}^{-1/2} C_{xy} C_{yy}^{-1/2}$ per centred Gram.

    ``scale``: ``(Dx + Dy,)`` per-dimension variance of all the data; eigenvalues below
    ``1e-12 * n * mean variance`` of a side are treated as zero.
    """
    if scale is None:
        ax = ay = 0.0
    else:
        ax = 1e-12 * lengths * max(float(np.mean(scale[:dx])), 1e-300)
        ay = 1e-12 * lengths * max(float(np.mean(scale[dx:])), 1e-300)
    wx = _whitener(grams[:, :dx, :dx], rtol, ax)
    wy = _whitener(grams[:, dx:, dx:], rtol, ay)
    m = np.swapaxes(wx, 1, 2) @ grams[:, :dx, dx:] @ wy
    rho = np.linalg.svd(m, compute_uv=False)[:, 0]
    empty = (lengths < 2) | ~np.any(wx != 0, axis=(1, 2)) | ~np.any(wy != 0, axis=(1, 2))
    return np.where(empty, np.nan, np.minimum(rho, 1.0))


def _gram(z: np.ndarray) -> np.ndarray:
    zc = z - z.mean(axis=0)
    return zc.T @ zc


def _ridge_whiten(x: np.ndarray, ridge: float) -> np.ndarray:
    """Orthonormal basis of the centred, ridge-regularised column space of ``x``."""
    x = x - x.mean(axis=0)
    n, d = x.shape
    scale = np.linalg.norm(x) ** 2 / max(n * d, 1)
    # Ridge: append sqrt(ridge * mean variance * n) * I rows, i.e. C + ridge * s * I.
    aug = np.vstack([x, np.sqrt(ridge * scale * n) * np.eye(d)])
    _, r = np.linalg.qr(aug)
    # The whitened data X R^-1 has X^T X + lambda I = R^T R.
    return np.linalg.solve(r.T, x.T).T


def ridge_cca(x: np.ndarray, y: np.ndarray, ridge: float = 1e-6) -> float:
    r"""First canonical correlation of paired rows of ``x`` (n, p) and ``y`` (n, q), ridged.

    Unlike :func:`first_cca` (which drops numerically null directions), both blocks are
    centred and whitened by QR with a small ridge (``ridge`` times the mean variance added to
    each covariance diagonal); the first canonical correlation is then the largest singular
    value of $W_x^\top W_y$ (Hotelling 1936). The simulated corpus's coupling statistic
    (:mod:`hmjax.simulated.coupling`), on raw prosody whose columns differ in scale.

    Raises:
        ValueError: different numbers of rows or fewer than 2 rows.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.ndim == 1:
        x = x[:, None]
    if y.ndim == 1:
        y = y[:, None]
    if x.shape[0] != y.shape[0]:
        raise ValueError(f"x and y need the same number of rows, got {x.shape} and {y.shape}")
    if x.shape[0] < 2:
        raise ValueError(f"need at least 2 rows, got {x.shape[0]}")
    wx, wy = _ridge_whiten(x, ridge), _ridge_whiten(y, ridge)
    return float(np.clip(np.linalg.svd(wx.T @ wy, compute_uv=False)[0], 0.0, 1.0))


def first_cca(x, y, *, rtol: float = 1e-10) -> float:
    r"""First canonical correlation between ``(T, Dx)`` and ``(T, Dy)`` arrays.

    $\rho_1$ is the largest singular value of $C_{xx}^{-1/2} C_{xy} C_{yy}^{-1/2}$ (sample
    covariances of the centred data, float64), the inverse square roots taken on each
    covariance's numerical range (eigenvalues above ``rtol`` times the largest), so
    constant or collinear columns drop out instead of making $\rho_1 = 1$. NaN when either
    side has no variation or there are fewer than 2 frames.

    Raises:
        ValueError: the two arrays have different numbers of frames.
    """
    x = np.asarray(x, np.float64).reshape(len(x), -1)
    y = np.asarray(y, np.float64).reshape(len(y), -1)
    if x.shape[0] != y.shape[0]:
        raise ValueError(f"CCA needs equal lengths, got {x.shape[0]} and {y.shape[0]} frames")
    if x.shape[0] < 2:
        return float("nan")
    gram = _gram(np.concatenate([x, y], axis=1))[None]
    return float(_cca_from_grams(gram, x.shape[1], np.array([len(x)]), rtol)[0])


class Reference(NamedTuple):
    """Fixed ``(T_i, D)`` sequences that many candidates are scored against, with the
    statistics :func:`cca_against` needs computed once (see :func:`reference`).

    Attributes:
        centred: ``(N, D)`` concatenated frames minus their global mean (float64).
        lengths, starts: frames and first row of each sequence in ``centred``.
        sums: ``(U, D)`` per-sequence sums of ``centred``.
        grams: ``(U, D, D)`` per-sequence Gram matrices centred on the sequence's mean.
        total: ``(D, D)`` Gram matrix of ``centred`` (all frames, global mean).
        mean, cov: global mean and covariance (``N - 1``) of the frames.
    """

    centred: np.ndarray
    lengths: np.ndarray
    starts: np.ndarray
    sums: np.ndarray
    grams: np.ndarray
    total: np.ndarray
    mean: np.ndarray
    cov: np.ndarray


def _segment_grams(a: np.ndarray, b: np.ndarray, starts, lengths) -> np.ndarray:
    """``(U, Da, Db)`` uncentred ``a_u^T b_u`` of each segment (small matmuls)."""
    return np.stack([a[o : o + n].T @ b[o : o + n] for o, n in zip(starts, lengths, strict=True)])


def reference(ys: Sequence) -> Reference:
    """The :class:`Reference` of a list of ``(T_i, D)`` sequences."""
    if not len(ys):
        raise ValueError("a reference needs at least one sequence")
    lengths = np.array([len(y) for y in ys], np.int64)
    pooled = pool(ys)
    yc = pooled.centred
    starts = np.cumsum(lengths) - lengths
    sums = np.add.reduceat(yc, starts, axis=0)
    grams = _segment_grams(yc, yc, starts, lengths) - _outer(sums, sums, lengths)
    return Reference(yc, lengths, starts, sums, grams, pooled.total, pooled.mean, pooled.cov)


def _outer(sa: np.ndarray, sb: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """``n_u m^a_u (m^b_u)^T`` from per-segment sums (the centring term of a Gram)."""
    return sa[:, :, None] * sb[:, None, :] / np.maximum(lengths, 1)[:, None, None]


class Pooled(NamedTuple):
    """Sequences concatenated (float64) and centred on their global mean, with their Gram
    matrix: computed once when one candidate is scored against several references."""

    centred: np.ndarray
    mean: np.ndarray
    total: np.ndarray

    @property
    def cov(self) -> np.ndarray:
        return self.total / max(len(self.centred) - 1, 1)


def pool(xs: Sequence) -> Pooled:
    """The :class:`Pooled` frames of a list of ``(T_i, D)`` sequences."""
    x = _pool(xs)
    mean = x.mean(axis=0)
    xc = x - mean
    return Pooled(xc, mean, xc.T @ xc)


def cca_against(
    xs: Sequence | Pooled, ref: Reference, *, rtol: float = 1e-10
) -> tuple[np.ndarray, float]:
    """Per-sequence and global first canonical correlation of ``xs`` with ``ref``'s sequences.

    The same statistics as :func:`segment_cca` and :func:`global_cca` of ``(xs, ys)``, with
    ``ys``'s part of every Gram matrix taken from ``ref``: scoring many candidates against
    one test set costs one pass over each candidate's frames. ``xs`` may be pooled already
    (:func:`pool`), and must then follow ``ref``'s sequence lengths.

    Returns:
        ``(values (U,), global value)``; NaN where :func:`first_cca` is.
    """
    if not isinstance(xs, Pooled):
        if len(xs) != len(ref.lengths):
            raise ValueError(f"{len(xs)} and {len(ref.lengths)} sequences")
        for i, (x, n) in enumerate(zip(xs, ref.lengths, strict=True)):
            if len(x) != n:
                raise ValueError(f"sequence {i}: CCA needs equal lengths, got {len(x)} and {n}")
        xs = pool(xs)
    xc = xs.centred
    if len(xc) != len(ref.centred):
        raise ValueError(f"{len(xc)} and {len(ref.centred)} frames")
    dx = xc.shape[1]
    starts, lengths = ref.starts, ref.lengths
    sx = np.add.reduceat(xc, starts, axis=0)
    xx = _segment_grams(xc, xc, starts, lengths) - _outer(sx, sx, lengths)
    xy = _segment_grams(xc, ref.centred, starts, lengths) - _outer(sx, ref.sums, lengths)
    grams = np.concatenate(
        [
            np.concatenate([xx, xy], axis=2),
            np.concatenate([np.swapaxes(xy, 1, 2), ref.grams], axis=2),
        ],
        axis=1,
    )
    scale = np.concatenate([np.diag(xs.total), np.diag(ref.total)]) / len(xc)
    values = _cca_from_grams(grams, dx, lengths, rtol, scale)
    cross = xc.T @ ref.centred
    total = np.block([[xs.total, cross], [cross.T, ref.total]])[None]
    glob = _cca_from_grams(total, dx, np.array([len(xc)]), rtol)[0] if len(xc) >= 2 else np.nan
    return values, float(glob)


def segment_cca(xs: Sequence, ys: Sequence, *, rtol: float = 1e-10) -> np.ndarray:
    r"""First canonical correlation of each pair ``(xs[i], ys[i])``, whitening batched.

    The same statistic as :func:`first_cca` per pair: one Gram matrix per pair from a
    slice of the concatenated frames, centred with per-pair means
    ($Z^\top Z - n \bar z \bar z^\top$, after subtracting the global mean for
    conditioning), then one batched eigendecomposition and SVD for all pairs. NaN where
    :func:`first_cca` is.
    """
    if len(xs) != len(ys):
        raise ValueError(f"{len(xs)} and {len(ys)} sequences")
    if not len(xs):
        return np.zeros(0)
    return cca_against(xs, reference(ys), rtol=rtol)[0]


def turn_cca(xs: Sequence, ys: Sequence) -> tuple[float, np.ndarray]:
    """Turn-level CCA: ``(mean over utterances, per-utterance values)``; NaNs skipped."""
    if len(xs) != len(ys):
        raise ValueError(f"{len(xs)} and {len(ys)} sequences")
    values = segment_cca(xs, ys)
    finite = values[np.isfinite(values)]
    return (float(finite.mean()) if finite.size else float("nan")), values


def global_cca(xs: Sequence, ys: Sequence) -> float:
    """Global CCA: one canonical correlation over all utterances concatenated."""
    return first_cca(np.concatenate(list(xs)), np.concatenate(list(ys)))


def mismatched_pairs(
    xs: Sequence, ys: Sequence, rng: np.random.Generator
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Pair each ``xs[i]`` with ``ys[j]`` of a random other utterance ``j != i``.

    Both are cut to the shorter of the two lengths, so the baseline sees sequences of the
    same lengths as the matched metric (up to the cut). ``j`` is a random derangement.
    """
    n = len(xs)
    if n != len(ys):
        raise ValueError(f"{n} and {len(ys)} sequences")
    if n < 2:
        raise ValueError("mismatched pairs need at least 2 utterances")
    perm = rng.permutation(n)
    partner = np.empty(n, np.int64)
    partner[perm] = np.roll(perm, 1)  # a cyclic shift of a random order: no fixed points
    out_x, out_y = [], []
    for i, j in enumerate(partner):
        t = min(len(xs[i]), len(ys[j]))
        out_x.append(np.asarray(xs[i])[:t])
        out_y.append(np.asarray(ys[j])[:t])
    return out_x, out_y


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


def _pool(seqs) -> np.ndarray:
    return np.concatenate([np.asarray(s, np.float64).reshape(len(s), -1) for s in seqs])


def kld_gaussian(original: Sequence, synthesized: Sequence, *, ridge: float = 1e-6) -> float:
    r"""$\mathrm{KL}(p_{orig} \| q_{synth})$ of Gaussians fitted to the pooled frames.

    ``ridge`` times the mean variance of each side is added to its covariance, so that a
    synthesized motion with (near) zero variance along a direction gives a large finite
    value instead of an error.
    """
    p, q = _pool(original), _pool(synthesized)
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
    p = _subsample(_pool(original), max_points, rng)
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
    q = _subsample(_pool(synthesized), reference.max_points, rng)
    n, m, d = len(p), len(q), p.shape[1]
    if m < k:
        raise ValueError(f"kNN KL needs more than k={k} frames per side, got {n} and {m}")
    q = q + rng.normal(scale=reference.jitter, size=q.shape)
    nu = cKDTree(q).query(p, k=k)[0]
    nu = nu[:, k - 1] if nu.ndim == 2 else nu
    # Same k on both sides: the digamma terms of the general estimator cancel.
    return float(d * np.mean(np.log(nu / reference.rho)) + np.log(m / (n - 1)))
