r"""HMM inference, time-major: arrays in, NamedTuple out; ``lax.scan`` over time.

Every function takes log-likelihoods of shape ``(T, K)`` for one sequence, or
``(T, B, K)`` for ``B`` *lanes* scanned together (any number of batch axes may sit between
time and state). A lane (see :mod:`hmjax.jdbn.batching`) holds one or more sequences back to
back: ``starts`` marks the first frame of each (the chain restarts from
``initial_probs``) and ``mask`` marks real frames; masked frames are padding at the end
of a lane (every frame after a masked one must be masked too) and contribute nothing.
With the defaults (one sequence, no padding) these are the textbook algorithms.
Time-major lanes make each scan step one small matrix product over all lanes, about
twice as fast on CPU as a ``vmap`` of single-sequence scans; ``vmap`` works as well.

The forward pass is scaled (Rabiner 1989, Sec. V.A): $\hat\alpha_t \propto
(\hat\alpha_{t-1} A) \circ b_t$ with normaliser $c_t$, so $\log p(x_{1:T}) = \sum_t \log c_t$;
the backward pass reuses the same $c_t$, so $\gamma_t = \hat\alpha_t \circ \hat\beta_t$. The
expected transition counts $\sum_t \xi_t$ are accumulated inside the backward scan (summed
over lanes by a matrix product), so memory is $O(TK)$, never $O(TK^2)$.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from hmjax._util.types import (
    LogLikelihoods,
    Mask,
    Probs,
    Scalar,
    StateProbs,
    States,
    TransitionMatrix,
)


class HMMPosterior(NamedTuple):
    r"""Smoothed posterior.

    Attributes:
        marginal_loglik: $\log p(x)$, summed over all sequences given.
        log_normalizers: per-frame $\log p(x_t \mid x_{<t})$ within its sequence; 0 if masked.
        filtered_probs: $p(z_t \mid x_{\le t})$, like the log-likelihoods.
        smoothed_probs: $p(z_t \mid x)$, like the log-likelihoods; zero on masked frames.
        initial_counts: smoothed probabilities summed over the sequence starts, ``(K,)``.
        trans_counts: expected transition counts $\sum_t \xi_t$, ``(K, K)``.
    """

    marginal_loglik: Scalar
    log_normalizers: jax.Array
    filtered_probs: StateProbs
    smoothed_probs: StateProbs
    initial_counts: Probs
    trans_counts: TransitionMatrix


class HMMPosteriorFiltered(NamedTuple):
    r"""Filtered posterior (:func:`hmm_filter`).

    Attributes:
        marginal_loglik: $\log p(x)$, summed over all sequences given.
        filtered_probs: $p(z_t \mid x_{\le t})$, like the log-likelihoods.
    """

    marginal_loglik: Scalar
    filtered_probs: StateProbs


class ScaledForwardBackward(NamedTuple):
    r"""The scaled recursions of :func:`forward_backward` (Rabiner 1989, Sec. V.A).

    Attributes:
        filtered_probs: $\hat\alpha_t = p(z_t \mid x_{\le t})$, like the emissions.
        scaled_betas: $\hat\beta_t$, so that $\gamma_t = \hat\alpha_t \circ \hat\beta_t$
            on real frames.
        normalizers: $c_t$, the normaliser of each frame's scaled emissions.
        weighted_transitions: $\sum_t \hat\alpha_t w_t^\top / s_t$, ``(K, K)``; times $A$
            elementwise, the expected transition counts.
    """

    filtered_probs: StateProbs
    scaled_betas: StateProbs
    normalizers: jax.Array
    weighted_transitions: TransitionMatrix


class ExpectedStats(NamedTuple):
    r"""What the E-step needs, from the fused pass :func:`hmm_expected_stats`.

    Attributes:
        weighted_features: $\sum_t \gamma_t \phi_t^\top$, ``(K, F)``.
        trans_counts: expected transition counts $\sum_t \xi_t$, ``(K, K)``.
        marginal_loglik: $\log p(x)$, summed over all lanes.
    """

    weighted_features: jax.Array
    trans_counts: TransitionMatrix
    marginal_loglik: Scalar


def _defaults(log_likelihoods, starts, mask):
    frame_shape = log_likelihoods.shape[:-1]
    if starts is None:
        starts = jnp.zeros(frame_shape, bool)
    if mask is None:
        mask = jnp.ones(frame_shape, bool)
    # The first frame of a lane always starts a sequence.
    return starts.at[0].set(True), mask


def _shift_back(x, fill):
    """``x[t + 1]`` at position ``t``; ``fill`` after the last frame."""
    return jnp.concatenate([x[1:], jnp.full_like(x[:1], fill)])


def _last_frames(starts, mask):
    """True where frame t is the last real frame of its sequence (no transition t -> t+1)."""
    return _shift_back(starts, True) | ~_shift_back(mask, False)


def scaled_emissions(log_likelihoods, mask=None):
    r"""$b_t(k) / \max_k b_t(k)$ and the log of the divisor; 1 and 0 on masked frames."""
    if mask is not None:
        log_likelihoods = jnp.where(mask[..., None], log_likelihoods, 0.0)
    shift = jnp.max(log_likelihoods, axis=-1, keepdims=True)
    shift = jnp.where(jnp.isfinite(shift), shift, 0.0)
    return jnp.exp(log_likelihoods - shift), shift[..., 0]


def _forward(initial_probs, transition_matrix, b, starts):
    r"""Scaled forward pass over all frames; returns filtered probs and normalisers ``c``.

    The prediction gets a floor of the smallest normal number, so a frame that is
    numerically impossible under it (possible only with exact zeros in $A$) cannot make
    every $\hat\alpha_t$ vanish; the change to any likelihood is below float resolution.
    As $\hat\alpha_{t-1}$ sums to one, $\hat\alpha_{t-1} A + \text{tiny}$ is the
    prediction of the chain $(\pi + \text{tiny}, A + \text{tiny})$: filter and likelihood
    are exact for that chain. The backward passes use the same chain, so
    $\hat\alpha_t \hat\beta_t$ sums to one on every frame even where the data need a
    transition that $A$ forbids (synthetic speech under a model of natural speech: a
    backward pass with $A$ itself would divide by a prediction of order tiny and overflow to
    NaN); expected transition counts are then multiplied by $A$, so a forbidden transition's
    count stays zero.
    """
    tiny = jnp.finfo(b.dtype).tiny

    def step(alpha_prev, inputs):
        b_t, start_t = inputs
        restart = jnp.broadcast_to(initial_probs, alpha_prev.shape)
        pred = jnp.where(start_t[..., None], restart, alpha_prev @ transition_matrix)
        u = (pred + tiny) * b_t
        c = u.sum(-1)
        alpha = u / c[..., None]
        return alpha, (alpha, c)

    init = jnp.broadcast_to(initial_probs, b.shape[1:])
    _, (alphas, norms) = lax.scan(step, init, (b, starts))
    return alphas, norms


@jax.jit
def hmm_filter(
    initial_probs: Probs,
    transition_matrix: TransitionMatrix,
    log_likelihoods: LogLikelihoods,
    starts: Mask | None = None,
    mask: Mask | None = None,
) -> HMMPosteriorFiltered:
    r"""Forward filtering: $\log p(x)$ and $p(z_t \mid x_{\le t})$."""
    starts, mask = _defaults(log_likelihoods, starts, mask)
    b, shift = scaled_emissions(log_likelihoods, mask)
    alphas, norms = _forward(initial_probs, transition_matrix, b, starts)
    marginal_loglik = jnp.sum(jnp.where(mask, jnp.log(norms) + shift, 0.0))
    return HMMPosteriorFiltered(marginal_loglik=marginal_loglik, filtered_probs=alphas)


def _unit_peak(w, axis=-1):
    r"""$w_t = b_{t+1} \hat\beta_{t+1} / c_{t+1}$ divided by its largest entry: $b/c$ reaches
    $1/\text{tiny}$ on a frame only the prediction floor allows, and $A w$ would overflow.
    (Any positive factor of $w_t$ cancels in :func:`_rescaled_beta`.)"""
    peak = w.max(axis, keepdims=True)
    return w / jnp.where(peak > 0, peak, 1.0)


def _rescaled_beta(beta_raw, alpha, axis=-1):
    r"""The backward step's $\hat\beta_t$ rescaled to a peak of one, the frame's normaliser
    $s_t$ of the transition terms, and the posterior $\gamma_t$.

    In exact arithmetic the scaled $\hat\beta_t$ already satisfies
    $\hat\alpha_t \cdot \hat\beta_t = 1$. In float32, a state whose filtered
    probability underflows to zero can still gain backward mass frame after frame (when the
    data after $t$ need it), and its $\hat\beta$ overflows to inf; 0 x inf is then NaN in
    every posterior of the utterance. Keeping $\max_k \hat\beta_t(k) = 1$ bounds every
    $\hat\beta$, and dividing by $s_t = \hat\alpha_t \cdot \hat\beta_t^{\text{raw}}$
    restores the exact normalisation: nothing changes where nothing overflows. Where
    forward and backward share no representable mass, the frame adds no transition count
    ($s_t = \infty$) and its posterior is the filtered one.
    """
    peak = beta_raw.max(axis)
    peak = jnp.where(peak > 0, peak, 1.0)
    beta = beta_raw / jnp.expand_dims(peak, axis)
    overlap = (alpha * beta).sum(axis)
    scale = peak * overlap
    shared = jnp.expand_dims(overlap > 0, axis)
    gamma = jnp.where(
        shared, alpha * beta / jnp.expand_dims(jnp.where(overlap > 0, overlap, 1.0), axis), alpha
    )
    return beta, jnp.where(scale >= _MIN_SCALE, scale, jnp.inf), gamma


#: Frames whose transition normaliser $s_t$ is below this add no transition count: there
#: $\hat\alpha_t w_t^\top / s_t$ is large only on transitions $A$ forbids (true counts are at
#: most one), and up to $10^{25}$ per lane and frame their sum stays finite before it is
#: multiplied by $A$, whose zeros then make it zero.
_MIN_SCALE = 1e-25


@jax.jit
def forward_backward(
    initial_probs: Probs, transition_matrix: TransitionMatrix, b: jax.Array, starts, mask
) -> ScaledForwardBackward:
    r"""Scaled forward-backward on scaled emissions ``b`` (see :func:`hmm_smoother`)."""
    dtype = b.dtype
    num_states = initial_probs.shape[0]
    alphas, norms = _forward(initial_probs, transition_matrix, b, starts)
    chain = transition_matrix + jnp.finfo(dtype).tiny  # the forward pass's chain
    last = _last_frames(starts, mask)
    # w_t = b_{t+1} beta_{t+1} / c_{t+1}, zero where t ends its sequence, so that
    # xi_t = alpha_t w_t^T * A needs no branch.
    b_over_c = _shift_back(b, 1.0) / _shift_back(norms, 1.0)[..., None]
    b_over_c = jnp.where(last[..., None], 0.0, b_over_c)
    batch_axes = "".join("abcdefgh"[: b.ndim - 2])

    def step(carry, inputs):
        beta_next, xi_sum = carry
        b_over_c_t, last_t, alpha_t = inputs
        w = _unit_peak(b_over_c_t * beta_next)
        raw = jnp.where(last_t[..., None], 1.0, w @ chain.T)
        beta, scale, gamma = _rescaled_beta(raw, alpha_t)
        xi_t = jnp.einsum(f"{batch_axes}i,{batch_axes}j->ij", alpha_t / scale[..., None], w)
        xi_sum = xi_sum + xi_t
        # gamma / alpha where alpha > 0 (elsewhere gamma is 0 too): alpha * this = gamma.
        safe = jnp.where(alpha_t > 0, alpha_t, 1.0)
        return (beta, xi_sum), jnp.where(alpha_t > 0, gamma / safe, 0.0)

    init = (jnp.ones(b.shape[1:], dtype), jnp.zeros((num_states, num_states), dtype))
    (_, xi_sum), betas = lax.scan(step, init, (b_over_c, last, alphas), reverse=True)
    return ScaledForwardBackward(
        filtered_probs=alphas, scaled_betas=betas, normalizers=norms, weighted_transitions=xi_sum
    )


@jax.jit
def hmm_expected_stats(
    initial_probs: Probs,
    transition_matrix: TransitionMatrix,
    weights: jax.Array,
    features: jax.Array,
    starts: jax.Array,
    mask: jax.Array,
) -> ExpectedStats:
    r"""Forward-backward fused with emissions and statistics, for emissions linear in features.

    For $\log b_t(k) = (W^\top \phi_t)_k$ (Gaussians, see :mod:`hmjax.jdbn.emissions`) the E-step
    needs only $\sum_t \gamma_t \phi_t^\top$, the expected transitions and $\log p$. This
    computes them in one forward and one backward scan over lanes-last arrays, recomputing
    $b_t$ from $\phi_t$ in each pass instead of storing it, so the only per-frame array
    kept is $\hat\alpha$. It is the same scaled recursion as :func:`hmm_smoother`, laid out
    so that each step is a few small matrix products over contiguous lanes.

    Args:
        initial_probs, transition_matrix: the chain.
        weights: ``(F, K)``.
        features: ``(T, F, B)``: $\phi_t$ of each lane; zero on padded frames.
        starts, mask: ``(T, B)`` as in :func:`hmm_smoother` (padding at lane ends).

    Returns:
        :class:`ExpectedStats`.
    """
    dtype = features.dtype
    num_states, num_lanes = initial_probs.shape[0], features.shape[2]
    weights_t = weights.T
    tiny = jnp.finfo(dtype).tiny

    def forward(alpha_prev, inputs):
        phi_t, start_t = inputs
        log_b = weights_t @ phi_t
        shift = log_b.max(0)
        restart = jnp.broadcast_to(initial_probs[:, None], alpha_prev.shape)
        pred = jnp.where(start_t[None, :], restart, transition_matrix.T @ alpha_prev)
        u = (pred + tiny) * jnp.exp(log_b - shift[None, :])
        c = u.sum(0)
        alpha = u / c[None, :]
        return alpha, (alpha, jnp.log(c) + shift)

    init = jnp.broadcast_to(initial_probs[:, None], (num_states, num_lanes))
    _, (alphas, log_norms) = lax.scan(forward, init, (features, starts))
    last = _last_frames(starts, mask)

    def backward(carry, inputs):
        beta_next, b_over_c_next, xi_sum, stats = carry
        phi_t, alpha_t, log_norm_t, last_t = inputs
        w = jnp.where(last_t[None, :], 0.0, _unit_peak(b_over_c_next * beta_next, axis=0))
        beta_raw = jnp.where(last_t[None, :], 1.0, (transition_matrix + tiny) @ w)
        beta, scale, gamma = _rescaled_beta(beta_raw, alpha_t, axis=0)
        xi_sum = xi_sum + (alpha_t / scale[None, :]) @ w.T
        stats = stats + gamma @ phi_t.T
        b_over_c = jnp.exp(weights_t @ phi_t - log_norm_t[None, :])  # b_t / c_t for step t - 1
        return (beta, b_over_c, xi_sum, stats), None

    init = (
        jnp.ones((num_states, num_lanes), dtype),
        jnp.zeros((num_states, num_lanes), dtype),
        jnp.zeros((num_states, num_states), dtype),
        jnp.zeros((num_states, features.shape[1]), dtype),
    )
    (_, _, xi_sum, stats), _ = lax.scan(
        backward, init, (features, alphas, log_norms, last), reverse=True
    )
    return ExpectedStats(
        weighted_features=stats,
        trans_counts=xi_sum * transition_matrix,
        marginal_loglik=jnp.sum(jnp.where(mask, log_norms, 0.0)),
    )


@jax.jit
def hmm_smoother(
    initial_probs: Probs,
    transition_matrix: TransitionMatrix,
    log_likelihoods: LogLikelihoods,
    starts: Mask | None = None,
    mask: Mask | None = None,
) -> HMMPosterior:
    """Forward-backward smoothing with expected counts."""
    starts, mask = _defaults(log_likelihoods, starts, mask)
    num_states = initial_probs.shape[0]
    b, shift = scaled_emissions(log_likelihoods, mask)
    fb = forward_backward(initial_probs, transition_matrix, b, starts, mask)
    gamma = fb.filtered_probs * fb.scaled_betas
    total = gamma.sum(-1, keepdims=True)  # one up to rounding; exactly one after this
    gamma = jnp.where(mask[..., None], gamma / jnp.where(total > 0, total, 1.0), 0.0)
    log_norms = jnp.where(mask, jnp.log(fb.normalizers) + shift, 0.0)
    starts_gamma = jnp.where(starts[..., None], gamma, 0.0)
    return HMMPosterior(
        marginal_loglik=log_norms.sum(),
        log_normalizers=log_norms,
        filtered_probs=fb.filtered_probs,
        smoothed_probs=gamma,
        initial_counts=starts_gamma.reshape(-1, num_states).sum(0),
        trans_counts=fb.weighted_transitions * transition_matrix,
    )


@jax.jit
def hmm_posterior_mode(
    initial_probs: Probs,
    transition_matrix: TransitionMatrix,
    log_likelihoods: LogLikelihoods,
    starts: Mask | None = None,
    mask: Mask | None = None,
) -> States:
    """Most likely state path of each sequence (Viterbi, in log space)."""
    starts, mask = _defaults(log_likelihoods, starts, mask)
    log_pi = jnp.log(initial_probs)
    log_a = jnp.log(transition_matrix)
    lane_axes = (1,) * (log_likelihoods.ndim - 2)  # one per axis between time and state

    def forward(delta_prev, inputs):
        ll_t, start_t, mask_t = inputs
        scores = delta_prev[..., :, None] + log_a.reshape(lane_axes + log_a.shape)  # i -> j
        psi = jnp.argmax(scores, axis=-2)
        restart = jnp.broadcast_to(log_pi, delta_prev.shape)
        delta = jnp.where(start_t[..., None], restart, jnp.max(scores, axis=-2)) + ll_t
        delta = delta - jnp.max(delta, -1, keepdims=True)  # bounded; argmax unchanged
        delta = jnp.where(mask_t[..., None], delta, delta_prev)
        return delta, (delta, psi)

    init = jnp.broadcast_to(log_pi, log_likelihoods.shape[1:])
    _, (deltas, psis) = lax.scan(forward, init, (log_likelihoods, starts, mask))
    psis = psis.astype(jnp.int32)
    last = _last_frames(starts, mask)

    def backward(state_next, inputs):
        delta_t, psi_n, last_t = inputs
        follow = jnp.take_along_axis(psi_n, state_next[..., None], -1)[..., 0]
        state = jnp.where(last_t, jnp.argmax(delta_t, -1).astype(jnp.int32), follow)
        return state, state

    init = jnp.argmax(deltas[-1], -1).astype(jnp.int32)
    _, states = lax.scan(backward, init, (deltas, _shift_back(psis, 0), last), reverse=True)
    return states


@jax.jit
def hmm_posterior_sample(
    key: jax.Array,
    initial_probs: Probs,
    transition_matrix: TransitionMatrix,
    log_likelihoods: LogLikelihoods,
    starts: Mask | None = None,
    mask: Mask | None = None,
) -> States:
    r"""Draw a state path from $p(z \mid x)$: forward filtering, backward sampling."""
    starts, mask = _defaults(log_likelihoods, starts, mask)
    b, _ = scaled_emissions(log_likelihoods, mask)
    alphas, _ = _forward(initial_probs, transition_matrix, b, starts)
    last = _last_frames(starts, mask)
    keys = jax.random.split(key, log_likelihoods.shape[0])

    def backward(state_next, inputs):
        key_t, alpha_t, last_t = inputs
        probs = jnp.where(last_t[..., None], alpha_t, alpha_t * transition_matrix.T[state_next])
        state = jax.random.categorical(key_t, jnp.log(probs)).astype(jnp.int32)
        return state, state

    init = jnp.zeros(log_likelihoods.shape[1:-1], jnp.int32)
    _, states = lax.scan(backward, init, (keys, alphas, last), reverse=True)
    return states
