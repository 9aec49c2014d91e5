r"""MAP adaptation of the speech Gaussians to the parallel corpus (Sec. 4.3, eqs. 1-2).

The model trained on natural speech is the prior; the adaptation data are the synthetic
(TTS, time-aligned) sentences of the parallel corpus with the *original* head motion. Each
iteration runs the jDBN E-step with the current model on (synthetic speech, original head)
(:func:`hmjax.jdbn.em.e_step`, the same :class:`~hmjax.jdbn.em.SuffStats` as EM) and, for every
state $i$ with expected count $n_i = \sum_t \gamma_{ti}$ and expected mean
$\bar x_i = \sum_t \gamma_{ti} x_t / n_i$ of the new speech frames, sets

$$\mu_i = \frac{n_p \mu_{p,i} + n_i \bar x_i}{n_p + n_i}
  \qquad \text{(Eq. 1)}$$

$$\Sigma_i = \frac{n_p\,[\Sigma_{p,i} + (\mu_{p,i} - \mu_i)(\mu_{p,i} - \mu_i)^\top]
  + n_i (\bar x_i - \mu_i)(\bar x_i - \mu_i)^\top}{n_p + n_i}
  \qquad \text{(Eq. 2, ``covariance_form="paper"``)}$$

Only the speech Gaussians change (and the head means with ``adapt_head``, below); head
covariances, initial and transition probabilities are the prior model's. The prior
($\mu_p, \Sigma_p$, and $\mu^h_p$) stays the *initial* model over all iterations (Gauvain &
Lee 1994); only the E-step posteriors move.

Prior weight. Write $w_i = n_p / (n_p + n_i)$. The paper fixes $w_i = 0.5$ for every state
(``prior_weight=0.5``, the default). The relevance-factor form of GMM-UBM adaptation
(Reynolds et al. 2000) instead fixes $n_p = \tau$ (``relevance=tau``), so states that see
many adaptation frames move further. ``prior_weight=1`` (or $\tau \to \infty$) returns the
prior; ``prior_weight=0`` gives the maximum-likelihood estimate on the new data (for the
means in both forms, and for the covariances in the Normal-Wishart form).

Covariance forms.

- ``"paper"`` (Eq. 2 as printed): the data term is only the outer product of the shift
  $\bar x_i - \mu_i$; the *within-state scatter* of the new frames,
  $S_i = \sum_t \gamma_{ti} (x_t - \bar x_i)(x_t - \bar x_i)^\top$, is absent. With
  $w = 0.5$ this gives $\Sigma_i = \tfrac12 \Sigma_{p,i} + \tfrac14 \delta\delta^\top$,
  $\delta = \bar x_i - \mu_{p,i}$: every iteration roughly halves the covariances. With
  $w = 0$ it collapses to the floor, so it has no ML limit.
- ``"normal_wishart"``: the mode of the Normal-Wishart posterior in the usual
  (Reynolds/Gauvain-Lee) parameterisation, which adds $S_i$:
  $\Sigma_i = w_i[\Sigma_{p,i} + (\mu_{p,i} - \mu_i)(\cdot)^\top]
  + (1 - w_i)[S_i / n_i + (\bar x_i - \mu_i)(\cdot)^\top]$. With $w = 0$ it is the ML
  covariance of the new data; with $w = 1$ the prior.

The covariance floor of :func:`hmjax.jdbn.em.covariance_floor` (``covariance_reg`` times the
batch variance) is added to the data term, i.e. weighted by $1 - w_i$, so ``prior_weight=1``
reproduces the prior exactly and ``prior_weight=0`` the EM M-step exactly. A state with no
adaptation frames (count below ``min_state_count``) keeps its current speech Gaussian.

Two variants that Sec. 4.3 leaves open (both off by default, i.e. the paper's method).

- E-step (``estep``). ``"joint"``: the posteriors $\gamma_{ti} = p(z_t = i \mid s, h)$ of
  the jDBN E-step on (synthetic speech, original head). ``"speech"``: the posteriors
  $\gamma_{ti} = p(z_t = i \mid s)$ of the synthetic speech alone, the head emission term
  left out of the forward-backward (as at synthesis time, when there is no head), so the
  states are aligned to the new speech by the speech model only. The statistics
  $n_i, \bar x_i, \bar h_i$ are accumulated with those posteriors either way
  (:func:`hmjax.jdbn.em.e_step` with ``head_in_posterior=False``), and the step's
  ``marginal_loglik`` is then $\log p(s)$.
- Head means (``adapt_head``). With ``adapt_head=True`` the head means also follow Eq. 1
  with the same per-state weights and the prior model's head means $\mu^h_{p,i}$:

  $$\mu^h_i = w_i\, \mu^h_{p,i} + (1 - w_i)\, \bar h_i, \qquad
    \bar h_i = \sum_t \gamma_{ti} h_t / n_i,$$

  from the head moments of the E-step statistics; the head covariances stay the prior's.
  ``prior_weight=0`` gives the posterior-weighted head means, ``prior_weight=1`` the prior.

``adapt_step(params, batch, features, prior, options) -> (params, StepInfo)`` is
:func:`hmjax.jdbn.em.em_step` with a MAP update (:class:`MAPUpdate`, from :func:`map_means` or
:func:`map_means_covs`) and compiles once per batch shape; :func:`adapt` runs iterations and
returns the per-iteration parameters like :func:`hmjax.fit`. C3-1 of the paper is
``update_covs=False`` with 4 iterations, C3-2 ``update_covs=True`` with 2.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.sharding import Mesh
from jax.typing import ArrayLike

from hmjax.jdbn.batching import Batch, check_dims, check_sequences, pack
from hmjax.jdbn.em import (
    FitInfo,
    StepInfo,
    SuffStats,
    iterate,
    stats_covariance_floor,
    step,
)
from hmjax.jdbn.emissions import Features
from hmjax.jdbn.params import JDBNParams, check_params

__all__ = [
    "COVARIANCE_FORMS",
    "ESTEPS",
    "GaussianPrior",
    "MAPOptions",
    "MAPResult",
    "MAPUpdate",
    "adapt",
    "adapt_batch",
    "adapt_step",
    "map_means",
    "map_means_covs",
    "map_update",
    "prior_weights",
]

COVARIANCE_FORMS = ("paper", "normal_wishart")
ESTEPS = ("joint", "speech")


class GaussianPrior(NamedTuple):
    """The prior Gaussians (the natural-speech model's).

    Attributes:
        means: prior speech means, ``(K, Ds)``.
        covs: prior speech covariances, ``(K, Ds, Ds)``.
        head_means: prior head means, ``(K, Dh)``, needed by ``adapt_head=True`` only;
            ``None``: not given.
    """

    means: jax.Array
    covs: jax.Array
    head_means: jax.Array | None = None

    @classmethod
    def from_params(cls, params: JDBNParams) -> GaussianPrior:
        return cls(
            jnp.asarray(params.speech_means),
            jnp.asarray(params.speech_covs),
            jnp.asarray(params.head_means),
        )


class MAPOptions(NamedTuple):
    r"""Static options of a MAP step (hashable; a ``jit`` static argument).

    Attributes:
        prior_weight: $n_p / (n_p + n)$, the same for every state (paper: 0.5). Ignored
            when ``relevance`` is set.
        relevance: $\tau$ of the relevance-factor form, $n_p = \tau$ (state-dependent
            weight $\tau / (\tau + n_i)$); ``None``: the fixed weight.
        update_covs: adapt covariances too (C3-2) or only means (C3-1).
        covariance_form: ``"paper"`` (Eq. 2) or ``"normal_wishart"``.
        covariance_reg: floor scale, as in :func:`hmjax.jdbn.em.m_step`.
        min_state_count: states with fewer expected frames keep their current Gaussian.
        estep: where the state posteriors come from: ``"joint"`` (the jDBN E-step on
            speech and head, the paper's) or ``"speech"`` ($p(z_t \mid s)$ of the speech
            alone; the head moments are still accumulated with them).
        adapt_head: also MAP-adapt the head means, $\mu^h_i = w_i \mu^h_{p,i}
            + (1 - w_i) \bar h_i$ (Eq. 1 with the same $w_i$; the prior's head means from
            :attr:`GaussianPrior.head_means`); head covariances are kept. ``False``: head
            Gaussians unchanged (the paper's).
    """

    prior_weight: float = 0.5
    relevance: float | None = None
    update_covs: bool = False
    covariance_form: str = "paper"
    covariance_reg: float = 1e-3
    min_state_count: float = 1e-3
    estep: str = "joint"
    adapt_head: bool = False

    def check(self) -> MAPOptions:
        if self.covariance_form not in COVARIANCE_FORMS:
            raise ValueError(
                f"unknown covariance_form {self.covariance_form!r}; choose one of "
                f"{COVARIANCE_FORMS}"
            )
        if self.estep not in ESTEPS:
            raise ValueError(f"unknown estep {self.estep!r}; choose one of {ESTEPS}")
        if self.adapt_head not in (True, False):
            raise ValueError(f"adapt_head must be True or False, got {self.adapt_head!r}")
        if self.relevance is None and not 0.0 <= self.prior_weight <= 1.0:
            raise ValueError(f"prior_weight must lie in [0, 1], got {self.prior_weight}")
        if self.relevance is not None and self.relevance < 0:
            raise ValueError(f"relevance must be >= 0, got {self.relevance}")
        return self


DEFAULT_OPTIONS = MAPOptions()


class MAPResult(NamedTuple):
    """What :func:`map_update` returns.

    Attributes:
        params: the adapted parameters.
        prior_weights: the per-state prior weights $w_i$ used, ``(K,)``.
    """

    params: JDBNParams
    prior_weights: jax.Array


def prior_weights(state_counts, options: MAPOptions):
    r"""$w_i = n_p / (n_p + n_i)$ per state: fixed, or $\tau / (\tau + n_i)$."""
    counts = jnp.asarray(state_counts)
    if options.relevance is None:
        return jnp.full_like(counts, options.prior_weight)
    tau = jnp.asarray(options.relevance, counts.dtype)
    return tau / jnp.maximum(tau + counts, jnp.finfo(counts.dtype).tiny)


def map_update(
    params: JDBNParams, stats: SuffStats, prior: GaussianPrior, options: MAPOptions
) -> MAPResult:
    """The closed-form MAP update (Eqs. 1-2) from E-step statistics.

    Updates the speech Gaussians (the means only unless ``options.update_covs``) and, with
    ``options.adapt_head``, the head means (Eq. 1 with the same weights).

    Args:
        params: the current model (its head covariances and chain are kept; its head means
            too unless ``options.adapt_head``).
        stats: :func:`hmjax.jdbn.em.e_step` statistics of the adaptation data under ``params``.
        prior: the prior Gaussians (:meth:`GaussianPrior.from_params`).
        options: :class:`MAPOptions`.

    Returns:
        The adapted parameters and the per-state prior weights used (:class:`MAPResult`).

    Raises:
        ValueError: ``adapt_head`` without head statistics or without ``prior.head_means``.
    """
    counts = stats.state_counts
    ok = counts > options.min_state_count
    safe = jnp.where(ok, counts, 1.0)
    w = prior_weights(counts, options)
    center = stats.speech.center
    mean_c = stats.speech.sum / safe[:, None]  # x̄_i - c
    xbar = center[None, :] + mean_c
    # Eq. 1: mu = (n_p mu_p + n x̄) / (n_p + n) = w mu_p + (1 - w) x̄
    means = w[:, None] * prior.means + (1.0 - w[:, None]) * xbar
    means = jnp.where(ok[:, None], means, params.speech_means)
    covs = params.speech_covs
    if options.update_covs is not False:  # True, or a traced flag (see MAPUpdate)
        floor = jnp.diag(stats_covariance_floor(stats.speech, counts, options.covariance_reg))
        d_prior = prior.means - means
        d_data = xbar - means
        outer = lambda d: d[:, :, None] * d[:, None, :]
        data = outer(d_data) + floor[None]
        if options.covariance_form == "normal_wishart":
            scatter = stats.speech.sumsq / safe[:, None, None] - outer(mean_c)  # S_i / n_i
            data = data + scatter
        # Eq. 2: [n_p (Sigma_p + d_p d_p^T) + n (data term)] / (n_p + n)
        new = w[:, None, None] * (prior.covs + outer(d_prior)) + (1.0 - w[:, None, None]) * data
        new = 0.5 * (new + jnp.swapaxes(new, -1, -2))
        update = jnp.logical_and(options.update_covs, ok)
        covs = jnp.where(update[:, None, None], new, params.speech_covs)
    head_means = params.head_means
    if options.adapt_head:
        if stats.head is None:
            raise ValueError("adapt_head needs head statistics: the E-step had no head")
        if prior.head_means is None:
            raise ValueError(
                "adapt_head needs the prior head means: GaussianPrior.head_means is None "
                "(GaussianPrior.from_params fills it)"
            )
        hbar = stats.head.center[None, :] + stats.head.sum / safe[:, None]
        # Eq. 1 on the head means, with the speech states' weights w_i.
        head = w[:, None] * prior.head_means + (1.0 - w[:, None]) * hbar
        head_means = jnp.where(ok[:, None], head, params.head_means)
    new_params = params._replace(speech_means=means, speech_covs=covs, head_means=head_means)
    return MAPResult(new_params, w)


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["prior", "update_covs"],
    meta_fields=["options"],
)
@dataclass(frozen=True)
class MAPUpdate:
    """The MAP update (:func:`map_update`) as ``update(params, stats) -> params``.

    A pytree: the prior and the ``update_covs`` flag are traced, so C3-1 (means only) and
    C3-2 (means and covariances) share one compilation of :func:`hmjax.jdbn.em.step`; the
    other options are static. Make one with :func:`map_means` or :func:`map_means_covs`.
    :func:`hmjax.jdbn.em.step` reads :attr:`head_in_posterior` for its E-step.
    """

    prior: GaussianPrior
    update_covs: ArrayLike
    options: MAPOptions = DEFAULT_OPTIONS

    @property
    def head_in_posterior(self) -> bool:
        """Whether the E-step posteriors see the head (``options.estep == "joint"``)."""
        return self.options.estep == "joint"

    def __call__(self, params: JDBNParams, stats: SuffStats) -> JDBNParams:
        options = self.options._replace(update_covs=self.update_covs)
        return map_update(params, stats, self.prior, options).params


def _map(prior: GaussianPrior, options: MAPOptions, update_covs: bool) -> MAPUpdate:
    static = options.check()._replace(update_covs=True)  # the covariance branch is traced
    return MAPUpdate(prior, jnp.asarray(update_covs), static)


def map_means(prior: GaussianPrior, options: MAPOptions = DEFAULT_OPTIONS) -> MAPUpdate:
    """The MAP update of the speech means only (Eq. 1; the paper's C3-1)."""
    return _map(prior, options, False)


def map_means_covs(prior: GaussianPrior, options: MAPOptions = DEFAULT_OPTIONS) -> MAPUpdate:
    """The MAP update of the speech means and covariances (Eqs. 1-2; the paper's C3-2)."""
    return _map(prior, options, True)


def _update(prior: GaussianPrior, options: MAPOptions) -> MAPUpdate:
    """The update ``options.update_covs`` asks for."""
    return (map_means_covs if options.update_covs else map_means)(prior, options)


def adapt_step(
    params: JDBNParams,
    batch: Batch,
    features: Features | None,
    prior: GaussianPrior,
    options: MAPOptions = DEFAULT_OPTIONS,
    *,
    mesh: Mesh | None = None,
) -> tuple[JDBNParams, StepInfo]:
    r"""One jitted MAP iteration: new parameters and a :class:`~hmjax.jdbn.em.StepInfo` ($\log p$
    of the batch under the old ones).

    The EM step (:func:`hmjax.jdbn.em.step`) with a :class:`MAPUpdate`: compiles once per
    batch shape and option set (``update_covs`` is traced: C3-1 and C3-2 share one
    compilation); with a ``mesh``, splits the lanes over its devices. With
    ``options.estep="speech"`` the E-step posteriors come from the speech alone and the
    returned ``marginal_loglik`` is $\log p(s)$.
    """
    if batch.head is None:
        raise ValueError("MAP adaptation needs the original head motion: the batch has none")
    return step(params, batch, features, _update(prior, options), mesh=mesh)


def adapt_batch(
    params: JDBNParams,
    batch: Batch,
    num_iters: int,
    options: MAPOptions = DEFAULT_OPTIONS,
    *,
    prior: GaussianPrior | None = None,
    return_history: bool = False,
    progress: bool = False,
    features: Features | None = None,
    mesh: Mesh | None = None,
) -> tuple[JDBNParams, FitInfo]:
    """``num_iters`` MAP iterations on a packed batch; the prior defaults to ``params``.

    ``features``: ``featurize(batch)``, when the caller keeps it for several runs.
    ``mesh``: split the lanes over its devices (pack the batch with the same mesh).
    """
    if batch.head is None:
        raise ValueError("MAP adaptation needs the original head motion: the batch has none")
    prior = GaussianPrior.from_params(params) if prior is None else prior
    return iterate(
        params,
        batch,
        num_iters,
        _update(prior, options),
        name="MAP adaptation",
        mesh=mesh,
        features=features,
        return_history=return_history,
        progress=progress,
    )


def adapt(
    params: JDBNParams,
    speech: Sequence,
    head: Sequence,
    num_iters: int,
    options: MAPOptions | None = None,
    *,
    mesh: Mesh | None = None,
    **kwargs,
) -> tuple[JDBNParams, FitInfo]:
    """MAP-adapt a natural-speech jDBN to (synthetic speech, original head) sequences.

    Args:
        params: the prior model (trained on natural speech), also the starting point.
        speech: per-utterance ``(T_i, Ds)`` synthetic speech features (normalised).
        head: the original ``(T_i, Dh)`` head motion of each utterance.
        num_iters: MAP iterations (paper: 4 for means only, 2 for means and covariances).
        options: :class:`MAPOptions` (default: prior weight 0.5, means only, Eq. 2).
        mesh: split the lanes over its devices (:func:`hmjax._util.devices.lanes_mesh`).
        **kwargs: ``return_history``, ``progress`` (see :func:`adapt_batch`).

    Returns:
        The adapted parameters and a :class:`~hmjax.jdbn.em.FitInfo` (``params_history[i]``:
        after ``i + 1`` iterations).
    """
    speech, head = check_sequences(speech, head)
    check_params(params, where="prior model")
    check_dims(params, speech, head)
    batch, _ = pack(speech, head, validate=False, mesh=mesh)
    return adapt_batch(params, batch, num_iters, options or MAPOptions(), mesh=mesh, **kwargs)
