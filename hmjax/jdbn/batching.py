"""Pack ragged sequences into lanes of one padded array with masks; unpack results.

Utterances last 1-15 s at 120 fps. Padding every utterance to the longest wastes most of
the work, and one array shape per length bucket costs one compilation per bucket. hmjax
therefore packs sequences *back to back* into ``num_lanes`` lanes of one common length
(best-fit decreasing bin packing): each lane is a length bucket holding several sequences,
``starts`` marks the first frame of each sequence (the chain restarts from
``initial_probs`` there) and ``mask`` marks real frames. One batch is one shape, so EM
compiles once, and padding is a few percent on realistic length mixes (see
:func:`padding_fraction`). Masked frames contribute nothing to likelihoods or statistics.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh
from jaxtyping import Array, Bool, Float

from hmjax._util.devices import LANES, lanes_sharding, mesh_size
from hmjax.jdbn.params import default_dtype


class Batch(NamedTuple):
    """Sequences packed into lanes, time-major (a pytree of device arrays).

    Attributes:
        speech: ``(lane_length, num_lanes, speech_dim)``; zeros where masked.
        head: ``(lane_length, num_lanes, head_dim)`` or ``None`` when head is missing.
        mask: ``(lane_length, num_lanes)``, True on real frames.
        starts: ``(lane_length, num_lanes)``, True on the first frame of each sequence.
    """

    speech: Float[Array, "lane_length num_lanes speech_dim"]
    head: Float[Array, "lane_length num_lanes head_dim"] | None
    mask: Bool[Array, "lane_length num_lanes"]
    starts: Bool[Array, "lane_length num_lanes"]


class Layout(NamedTuple):
    """Where each sequence sits in a :class:`Batch` (host numpy; sequence order kept)."""

    lane: np.ndarray
    offset: np.ndarray
    length: np.ndarray
    num_lanes: int
    lane_length: int


def magnitude_limit(dtype=None) -> float:
    """The largest feature magnitude whose square the working ``dtype`` can hold.

    Gaussian log-densities and EM statistics are built from squared features
    (:func:`hmjax.jdbn.emissions.quadratic_features`), so a value beyond this limit (1.8e19 in
    float32, 1.3e154 in float64) cannot give a finite density in that dtype.
    """
    return float(np.sqrt(np.finfo(dtype or default_dtype()).max))


def _as_float_array(x, label: str, i: int) -> np.ndarray:
    try:
        out = np.asarray(x)
        if out.dtype.kind == "c":
            raise TypeError("complex values")
        return out.astype(np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{label} sequence {i} is not a real numeric array: {error}") from error


def check_sequences(
    speech: Sequence, head: Sequence | None = None, *, name: str = "speech", dtype=None
) -> tuple[list[np.ndarray], list[np.ndarray] | None]:
    """Validate a list of ``(T_i, D)`` sequences (and matching head sequences).

    Returns them as float64 numpy arrays. Sequences of one frame are valid (they contribute
    no transitions); empty sequences, non-numeric or complex arrays, non-finite frames,
    values too large for the working ``dtype`` (see :func:`magnitude_limit`; default
    float32, or float64 with x64), ragged dimensions and speech/head length mismatches
    raise ``ValueError`` naming the sequence index and frame.
    """
    if isinstance(speech, np.ndarray | jax.Array) and np.ndim(speech) == 2:
        raise ValueError(f"{name} must be a list of (T_i, D) arrays, got one 2-D array")
    if isinstance(speech, str | bytes) or not hasattr(speech, "__iter__"):
        raise ValueError(f"{name} must be a list of (T_i, D) arrays, got {type(speech).__name__}")
    seqs = [_as_float_array(s, name, i) for i, s in enumerate(speech)]
    if not seqs:
        raise ValueError(f"{name}: no sequences given")
    if head is not None and (isinstance(head, str | bytes) or not hasattr(head, "__iter__")):
        raise ValueError(f"head must be a list of (T_i, D) arrays, got {type(head).__name__}")
    heads = None if head is None else [_as_float_array(h, "head", i) for i, h in enumerate(head)]
    limit = magnitude_limit(dtype)
    if heads is not None and len(heads) != len(seqs):
        raise ValueError(f"{len(seqs)} speech sequences but {len(heads)} head sequences")
    for label, group in ((name, seqs), ("head", heads)):
        if group is None:
            continue
        dim = None
        for i, x in enumerate(group):
            if x.ndim != 2:
                raise ValueError(f"{label} sequence {i}: expected a (T, D) array, got {x.shape}")
            if x.shape[0] == 0:
                raise ValueError(f"{label} sequence {i} is empty (0 frames)")
            if dim is None:
                dim = x.shape[1]
            elif x.shape[1] != dim:
                raise ValueError(f"{label} sequence {i} has dimension {x.shape[1]}, not {dim}")
            bad = np.flatnonzero(~np.isfinite(x).all(axis=1))
            if bad.size:
                raise ValueError(
                    f"{label} sequence {i} has NaN or inf in {bad.size} frame(s), "
                    f"first at frame {bad[0]}"
                )
            big = np.flatnonzero((np.abs(x) >= limit).any(axis=1))
            if big.size:
                raise ValueError(
                    f"{label} sequence {i} has {big.size} frame(s) with values too large for "
                    f"{np.dtype(dtype or default_dtype()).name} densities (|x| >= {limit:.2g}), "
                    f"first at frame {big[0]} (max |x| = {np.abs(x[big[0]]).max():.3g}); "
                    "features are expected to be normalised"
                )
    if heads is not None:
        for i, (x, h) in enumerate(zip(seqs, heads, strict=True)):
            if x.shape[0] != h.shape[0]:
                raise ValueError(
                    f"sequence {i}: speech has {x.shape[0]} frames but head has {h.shape[0]}"
                )
    return seqs, heads


def check_dims(params, speech, head=None) -> None:
    """Raise ``ValueError`` if validated sequences do not match the model's dimensions."""
    if speech[0].shape[1] != params.speech_dim:
        raise ValueError(
            f"speech has {speech[0].shape[1]} dimensions, the model {params.speech_dim}"
        )
    if head is not None and head[0].shape[1] != params.head_dim:
        raise ValueError(f"head has {head[0].shape[1]} dimensions, the model {params.head_dim}")


def bucket(n: int, bits: int) -> int:
    """The smallest ``m * 2**e >= n`` with ``m < 2**bits``: sizes with ``bits`` significant
    bits, at most ``2**(1 - bits)`` above ``n`` (4 bits: 6.25 %)."""
    n = max(int(n), 1)
    shift = max(n.bit_length() - bits, 0)
    return -(-n >> shift) << shift


def plan_lanes(
    lengths: Sequence[int],
    lane_length: int | None = None,
    *,
    length_bits: int = 3,
    lanes_bits: int = 4,
    lane_multiple: int = 8,
) -> Layout:
    """Assign sequences to lanes by best-fit decreasing bin packing.

    Shapes are rounded to a few significant bits (:func:`bucket`), so data sets of similar
    size (the training parts of different CV folds, validation and test parts) share one
    array shape and one compilation of every jitted step; the rounding costs a few percent
    of padding.

    Args:
        lengths: frames per sequence.
        lane_length: frames per lane; default the longest sequence rounded up to
            ``length_bits`` significant bits (at least 32).
        length_bits, lanes_bits: significant bits of the default lane length and of the
            number of lanes (in units of ``lane_multiple``).
        lane_multiple: the number of lanes is a multiple of this (:func:`lane_multiple`:
            shards evenly over the devices of a mesh).
    """
    lengths = np.asarray(lengths, dtype=np.int64)
    longest = int(lengths.max())
    if lane_length is None:
        lane_length = bucket(max(longest, 32), length_bits)
    if longest > lane_length:
        raise ValueError(f"a sequence of {longest} frames does not fit lanes of {lane_length}")
    lane = np.empty(len(lengths), np.int64)
    offset = np.empty(len(lengths), np.int64)
    room: list[tuple[int, int]] = []  # sorted (remaining frames, lane id)
    fill: list[int] = []
    for i in np.argsort(-lengths, kind="stable"):
        t = int(lengths[i])
        j = bisect.bisect_left(room, (t, -1))
        if j < len(room):
            _, lane_id = room.pop(j)
        else:
            lane_id = len(fill)
            fill.append(0)
        lane[i], offset[i] = lane_id, fill[lane_id]
        fill[lane_id] += t
        if lane_length - fill[lane_id] > 0:
            bisect.insort(room, (lane_length - fill[lane_id], lane_id))
    num_lanes = bucket(math.ceil(len(fill) / lane_multiple), lanes_bits) * lane_multiple
    return Layout(lane, offset, lengths, num_lanes, lane_length)


def padding_fraction(layout: Layout) -> float:
    """Fraction of the packed array that is padding."""
    return 1.0 - layout.length.sum() / (layout.num_lanes * layout.lane_length)


def lane_multiple(mesh: Mesh | None = None) -> int:
    """The number of lanes :func:`pack` rounds to: a multiple of 8 and of the mesh size."""
    return math.lcm(8, mesh_size(mesh))


def pack(
    speech: Sequence,
    head: Sequence | None = None,
    *,
    lane_length: int | None = None,
    dtype=None,
    validate: bool = True,
    mesh: Mesh | None = None,
) -> tuple[Batch, Layout]:
    """Validate and pack ``(T_i, D)`` sequences into a :class:`Batch`.

    With a ``mesh`` (:func:`hmjax._util.devices.lanes_mesh`) the lanes are sharded over its
    devices, so that each core runs its share of the scan, and their number is a multiple
    of the mesh size; with ``None`` (default) the batch lives on the default device.
    """
    if validate:
        speech, head = check_sequences(speech, head)
    layout = plan_lanes([len(x) for x in speech], lane_length, lane_multiple=lane_multiple(mesh))
    dtype = dtype or default_dtype()
    shape = (layout.lane_length, layout.num_lanes)

    def fill(seqs):
        out = np.zeros(shape + (seqs[0].shape[1],), dtype=dtype)
        for x, b, o in zip(seqs, layout.lane, layout.offset, strict=True):
            out[o : o + len(x), b] = x
        return out

    mask = np.zeros(shape, bool)
    starts = np.zeros(shape, bool)
    for b, o, n in zip(layout.lane, layout.offset, layout.length, strict=True):
        mask[o : o + n, b] = True
        starts[o, b] = True
    arrays = (fill(speech), None if head is None else fill(head), mask, starts)
    return Batch(*_to_device(arrays, mesh)), layout


def _to_device(arrays, mesh):
    if mesh is None:
        return [None if a is None else jnp.asarray(a) for a in arrays]
    sharding = lanes_sharding(mesh, None, LANES)
    return [None if a is None else jax.device_put(a, sharding) for a in arrays]


def replicate(tree, mesh: Mesh | None = None):
    """``tree``'s arrays on every device of ``mesh`` (unchanged for ``None``): the sharding
    a jitted step's outputs have, so that its first call and later calls compile once."""
    if mesh is None:
        return tree
    return jax.device_put(tree, lanes_sharding(mesh))


def unpack(values, layout: Layout) -> list[np.ndarray]:
    """Split a ``(lane_length, num_lanes, ...)`` array back into per-sequence numpy arrays."""
    values = np.asarray(values)
    return [
        values[o : o + n, b]
        for b, o, n in zip(layout.lane, layout.offset, layout.length, strict=True)
    ]


def sequence_sums(values, layout: Layout) -> np.ndarray:
    """Sum a ``(lane_length, num_lanes)`` per-frame quantity within each sequence."""
    return np.array([x.sum() for x in unpack(np.asarray(values, np.float64), layout)])
