"""Model files: round trip and clear errors for files that are not models."""

import json
import zipfile

import numpy as np
import pytest
from reference import random_params

import hmjax


@pytest.fixture
def params(rng):
    return hmjax.make_params(*random_params(rng, 4, 6, 3))


def test_round_trip(tmp_path, params):
    meta = {"normalization": {"mean": [1.0, 2.0], "std": [3.0]}, "corpus": "simulated"}
    path = hmjax.save(tmp_path / "model", params, meta)
    assert path.name == "model.npz"
    loaded, loaded_meta = hmjax.load(path)
    assert loaded_meta == meta
    for a, b in zip(loaded, params, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    header = hmjax.io.read_header(path)
    assert header["num_states"] == 4 and header["speech_dim"] == 6 and header["head_dim"] == 3
    # The file is a plain npz, readable without pickle by any numpy.
    with np.load(path, allow_pickle=False) as data:
        assert json.loads(str(data["header"]))["format"] == "hmjax-jdbn"


def test_not_a_model_file(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip at all")
    with pytest.raises(ValueError, match="junk.npz: not an hmjax model file"):
        hmjax.load(junk)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(ValueError, match="other.npz: not an hmjax model file \\(no header"):
        hmjax.load(other)
    with pytest.raises(FileNotFoundError, match="missing.npz"):
        hmjax.load(tmp_path / "missing.npz")


def test_object_arrays_are_refused_not_unpickled(tmp_path, params):
    path = tmp_path / "evil.npz"
    np.savez(path, header=np.array([{"format": "hmjax-jdbn"}], dtype=object))
    with pytest.raises(ValueError, match="evil.npz: not an hmjax model file"):
        hmjax.load(path)


def _rewrite(path, out, change_header=None, change_arrays=None):
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(str(arrays.pop("header")))
    if change_header:
        change_header(header)
    if change_arrays:
        change_arrays(arrays)
    np.savez(out, header=np.array(json.dumps(header)), **arrays)


def test_other_format_version(tmp_path, params):
    path = hmjax.save(tmp_path / "m.npz", params)
    _rewrite(path, tmp_path / "v2.npz", lambda h: h.update(format_version=2))
    with pytest.raises(
        ValueError, match="v2.npz: model format version 2; this hmjax reads version 1"
    ):
        hmjax.load(tmp_path / "v2.npz")


def test_wrong_shapes(tmp_path, params):
    path = hmjax.save(tmp_path / "m.npz", params)

    def drop_state(arrays):
        arrays["head_means"] = arrays["head_means"][:3]

    _rewrite(path, tmp_path / "bad.npz", change_arrays=drop_state)
    with pytest.raises(
        ValueError, match=r"bad.npz: head_means has shape \(3, 3\), the header says"
    ):
        hmjax.load(tmp_path / "bad.npz")


def test_invalid_parameters_are_refused(tmp_path, params):
    path = hmjax.save(tmp_path / "m.npz", params)

    def break_cov(arrays):
        arrays["speech_covs"] = arrays["speech_covs"].copy()
        arrays["speech_covs"][1] = -np.eye(6)

    _rewrite(path, tmp_path / "neg.npz", change_arrays=break_cov)
    with pytest.raises(ValueError, match=r"speech_covs of state\(s\) \[1\] are not positive"):
        hmjax.load(tmp_path / "neg.npz")
    bad = params._replace(initial_probs=params.initial_probs * 2)
    with pytest.raises(ValueError, match="initial_probs rows must be probabilities"):
        hmjax.save(tmp_path / "x.npz", bad)
    assert not (tmp_path / "x.npz").exists()


def test_metadata_must_be_json(tmp_path, params):
    with pytest.raises(ValueError, match="not JSON-serialisable"):
        hmjax.save(tmp_path / "m.npz", params, {"when": object()})
    assert [p.name for p in tmp_path.iterdir()] == []  # no partial file left


def test_saved_file_is_a_zip_with_only_arrays(tmp_path, params):
    path = hmjax.save(tmp_path / "m.npz", params)
    with zipfile.ZipFile(path) as z:
        assert sorted(z.namelist()) == sorted(f"{n}.npy" for n in ["header", *params._fields])
