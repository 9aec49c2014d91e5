"""Broken model files a user will meet, shared by the model-file and `hmjax speak` tests:
``BAD_MODEL_FILES`` maps a case to how the file is made and what its error must say."""

import io
import json
import os
import struct
import zipfile
from pathlib import Path

import numpy as np

import hmjax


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


def model_parts(good) -> dict:
    """The entries of model file ``good``, its header parsed (to edit and write back)."""
    with np.load(good, allow_pickle=False) as data:
        parts = {k: data[k] for k in data.files}
    parts["header"] = json.loads(str(parts["header"]))
    return parts


def _edit(change):
    """A case made by ``change(parts)`` on the parts of a good model file."""

    def make(good, out):
        parts = model_parts(good)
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
    for name, shape in hmjax.jdbn.params.param_shapes(k, 6, 3).items():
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
