r"""EM for the jDBN: ``e_step`` -> sufficient statistics, closed-form ``m_step``, ``fit``.

The E-step runs the scaled forward-backward of :mod:`hmjax.jdbn.inference` over all lanes of a
packed :class:`~hmjax.jdbn.batching.Batch` at once and reduces the smoothed state probabilities
against the quadratic features of :mod:`hmjax.jdbn.emissions`: one matrix product gives every
state's count, first and second moments, and another gives every frame's log-density. The
M-step is the maximum-likelihood update (Rabiner 1989, eqs. 40a-c, 53) with a covariance
regulariser. ``fit`` keeps the parameters after every iteration on request, so a sweep over
"number of iterations" needs one run.

EM and MAP adaptation (:mod:`hmjax.jdbn.adapt`) share one step, after optax's update functions:
an *update* ``update(params, stats) -> params`` turns E-step statistics into new
parameters (:class:`MaximumLikelihood` here; the MAP updates in :mod:`hmjax.jdbn.adapt`), and
the jitted :func:`step` runs ``e_step`` then the update and returns
``(params, StepInfo)``; :func:`iterate` runs it for a number of iterations. With a
``mesh`` (:func:`hmjax._util.devices.lanes_mesh`) the E-step splits the lanes over its devices
with ``shard_map`` and sums the statistics; ``mesh=None`` runs on one device.

``head_in_posterior=False`` (of :func:`e_step` and :func:`step`) leaves the head emission
term out of the forward-backward: the state posteriors $\gamma_t$ are those of the speech
alone, $p(z_t \mid s_{1:T})$, while the statistics, head moments included, are still
$\sum_t \gamma_t \phi(\cdot)$ (MAP adaptation's ``estep="speech"``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh
from jax.sharding import PartitionSpec as P
from jax.typing import ArrayLike
from tqdm.auto import tqdm

from hmjax._util.devices import LANES
from hmjax._util.types import Probs, Scalar
from hmjax.jdbn.batching import Batch, check_dims, check_sequences, pack, replicate
from hmjax.jdbn.emissions import Features, feature_coefficients, featurize, split_feature_sums
from hmjax.jdbn.inference import hmm_expected_stats
from hmjax.jdbn.params import JDBNParams, check_params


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


class StepInfo(NamedTuple):
    r"""What one EM or MAP :func:`step` measured, under the parameters *entering* it.

    Attributes:
        marginal_loglik: $\log p$ of the batch.
        state_counts: expected frames per state $\sum_t \gamma_t$, ``(K,)``.
    """

    marginal_loglik: Scalar
    state_counts: Probs


Update = Callable[[JDBNParams, SuffStats], JDBNParams]
"""``update(params, stats) -> params``: new parameters from E-step statistics. To reuse one
compilation of :func:`step` for new values, make it a pytree whose leaves are the values
(as :class:`MaximumLikelihood` and :class:`hmjax.jdbn.adapt.MAPUpdate` are). An update with a
``head_in_posterior`` attribute (:class:`hmjax.jdbn.adapt.MAPUpdate`) tells :func:`step` which
E-step it wants; without one, the joint E-step."""


def _moments(weighted, center):
    r"""Split rows of $\gamma^\top \phi(x)$ into first and full symmetric second moments."""
    dim = center.shape[0]
    i, j = np.triu_indices(dim)
    upper = weighted[:, dim:]
    sumsq = jnp.zeros((weighted.shape[0], dim, dim), weighted.dtype)
    sumsq = sumsq.at[:, i, j].set(upper).at[:, j, i].set(upper)
    return GaussianStats(center, weighted[:, :dim], sumsq)


def _coefficients(params: JDBNParams, features: Features, head_in_posterior: bool):
    r""":func:`~hmjax.jdbn.emissions.feature_coefficients`, with the head rows (and the head
    offset $b_h$ in the constant row) zero unless ``head_in_posterior``: then
    $\phi_t W$ is the speech log-density alone, and $\gamma^\top \phi$ still holds the
    head moments."""
    if head_in_posterior or features.head_center is None:
        return feature_coefficients(params, features)
    speech = feature_coefficients(params, features._replace(head_center=None))
    num_head = features.matrix.shape[1] - speech.shape[0]  # phi(head): the last columns
    return jnp.concatenate([speech, jnp.zeros((num_head, speech.shape[1]), speech.dtype)], 0)


def e_step(
    params: JDBNParams,
    batch: Batch,
    features: Features | None = None,
    *,
    mesh: Mesh | None = None,
    head_in_posterior: bool = True,
) -> SuffStats:
    r"""Expected sufficient statistics of ``batch`` (padded frames contribute nothing).

    Args:
        params: current parameters.
        batch: packed sequences; ``batch.head=None`` gives speech-only statistics.
        features: ``featurize(batch)``; computed here if not given (pass it when calling
            repeatedly on the same batch).
        mesh: split the lanes over the devices of this mesh (``shard_map``) and sum the
            statistics; the number of lanes must be a multiple of its size.
        head_in_posterior: ``True``: posteriors from speech and head (the jDBN E-step).
            ``False``: posteriors $p(z_t \mid s_{1:T})$ from the speech alone (the head
            emission term left out of the forward-backward; ``marginal_loglik`` is then
            $\log p(s)$), with the head moments, if the batch has head, still accumulated
            under them. Static (a Python bool).
    """
    if features is None:
        features = featurize(batch)
    if mesh is not None:
        return _sharded_e_step(params, batch, features, mesh, head_in_posterior)
    expected = hmm_expected_stats(
        params.initial_probs,
        params.transition_matrix,
        _coefficients(params, features, head_in_posterior),
        features.matrix,
        batch.starts,
        batch.mask,
    )
    sums = split_feature_sums(expected.weighted_features, features)
    head = None
    if sums.head is not None:
        head = _moments(sums.head, features.head_center)
    return SuffStats(
        initial_counts=sums.initial_counts,
        trans_counts=expected.trans_counts,
        state_counts=sums.state_counts,
        speech=_moments(sums.speech, features.speech_center),
        head=head,
        marginal_loglik=expected.marginal_loglik,
    )


def _sharded_e_step(params, batch, features, mesh, head_in_posterior=True):
    """``e_step`` over lanes split across the devices of ``mesh``, statistics summed."""
    lanes = P(None, LANES)
    batch_spec = Batch(lanes, None if batch.head is None else lanes, lanes, lanes)
    features_spec = Features(
        P(None, None, LANES), P(), None if features.head_center is None else P()
    )

    def local(params, batch, features):
        stats = e_step(params, batch, features, head_in_posterior=head_in_posterior)
        summed = jax.lax.psum(stats, LANES)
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


def covariance_floor(variance, covariance_reg):
    r"""Diagonal added to every covariance: $\rho \max(\sigma^2_d, 10^{-6} \max_e \sigma^2_e)$.

    $\sigma^2$ is the variance of the whole data per dimension and $\rho$ is
    ``covariance_reg``, so the floor is in the data's own units; the second term keeps a
    constant dimension (zero variance) from making a covariance singular.
    """
    variance = jnp.maximum(jnp.asarray(variance), 0.0)
    scale = jnp.maximum(variance, 1e-6 * jnp.max(variance))
    scale = jnp.where(scale > 0, scale, 1.0)
    return covariance_reg * scale


def stats_covariance_floor(stats: GaussianStats, counts, covariance_reg):
    r""":func:`covariance_floor` of the variance of all frames, from E-step moments.

    The variance is $\sum_k S_k / n - \bar x^2$ on the diagonal (moments about
    ``stats.center``); the ML M-step and the MAP update share this one floor.
    """
    total = jnp.sum(counts)
    global_mean = stats.sum.sum(0) / total
    global_var = jnp.diagonal(stats.sumsq.sum(0)) / total - global_mean**2
    return covariance_floor(global_var, covariance_reg)


def gaussian_m_step(stats: GaussianStats, counts, old_means, old_covs, covariance_reg, ok):
    r"""ML means and covariances from moments; states not ``ok`` keep their old values.

    The covariance gets the diagonal :func:`stats_covariance_floor` of the batch's variance.
    """
    safe = jnp.where(ok, counts, 1.0)[:, None]
    mean_c = stats.sum / safe
    cov = stats.sumsq / safe[..., None] - mean_c[:, :, None] * mean_c[:, None, :]
    cov = cov + jnp.diag(stats_covariance_floor(stats, counts, covariance_reg))[None]
    cov = 0.5 * (cov + jnp.swapaxes(cov, -1, -2))
    means = jnp.where(ok[:, None], stats.center[None, :] + mean_c, old_means)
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


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["covariance_reg", "min_state_count"],
    meta_fields=[],
)
@dataclass(frozen=True)
class MaximumLikelihood:
    """The EM update: :func:`m_step` as ``update(params, stats) -> params``.

    A pytree of its two values, so new values reuse the compiled :func:`step`.
    """

    covariance_reg: ArrayLike = 1e-3
    min_state_count: ArrayLike = 1e-3

    def __call__(self, params: JDBNParams, stats: SuffStats) -> JDBNParams:
        return m_step(params, stats, self.covariance_reg, self.min_state_count)


@partial(jax.jit, static_argnames=("mesh", "head_in_posterior"))
def _step(params, batch, features, update, mesh, head_in_posterior):
    stats = e_step(params, batch, features, mesh=mesh, head_in_posterior=head_in_posterior)
    return update(params, stats), StepInfo(stats.marginal_loglik, stats.state_counts)


def step(
    params: JDBNParams,
    batch: Batch,
    features: Features | None,
    update: Update,
    *,
    mesh: Mesh | None = None,
    head_in_posterior: bool | None = None,
) -> tuple[JDBNParams, StepInfo]:
    """One jitted iteration: ``e_step`` under ``params``, then ``update``.

    Shared by EM (:func:`em_step`) and MAP adaptation (:func:`hmjax.jdbn.adapt.adapt_step`);
    compiles once per batch shape, update type (and its static options) and mesh.

    Args:
        params: the parameters entering the step.
        batch: packed sequences.
        features: ``featurize(batch)``, or ``None`` to compute it here.
        update: ``update(params, stats) -> params``, e.g. :class:`MaximumLikelihood`.
        mesh: split the lanes over this mesh's devices (:func:`hmjax._util.devices.lanes_mesh`);
            ``None``: one device.
        head_in_posterior: the :func:`e_step` option (static); ``None``: the update's
            ``head_in_posterior`` attribute if it has one (a MAP update with
            ``estep="speech"`` says ``False``), else ``True`` (the jDBN E-step).

    Returns:
        The new parameters and a :class:`StepInfo` (with ``head_in_posterior=False``, its
        ``marginal_loglik`` is that of the speech alone).
    """
    if features is None:
        features = featurize(batch)
    if mesh is not None and batch.mask.shape[1] % mesh.size:
        raise ValueError(
            f"{batch.mask.shape[1]} lanes do not split over a mesh of {mesh.size} devices: "
            "pack the batch with the same mesh (hmjax.pack(..., mesh=mesh))"
        )
    if head_in_posterior is None:
        head_in_posterior = getattr(update, "head_in_posterior", True)
    return _step(params, batch, features, update, mesh, bool(head_in_posterior))


def em_step(
    params: JDBNParams,
    batch: Batch,
    features: Features | None = None,
    covariance_reg=1e-3,
    min_state_count=1e-3,
    *,
    mesh: Mesh | None = None,
) -> tuple[JDBNParams, StepInfo]:
    r"""One jitted EM iteration: the new parameters and a :class:`StepInfo` ($\log p$ under
    the old ones).

    Compiles once per batch shape (new ``covariance_reg`` or ``min_state_count`` values
    reuse it); with a ``mesh``, splits the lanes over its devices.
    """
    return step(
        params, batch, features, MaximumLikelihood(covariance_reg, min_state_count), mesh=mesh
    )


def check_num_iters(num_iters) -> None:
    """Raise ``ValueError`` unless ``num_iters`` is an integer >= 1."""
    if isinstance(num_iters, bool) or not isinstance(num_iters, int | np.integer) or num_iters < 1:
        raise ValueError(f"num_iters must be an integer >= 1, got {num_iters!r}")


class NumericalError(ValueError, FloatingPointError):
    """Training diverged to a non-finite value (degenerate data for the working dtype)."""


def _as_dtype(tree, dtype):
    """Floating leaves of ``tree`` as ``dtype`` arrays; other leaves (flags) as arrays."""

    def cast(x):
        x = jnp.asarray(x)
        return x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x

    return jax.tree.map(cast, tree)


def iterate(
    params: JDBNParams,
    batch: Batch,
    num_iters: int,
    update: Update,
    *,
    name: str,
    mesh: Mesh | None = None,
    features: Features | None = None,
    return_history: bool = False,
    progress: bool = False,
) -> tuple[JDBNParams, FitInfo]:
    """Run ``num_iters`` :func:`step` iterations with ``update`` and collect a :class:`FitInfo`.

    The set-up shared by EM (:func:`fit_batch`) and MAP adaptation
    (:func:`hmjax.jdbn.adapt.adapt_batch`): the parameters and the update's values are cast to
    the batch's dtype and replicated over ``mesh``, and the features computed once.

    Raises:
        NumericalError: a log-likelihood was not finite (``name`` says which training).
    """
    check_num_iters(num_iters)
    dtype = batch.speech.dtype
    params = replicate(JDBNParams(*_as_dtype(tuple(params), dtype)), mesh)
    update = replicate(_as_dtype(update, dtype), mesh)
    features = featurize(batch) if features is None else features
    log_likelihoods, history = [], []
    for _ in tqdm(range(num_iters), desc=name, disable=not progress, leave=False):
        params, info = step(params, batch, features, update, mesh=mesh)
        log_likelihoods.append(info.marginal_loglik)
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
    mesh: Mesh | None = None,
) -> tuple[JDBNParams, FitInfo]:
    """Run ``num_iters`` EM iterations on a packed batch (compiles once per shape).

    ``features``: ``featurize(batch)``, when the caller keeps it for several fits.
    ``mesh``: split the lanes over its devices (pack the batch with the same mesh).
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
    return iterate(
        params,
        batch,
        num_iters,
        MaximumLikelihood(covariance_reg, min_state_count),
        name="EM",
        mesh=mesh,
        features=features,
        return_history=return_history,
        progress=progress,
    )


def fit(
    params: JDBNParams,
    speech: Sequence,
    head: Sequence,
    num_iters: int,
    *,
    mesh: Mesh | None = None,
    **options,
) -> tuple[JDBNParams, FitInfo]:
    """Fit a jDBN by EM on lists of ``(T_i, Ds)`` speech and ``(T_i, Dh)`` head sequences.

    Args:
        params: initial parameters (e.g. from :func:`hmjax.init_lbg`).
        speech, head: per-utterance feature arrays, frame-aligned.
        num_iters: EM iterations.
        mesh: split the lanes over its devices (:func:`hmjax._util.devices.lanes_mesh`).
        **options: ``covariance_reg``, ``min_state_count``, ``return_history``, ``progress``
            (see :func:`fit_batch`).

    Returns:
        The parameters after ``num_iters`` iterations and a :class:`FitInfo`.
    """
    check_num_iters(num_iters)
    speech, head = check_sequences(speech, head)
    check_params(params, where="initial parameters")
    check_dims(params, speech, head)
    batch, _ = pack(speech, head, validate=False, mesh=mesh)
    return fit_batch(params, batch, num_iters, mesh=mesh, **options)
