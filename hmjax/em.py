"""EM for the jDBN: ``e_step`` -> sufficient statistics, closed-form ``m_step``, ``fit``.

The E-step runs the scaled forward-backward of :mod:`hmjax.inference` over all lanes of a
packed :class:`~hmjax.batching.Batch` at once and reduces the smoothed state probabilities
against the quadratic features of :mod:`hmjax.emissions`: one matrix product gives every
state's count, first and second moments, and another gives every frame's log-density. The
M-step is the maximum-likelihood update (Rabiner 1989, eqs. 40a-c, 53) with a covariance
regulariser. ``fit`` keeps the parameters after every iteration on request, so a sweep over
"number of iterations" needs one run. With several host devices (:mod:`hmjax.devices`)
the lanes are split over them with ``shard_map`` and the statistics summed.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as P
from tqdm.auto import tqdm

from hmjax.batching import Batch, check_dims, check_sequences, pack, replicate
from hmjax.emissions import (
    FEATURE_OFFSET,
    Features,
    feature_coefficients,
    featurize,
    num_features,
)
from hmjax.inference import hmm_expected_stats
from hmjax.params import JDBNParams, check_params


class GaussianStats(NamedTuple):
    r"""Posterior-weighted moments of one modality, taken about ``center``.

    Attributes:
        center: ``(D,)`` the point the moments are centred on (numerical conditioning).
        sum: $\sum_t \gamma_{tk} (x_t - c)$, ``(K, D)``.
        sumsq: $\sum_t \gamma_{tk} (x_t - c)(x_t - c)^\top$, ``(K, D, D)``.
    """

    center: jax.Array
    sum: jax.Array
    sumsq: jax.Array


class SuffStats(NamedTuple):
    """Expected sufficient statistics of a batch under the current parameters."""

    initial_counts: jax.Array
    trans_counts: jax.Array
    state_counts: jax.Array
    speech: GaussianStats
    head: GaussianStats | None
    marginal_loglik: jax.Array


class FitInfo(NamedTuple):
    r"""What ``fit`` measured.

    Attributes:
        log_likelihoods: ``(num_iters,)``; entry ``i`` is $\log p$ of the data under the
            parameters *entering* iteration ``i`` (entry 0: the initial parameters).
        params_history: with ``return_history=True``, the parameters after each iteration,
            host numpy arrays stacked on a leading ``(num_iters,)`` axis (``history[i]`` =
            after ``i + 1`` iterations); else ``None``.
        num_frames: frames used.
    """

    log_likelihoods: np.ndarray
    params_history: JDBNParams | None
    num_frames: int


def _moments(weighted, center):
    r"""Split rows of $\gamma^\top \phi(x)$ into first and full symmetric second moments."""
    dim = center.shape[0]
    i, j = np.triu_indices(dim)
    upper = weighted[:, dim:]
    sumsq = jnp.zeros((weighted.shape[0], dim, dim), weighted.dtype)
    sumsq = sumsq.at[:, i, j].set(upper).at[:, j, i].set(upper)
    return GaussianStats(center, weighted[:, :dim], sumsq)


def e_step(params: JDBNParams, batch: Batch, features: Features | None = None) -> SuffStats:
    """Expected sufficient statistics of ``batch`` (padded frames contribute nothing).

    Args:
        params: current parameters.
        batch: packed sequences; ``batch.head=None`` gives speech-only statistics.
        features: ``featurize(batch)``; computed here if not given (pass it when calling
            repeatedly on the same batch).
    """
    if features is None:
        features = featurize(batch)
    weighted, trans_counts, marginal_loglik = hmm_expected_stats(
        params.initial_probs,
        params.transition_matrix,
        feature_coefficients(params, features),
        features.matrix,
        batch.starts,
        batch.mask,
    )
    split = FEATURE_OFFSET + num_features(params.speech_dim)
    head = None
    if features.head_center is not None:
        head = _moments(weighted[:, split:], features.head_center)
    return SuffStats(
        initial_counts=weighted[:, 1],
        trans_counts=trans_counts,
        state_counts=weighted[:, 0],
        speech=_moments(weighted[:, FEATURE_OFFSET:split], features.speech_center),
        head=head,
        marginal_loglik=marginal_loglik,
    )


def covariance_floor(variance, covariance_reg):
    r"""Diagonal added to every covariance: $
    ho \max(\sigma^2_d, 10^{-6} \max_e \sigma^2_e)$.

        $\sigma^2$ is the variance of the whole data per dimension and $
    ho$ is
        ``covariance_reg``, so the floor is in the data's own units; the second term keeps a
        constant dimension (zero variance) from making a covariance singular.
    """
    variance = jnp.maximum(jnp.asarray(variance), 0.0)
    scale = jnp.maximum(variance, 1e-6 * jnp.max(variance))
    scale = jnp.where(scale > 0, scale, 1.0)
    return covariance_reg * scale


def gaussian_m_step(stats: GaussianStats, counts, old_means, old_covs, covariance_reg, ok):
    r"""ML means and covariances from moments; states not ``ok`` keep their old values.

    The covariance gets the diagonal :func:`covariance_floor` of the batch's variance.
    """
    safe = jnp.where(ok, counts, 1.0)[:, None]
    mean_c = stats.sum / safe
    cov = stats.sumsq / safe[..., None] - mean_c[:, :, None] * mean_c[:, None, :]
    total = jnp.sum(counts)
    global_mean = stats.sum.sum(0) / total
    global_var = jnp.diagonal(stats.sumsq.sum(0)) / total - global_mean**2
    cov = cov + jnp.diag(covariance_floor(global_var, covariance_reg))
    cov = 0.5 * (cov + jnp.swapaxes(cov, -1, -2))
    means = jnp.where(ok[:, None], stats.center + mean_c, old_means)
    covs = jnp.where(ok[:, None, None], cov, old_covs)
    return means, covs


def m_step(
    params: JDBNParams,
    stats: SuffStats,
    covariance_reg: float = 1e-3,
    min_state_count: float = 1e-3,
) -> JDBNParams:
    """Closed-form maximum-likelihood update.

    A state whose expected frame count falls below ``min_state_count`` (it lost all its
    frames) keeps its previous emission parameters instead of becoming NaN; a transition
    row with no expected transitions keeps its previous values too.
    """
    ok = stats.state_counts > min_state_count
    speech_means, speech_covs = gaussian_m_step(
        stats.speech,
        stats.state_counts,
        params.speech_means,
        params.speech_covs,
        covariance_reg,
        ok,
    )
    head_means, head_covs = params.head_means, params.head_covs
    if stats.head is not None:
        head_means, head_covs = gaussian_m_step(
            stats.head, stats.state_counts, params.head_means, params.head_covs, covariance_reg, ok
        )
    initial_probs = stats.initial_counts / jnp.sum(stats.initial_counts)
    rows = stats.trans_counts.sum(1, keepdims=True)
    has_rows = rows > 0
    transition_matrix = jnp.where(
        has_rows, stats.trans_counts / jnp.where(has_rows, rows, 1.0), params.transition_matrix
    )
    return JDBNParams(
        initial_probs, transition_matrix, speech_means, speech_covs, head_means, head_covs
    )


def _sharded_e_step(params, batch, features):
    """``e_step`` over lanes split across the host devices, statistics summed."""
    mesh = jax.sharding.Mesh(np.array(jax.local_devices()), ("lanes",))
    lanes = P(None, "lanes")
    batch_spec = Batch(lanes, None if batch.head is None else lanes, lanes, lanes)
    features_spec = Features(
        P(None, None, "lanes"), P(), None if features.head_center is None else P()
    )

    def local(params, batch, features):
        stats = e_step(params, batch, features)
        summed = jax.lax.psum(stats, "lanes")
        # Centres are replicated, not summed.
        speech = summed.speech._replace(center=stats.speech.center)
        head = None if stats.head is None else summed.head._replace(center=stats.head.center)
        return summed._replace(speech=speech, head=head)

    return jax.shard_map(
        local,
        mesh=mesh,
        in_specs=(P(), batch_spec, features_spec),
        out_specs=P(),
        check_vma=False,
    )(params, batch, features)


@partial(jax.jit, static_argnames="sharded")
def _em_step(params, batch, features, covariance_reg, min_state_count, sharded):
    stats = (_sharded_e_step if sharded else e_step)(params, batch, features)
    return m_step(params, stats, covariance_reg, min_state_count), stats.marginal_loglik


def em_step(
    params: JDBNParams,
    batch: Batch,
    features: Features | None = None,
    covariance_reg=1e-3,
    min_state_count=1e-3,
) -> tuple[JDBNParams, jax.Array]:
    r"""One jitted EM iteration: the new parameters and $\log p$ under the old ones.

    Compiles once per batch shape; uses every host device when the batch is sharded.
    """
    if features is None:
        features = featurize(batch)
    sharded = jax.local_device_count() > 1 and batch.mask.shape[1] % jax.local_device_count() == 0
    return _em_step(params, batch, features, covariance_reg, min_state_count, sharded)


def fit_batch(
    params: JDBNParams,
    batch: Batch,
    num_iters: int,
    *,
    covariance_reg: float = 1e-3,
    min_state_count: float = 1e-3,
    return_history: bool = False,
    progress: bool = False,
    features: Features | None = None,
) -> tuple[JDBNParams, FitInfo]:
    """Run ``num_iters`` EM iterations on a packed batch (compiles once per shape).

    ``features``: ``featurize(batch)``, when the caller keeps it for several fits.
    """
    if batch.head is None:
        raise ValueError("training needs head motion: the batch has no head sequences")
    check_num_iters(num_iters)
    num_frames = int(np.asarray(batch.mask).sum())
    if params.num_states > num_frames:
        raise ValueError(
            f"num_states={params.num_states} exceeds the number of frames ({num_frames}): "
            "EM needs at least one frame per state"
        )
    dtype = batch.speech.dtype
    params = replicate(JDBNParams(*(jnp.asarray(p, dtype) for p in params)))
    reg = jnp.asarray(covariance_reg, dtype)
    min_count = jnp.asarray(min_state_count, dtype)
    features = featurize(batch) if features is None else features
    return iterate(
        lambda p: em_step(p, batch, features, reg, min_count),
        params,
        batch,
        num_iters,
        name="EM",
        return_history=return_history,
        progress=progress,
    )


def check_num_iters(num_iters) -> None:
    """Raise ``ValueError`` unless ``num_iters`` is an integer >= 1."""
    if isinstance(num_iters, bool) or not isinstance(num_iters, int | np.integer) or num_iters < 1:
        raise ValueError(f"num_iters must be an integer >= 1, got {num_iters!r}")


class NumericalError(ValueError, FloatingPointError):
    """Training diverged to a non-finite value (degenerate data for the working dtype)."""


def iterate(step, params, batch: Batch, num_iters: int, *, name, return_history, progress):
    """Run ``params, loglik = step(params)`` ``num_iters`` times and collect a :class:`FitInfo`.

    Shared by EM (:func:`fit_batch`) and MAP adaptation (:func:`hmjax.adapt.adapt_batch`).
    """
    log_likelihoods, history = [], []
    for _ in tqdm(range(num_iters), desc=name, disable=not progress, leave=False):
        params, loglik = step(params)
        log_likelihoods.append(loglik)
        if return_history:
            history.append(params)
    log_likelihoods = np.asarray(jax.device_get(log_likelihoods), np.float64)
    bad = np.flatnonzero(~np.isfinite(log_likelihoods))
    if bad.size:
        raise NumericalError(
            f"{name} produced a non-finite log-likelihood at iteration {bad[0]}; the data may "
            "hold near-constant dimensions: raise covariance_reg or use float64"
        )
    # Stacked on the host: no compilation per parameter shape for a few small arrays.
    stacked = jax.tree.map(lambda *xs: np.stack(xs), *jax.device_get(history)) if history else None
    return params, FitInfo(log_likelihoods, stacked, int(np.asarray(batch.mask).sum()))


def fit(
    params: JDBNParams,
    speech: Sequence,
    head: Sequence,
    num_iters: int,
    **options,
) -> tuple[JDBNParams, FitInfo]:
    """Fit a jDBN by EM on lists of ``(T_i, Ds)`` speech and ``(T_i, Dh)`` head sequences.

    Args:
        params: initial parameters (e.g. from :func:`hmjax.init_lbg`).
        speech, head: per-utterance feature arrays, frame-aligned.
        num_iters: EM iterations.
        **options: ``covariance_reg``, ``min_state_count``, ``return_history``, ``progress``
            (see :func:`fit_batch`).

    Returns:
        The parameters after ``num_iters`` iterations and a :class:`FitInfo`.
    """
    check_num_iters(num_iters)
    speech, head = check_sequences(speech, head)
    check_params(params, where="initial parameters")
    check_dims(params, speech, head)
    batch, _ = pack(speech, head, validate=False)
    return fit_batch(params, batch, num_iters, **options)
