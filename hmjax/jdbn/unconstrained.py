r"""The jDBN as a differentiable model: unconstrained parameters, likelihoods, optax training.

EM (:mod:`hmjax.jdbn.em`) maximises $\log p(s, h)$ in closed form. Other objectives, such as
the conditional likelihood $\log p(h \mid s)$ of the head motion given the speech that
drives it at synthesis time, have no closed-form update; this module makes every
likelihood a differentiable function of real vectors so that any optax optimiser can
follow its gradient:

- :func:`to_unconstrained` / :func:`from_unconstrained`: probabilities as logits
  (``softmax`` back, rows of the transition matrix each), covariances as Cholesky factors
  $\Sigma = L L^\top$ whose diagonal is $\sqrt{f} + \mathrm{softplus}$ of a free number
  (so $\Sigma$ is positive definite for every real input, and with a
  :class:`CovarianceFloor` $f$ the likelihood stays bounded, as EM's floor keeps it),
  means as they are.
- :func:`marginal_loglik` $= \log p(s, h)$ and :func:`conditional_loglik`
  $= \log p(h \mid s) = \log p(s, h) - \log p(s)$ of a packed
  :class:`~hmjax.jdbn.batching.Batch`. The speech-only term leaves the head out of the
  emissions, exactly as synthesis marginalises the missing head. Their reverse-mode
  gradient is Fisher's identity: the E-step statistics of one fused forward-backward pass
  (:func:`hmjax.jdbn.inference.hmm_expected_stats`), chained through the Gaussian coefficients
  by JAX, so a gradient costs about one EM iteration.
- :func:`gradient_step` (jitted) and :func:`fit_gradient`: optax steps on the per-frame
  objective, with per-step values and wall times.

Padded frames contribute neither to the objectives nor to their gradients.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, Float
from tqdm.auto import tqdm

from hmjax._util.types import Scalar, SpeechMeans
from hmjax.jdbn.batching import Batch
from hmjax.jdbn.em import covariance_floor
from hmjax.jdbn.emissions import START_COLUMN, Features, feature_coefficients, featurize
from hmjax.jdbn.inference import hmm_expected_stats
from hmjax.jdbn.params import JDBNParams

__all__ = [
    "CovarianceFloor",
    "GradientFitInfo",
    "GradientStepInfo",
    "ObjectiveFeatures",
    "UnconstrainedParams",
    "batch_covariance_floor",
    "conditional_loglik",
    "fit_gradient",
    "from_unconstrained",
    "gradient_step",
    "marginal_loglik",
    "objective_features",
    "to_unconstrained",
]


class UnconstrainedParams(NamedTuple):
    r"""A jDBN as unconstrained real arrays (a pytree; the inverse of :class:`JDBNParams`).

    Attributes:
        initial_logits: $\log \pi$ up to a constant, ``(num_states,)``; $\pi = \mathrm{softmax}$.
        transition_logits: $\log A$ up to a constant per row, ``(num_states, num_states)``.
        speech_means: ``(num_states, speech_dim)``.
        speech_scale_raw: ``(num_states, speech_dim, speech_dim)``: the strict lower triangle
            is that of the Cholesky factor $L$ of the speech covariance, the diagonal is
            $\mathrm{softplus}^{-1}(L_{dd} - \sqrt{f_d})$ for a floor $f$
            (:class:`CovarianceFloor`; 0 without one), the upper triangle is ignored (zero).
        head_means: ``(num_states, head_dim)``.
        head_scale_raw: ``(num_states, head_dim, head_dim)``, like ``speech_scale_raw``.
    """

    initial_logits: Float[Array, " num_states"]
    transition_logits: Float[Array, "num_states num_states"]
    speech_means: SpeechMeans
    speech_scale_raw: Float[Array, "num_states speech_dim speech_dim"]
    head_means: Float[Array, "num_states head_dim"]
    head_scale_raw: Float[Array, "num_states head_dim head_dim"]


class CovarianceFloor(NamedTuple):
    r"""Lower bounds $f_d$ on the Cholesky diagonal of every covariance: $L_{dd}^2 \ge f_d$.

    $L_{dd}^2$ is the variance of dimension $d$ given the dimensions before it, so the
    bound keeps $\log|\Sigma| = \sum_d \log L_{dd}^2 \ge \sum_d \log f_d$ and the likelihood
    bounded: without it, maximum likelihood collapses a state onto a near-constant stretch
    of features (e.g. the interpolated F0 of unvoiced frames), which EM prevents with its
    covariance floor (:func:`hmjax.jdbn.em.covariance_floor`). :func:`batch_covariance_floor`
    gives EM's floor of a batch.

    Attributes:
        speech: ``(speech_dim,)`` variances.
        head: ``(head_dim,)`` variances.
    """

    speech: Float[Array, " speech_dim"]
    head: Float[Array, " head_dim"]


def _masked_variance(x, mask):
    weights = mask[..., None].astype(x.dtype)
    n = jnp.maximum(jnp.sum(weights), 1.0)
    mean = jnp.sum(x * weights, axis=(0, 1)) / n
    return jnp.sum(((x - mean[None, None, :]) ** 2) * weights, axis=(0, 1)) / n


@jax.jit
def batch_covariance_floor(batch: Batch, covariance_reg=1e-3) -> CovarianceFloor:
    r"""EM's covariance floor of a batch: ``covariance_reg`` times each dimension's variance
    over all real frames (:func:`hmjax.jdbn.em.covariance_floor`); no head floor (0) for a
    speech-only batch."""
    speech = covariance_floor(_masked_variance(batch.speech, batch.mask), covariance_reg)
    if batch.head is None:
        return CovarianceFloor(speech, jnp.zeros((), speech.dtype))
    return CovarianceFloor(
        speech, covariance_floor(_masked_variance(batch.head, batch.mask), covariance_reg)
    )


def _inverse_softplus(y):
    r"""$\log(e^y - 1)$, stable for small and large $y > 0$."""
    return y + jnp.log(-jnp.expm1(-y))


def _log_probs(p):
    """Logits of probabilities; exact zeros become the log of the smallest normal number."""
    return jnp.log(jnp.maximum(p, jnp.finfo(p.dtype).tiny))


def _to_raw(covs, floor):
    chol = jnp.linalg.cholesky(covs)
    diag = jnp.diagonal(chol, axis1=-2, axis2=-1)
    excess = diag - jnp.broadcast_to(jnp.sqrt(floor), diag.shape)
    excess = jnp.maximum(excess, jnp.finfo(covs.dtype).tiny)  # on the floor: stays there
    eye = jnp.broadcast_to(jnp.eye(covs.shape[-1], dtype=bool), chol.shape)
    return jnp.where(eye, _inverse_softplus(excess)[..., None, :], jnp.tril(chol, -1))


def _from_raw(raw, floor):
    eye = jnp.broadcast_to(jnp.eye(raw.shape[-1], dtype=bool), raw.shape)
    softplus = jax.nn.softplus(jnp.diagonal(raw, axis1=-2, axis2=-1))
    diag = jnp.broadcast_to(jnp.sqrt(floor), softplus.shape) + softplus
    chol = jnp.where(eye, diag[..., None, :], jnp.tril(raw, -1))
    return chol @ jnp.swapaxes(chol, -1, -2)


def _floors(params_or_u, floor: CovarianceFloor | None):
    if floor is not None:
        return floor.speech, floor.head
    dtype = params_or_u.speech_means.dtype
    return jnp.zeros((), dtype), jnp.zeros((), dtype)


def to_unconstrained(
    params: JDBNParams, floor: CovarianceFloor | None = None
) -> UnconstrainedParams:
    """Map a valid :class:`JDBNParams` to :class:`UnconstrainedParams` (differentiable).

    With a ``floor``, a Cholesky diagonal entry at or below its bound maps to the bound
    (EM's covariances, which include EM's floor, are above it).
    """
    speech_floor, head_floor = _floors(params, floor)
    return UnconstrainedParams(
        initial_logits=_log_probs(params.initial_probs),
        transition_logits=_log_probs(params.transition_matrix),
        speech_means=params.speech_means,
        speech_scale_raw=_to_raw(params.speech_covs, speech_floor),
        head_means=params.head_means,
        head_scale_raw=_to_raw(params.head_covs, head_floor),
    )


def from_unconstrained(u: UnconstrainedParams, floor: CovarianceFloor | None = None) -> JDBNParams:
    r"""Map any real :class:`UnconstrainedParams` to a valid :class:`JDBNParams`.

    Probabilities are ``softmax`` of the logits (per row), covariances $L L^\top$ with
    $L_{dd} = \sqrt{f_d} + \mathrm{softplus}(\cdot)$, hence symmetric positive definite
    (and above the ``floor`` in the sense of :class:`CovarianceFloor`).
    """
    speech_floor, head_floor = _floors(u, floor)
    return JDBNParams(
        initial_probs=jax.nn.softmax(u.initial_logits, axis=-1),
        transition_matrix=jax.nn.softmax(u.transition_logits, axis=-1),
        speech_means=u.speech_means,
        speech_covs=_from_raw(u.speech_scale_raw, speech_floor),
        head_means=u.head_means,
        head_covs=_from_raw(u.head_scale_raw, head_floor),
    )


@jax.custom_vjp
def _loglik(initial_probs, transition_matrix, weights, features, starts, mask):
    r"""$\log p$ of emissions linear in features, $\log b_t = W^\top \phi_t$ (one fused scan)."""
    expected = hmm_expected_stats(initial_probs, transition_matrix, weights, features, starts, mask)
    return expected.marginal_loglik


def _loglik_fwd(initial_probs, transition_matrix, weights, features, starts, mask):
    expected = hmm_expected_stats(initial_probs, transition_matrix, weights, features, starts, mask)
    residuals = (
        initial_probs,
        transition_matrix,
        expected.weighted_features,
        expected.trans_counts,
    )
    return expected.marginal_loglik, residuals


def _loglik_bwd(residuals, g):
    r"""Fisher's identity: the gradient of $\log p$ is the posterior expectation of the
    complete-data gradient, i.e. the E-step statistics (Cappé, Moulines & Rydén 2005, 10.1).

    $\partial / \partial W_{fk} = \sum_t \gamma_{tk} \phi_{tf}$,
    $\partial / \partial A_{ij} = \sum_t \xi_t(i, j) / A_{ij}$,
    $\partial / \partial \pi_k = \sum_{\text{starts}} \gamma_{tk} / \pi_k$.
    """
    initial_probs, transition_matrix, stats, trans_counts = residuals
    tiny = jnp.finfo(stats.dtype).tiny
    d_initial = g * stats[:, START_COLUMN] / jnp.maximum(initial_probs, tiny)
    d_transition = g * trans_counts / jnp.maximum(transition_matrix, tiny)
    return d_initial, d_transition, g * stats.T, None, None, None


_loglik.defvjp(_loglik_fwd, _loglik_bwd)


class ObjectiveFeatures(NamedTuple):
    """The per-frame features the objectives read, computed once per batch.

    Inside a jitted step, features computed from the batch on every call make the fused
    scan about twice as slow as reading precomputed ones, so :func:`fit_gradient` computes
    these once and passes them to every step.

    Attributes:
        joint: :func:`hmjax.jdbn.emissions.featurize` of the batch (speech and head).
        speech: the same without the head (the speech-only likelihood).
    """

    joint: Features
    speech: Features


@jax.jit
def objective_features(batch: Batch) -> ObjectiveFeatures:
    """:class:`ObjectiveFeatures` of a batch (speech-only twice if it has no head)."""
    speech = featurize(batch._replace(head=None))
    return ObjectiveFeatures(speech if batch.head is None else featurize(batch), speech)


def _fused_loglik(params: JDBNParams, batch: Batch, features: Features) -> Scalar:
    return _loglik(
        params.initial_probs,
        params.transition_matrix,
        feature_coefficients(params, features),
        features.matrix,
        batch.starts,
        batch.mask,
    )


def marginal_loglik(
    params: JDBNParams, batch: Batch, features: ObjectiveFeatures | None = None
) -> Scalar:
    r"""$\log p(s, h)$ summed over the sequences of ``batch`` (speech only if it has no head).

    The value is the scaled forward pass; the gradient (reverse mode) comes from one fused
    forward-backward pass by Fisher's identity (the E-step statistics of
    :func:`hmjax.jdbn.inference.hmm_expected_stats`), as fast as an EM iteration and with
    $O(TK)$ memory, instead of differentiating through the scan. Masked (padded) frames
    contribute nothing to the value or its gradient. Forward-mode derivatives are not
    defined (``jax.grad`` and ``jax.vjp`` work, ``jax.jvp`` does not).

    Args:
        params: the model.
        batch: packed sequences.
        features: :func:`objective_features` of ``batch``, computed here if not given
            (pass them when evaluating repeatedly on the same batch).
    """
    if features is None:
        features = objective_features(batch)
    return _fused_loglik(params, batch, features.joint)


def conditional_loglik(
    params: JDBNParams, batch: Batch, features: ObjectiveFeatures | None = None
) -> Scalar:
    r"""$\log p(h \mid s) = \log p(s, h) - \log p(s)$ summed over the sequences of ``batch``.

    $\log p(s)$ is the speech-only likelihood with the head pose marginalised, the same
    quantity synthesis conditions on (:mod:`hmjax.jdbn.synthesis`: the head term left out of
    the emissions). Needs head motion; arguments and gradients as in
    :func:`marginal_loglik`.
    """
    if batch.head is None:
        raise ValueError("the conditional log-likelihood needs head motion: the batch has none")
    if features is None:
        features = objective_features(batch)
    return _fused_loglik(params, batch, features.joint) - _fused_loglik(
        params, batch, features.speech
    )


Objective = Callable[[JDBNParams, Batch, ObjectiveFeatures], Scalar]


class GradientStepInfo(NamedTuple):
    """What one :func:`gradient_step` measured (before its update).

    Attributes:
        objective: the objective per real frame under the parameters entering the step.
        grad_norm: global norm of the gradient of the per-frame loss.
    """

    objective: Scalar
    grad_norm: Scalar


@partial(jax.jit, static_argnames=("optimizer", "objective"))
def gradient_step(
    u: UnconstrainedParams,
    opt_state: optax.OptState,
    batch: Batch,
    features: ObjectiveFeatures,
    floor: CovarianceFloor | None = None,
    *,
    optimizer: optax.GradientTransformation,
    objective: Objective = marginal_loglik,
) -> tuple[UnconstrainedParams, optax.OptState, GradientStepInfo]:
    r"""One optax step ascending the objective of ``from_unconstrained(u, floor)`` per frame.

    The loss is $-\text{objective} / n$ with $n$ the number of real frames, so learning
    rates do not depend on the amount of data. ``features`` are
    :func:`objective_features` of ``batch``; ``floor`` the parameterisation's covariance
    floor (:func:`from_unconstrained`). Compiles once per batch shape, optimiser and
    objective (pass the same optimiser object to reuse the compilation).
    """
    num_frames = jnp.maximum(jnp.sum(batch.mask), 1).astype(batch.speech.dtype)

    def loss(u):
        return -objective(from_unconstrained(u, floor), batch, features) / num_frames

    value, grads = jax.value_and_grad(loss)(u)
    updates, opt_state = optimizer.update(grads, opt_state, u)
    u = optax.apply_updates(u, updates)
    return u, opt_state, GradientStepInfo(-value, optax.tree.norm(grads))


class GradientFitInfo(NamedTuple):
    r"""What :func:`fit_gradient` measured.

    Attributes:
        objectives: ``(num_steps,)`` objective per frame under the parameters *entering*
            each step (entry 0: the initial parameters), like
            :attr:`hmjax.jdbn.em.FitInfo.log_likelihoods` but per frame.
        wall_times: ``(num_steps,)`` seconds from the start of the first step to the start
            of each step (entry 0 is 0), compilation excluded: plot ``objectives`` against
            it for a learning curve.
        grad_norms: ``(num_steps,)`` global gradient norm at each step.
        final_objective: objective per frame of the returned parameters.
        total_time: seconds of all steps (compilation excluded).
        compile_time: seconds spent compiling the step.
        num_frames: real frames in the batch.
    """

    objectives: np.ndarray
    wall_times: np.ndarray
    grad_norms: np.ndarray
    final_objective: float
    total_time: float
    compile_time: float
    num_frames: int


@partial(jax.jit, static_argnames="objective")
def _per_frame(params: JDBNParams, batch: Batch, features, objective: Objective):
    num_frames = jnp.maximum(jnp.sum(batch.mask), 1).astype(batch.speech.dtype)
    return objective(params, batch, features) / num_frames


def fit_gradient(
    params: JDBNParams,
    batch: Batch,
    optimizer: optax.GradientTransformation,
    num_steps: int,
    objective: Objective = marginal_loglik,
    *,
    covariance_reg: float | None = 1e-3,
    progress: bool = False,
) -> tuple[JDBNParams, GradientFitInfo]:
    r"""Maximise ``objective`` by ``num_steps`` optax steps from ``params``.

    Args:
        params: the starting model (e.g. :func:`hmjax.init_lbg` or an EM fit).
        batch: packed training sequences (:func:`hmjax.pack`), with head motion for the
            joint and conditional objectives.
        optimizer: any optax transformation, e.g.
            ``optax.adam(optax.warmup_cosine_decay_schedule(0.0, 0.05, 20, 500))``.
        num_steps: optimiser steps.
        objective: ``(JDBNParams, Batch, ObjectiveFeatures) -> scalar`` to maximise
            (summed over frames): :func:`marginal_loglik` (default),
            :func:`conditional_loglik` or your own, e.g. one of them plus a log-prior.
        covariance_reg: keep every covariance above EM's floor for this value
            (:func:`batch_covariance_floor`, :class:`CovarianceFloor`), as
            :func:`hmjax.fit` does with the same argument; ``None`` or 0: no floor (the
            likelihood is then unbounded and ascent may collapse a covariance).
        progress: show a progress bar.

    Returns:
        The parameters after ``num_steps`` steps and a :class:`GradientFitInfo`.

    Raises:
        FloatingPointError: the objective became non-finite (try a smaller learning rate).
    """
    if num_steps < 1:
        raise ValueError(f"num_steps must be >= 1, got {num_steps}")
    dtype = batch.speech.dtype
    params = JDBNParams(*(jnp.asarray(p, dtype) for p in params))
    floor = None
    if covariance_reg:
        floor = batch_covariance_floor(batch, jnp.asarray(covariance_reg, dtype))
    u = to_unconstrained(params, floor)
    opt_state = optimizer.init(u)
    features = objective_features(batch)
    tick = time.perf_counter()
    step = gradient_step.lower(
        u, opt_state, batch, features, floor, optimizer=optimizer, objective=objective
    ).compile()
    compile_time = time.perf_counter() - tick
    objectives, grad_norms, wall_times = [], [], []
    for _ in tqdm(range(num_steps), desc="gradient", disable=not progress, leave=False):
        wall_times.append(time.perf_counter())
        u, opt_state, info = step(u, opt_state, batch, features, floor)
        jax.block_until_ready(info)
        objectives.append(info.objective)
        grad_norms.append(info.grad_norm)
    total_time = time.perf_counter() - wall_times[0]
    wall_times = np.asarray(wall_times) - wall_times[0]
    objectives = np.asarray(jax.device_get(objectives), np.float64)
    bad = np.flatnonzero(~np.isfinite(objectives))
    if bad.size:
        raise FloatingPointError(
            f"gradient training produced a non-finite objective at step {bad[0]}; "
            "lower the learning rate or use float64"
        )
    params = from_unconstrained(u, floor)
    final = float(_per_frame(params, batch, features, objective))
    return params, GradientFitInfo(
        objectives=objectives,
        wall_times=wall_times,
        grad_norms=np.asarray(jax.device_get(grad_norms), np.float64),
        final_objective=final,
        total_time=total_time,
        compile_time=compile_time,
        num_frames=int(np.asarray(batch.mask).sum()),
    )
