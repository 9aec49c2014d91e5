r"""Fixed-lag smoothing in the jDBN: the head pose given speech up to a fixed lag ahead.

Offline synthesis (:mod:`hmjax.jdbn.synthesis`) takes the posterior of every frame given the
whole utterance. A live agent cannot wait for the end of the sentence, so frame $t$ is
emitted as $\hat h_t = \sum_k p(z_t = k \mid s_{1:t+L})\,\mu^h_k$, the MMSE head pose given
the speech up to $L$ frames after it (fixed-lag smoothing, Särkkä 2013, Sec. 10.4). $L = 0$
is pure filtering; $L \ge T$ is the offline MMSE.

The forward filter $\hat\alpha_u \propto (\hat\alpha_{u-1} A) \circ b_u$ carries its state
across calls. For each new frame $u$ the frame $t = u - L$ is emitted with
$\gamma_t \propto \hat\alpha_t \circ \beta^{(u)}_t$, where $\beta^{(u)}$ is the backward
recursion $\beta \leftarrow A\,(b_v \circ \beta)$ over $v = u, \dots, t + 1$ started from
ones: exactly $L$ frames of look-ahead for every frame, whatever the calls' sizes. The
backward passes of a block's frames are independent, so one ``lax.scan`` of $L$ steps
runs them side by side (``(N, K)`` per step). At the end of a stream, $L$ *virtual* frames
with $b = 1$ flush the last frames: an uninformative frame leaves $\beta$ unchanged (the
rows of $A$ sum to one), so their look-ahead stops at the last real frame, as offline.

Every call has the same shapes (a block of :data:`BLOCK` frames, a validity mask), so the
step compiles once per (model shape, lag).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from hmjax.jdbn.emissions import emission_log_probs
from hmjax.jdbn.inference import scaled_emissions
from hmjax.jdbn.params import JDBNParams

__all__ = ["BLOCK", "FixedLagSmoother", "LagState", "fixed_lag_mmse", "init_lag_state", "lag_step"]

#: Frames per jitted step; a longer push runs several steps.
BLOCK = 16


class LagState(NamedTuple):
    r"""The fixed-lag smoother's carry between calls.

    Attributes:
        last_alpha: $\hat\alpha$ of the newest frame, ``(K,)`` (``initial_probs`` before
            the first).
        alphas: $\hat\alpha$ of the ``L`` newest frames, oldest first, ``(L, K)``: the
            frames not emitted yet.
        emissions: their scaled emissions $b$, ``(L, K)`` (1 for a virtual frame).
        real: which of them are real speech frames, ``(L,)`` (False before the stream's
            start and for virtual frames).
        count: frames pushed so far (real and virtual), a scalar.
    """

    last_alpha: jax.Array
    alphas: jax.Array
    emissions: jax.Array
    real: jax.Array
    count: jax.Array


def init_lag_state(params: JDBNParams, lag_frames: int) -> LagState:
    """The state of a stream that has seen no frame, for a lag of ``lag_frames``."""
    lag = int(lag_frames)
    if lag < 0:
        raise ValueError(f"lag_frames must be >= 0, got {lag_frames}")
    probs = jnp.asarray(params.initial_probs)
    k = probs.shape[-1]
    return LagState(
        last_alpha=probs,
        alphas=jnp.zeros((lag, k), probs.dtype),
        emissions=jnp.ones((lag, k), probs.dtype),
        real=jnp.zeros((lag,), bool),
        count=jnp.zeros((), jnp.int32),
    )


@jax.jit
def lag_step(
    params: JDBNParams, state: LagState, speech: jax.Array, valid: jax.Array, virtual: jax.Array
) -> tuple[LagState, jax.Array, jax.Array]:
    r"""Push up to ``N`` frames; emit the frames whose look-ahead is complete.

    Args:
        params: the model.
        state: the carry (:func:`init_lag_state`); its window length is the lag $L$.
        speech: ``(N, Ds)`` normalised speech frames (any values where not ``valid`` or
            ``virtual``).
        valid: ``(N,)`` frames present in this block: a prefix of it.
        virtual: ``(N,)`` uninformative frames ($b = 1$) that flush the end of a stream.

    Returns:
        ``(state, head, emitted)``: the new carry; ``(N, Dh)`` head poses and the mask of
        the rows that are emitted frames (a contiguous run, in frame order).
    """
    lag = state.alphas.shape[0]
    n = speech.shape[0]
    dtype = state.alphas.dtype
    tiny = jnp.finfo(dtype).tiny
    b, _ = scaled_emissions(emission_log_probs(params, speech.astype(dtype)))
    b = jnp.where((virtual | ~valid)[:, None], 1.0, b)
    chain = params.transition_matrix + tiny  # as the offline passes (hmjax.jdbn.inference)

    def forward(carry, inputs):
        alpha_prev, count = carry
        b_u, valid_u = inputs
        pred = jnp.where(count == 0, params.initial_probs, alpha_prev @ params.transition_matrix)
        u = (pred + tiny) * b_u
        alpha = u / u.sum()
        alpha = jnp.where(valid_u, alpha, alpha_prev)
        return (alpha, count + valid_u.astype(count.dtype)), alpha

    (last_alpha, count), alphas = lax.scan(forward, (state.last_alpha, state.count), (b, valid))
    ext_alpha = jnp.concatenate([state.alphas, alphas])  # (L + N, K)
    ext_b = jnp.concatenate([state.emissions, b])
    ext_real = jnp.concatenate([state.real, valid & ~virtual])
    rows = jnp.arange(n)

    def backward(beta, step):
        w = ext_b[rows + lag - step] * beta  # frame i + L - step, for every new frame i
        w = w / jnp.maximum(w.max(-1, keepdims=True), tiny)
        return w @ chain.T, None

    beta, _ = lax.scan(backward, jnp.ones_like(b), jnp.arange(lag))
    alpha_t = ext_alpha[rows]  # frame i - L of new frame i
    weights = alpha_t * beta
    total = weights.sum(-1, keepdims=True)
    gamma = jnp.where(total > 0, weights / jnp.where(total > 0, total, 1.0), alpha_t)
    head = gamma @ params.head_means.astype(dtype)
    emitted = valid & ext_real[rows]
    pushed = valid.sum()
    window = lambda x: lax.dynamic_slice_in_dim(x, pushed, lag)
    state = LagState(last_alpha, window(ext_alpha), window(ext_b), window(ext_real), count)
    return state, head, emitted


class FixedLagSmoother:
    r"""MMSE head pose with a fixed lag, frame by frame, across any number of pushes.

    ::

        s = FixedLagSmoother(params, lag_frames=12)
        heads = [s.push(x) for x in speech_chunks]  # (n_i, Dh) each, in frame order
        heads.append(s.flush())                     # the last lag_frames frames

    The output does not depend on how the frames are cut into pushes: frame ``t`` is
    emitted once frame ``t + lag_frames`` has been pushed, from exactly the frames up to
    it.

    Args:
        params: the model (its dtype is the computation's).
        lag_frames: $L$, look-ahead in frames (0: filtering).
    """

    def __init__(self, params: JDBNParams, lag_frames: int):
        self.params = jax.tree.map(jnp.asarray, params)
        self.lag_frames = int(lag_frames)
        self.state = init_lag_state(self.params, self.lag_frames)
        self._dtype = np.dtype(self.params.initial_probs.dtype)
        self._speech_dim = self.params.speech_means.shape[-1]
        self.frames_in = 0
        self.frames_out = 0
        self.closed = False

    def compile(self) -> None:
        """Compile the step for this model and lag now (a call that changes nothing), so
        that no push pays for it."""
        block = np.zeros((BLOCK, self._speech_dim), self._dtype)
        none = np.zeros(BLOCK, bool)
        jax.block_until_ready(lag_step(self.params, self.state, block, none, none))

    def _run(self, speech: np.ndarray, virtual: bool) -> np.ndarray:
        out = []
        for start in range(0, len(speech), BLOCK):
            piece = speech[start : start + BLOCK]
            n = len(piece)
            block = np.zeros((BLOCK, self._speech_dim), self._dtype)
            block[:n] = piece
            valid = np.arange(BLOCK) < n
            self.state, head, emitted = lag_step(
                self.params, self.state, block, valid, valid & virtual
            )
            out.append(np.asarray(head)[np.asarray(emitted)])
        head_dim = self.params.head_means.shape[-1]
        heads = np.concatenate(out) if out else np.zeros((0, head_dim), self._dtype)
        self.frames_out += len(heads)
        return heads

    def push(self, speech) -> np.ndarray:
        """Push ``(n, Ds)`` normalised speech frames; returns the ``(m, Dh)`` frames now due."""
        if self.closed:
            raise RuntimeError("the smoother was flushed; start a new one")
        speech = np.asarray(speech, self._dtype).reshape(-1, self._speech_dim)
        self.frames_in += len(speech)
        return self._run(speech, virtual=False)

    def flush(self) -> np.ndarray:
        """The frames still waiting for look-ahead (their look-ahead ends at the last frame)."""
        if self.closed:
            raise RuntimeError("the smoother was flushed already")
        self.closed = True
        pending = self.lag_frames if self.frames_in else 0
        return self._run(np.zeros((pending, self._speech_dim), self._dtype), virtual=True)


def fixed_lag_mmse(params: JDBNParams, speech: Sequence, lag_frames: int) -> list[np.ndarray]:
    """:class:`FixedLagSmoother` over each whole sequence: one ``(T_i, Dh)`` array each."""
    out = []
    for x in speech:
        s = FixedLagSmoother(params, lag_frames)
        out.append(np.concatenate([s.push(x), s.flush()]))
    return out
