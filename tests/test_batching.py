"""Packing ragged sequences into lanes."""

import numpy as np
import pytest

import hmjax
from hmjax.batching import padding_fraction, plan_lanes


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
