r"""Metrics of the gesture-generation literature, for head rotations in degrees at ``fps``.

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
  over the original motion.
- **Diversity** (:func:`diversity`): the mean distance between draws for the same speech.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.signal import find_peaks

from hmjax.eval.frames import as_frames, pool_frames

__all__ = [
    "ACCELERATION_BINS",
    "VELOCITY_BINS",
    "amplitude_ratio",
    "beat_consistency",
    "beat_consistency_of",
    "diversity",
    "fd_pose",
    "fd_velocity",
    "frechet_distance",
    "hellinger",
    "hellinger_acceleration",
    "hellinger_velocity",
    "mean_jerk",
    "motion_beats",
    "motion_histogram",
    "speech_onsets",
    "velocity_windows",
]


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

    speech = as_frames(speech)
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
    head = as_frames(head)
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
    return _fd_of_samples(pool_frames(original), pool_frames(synthesized))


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
        x = as_frames(s)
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
        for x in map(as_frames, seqs)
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
    so, ss = pool_frames(original).std(axis=0), pool_frames(synthesized).std(axis=0)
    if so.shape != ss.shape:
        raise ValueError(f"{so.size} and {ss.size} axes")
    ok = so > 0
    return np.where(ok, ss / np.where(ok, so, 1.0), np.nan)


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
