"""Model files: round trip and clear errors for files that are not models."""

import json
import re
import zipfile

import numpy as np
import pytest
from helpers.bad_model_files import BAD_MODEL_FILES, bad_model_file, model_parts
from helpers.reference import random_params

import hmjax

pytestmark = pytest.mark.core  # strict dtype and rank promotion; rerun in float64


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
    header = hmjax.data.formats.model.read_header(path)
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


# --- bad input: every unreadable model file is a ValueError naming the file and the problem


@pytest.mark.parametrize("case", sorted(BAD_MODEL_FILES))
def test_bad_model_file_is_a_clear_value_error(tmp_path, params, case):
    path = bad_model_file(case, tmp_path, params)
    problem = BAD_MODEL_FILES[case][1]
    with pytest.raises(ValueError, match=re.escape(f"{path}: ") + ".*" + problem) as err:
        hmjax.load(path)
    assert isinstance(err.value, hmjax.data.formats.model.ModelFileError) and err.value.path == path
    assert re.search(problem, err.value.problem)


def test_missing_model_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match=re.escape(f"{tmp_path}/absent.npz: no such")):
        hmjax.load(tmp_path / "absent.npz")


def _load_or_clear_error(path):
    """``hmjax.load(path)``, or None if it raised a ValueError naming ``path``."""
    try:
        return hmjax.load(path)
    except ValueError as err:
        assert str(err).startswith(f"{path}: "), err
        return None


def test_every_flipped_byte_is_a_clear_error_or_harmless(tmp_path, params):
    """Flip each byte of a model file in turn: a ValueError naming the file, or (bytes the
    zip does not check: timestamps, attributes) exactly the saved model."""
    data = hmjax.save(tmp_path / "good.npz", params, {"a": 1}).read_bytes()
    path = tmp_path / "flipped.npz"
    refused = 0
    for at in range(len(data)):
        path.write_bytes(data[:at] + bytes([data[at] ^ 0xFF]) + data[at + 1 :])
        loaded = _load_or_clear_error(path)
        if loaded is None:
            refused += 1
            continue
        assert loaded[1] == {"a": 1}, at
        for a, b in zip(loaded[0], params, strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"byte {at}")
    assert refused > 0.7 * len(data)  # the CRC guards every array and the header


def test_every_truncation_is_a_clear_error(tmp_path, params):
    data = hmjax.save(tmp_path / "good.npz", params).read_bytes()
    path = tmp_path / "short.npz"
    for size in range(len(data)):
        path.write_bytes(data[:size])
        assert _load_or_clear_error(path) is None, size


def test_compressed_model_files_load(tmp_path, params):
    parts = model_parts(hmjax.save(tmp_path / "good.npz", params))
    parts["header"] = np.array(json.dumps(parts["header"]))
    np.savez_compressed(tmp_path / "small.npz", **parts)
    loaded, _ = hmjax.load(tmp_path / "small.npz")
    for a, b in zip(loaded, params, strict=True):
        np.testing.assert_array_equal(a, b)


def test_save_stores_one_float_dtype(tmp_path, params):
    mixed = params._replace(speech_means=np.asarray(params.speech_means, np.float64))
    path = hmjax.save(tmp_path / "mixed.npz", mixed)
    assert hmjax.data.formats.model.read_header(path)["dtype"] == "float64"
    with np.load(path) as data:
        assert {data[f].dtype for f in params._fields} == {np.dtype(np.float64)}
    hmjax.load(path)


def test_an_unknown_compression_method_is_a_bad_model_file(tmp_path, params):
    path = hmjax.save(tmp_path / "m.npz", params)
    data = bytearray(path.read_bytes())
    at = data.find(b"PK\x01\x02")  # the first central-directory entry; method at +10
    data[at + 10 : at + 12] = (99).to_bytes(2, "little")
    path.write_bytes(bytes(data))
    with pytest.raises(hmjax.data.formats.model.ModelFileError, match="compression method 99"):
        hmjax.load(path)
