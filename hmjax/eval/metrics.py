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

Metrics of the gesture-generation literature, for head rotations in degrees at ``fps``:

- **Beat consistency** (:func:`beat_consistency`, EMAGE, Liu et al. 2024; Bailando, Siyao
  et al. 2022): how close each speech onset (:func:`speech_onsets`, from the intensity
  feature) is to a kinematic beat of the head (:func:`motion_beats`, minima of the
  angular speed).
- **Fréchet distances** (:func:`frechet_distance`): between Gaussians fitted to the pooled
  poses (:func:`fd_pose`) or to short windows of angular velocity (:func:`fd_velocity`).
- **Histogram distances** (GENEA 2020, Kucherenko et al. 2021): the Hellinger distance
  between histograms of angular speed or acceleration (:func:`hellinger_velocity`,
  :func:`hellinger_acceleration`); the average jerk (:func:`mean_jerk`).
- **Amplitude** (:func:`amplitude_ratio`): per-axis standard deviation of the synthesized
  over the original motion; **GENEA-style CCA** by sklearn (:func:`cca_genea`).
- **Diversity** (:func:`diversity`): the mean distance between draws for the same speech.
- **Every-pairing chance baseline** (:func:`mismatched_cca`): turn-level and global CCA
  over all (or a uniform sample of) mismatched ordered pairs of utterances.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from scipy.signal import find_peaks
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
    "ACCELERATION_BINS",
    "VELOCITY_BINS",
    "amplitude_ratio",
    "beat_consistency",
    "beat_consistency_of",
    "cca_genea",
    "diversity",
    "fd_pose",
    "fd_velocity",
    "frechet_distance",
    "hellinger",
    "hellinger_acceleration",
    "hellinger_velocity",
    "mean_jerk",
    "mismatched_cca",
    "motion_beats",
    "motion_histogram",
    "speech_onsets",
    "velocity_windows",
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


# ---------------------------------------------------------------------------------------
# Motion metrics of the gesture-generation literature (beats, Fréchet distances,
# histograms, jerk, amplitude, diversity), for head rotations in degrees.
# ---------------------------------------------------------------------------------------


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


VELOCITY_BINS = _frozen(np.linspace(0.0, 300.0, 61))
r"""Default edges (deg/s) of :func:`motion_histogram` for angular speed: 60 bins of 5 deg/s.

Conversational head rotations peak at roughly 100-200 deg/s and fast turns reach about
300 deg/s; frame differences at 120 fps add noise at the low end, which 5 deg/s bins
resolve. Speeds above 300 deg/s are counted in the last bin.
"""

ACCELERATION_BINS = _frozen(np.linspace(0.0, 6000.0, 61))
r"""Default edges (deg/s²) of :func:`motion_histogram` for angular acceleration: 60 bins of
100 deg/s².

A 20 deg turn in 0.3 s (raised cosine) peaks at $10 (\pi / 0.3)^2 \approx 1100$ deg/s²
(and 105 deg/s); quicker nods reach a few thousand, and second differences at 120 fps
amplify tracking noise, so the range is wider, relative to typical values, than the
speed's. Accelerations above 6000 deg/s² are counted in the last bin.
"""


def _seq(x) -> np.ndarray:
    """One ``(T, D)`` float64 sequence (a 1-d array is one column)."""
    x = np.asarray(x, np.float64)
    return x[:, None] if x.ndim == 1 else x.reshape(len(x), -1)


def _speed(head: np.ndarray, fps: float) -> np.ndarray:
    """``(T,)`` angular speed (deg/s): norm of the frame-aligned finite-difference velocity
    (forward at the first frame, central inside, backward at the last, as EMAGE's
    ``BC.load_motion``)."""
    return np.linalg.norm(np.gradient(head, 1.0 / fps, axis=0), axis=1)


def speech_onsets(speech: np.ndarray, fps: float = 120.0) -> np.ndarray:
    r"""Onset times (s) of one utterance, from its speech features.

    EMAGE (Liu et al., CVPR 2024) and BEAT (Liu et al., ECCV 2022) detect audio onsets with
    ``librosa.onset.onset_detect`` on the waveform, whose onset strength is the
    half-wave-rectified frame-to-frame increase of the log-mel spectrum. This is the
    feature-level stand-in: the onset envelope is the half-wave-rectified first difference
    of the intensity column (column 1; intensity is a log energy),
    $e_t = \max(0, I_t - I_{t-1})$ with $e_0 = 0$, peak-picked by
    ``librosa.onset.onset_detect(onset_envelope=e, sr=fps, hop_length=1)``, i.e. librosa's
    defaults with the same windows in seconds (30 ms local maximum and wait, 100 ms
    moving average, threshold 0.07 of the envelope's range). librosa scales the envelope to
    $[0, 1]$ first, so the onsets do not depend on the features' normalisation
    (shift or positive scale of the intensity). librosa's peak picking looks back only
    (a frame is a peak when it is the maximum of itself and the 30 ms before it), so an
    onset marks the rise of the envelope and can precede its maximum by a frame or two.

    Args:
        speech: ``(T, 6)`` features ``[F0, intensity, dF0, d_intensity, ddF0, dd_intensity]``.
        fps: frame rate of the features.

    Returns:
        ``(n_onsets,)`` onset times in seconds (frame index / ``fps``); empty when the
        intensity never rises.
    """
    import librosa  # heavy import, only needed here

    speech = _seq(speech)
    if len(speech) < 2:
        return np.zeros(0)
    envelope = np.concatenate([[0.0], np.maximum(np.diff(speech[:, 1]), 0.0)])
    frames = librosa.onset.onset_detect(
        onset_envelope=envelope, sr=fps, hop_length=1, units="frames"
    )
    return np.asarray(frames, np.float64) / fps


def motion_beats(head: np.ndarray, fps: float = 120.0, *, prominence: float = 0.02) -> np.ndarray:
    r"""Kinematic beat times (s) of one head-motion sequence: local minima of angular speed.

    Bailando (Siyao et al., CVPR 2022) and EMAGE (Liu et al., CVPR 2024) take motion beats
    as the local minima of the velocity magnitude, where a movement stops or changes
    direction. The speed is $\|\dot h_t\|$ (deg/s) of the frame-aligned finite-difference
    velocity (central inside, one-sided at the ends, as EMAGE's ``BC.load_motion``), without
    smoothing (Bailando smooths with a Gaussian of 5 frames at 60 fps, EMAGE does not).
    A minimum counts when its prominence (``scipy.signal.find_peaks`` on $-\|\dot h\|$)
    exceeds ``prominence`` times the utterance's speed range, so rounding noise on a still
    stretch does not make beats; a constant sequence has none. (EMAGE instead keeps minima
    of ``argrelextrema(order=7)`` at 30 fps whose speed exceeds 0.1 of a dataset mean
    speed, a per-joint rule that needs a dataset constant.) Minima on plateaus are placed
    at the plateau's middle; the first and last frames are never beats.

    Args:
        head: ``(T, 3)`` head rotations (degrees).
        fps: frame rate.
        prominence: minimum prominence, as a fraction of ``max - min`` of the speed.

    Returns:
        ``(n_beats,)`` beat times in seconds (frame index / ``fps``).
    """
    head = _seq(head)
    if len(head) < 3:
        return np.zeros(0)
    speed = _speed(head, fps)
    span = float(speed.max() - speed.min())
    if not span > 1e-12 * max(float(speed.max()), 1e-300):
        return np.zeros(0)
    frames, _ = find_peaks(-speed, prominence=prominence * span)
    return frames.astype(np.float64) / fps


def _beat_align(onsets: np.ndarray, beats: np.ndarray, sigma: float) -> float:
    """EMAGE's ``BC.GAHR(beats, onsets, sigma)``: mean over onsets of the Gaussian of the
    distance to the nearest beat (0 when there are no beats)."""
    if not beats.size:
        return 0.0
    d = np.abs(onsets[:, None] - beats[None, :]).min(axis=1)
    return float(np.mean(np.exp(-(d**2) / (2.0 * sigma**2))))


def beat_consistency(
    onsets_per_utt: Sequence,
    beats_per_utt: Sequence,
    sigma: float = 0.3,
    *,
    weights: Sequence | None = None,
) -> float:
    r"""Beat consistency (BC) of EMAGE (Liu et al., CVPR 2024) / beat align score of
    Bailando (Siyao et al., CVPR 2022), in $[0, 1]$, higher is better.

    Per utterance, averaged over the **audio onsets** $B^a$ (each onset looks for the
    nearest motion beat in $B^m$):

    $$\mathrm{BC} = \frac{1}{|B^a|} \sum_{t^a \in B^a}
    \exp\Big(-\frac{\min_{t^m \in B^m} (t^a - t^m)^2}{2\sigma^2}\Big),$$

    with times in seconds and $\sigma = 0.3$ s (EMAGE's default; Bailando uses 3 frames
    at 60 fps). This is ``BC.GAHR(pose_bt, onset_bt, sigma)`` of PantoMatrix/PantoMatrix
    ``emage_evaltools/mertic.py`` (and ``BA(music_beats, motion_beats)`` of
    lisiyao21/Bailando ``utils/beat_align_score.py``). As there, an utterance with onsets
    but no motion beat scores 0 (EMAGE's ``BC.compute`` appends 0); an utterance without
    onsets is skipped (the reference would divide by zero). The utterances' scores are
    then averaged per utterance, unweighted by default (Bailando's ``calc_ba_score``,
    EMAGE's ``BC.compute`` with ``length=1``), or weighted by ``weights`` (EMAGE's
    trainers weight each sequence by its number of frames). The onset side is averaged,
    so the score is asymmetric: many motion beats never lower it.

    Args:
        onsets_per_utt: per utterance, audio onset times (s), e.g. :func:`speech_onsets`.
        beats_per_utt: per utterance, motion beat times (s), e.g. :func:`motion_beats`.
        sigma: width of the Gaussian tolerance (s).
        weights: optional per-utterance weights (e.g. frame counts).

    Returns:
        The (weighted) mean over utterances with at least one onset; NaN if there is none.
    """
    if len(onsets_per_utt) != len(beats_per_utt):
        raise ValueError(f"{len(onsets_per_utt)} and {len(beats_per_utt)} utterances")
    if weights is None:
        weights = np.ones(len(onsets_per_utt))
    weights = np.asarray(weights, np.float64)
    if weights.shape != (len(onsets_per_utt),):
        raise ValueError(f"weights of shape {weights.shape} for {len(onsets_per_utt)} utterances")
    scores, used = [], []
    for onsets, beats, w in zip(onsets_per_utt, beats_per_utt, weights, strict=True):
        onsets = np.asarray(onsets, np.float64).ravel()
        if not onsets.size:
            continue
        scores.append(_beat_align(onsets, np.asarray(beats, np.float64).ravel(), sigma))
        used.append(w)
    if not scores or not np.sum(used) > 0:
        return float("nan")
    return float(np.average(scores, weights=used))


def beat_consistency_of(
    speech_list: Sequence, head_list: Sequence, fps: float = 120.0, sigma: float = 0.3
) -> float:
    """:func:`beat_consistency` of :func:`speech_onsets` and :func:`motion_beats` of each
    (speech, head) utterance, each utterance weighted by its number of frames (as EMAGE's
    trainers)."""
    if len(speech_list) != len(head_list):
        raise ValueError(f"{len(speech_list)} and {len(head_list)} utterances")
    onsets = [speech_onsets(s, fps) for s in speech_list]
    beats = [motion_beats(h, fps) for h in head_list]
    return beat_consistency(onsets, beats, sigma, weights=[len(h) for h in head_list])


def _psd_sqrt(c: np.ndarray) -> np.ndarray:
    """Symmetric square root of a symmetric PSD matrix (eigh, negative eigenvalues clipped)."""
    eigval, eigvec = np.linalg.eigh(0.5 * (c + c.T))
    return (eigvec * np.sqrt(np.clip(eigval, 0.0, None))) @ eigvec.T


def frechet_distance(mean1, cov1, mean2, cov2) -> float:
    r"""Fréchet (2-Wasserstein squared) distance between two Gaussians.

    $\|\mu_1 - \mu_2\|^2 + \mathrm{tr}(\Sigma_1 + \Sigma_2 - 2(\Sigma_1\Sigma_2)^{1/2})$
    (Dowson & Landau 1982; the FID of Heusel et al. 2017, the FGD of Yoon et al. 2020).
    $\mathrm{tr}(\Sigma_1\Sigma_2)^{1/2} = \sum_i \sqrt{\lambda_i}$ with $\lambda_i$ the
    eigenvalues of the symmetric $\Sigma_1^{1/2}\Sigma_2\Sigma_1^{1/2}$, both by ``eigh``
    with tiny negative eigenvalues clipped to 0: stable for singular covariances, where
    ``scipy.linalg.sqrtm`` of the product can return complex parts. Scalars are 1-d
    Gaussians (``cov`` a variance). Clipped at 0 against rounding.
    """
    m1, m2 = np.atleast_1d(np.asarray(mean1, np.float64)), np.atleast_1d(np.asarray(mean2, float))
    c1 = np.atleast_2d(np.asarray(cov1, np.float64))
    c2 = np.atleast_2d(np.asarray(cov2, np.float64))
    if not (m1.shape == m2.shape and c1.shape == c2.shape == (m1.size, m1.size)):
        raise ValueError(f"shapes {m1.shape}, {c1.shape}, {m2.shape}, {c2.shape} do not match")
    s1 = _psd_sqrt(c1)
    inner = s1 @ c2 @ s1
    eigval = np.linalg.eigvalsh(0.5 * (inner + inner.T))
    trace_sqrt = float(np.sum(np.sqrt(np.clip(eigval, 0.0, None))))
    diff = m1 - m2
    value = float(diff @ diff + np.trace(c1) + np.trace(c2) - 2.0 * trace_sqrt)
    return max(value, 0.0)


def _fd_of_samples(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 2 or len(b) < 2:
        return float("nan")
    fit = lambda x: (x.mean(axis=0), np.atleast_2d(np.cov(x, rowvar=False)))
    return frechet_distance(*fit(a), *fit(b))


def fd_pose(original: Sequence, synthesized: Sequence) -> float:
    """Fréchet distance between Gaussians fitted to the pooled ``(T, 3)`` frames of each side
    (the raw-space FGD of Ahuja et al. 2020 / GENEA 2022, on head poses; deg²). NaN when
    a side has fewer than 2 frames."""
    return _fd_of_samples(_pool(original), _pool(synthesized))


def velocity_windows(
    seqs: Sequence,
    fps: float = 120.0,
    window_s: float = 0.5,
    stride_s: float = 0.25,
    rate: float = 30.0,
) -> np.ndarray:
    r"""Windows of head angular velocity (deg/s), flattened: the samples of :func:`fd_velocity`.

    Each sequence is resampled to ``rate`` by keeping every $s = \mathrm{fps}/\mathrm{rate}$-th
    frame (which must be an integer); its velocity is the difference of the kept frames times
    ``rate`` (equal to the average of the full-rate velocity over each block of $s$ frames).
    The velocity is cut into windows of $L = \mathrm{round}(\mathrm{window\_s} \cdot
    \mathrm{rate})$ frames every $\mathrm{round}(\mathrm{stride\_s} \cdot \mathrm{rate})$
    frames (at least 1), each flattened time-major to ``L * D`` values. A sequence whose
    velocity is shorter than one window gives none.

    Returns:
        ``(n_windows, L * D)`` float64 (``(0, L * D)`` when there is none).
    """
    step = fps / rate
    if rate <= 0 or abs(step - round(step)) > 1e-9 or round(step) < 1:
        raise ValueError(f"fps / rate must be a positive integer, got {fps} / {rate}")
    step = int(round(step))
    length = max(int(round(window_s * rate)), 1)
    stride = max(int(round(stride_s * rate)), 1)
    out, dim = [], None
    for s in seqs:
        x = _seq(s)
        dim = x.shape[1]
        v = np.diff(x[::step], axis=0) * (fps / step)
        if len(v) < length:
            continue
        starts = np.arange(0, len(v) - length + 1, stride)
        out.append(np.stack([v[o : o + length].ravel() for o in starts]))
    dim = 3 if dim is None else dim
    return np.concatenate(out) if out else np.zeros((0, length * dim))


def fd_velocity(original: Sequence, synthesized: Sequence, **window_kwargs) -> float:
    r"""Fréchet distance between Gaussians fitted to the :func:`velocity_windows` of each side.

    An FID$_k$-style statistic (the kinetic-feature FID of Li et al. 2021 / Bailando) on
    short windows of raw angular velocity instead of learned features, so it compares
    motion dynamics, not poses. ``window_kwargs`` go to :func:`velocity_windows`. NaN when
    either side has fewer than 2 windows.
    """
    return _fd_of_samples(
        velocity_windows(original, **window_kwargs), velocity_windows(synthesized, **window_kwargs)
    )


def hellinger(p, q) -> float:
    r"""Hellinger distance $\sqrt{1 - \sum_i \sqrt{p_i q_i}}$ between two histograms.

    Each histogram is normalised to sum 1 first; 0 for equal, 1 for disjoint histograms
    (the GENEA 2020 challenge's distance between motion histograms, Kucherenko et al.
    2021, ``genea-workshop/genea_numerical_evaluations``). NaN when either is all zero.

    Raises:
        ValueError: shapes differ or a count is negative.
    """
    p, q = np.asarray(p, np.float64).ravel(), np.asarray(q, np.float64).ravel()
    if p.shape != q.shape:
        raise ValueError(f"histograms of {p.size} and {q.size} bins")
    if np.any(p < 0) or np.any(q < 0):
        raise ValueError("histogram counts must be non-negative")
    sp, sq = p.sum(), q.sum()
    if not (sp > 0 and sq > 0):
        return float("nan")
    bc = np.sum(np.sqrt((p / sp) * (q / sq)))
    return float(np.sqrt(max(1.0 - bc, 0.0)))


def _magnitudes(seqs: Sequence, order: int, fps: float) -> np.ndarray:
    """Norms of the ``order``-th frame differences times ``fps ** order``, pooled."""
    parts = [
        np.linalg.norm(np.diff(x, n=order, axis=0), axis=1) * fps**order
        for x in map(_seq, seqs)
        if len(x) > order
    ]
    return np.concatenate(parts) if parts else np.zeros(0)


def motion_histogram(
    seqs: Sequence, kind: str = "velocity", bins=None, fps: float = 120.0
) -> np.ndarray:
    r"""Normalised histogram of per-frame angular speed or acceleration magnitude.

    ``kind='velocity'``: $\|h_{t+1} - h_t\| \cdot \mathrm{fps}$ (deg/s); ``'acceleration'``:
    $\|h_{t+1} - 2h_t + h_{t-1}\| \cdot \mathrm{fps}^2$ (deg/s²); pooled over all sequences
    (the histograms of moving distance of GENEA 2020, Kucherenko et al. 2021). ``bins``:
    edges, default :data:`VELOCITY_BINS` / :data:`ACCELERATION_BINS`; values above the
    last edge go into the last bin (values below the first are dropped).

    Returns:
        ``(len(bins) - 1,)`` fractions summing to 1 (all zero when there is no value).
    """
    orders = {"velocity": 1, "acceleration": 2}
    if kind not in orders:
        raise ValueError(f"kind must be 'velocity' or 'acceleration', got {kind!r}")
    if bins is None:
        bins = VELOCITY_BINS if kind == "velocity" else ACCELERATION_BINS
    edges = np.asarray(bins, np.float64)
    values = _magnitudes(seqs, orders[kind], fps)
    counts, _ = np.histogram(np.minimum(values, edges[-1]), bins=edges)
    total = counts.sum()
    return counts / total if total else counts.astype(np.float64)


def hellinger_velocity(
    original: Sequence, synthesized: Sequence, *, bins=None, fps: float = 120.0
) -> float:
    """:func:`hellinger` between the speed histograms (:func:`motion_histogram`) of each side."""
    return hellinger(
        motion_histogram(original, "velocity", bins, fps),
        motion_histogram(synthesized, "velocity", bins, fps),
    )


def hellinger_acceleration(
    original: Sequence, synthesized: Sequence, *, bins=None, fps: float = 120.0
) -> float:
    """:func:`hellinger` between the acceleration histograms of each side."""
    return hellinger(
        motion_histogram(original, "acceleration", bins, fps),
        motion_histogram(synthesized, "acceleration", bins, fps),
    )


def mean_jerk(seqs: Sequence, fps: float = 120.0) -> float:
    r"""Average jerk (deg/s³): mean over all frames of $\|\Delta^3 h_t\| \cdot \mathrm{fps}^3$.

    The third finite difference of each sequence, pooled over sequences (the average jerk
    of GENEA 2020, Kucherenko et al. 2021; Yoon et al. 2020). Sequences shorter than 4
    frames contribute nothing; NaN when none is long enough.
    """
    values = _magnitudes(seqs, 3, fps)
    return float(values.mean()) if values.size else float("nan")


def amplitude_ratio(original: Sequence, synthesized: Sequence) -> np.ndarray:
    r"""Per-axis $\sigma_{synth} / \sigma_{orig}$ of the pooled frames, ``(D,)``.

    Standard deviations about each side's pooled mean (``ddof=0``): 1 where the synthesized
    motion moves as much as the original, below 1 for damped motion (the over-smoothing
    that MMSE synthesis shows). NaN on an axis where the original is constant (whatever
    the synthesized is).
    """
    so, ss = _pool(original).std(axis=0), _pool(synthesized).std(axis=0)
    if so.shape != ss.shape:
        raise ValueError(f"{so.size} and {ss.size} axes")
    ok = so > 0
    return np.where(ok, ss / np.where(ok, so, 1.0), np.nan)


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

    x, y = _pool(synthesized), _pool(original)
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


def diversity(samples: Sequence) -> float:
    r"""Mean distance (degrees) between draws of motion for the same speech.

    ``samples``: per utterance, an ``(S, T_i, D)`` array of $S$ draws. Per utterance, the
    mean over unordered pairs $a < b$ of $\frac{1}{T}\sum_t \|x^a_t - x^b_t\|$; then the
    mean over utterances (the sample diversity of Yoon et al. 2020 / Ahuja et al. 2023,
    on head rotations). 0 for identical draws. Utterances with fewer than 2 draws are
    skipped; NaN when none has 2.
    """
    values = []
    for s in samples:
        s = np.asarray(s, np.float64)
        if s.ndim == 2:
            s = s[..., None]
        if s.shape[0] < 2 or s.shape[1] == 0:
            continue
        a, b = np.triu_indices(s.shape[0], k=1)
        values.append(np.linalg.norm(s[a] - s[b], axis=-1).mean())
    return float(np.mean(values)) if values else float("nan")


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
    xs = [_seq(x) for x in xs]
    ys = [_seq(y) for y in ys]
    # Centre on the pooled means (CCA is shift invariant; this conditions the Grams), then
    # per pair the uncentred Gram of [x_i[:t], y_j[:t]] from prefix sums of each side's
    # own terms and one small cross product: no pair is ever concatenated.
    mx, my = _pool(xs).mean(axis=0), _pool(ys).mean(axis=0)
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
    scale = np.concatenate([np.var(_pool(xs), axis=0), np.var(_pool(ys), axis=0)])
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
