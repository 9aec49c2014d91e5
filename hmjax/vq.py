r"""Linde-Buzo-Gray vector quantisation and the initial jDBN parameters it implies.

LBG (Linde, Buzo & Gray 1980) grows a codebook by splitting: start from the mean of all
frames, split codewords in two, refine with Lloyd iterations until the relative drop in
distortion is below a tolerance, and repeat. To reach any ``K`` (not only powers of two)
the last round splits only as many codewords as needed (16 -> 18 splits the two cells of
largest distortion). Each codeword splits along its cell's principal axis, which works
also for cells centred on the origin (where the classic $c(1 \pm \epsilon)$ split does not).
Frames are standardised per dimension first, so speech and head dimensions weigh alike.

The Lloyd step runs in JAX over a fixed ``K``-slot codebook with an *active* mask, so it
compiles once for the whole growth.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from hmjax.batching import check_sequences
from hmjax.em import covariance_floor
from hmjax.params import JDBNParams, make_params


@partial(jax.jit, static_argnames="num_slots")
def _assign(frames, codewords, active, num_slots):
    """Nearest active codeword of each frame, with per-cell counts, sums and distortion."""
    dist = (
        jnp.sum(frames**2, 1, keepdims=True)
        - 2.0 * frames @ codewords.T
        + jnp.sum(codewords**2, 1)[None, :]
    )
    dist = jnp.where(active[None, :], dist, jnp.inf)
    labels = jnp.argmin(dist, axis=1)
    best = jnp.maximum(jnp.min(dist, axis=1), 0.0)
    counts = jax.ops.segment_sum(jnp.ones_like(best), labels, num_slots)
    sums = jax.ops.segment_sum(frames, labels, num_slots)
    cell_dist = jax.ops.segment_sum(best, labels, num_slots)
    return labels, counts, sums, cell_dist


def _principal_offset(cell_frames: np.ndarray, scale: float) -> np.ndarray:
    cov = np.atleast_2d(np.cov(cell_frames, rowvar=False))
    eigvals, eigvecs = np.linalg.eigh(cov)
    return scale * np.sqrt(max(eigvals[-1], 0.0)) * eigvecs[:, -1]


def lbg(
    key: jax.Array,
    frames,
    num_codewords: int,
    *,
    rel_tol: float = 1e-3,
    max_lloyd_iters: int = 100,
    split_scale: float = 0.2,
) -> tuple[np.ndarray, np.ndarray, float]:
    """LBG codebook of ``num_codewords`` codewords.

    Args:
        key: PRNG key (a small jitter breaks ties between split halves).
        frames: ``(N, D)`` data (standardise it first if dimensions have different units).
        num_codewords: codebook size ``K`` (any positive integer).
        rel_tol: Lloyd refinement stops when the distortion drops by less than this fraction.
        max_lloyd_iters: cap on Lloyd iterations per round.
        split_scale: split offset in standard deviations along the cell's principal axis.

    Returns:
        ``(codewords (K, D), labels (N,), mean squared distortion)``.

    Raises:
        ValueError: if there are fewer distinct frames than ``num_codewords``.
    """
    x = np.asarray(frames, np.float64)
    n, dim = x.shape
    if num_codewords < 1:
        raise ValueError(f"num_codewords must be >= 1, got {num_codewords}")
    if n < num_codewords:
        raise ValueError(f"{n} frames cannot make {num_codewords} codewords")
    xj = jnp.asarray(x, dtype=jnp.zeros(()).dtype)
    codewords = np.zeros((num_codewords, dim))
    codewords[0] = x.mean(0)
    active = np.zeros(num_codewords, bool)
    active[0] = True
    jitter = np.asarray(jax.random.normal(key, (num_codewords, dim))) * 1e-6

    def refine(codewords):
        prev = np.inf
        for _ in range(max_lloyd_iters):
            labels, counts, sums, cell = (
                np.array(a) for a in _assign(xj, codewords, active, num_codewords)
            )
            empty = np.flatnonzero(active & (counts == 0))
            for slot in empty:  # re-seed: split the cell of largest distortion
                big = int(np.argmax(np.where(active, cell, -1.0)))
                members = x[labels == big]
                if len(members) < 2 or cell[big] <= 0:
                    raise ValueError(
                        f"fewer than {num_codewords} distinct frames: cannot fill codeword {slot}"
                    )
                offset = _principal_offset(members, split_scale)
                codewords[slot], codewords[big] = codewords[big] + offset, codewords[big] - offset
                cell[big] = 0.0
            if empty.size:
                prev = np.inf
                continue
            codewords = np.where(active[:, None], sums / np.maximum(counts, 1)[:, None], codewords)
            distortion = cell.sum() / n
            if prev - distortion <= rel_tol * max(distortion, 1e-300):
                break
            prev = distortion
        return codewords, labels, counts, cell

    while True:
        codewords, labels, counts, cell = refine(codewords)
        num_active = int(active.sum())
        if num_active == num_codewords:
            break
        order = np.argsort(-np.where(active, cell, -1.0))
        splittable = [i for i in order[:num_active] if cell[i] > 0 and counts[i] >= 2]
        splits = splittable[: num_codewords - num_active]
        if not splits:
            raise ValueError(f"fewer than {num_codewords} distinct frames in the data")
        for j, i in enumerate(splits):
            slot = num_active + j
            offset = _principal_offset(x[labels == i], split_scale)
            codewords[slot] = codewords[i] + offset + jitter[slot]
            codewords[i] = codewords[i] - offset
            active[slot] = True
    labels, _, _, cell = (np.array(a) for a in _assign(xj, codewords, active, num_codewords))
    distortion = float(cell.sum() / n)
    if len(np.unique(codewords, axis=0)) < num_codewords:
        raise ValueError(f"fewer than {num_codewords} distinct frames in the data")
    return codewords, labels, distortion


def init_lbg(
    key: jax.Array,
    speech: Sequence,
    head: Sequence,
    num_states: int,
    *,
    covariance_reg: float = 1e-3,
    max_frames: int = 200_000,
    pseudocount: float = 1.0,
    rel_tol: float = 1e-3,
) -> JDBNParams:
    """Initial jDBN parameters from an LBG codebook of the standardised joint frames.

    Each codebook cell becomes a state: its frames give the speech and head means and full
    covariances (regularised by ``covariance_reg`` times the global variance, as in
    :func:`hmjax.em.covariance_floor`); the cell labels of consecutive frames give the initial and
    transition probabilities, smoothed by ``pseudocount`` so no row is zero.

    Args:
        key: PRNG key (frame subsampling and split jitter).
        speech, head: per-utterance ``(T_i, Ds)`` and ``(T_i, Dh)`` arrays.
        num_states: ``K``.
        covariance_reg: covariance floor relative to each dimension's global variance.
        max_frames: the codebook is grown on at most this many random frames; all frames
            are then assigned to it.
        pseudocount: added to every initial and transition count.
        rel_tol: Lloyd tolerance (see :func:`lbg`).
    """
    speech, head = check_sequences(speech, head)
    lengths = np.array([len(s) for s in speech])
    joint = np.concatenate([np.concatenate(speech), np.concatenate(head)], axis=1)
    num_frames, ds = joint.shape[0], speech[0].shape[1]
    if num_states > num_frames:
        raise ValueError(f"num_states={num_states} exceeds the number of frames ({num_frames})")
    mean, std = joint.mean(0), joint.std(0)
    std = np.where(std > 0, std, 1.0)
    z = (joint - mean) / std
    key_sub, key_lbg = jax.random.split(key)
    sub = z
    if num_frames > max_frames:
        idx = np.sort(np.asarray(jax.random.choice(key_sub, num_frames, (max_frames,), False)))
        sub = z[idx]
    codewords, _, _ = lbg(key_lbg, sub, num_states, rel_tol=rel_tol)
    active = jnp.ones(num_states, bool)
    labels = np.asarray(
        _assign(jnp.asarray(z, jnp.zeros(()).dtype), codewords, active, num_states)[0]
    )

    global_var = joint.var(0)
    means = np.zeros((num_states, joint.shape[1]))
    covs = np.zeros((num_states, joint.shape[1], joint.shape[1]))
    for k in range(num_states):
        cell = joint[labels == k]
        if len(cell) == 0:  # a cell emptied by the full-data assignment keeps its codeword
            means[k] = codewords[k] * std + mean
            covs[k] = np.diag(global_var)  # the floor below is added on top
            continue
        means[k] = cell.mean(0)
        centred = cell - means[k]
        covs[k] = centred.T @ centred / len(cell)
    covs += np.diag(
        np.concatenate(
            [
                np.asarray(covariance_floor(global_var[:ds], covariance_reg)),
                np.asarray(covariance_floor(global_var[ds:], covariance_reg)),
            ]
        )
    )

    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    initial = np.bincount(labels[starts], minlength=num_states) + pseudocount
    same_seq = np.ones(num_frames - 1, bool)
    same_seq[starts[1:] - 1] = False
    trans = np.full((num_states, num_states), pseudocount)
    np.add.at(trans, (labels[:-1][same_seq], labels[1:][same_seq]), 1.0)
    return make_params(
        initial / initial.sum(),
        trans / trans.sum(1, keepdims=True),
        means[:, :ds],
        covs[:, :ds, :ds],
        means[:, ds:],
        covs[:, ds:, ds:],
    )
