"""Packing ragged sequences into lanes."""

import numpy as np
import pytest

import hmjax
from hmjax.jdbn.batching import bucket, padding_fraction, plan_lanes

pytestmark = pytest.mark.core  # strict dtype and rank promotion; rerun in float64


def test_lognormal_length_mix_pads_less_than_ten_percent(rng):
    lengths = np.clip(rng.lognormal(np.log(420), 0.55, 4000), 120, 1800).astype(int)
    layout = plan_lanes(lengths)
    assert padding_fraction(layout) < 0.10
    # Every sequence fits its lane and no two sequences overlap.
    for lane in range(layout.num_lanes):
        idx = np.flatnonzero(layout.lane == lane)
        spans = sorted((layout.offset[i], layout.offset[i] + layout.length[i]) for i in idx)
        assert all(a[1] <= b[0] for a, b in zip(spans, spans[1:], strict=False))
        assert all(end <= layout.lane_length for _, end in spans)


def test_pack_unpack_round_trip(rng):
    speech = [rng.normal(size=(n, 2)) for n in [5, 1, 17, 3]]
    head = [rng.normal(size=(len(s), 3)) for s in speech]
    batch, layout = hmjax.pack(speech, head)
    assert batch.speech.shape[:2] == batch.mask.shape == batch.starts.shape
    assert int(batch.mask.sum()) == sum(len(s) for s in speech)
    assert int(batch.starts.sum()) == len(speech)
    for a, b in zip(hmjax.unpack(batch.speech, layout), speech, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6)
    for a, b in zip(hmjax.unpack(batch.head, layout), head, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6)
    # Padding follows the real frames of each lane (the contract of the inference code).
    mask = np.asarray(batch.mask)
    assert np.all(np.diff(mask.astype(int), axis=0) <= 0)


def test_a_single_array_is_not_a_list_of_sequences(rng):
    with pytest.raises(ValueError, match="list of \\(T_i, D\\) arrays"):
        hmjax.pack(rng.normal(size=(10, 2)))
    with pytest.raises(ValueError, match="no sequences"):
        hmjax.pack([])
    with pytest.raises(ValueError, match="speech sequence 1 has dimension 3, not 2"):
        hmjax.pack([rng.normal(size=(4, 2)), rng.normal(size=(4, 3))])


def test_bucket_keeps_a_few_significant_bits():
    for bits in (1, 3, 4):
        for n in range(1, 5000):
            b = bucket(n, bits)
            assert n <= b <= n * (1 + 2.0 ** (1 - bits))
            m = b >> max(b.bit_length() - bits, 0)
            assert m << max(b.bit_length() - bits, 0) == b  # at most `bits` significant bits
    assert [bucket(n, 3) for n in (7, 8, 9, 1800)] == [7, 8, 10, 2048]


def test_similar_data_sets_share_one_shape(rng):
    # The training parts of different CV folds: same length mix, slightly different sizes.
    # Without rounding, each would need its own number of lanes (one compilation each).
    shapes, lanes_needed = set(), set()
    for n in (3170, 3180, 3190, 3200, 3210, 3220):
        lengths = np.clip(rng.lognormal(np.log(420), 0.6, n), 60, 1800).astype(int)
        layout = plan_lanes(lengths)
        shapes.add((layout.lane_length, layout.num_lanes))
        lanes_needed.add(len(np.unique(layout.lane)))
        assert padding_fraction(layout) < 0.10
    assert len(shapes) <= 2 < len(lanes_needed)
