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

import jax
import jax.numpy as jnp
import numpy as np

from hmjax.jdbn.batching import bucket, check_sequences
from hmjax.jdbn.em import covariance_floor
from hmjax.jdbn.params import JDBNParams, make_params

_CHUNK = 1 << 16  # frames per assignment call when labelling many frames


def _num_slots(num_codewords: int) -> int:
    """Codebook slots: ``K`` rounded up to a multiple of 8, so one compilation serves
    several ``K`` (the unused slots stay inactive)."""
    return 8 * -(-num_codewords // 8)


def _rng(key: jax.Array) -> np.random.Generator:
    """A numpy generator seeded by a JAX key (host-side draws compile nothing)."""
    return np.random.default_rng(np.asarray(jax.random.key_data(key)).ravel())


def _padded(x: np.ndarray, rows: int, dtype) -> tuple[jax.Array, jax.Array]:
    """``x`` padded with zero rows to ``rows`` rows, and weights (1 real, 0 padding)."""
    out = np.zeros((rows, x.shape[1]), dtype)
    out[: len(x)] = x
    weights = np.zeros(rows, dtype)
    weights[: len(x)] = 1.0
    return jnp.asarray(out), jnp.asarray(weights)


def _assign(frames, weights, codewords, active):
    """Nearest active codeword of each frame, with weighted per-cell counts, sums and
    distortion."""
    dist = (
        jnp.sum(frames**2, 1, keepdims=True)
        - 2.0 * frames @ codewords.T
        + jnp.sum(codewords**2, 1)[None, :]
    )
    dist = jnp.where(active[None, :], dist, jnp.inf)
    labels = jnp.argmin(dist, axis=1)
    best = jnp.maximum(jnp.min(dist, axis=1), 0.0) * weights
    num_slots = codewords.shape[0]
    counts = jax.ops.segment_sum(weights, labels, num_slots)
    sums = jax.ops.segment_sum(frames * weights[:, None], labels, num_slots)
    cell_dist = jax.ops.segment_sum(best, labels, num_slots)
    return labels, counts, sums, cell_dist


_assign_jit = jax.jit(_assign)


@jax.jit
def _lloyd(frames, weights, codewords, active, rel_tol, max_iters):
    """Lloyd iterations until the distortion drops by less than ``rel_tol`` (relative),
    ``max_iters`` iterations, or an active cell is empty (returned unchanged for the host
    to re-seed). Returns ``(codewords, iterations used, an active cell is empty)``."""
    total = jnp.sum(weights)

    def body(carry):
        it, prev, codewords, _, _ = carry
        _, counts, sums, cell = _assign(frames, weights, codewords, active)
        empty = jnp.any(active & (counts == 0))
        filled = (active & (counts > 0))[:, None]
        centroids = jnp.where(filled, sums / jnp.maximum(counts, 1e-30)[:, None], codewords)
        distortion = jnp.sum(cell) / total
        converged = prev - distortion <= rel_tol * jnp.maximum(distortion, 1e-30)
        codewords = jnp.where(empty, codewords, centroids)
        return it + 1, jnp.where(empty, jnp.inf, distortion), codewords, empty, converged

    def cond(carry):
        it, _, _, empty, converged = carry
        return (it < max_iters) & ~empty & ~converged

    inf = jnp.asarray(jnp.inf, frames.dtype)
    no = jnp.asarray(False)
    it, _, codewords, empty, _ = jax.lax.while_loop(
        cond, body, (jnp.asarray(0), inf, codewords, no, no)
    )
    return codewords, it, empty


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

    Each round of Lloyd refinement runs as one jitted ``while_loop``; splitting and the
    (rare) re-seeding of an emptied cell happen on the host between rounds. The frames are
    padded to a size with 4 significant bits and the codebook to a multiple of 8 slots
    (masked), so a grid over ``K`` compiles a handful of times, not once per ``K``.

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
    dtype = jnp.zeros(()).dtype
    xj, weights = _padded(x, bucket(n, 4), dtype)
    slots = _num_slots(num_codewords)
    codewords = np.zeros((slots, dim))
    codewords[0] = x.mean(0)
    active = np.zeros(slots, bool)
    active[0] = True
    jitter = _rng(key).normal(size=(slots, dim)) * 1e-6

    def assign(codewords):
        out = _assign_jit(xj, weights, jnp.asarray(codewords, dtype), jnp.asarray(active))
        labels, counts, sums, cell = (np.array(a, np.float64) for a in out)
        return labels[:n].astype(np.int64), counts, cell

    def refine(codewords):
        budget = max_lloyd_iters
        while True:
            out, used, empty = _lloyd(
                xj, weights, jnp.asarray(codewords, dtype), jnp.asarray(active), rel_tol, budget
            )
            codewords = np.array(out, np.float64)
            budget -= int(used)
            labels, counts, cell = assign(codewords)
            if not bool(empty) or budget <= 0:
                return codewords, labels, counts, cell
            for slot in np.flatnonzero(active & (counts == 0)):  # split the worst cell
                big = int(np.argmax(np.where(active, cell, -1.0)))
                members = x[labels == big]
                if len(members) < 2 or cell[big] <= 0:
                    raise ValueError(
                        f"fewer than {num_codewords} distinct frames: cannot fill codeword {slot}"
                    )
                offset = _principal_offset(members, split_scale)
                codewords[slot], codewords[big] = codewords[big] + offset, codewords[big] - offset
                cell[big] = 0.0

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
    codewords = codewords[:num_codewords]
    if len(np.unique(codewords, axis=0)) < num_codewords:
        raise ValueError(f"fewer than {num_codewords} distinct frames in the data")
    return codewords, labels, float(cell.sum() / n)


def assign_labels(frames, codewords) -> np.ndarray:
    """Nearest codeword of each of ``(N, D)`` frames, in fixed-size chunks (one
    compilation for any ``N``)."""
    x = np.asarray(frames, np.float64)
    dtype = jnp.zeros(()).dtype
    k = len(codewords)
    slots = np.zeros((_num_slots(k), x.shape[1]))
    slots[:k] = codewords
    active = jnp.asarray(np.arange(len(slots)) < k)
    slots = jnp.asarray(slots, dtype)
    rows = min(_CHUNK, bucket(len(x), 4))
    labels = []
    for start in range(0, len(x), rows):
        chunk, weights = _padded(x[start : start + rows], rows, dtype)
        labels.append(np.asarray(_assign_jit(chunk, weights, slots, active)[0]))
    return np.concatenate(labels)[: len(x)].astype(np.int64)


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
    :func:`hmjax.jdbn.em.covariance_floor`); the cell labels of consecutive frames give the
    initial and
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
    if isinstance(num_states, bool) or not isinstance(num_states, int | np.integer):
        raise ValueError(f"num_states must be an integer >= 1, got {num_states!r}")
    if num_states < 1:
        raise ValueError(f"num_states must be an integer >= 1, got {num_states}")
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
        sub = z[np.sort(_rng(key_sub).choice(num_frames, max_frames, replace=False))]
    codewords, labels, _ = lbg(key_lbg, sub, num_states, rel_tol=rel_tol)
    if sub is not z:
        labels = assign_labels(z, codewords)

    global_var = joint.var(0)
    means = np.zeros((num_states, joint.shape[1]))
    covs = np.zeros((num_states, joint.shape[1], joint.shape[1]))
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(num_states + 1))
    for k in range(num_states):
        cell = joint[order[bounds[k] : bounds[k + 1]]]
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
