"""Model files: round trip and clear errors for files that are not models."""

import io
import json
import os
import re
import struct
import zipfile
from pathlib import Path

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


# --- bad input: every unreadable model file is a ValueError naming the file and the problem


def _npy(array=None, *, shape=None, dtype=None, data=None) -> bytes:
    """Bytes of an npy entry: ``array``, or a hand-made header (``shape``, ``dtype``) over
    ``data`` (whatever the header claims)."""
    buf = io.BytesIO()
    if array is not None:
        np.lib.format.write_array(buf, np.asarray(array), allow_pickle=True)
        return buf.getvalue()
    descr = np.lib.format.dtype_to_descr(np.dtype(dtype))
    np.lib.format.write_array_header_1_0(
        buf, {"descr": descr, "fortran_order": False, "shape": shape}
    )
    return buf.getvalue() + data


def _npy_version_3() -> bytes:
    entry = bytearray(_npy(shape=(4, 3), dtype="<f4", data=bytes(48)))
    entry[6] = 3  # the major version byte after the magic string
    return bytes(entry)


def _write_parts(path, parts: dict) -> None:
    """A zip of ``name.npy`` entries: a dict or str is the JSON header, bytes a raw entry."""
    with zipfile.ZipFile(path, "w") as z:
        for name, value in parts.items():
            if isinstance(value, dict | list | str):
                value = np.array(value if isinstance(value, str) else json.dumps(value))
            z.writestr(f"{name}.npy", value if isinstance(value, bytes) else _npy(value))


def _parts(good) -> dict:
    with np.load(good, allow_pickle=False) as data:
        parts = {k: data[k] for k in data.files}
    parts["header"] = json.loads(str(parts["header"]))
    return parts


def _edit(change):
    """A case made by ``change(parts)`` on the parts of a good model file."""

    def make(good, out):
        parts = _parts(good)
        change(parts)
        _write_parts(out, parts)

    return make


def _set(**fields):
    return _edit(lambda p: p["header"].update(fields))


def _drop_header(field):
    return _edit(lambda p: p["header"].pop(field))


def _array(name, value):
    return _edit(lambda p: p.update({name: value(p[name]) if callable(value) else value}))


def _raw(make_bytes):
    def make(good, out):
        out.write_bytes(make_bytes(good.read_bytes()))

    return make


def _flip_in(entry):
    """Flip one byte of ``entry``'s data (its CRC then fails)."""

    def flip(data: bytes) -> bytes:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            info = z.getinfo(f"{entry}.npy")
        # Local header: 30 bytes + name + extra, then the stored npy; flip its last byte.
        name_len, extra_len = struct.unpack_from("<HH", data, info.header_offset + 26)
        at = info.header_offset + 30 + name_len + extra_len + info.compress_size - 1
        return data[:at] + bytes([data[at] ^ 0x10]) + data[at + 1 :]

    return _raw(flip)


def _huge_sizes(data: bytes) -> bytes:
    """Claim 2 GB for the speech_covs entry in the zip's central directory."""
    name = b"speech_covs.npy"
    at = data.rindex(b"PK\x01\x02", 0, data.rindex(name))  # its central directory record
    return data[: at + 20] + struct.pack("<II", 2**31, 2**31) + data[at + 28 :]


def _short_data(parts):
    parts["speech_means"] = _npy(shape=(4, 6), dtype=np.float32, data=b"\0" * 48)


def _huge_npy(parts):
    """speech_covs claims 10^12 floats (4 TB): refused before allocating."""
    parts["speech_covs"] = _npy(shape=(10**12,), dtype=np.float32, data=b"\0" * 64)


def _huge_consistent(parts):
    """Header and every npy header agree on 10^6 states; the data is tiny."""
    k = 10**6
    parts["header"]["num_states"] = k
    for name, shape in hmjax.params.param_shapes(k, 6, 3).items():
        parts[name] = _npy(shape=shape, dtype=np.float32, data=b"\0" * 16)


def _put(name, index, number):
    def change(value):
        value = value.copy()
        value[index] = number
        return value

    return _array(name, change)


BAD_MODEL_FILES = {  # case -> (how the file is made, what the error says)
    # Not a zip, or a damaged one
    "empty": (_raw(lambda d: b""), r"not an hmjax model file \(unreadable as \.npz"),
    "random-bytes": (
        _raw(lambda d: np.random.default_rng(0).bytes(len(d))),
        r"not an hmjax model file \(unreadable",
    ),
    "truncated": (_raw(lambda d: d[: len(d) // 2]), r"not an hmjax model file \(unreadable"),
    "flipped-data-byte": (_flip_in("speech_means"), r"unreadable as \.npz: Bad CRC-32"),
    "flipped-header-byte": (_flip_in("header"), r"unreadable as \.npz: Bad CRC-32"),
    "zip-sizes-impossible": (_raw(_huge_sizes), r"speech_covs: impossible sizes"),
    "folder": (lambda good, out: out.mkdir(), "is a folder, not a model file"),
    "fifo": (lambda good, out: os.mkfifo(out), "is not a regular file, not a model file"),
    # The header
    "no-header": (_edit(lambda p: p.pop("header")), r"no header entry"),
    "header-not-json": (_edit(lambda p: p.update(header="{not json")), r"header is not JSON"),
    "header-json-list": (
        _edit(lambda p: p.update(header=[1, 2])),
        r"its header is a JSON array",
    ),
    "header-json-string": (
        _edit(lambda p: p.update(header=json.dumps("hmjax-jdbn"))),
        r"its header is a JSON string",
    ),
    "header-float-array": (
        _edit(lambda p: p.update(header=np.zeros(3))),
        r"its header entry is a float64 array, not text",
    ),
    "header-object-array": (
        _edit(lambda p: p.update(header=np.array([{"format": "hmjax-jdbn"}], dtype=object))),
        r"its header entry is a object array",
    ),
    "other-format": (_set(format="other"), r"not an hmjax model file \(format 'other'\)"),
    "format-version-string": (_set(format_version="1"), r"model format version '1'"),
    "format-version-true": (_set(format_version=True), r"model format version True"),
    "no-speech-dim": (_drop_header("speech_dim"), r"the header has no 'speech_dim'"),
    "num-states-string": (_set(num_states="4"), r"num_states must be a positive integer, got '4'"),
    "num-states-float": (_set(num_states=4.0), r"num_states must be a positive integer, got 4\.0"),
    "num-states-bool": (_set(num_states=True), r"num_states must be a positive integer, got True"),
    "speech-dim-zero": (_set(speech_dim=0), r"speech_dim must be a positive integer, got 0"),
    "head-dim-negative": (_set(head_dim=-3), r"head_dim must be a positive integer, got -3"),
    "dtype-complex": (_set(dtype="complex64"), r"dtype must name a real float dtype"),
    "dtype-nonsense": (_set(dtype="nonsense"), r"dtype must name a real float dtype"),
    "dtype-number": (_set(dtype=4), r"dtype must name a real float dtype, got 4"),
    "no-metadata": (_drop_header("metadata"), r"metadata must be a JSON object, got None"),
    "metadata-list": (_set(metadata=[1]), r"metadata must be a JSON object, got \[1\]"),
    # The arrays, against the header and each other
    "missing-array": (_edit(lambda p: p.pop("head_covs")), r"lacks arrays \['head_covs'\]"),
    "npy-claims-1e12-floats": (_edit(_huge_npy), r"speech_covs has shape \(1000000000000,\)"),
    "huge-but-consistent": (_edit(_huge_consistent), r"initial_probs declares 4000000 bytes"),
    "npy-data-short": (_edit(_short_data), r"speech_means declares 96 bytes of data, .* 48"),
    "npy-not-npy": (_array("head_means", b"not an npy entry"), r"head_means is not a readable"),
    "npy-version-3": (
        _array("head_means", _npy_version_3()),
        r"head_means is not a readable npy array \(npy format version \(3, 0\)\)",
    ),
    "complex-array": (
        _array("speech_means", lambda a: a + 1j),
        r"speech_means is complex \(complex64\)",
    ),
    "object-array": (
        _array("speech_means", lambda a: a.astype(object)),
        r"speech_means is an object array",
    ),
    "int-array": (_array("initial_probs", lambda a: (a > 0).astype(np.int32)), r"dtype int32"),
    "float64-under-float32-header": (
        _array("head_covs", lambda a: a.astype(np.float64)),
        r"head_covs has dtype float64, the header says float32",
    ),
    "covs-of-other-dim": (
        _array("speech_covs", lambda a: a[:, :5, :5]),
        r"speech_covs has shape \(4, 5, 5\), the header says \(4, 6, 6\)",
    ),
    "head-means-fewer-states": (
        _array("head_means", lambda a: a[:3]),
        r"head_means has shape \(3, 3\), the header says \(4, 3\)",
    ),
    # Values
    "nan-mean": (
        _put("speech_means", (0, 0), np.nan),
        r"invalid parameters: speech_means has non-finite",
    ),
    "inf-cov": (_put("head_covs", (1, 0, 0), np.inf), r"head_covs has non-finite"),
    "probs-not-summing": (
        _array("initial_probs", lambda a: a * 2),
        r"initial_probs rows must be probabilities",
    ),
    "cov-not-positive": (
        _array("speech_covs", lambda a: -a),
        r"speech_covs of state\(s\) \[0, 1, 2, 3\] are not positive definite",
    ),
}


def bad_model_file(case, folder, params) -> Path:
    """Make the broken model file of ``case`` in ``folder`` (from a float32 model, which the
    cases are written for, also when the tests run in float64)."""
    good = hmjax.save(
        folder / "good.npz", hmjax.JDBNParams(*(np.asarray(a, np.float32) for a in params))
    )
    make, _ = BAD_MODEL_FILES[case]
    path = folder / f"bad-{case}.npz"
    make(good, path)
    return path


@pytest.mark.parametrize("case", sorted(BAD_MODEL_FILES))
def test_bad_model_file_is_a_clear_value_error(tmp_path, params, case):
    path = bad_model_file(case, tmp_path, params)
    problem = BAD_MODEL_FILES[case][1]
    with pytest.raises(ValueError, match=re.escape(f"{path}: ") + ".*" + problem) as err:
        hmjax.load(path)
    assert isinstance(err.value, hmjax.io.ModelFileError) and err.value.path == path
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
    parts = _parts(hmjax.save(tmp_path / "good.npz", params))
    parts["header"] = np.array(json.dumps(parts["header"]))
    np.savez_compressed(tmp_path / "small.npz", **parts)
    loaded, _ = hmjax.load(tmp_path / "small.npz")
    for a, b in zip(loaded, params, strict=True):
        np.testing.assert_array_equal(a, b)


def test_save_stores_one_float_dtype(tmp_path, params):
    mixed = params._replace(speech_means=np.asarray(params.speech_means, np.float64))
    path = hmjax.save(tmp_path / "mixed.npz", mixed)
    assert hmjax.io.read_header(path)["dtype"] == "float64"
    with np.load(path) as data:
        assert {data[f].dtype for f in params._fields} == {np.dtype(np.float64)}
    hmjax.load(path)
