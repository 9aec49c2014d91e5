r"""Canonical correlation of head motion and speech (Sec. 5.1), pure numpy, with its chance level.

- **CCA**: the first canonical correlation between two multivariate sequences,
  $\rho_1 = \max_{a, b} \mathrm{corr}(Xa, Yb)$, the largest singular value of the
  whitened cross-covariance, with a rank tolerance so constant columns do not make it 1.
  *Turn level*: the mean over utterances of the per-utterance CCA; *global*: one CCA over
  all utterances concatenated. ``CCA_s&h`` pairs the synthesized head with the speech that
  drove it, ``CCA_h`` the synthesized with the original head, the reference CCA the
  original head with the natural speech.
- **Mismatched pairs** (chance baseline, :func:`mismatched_pairs`, and over every pairing,
  :func:`mismatched_cca`): the same metric with each utterance's first signal paired with
  another utterance's second signal, both cut to the shorter length. Short,
  autocorrelated sequences give a high CCA by chance; a metric is only informative by its
  margin over this baseline.
- **GENEA-style CCA** by sklearn (:func:`cca_genea`): the same statistic as
  :func:`first_cca` of the pooled frames, by another algorithm (a cross-check).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from hmjax.eval.frames import as_frames, pool_frames

__all__ = [
    "Pooled",
    "Reference",
    "cca_against",
    "cca_genea",
    "first_cca",
    "global_cca",
    "mismatched_cca",
    "mismatched_pairs",
    "pool",
    "reference",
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
    (:mod:`hmjax.data.simulated.coupling`), on raw prosody whose columns differ in scale.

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
    x = pool_frames(xs)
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


def cca_genea(
    synthesized: Sequence,
    original: Sequence,
    *,
    max_frames: int = 50_000,
    rng: np.random.Generator | None = None,
) -> float:
    r"""First canonical correlation of the pooled frames by ``sklearn`` (GENEA-style CCA).

    ``sklearn.cross_decomposition.CCA(n_components=1)`` (scaled columns, iterated to
    ``tol=1e-12``) fitted on the paired pooled frames (synthesized, original); the value is
    $|r|$, the Pearson correlation of the first pair of canonical variates. The same
    statistic as :func:`first_cca` of the pooled frames, by a different algorithm. Beyond
    ``max_frames`` pooled frames, that many frames are drawn without replacement with
    ``rng`` (default ``np.random.default_rng(0)``). NaN when a side is constant.
    """
    from sklearn.cross_decomposition import CCA  # optional dependency, only needed here

    x, y = pool_frames(synthesized), pool_frames(original)
    if len(x) != len(y):
        raise ValueError(f"CCA needs equal lengths, got {len(x)} and {len(y)} frames")
    if len(x) > max_frames:
        rng = np.random.default_rng(0) if rng is None else rng
        idx = np.sort(rng.choice(len(x), max_frames, replace=False))
        x, y = x[idx], y[idx]
    if len(x) < 2 or not np.any(np.ptp(x, axis=0) > 0) or not np.any(np.ptp(y, axis=0) > 0):
        return float("nan")
    cca = CCA(n_components=1, max_iter=5000, tol=1e-12).fit(x, y)
    u, v = cca.transform(x, y)
    return float(abs(np.corrcoef(u[:, 0], v[:, 0])[0, 1]))


def mismatched_cca(
    xs: Sequence, ys: Sequence, rng: np.random.Generator, *, max_pairs: int = 2000
) -> tuple[float, float]:
    r"""Chance baseline of turn-level and global CCA over every mismatched pairing.

    Every ordered pair $(i, j)$, $i \ne j$, pairs ``xs[i]`` with ``ys[j]``, both cut to the
    shorter length (as :func:`mismatched_pairs`, which draws one derangement). When
    $n(n-1)$ exceeds ``max_pairs``, ``max_pairs`` distinct ordered pairs are drawn
    uniformly without replacement with ``rng``: the mean over them is an unbiased estimate
    of the every-pairing mean (the global value is then that of the sampled pairs). The
    Gram matrix of every pair comes from prefix sums of each side and one cross product,
    and the pairs' CCAs (and the global one, from the summed Grams) are whitened in one
    batch, so thousands of pairings cost milliseconds, not a pass over their frames.

    Returns:
        ``(mean turn-level CCA over the pairs, NaNs skipped; global CCA of all pairs
        concatenated)``.

    Raises:
        ValueError: different numbers of sequences, or fewer than 2.
    """
    n = len(xs)
    if n != len(ys):
        raise ValueError(f"{n} and {len(ys)} sequences")
    if n < 2:
        raise ValueError("mismatched pairs need at least 2 utterances")
    total = n * (n - 1)
    if total > max_pairs:
        k = np.sort(rng.choice(total, max_pairs, replace=False))
    else:
        k = np.arange(total)
    # k -> (i, j != i): row i of the n x (n - 1) grid, column r skipping the diagonal.
    i, r = np.divmod(k, n - 1)
    j = r + (r >= i)
    xs = [as_frames(x) for x in xs]
    ys = [as_frames(y) for y in ys]
    # Centre on the pooled means (CCA is shift invariant; this conditions the Grams), then
    # per pair the uncentred Gram of [x_i[:t], y_j[:t]] from prefix sums of each side's
    # own terms and one small cross product: no pair is ever concatenated.
    mx, my = pool_frames(xs).mean(axis=0), pool_frames(ys).mean(axis=0)
    xs = [x - mx for x in xs]
    ys = [y - my for y in ys]
    dx, dy = xs[0].shape[1], ys[0].shape[1]
    t = np.minimum([len(xs[a]) for a in i], [len(ys[b]) for b in j])
    grams = np.empty((len(t), dx + dy, dx + dy))
    sums = np.empty((len(t), dx + dy))
    prefix = lambda z: (  # cumulative sums and Grams, with a leading zero row
        np.concatenate([np.zeros((1, z.shape[1])), np.cumsum(z, axis=0)]),
        np.concatenate(
            [np.zeros((1, z.shape[1], z.shape[1])), np.cumsum(z[:, :, None] * z[:, None], 0)]
        ),
    )
    px, py = [prefix(x) for x in xs], [prefix(y) for y in ys]
    for m, (a, b, n_m) in enumerate(zip(i, j, t, strict=True)):
        sums[m, :dx], sums[m, dx:] = px[a][0][n_m], py[b][0][n_m]
        grams[m, :dx, :dx], grams[m, dx:, dx:] = px[a][1][n_m], py[b][1][n_m]
        cross = xs[a][:n_m].T @ ys[b][:n_m]
        grams[m, :dx, dx:], grams[m, dx:, :dx] = cross, cross.T
    scale = np.concatenate([np.var(pool_frames(xs), axis=0), np.var(pool_frames(ys), axis=0)])
    centred = grams - sums[:, :, None] * sums[:, None, :] / np.maximum(t, 1)[:, None, None]
    # Pairs cut below 2 frames have no CCA (_cca_from_grams gives NaN).
    values = _cca_from_grams(centred, dx, t, 1e-10, scale)
    finite = values[np.isfinite(values)]
    turn = float(finite.mean()) if finite.size else float("nan")
    total_n = int(t.sum())
    s_all = sums.sum(axis=0)
    total = grams.sum(axis=0) - np.outer(s_all, s_all) / max(total_n, 1)
    glob = _cca_from_grams(total[None], dx, np.array([total_n]), 1e-10)[0]
    return turn, float(glob)
