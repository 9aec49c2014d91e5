"""Inference over lists of sequences: log-likelihoods, posteriors and state paths.

Each function packs the sequences (:mod:`hmjax.jdbn.batching`), runs a jitted ``vmap`` of the
single-lane algorithm of :mod:`hmjax.jdbn.inference`, and unpacks per sequence. ``head=None``
runs speech-only inference (head pose missing, marginalised out).
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from hmjax.jdbn.batching import (
    Batch,
    Layout,
    check_dims,
    check_sequences,
    pack,
    sequence_sums,
    unpack,
)
from hmjax.jdbn.emissions import emission_log_probs
from hmjax.jdbn.inference import (
    HMMPosterior,
    hmm_posterior_mode,
    hmm_posterior_sample,
    hmm_smoother,
)
from hmjax.jdbn.params import JDBNParams


def _log_likelihoods(params: JDBNParams, batch: Batch):
    return emission_log_probs(params, batch.speech, batch.head)


@jax.jit
def smooth_batch(params: JDBNParams, batch: Batch) -> HMMPosterior:
    """Forward-backward over all lanes of a batch (per-frame fields are time-major)."""
    return hmm_smoother(
        params.initial_probs,
        params.transition_matrix,
        _log_likelihoods(params, batch),
        batch.starts,
        batch.mask,
    )


@jax.jit
def mode_batch(params: JDBNParams, batch: Batch) -> jax.Array:
    """Viterbi state paths of every lane, ``(lane_length, num_lanes)``."""
    return hmm_posterior_mode(
        params.initial_probs,
        params.transition_matrix,
        _log_likelihoods(params, batch),
        batch.starts,
        batch.mask,
    )


@jax.jit
def sample_batch(key: jax.Array, params: JDBNParams, batch: Batch) -> jax.Array:
    """One posterior state path per lane (forward filtering, backward sampling)."""
    return hmm_posterior_sample(
        key,
        params.initial_probs,
        params.transition_matrix,
        _log_likelihoods(params, batch),
        batch.starts,
        batch.mask,
    )


@jax.jit
def _unrepresentable_frames(params: JDBNParams, batch: Batch) -> jax.Array:
    """True on real frames whose log-density is not finite under any state."""
    finite = jnp.isfinite(_log_likelihoods(params, batch)).any(-1)
    return batch.mask & ~finite


def prepare(params: JDBNParams, speech: Sequence, head: Sequence | None = None):
    """Validate sequences against the model and pack them in its dtype.

    Raises:
        ValueError: invalid sequences (see :func:`~hmjax.jdbn.batching.check_sequences`), or a
            frame so far from every state that its log-density does not fit the model's
            dtype (it would turn every posterior into NaN); the message names the
            sequence and the frame.
    """
    dtype = np.asarray(params.speech_means).dtype
    speech, head = check_sequences(speech, head, dtype=dtype)
    check_dims(params, speech, head)
    batch, layout = pack(speech, head, dtype=dtype, validate=False)
    bad = unpack(_unrepresentable_frames(params, batch), layout)
    for i, frames in enumerate(bad):
        if frames.any():
            t = int(np.flatnonzero(frames)[0])
            raise ValueError(
                f"sequence {i}, frame {t}: its log-density under every state is below the "
                f"smallest {dtype.name} number ({int(frames.sum())} such frame(s)); the frame "
                f"is too far from the model (max |speech| = {np.abs(speech[i][t]).max():.3g}); "
                "features are expected to be normalised like the training data"
            )
    return batch, layout


def log_likelihood(
    params: JDBNParams, speech: Sequence, head: Sequence | None = None, *, per_sequence=False
):
    r"""Total $\log p(\text{speech}[, \text{head}])$ over all sequences (a float), or one
    value per sequence with ``per_sequence=True``."""
    batch, layout = prepare(params, speech, head)
    post = smooth_batch(params, batch)
    values = sequence_sums(post.log_normalizers, layout)
    return values if per_sequence else float(values.sum())


def posteriors(
    params: JDBNParams, speech: Sequence, head: Sequence | None = None
) -> list[np.ndarray]:
    r"""Smoothed state probabilities $p(z_t \mid x)$, one ``(T_i, K)`` array per sequence."""
    batch, layout = prepare(params, speech, head)
    return unpack(smooth_batch(params, batch).smoothed_probs, layout)


def most_likely_states(
    params: JDBNParams, speech: Sequence, head: Sequence | None = None
) -> list[np.ndarray]:
    """Viterbi state path, one ``(T_i,)`` int array per sequence."""
    batch, layout = prepare(params, speech, head)
    return unpack(mode_batch(params, batch), layout)


__all__ = [
    "Layout",
    "log_likelihood",
    "mode_batch",
    "most_likely_states",
    "posteriors",
    "prepare",
    "sample_batch",
    "smooth_batch",
]
