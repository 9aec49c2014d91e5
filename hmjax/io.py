"""Model files: ``.npz`` arrays plus a JSON header; never pickle.

A model file holds the six :class:`~hmjax.params.JDBNParams` arrays and one ``header``
entry, a JSON string with the format name and version, the dimensions, the dtype and the
caller's metadata (by convention the feature normalisation goes in
``metadata["normalization"]``, so a model carries what its inputs must look like).
Files are read with ``allow_pickle=False``.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from hmjax.files import atomic_file
from hmjax.params import JDBNParams, check_params, make_params, param_shapes

FORMAT = "hmjax-jdbn"
FORMAT_VERSION = 1


def save(path, params: JDBNParams, metadata: dict | None = None) -> Path:
    """Write ``params`` and JSON-serialisable ``metadata`` to ``path`` (``.npz``), atomically.

    Returns the path written (``.npz`` is appended if missing).
    """
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    check_params(params, where=f"{path}: parameters to save")
    arrays = {name: np.asarray(value) for name, value in params._asdict().items()}
    header = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "num_states": int(arrays["initial_probs"].shape[0]),
        "speech_dim": int(arrays["speech_means"].shape[1]),
        "head_dim": int(arrays["head_means"].shape[1]),
        "dtype": str(arrays["speech_means"].dtype),
        "metadata": metadata or {},
    }
    try:
        text = json.dumps(header, allow_nan=False)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: metadata is not JSON-serialisable: {err}") from err
    with atomic_file(path) as f:
        np.savez(f, header=np.array(text), **arrays)
    return path


def read_header(path) -> dict:
    """The JSON header of a model file (raises ``ValueError`` if it is not one)."""
    with _open(path) as data:
        return _header(path, data)


def _open(path):
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such model file")
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as err:
        raise ValueError(f"{path}: not an hmjax model file (unreadable as .npz: {err})") from err


def _header(path, data) -> dict:
    if not isinstance(data, np.lib.npyio.NpzFile) or "header" not in data.files:
        raise ValueError(f"{path}: not an hmjax model file (no header entry)")
    try:
        header = json.loads(str(data["header"]))
    except (ValueError, TypeError) as err:
        raise ValueError(f"{path}: not an hmjax model file (header is not JSON)") from err
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ValueError(f"{path}: not an hmjax model file (format {header.get('format')!r})")
    if header.get("format_version") != FORMAT_VERSION:
        raise ValueError(
            f"{path}: model format version {header.get('format_version')}; this hmjax reads "
            f"version {FORMAT_VERSION}"
        )
    return header


def load(path) -> tuple[JDBNParams, dict]:
    """Read a model file written by :func:`save`; returns ``(params, metadata)``.

    Raises:
        ValueError: not a model file, another format version, or arrays whose shapes do not
            match the header or each other.
    """
    with _open(path) as data:
        header = _header(path, data)
        missing = [f for f in JDBNParams._fields if f not in data.files]
        if missing:
            raise ValueError(f"{path}: model file lacks arrays {missing}")
        arrays = {f: data[f] for f in JDBNParams._fields}
    expected = param_shapes(header["num_states"], header["speech_dim"], header["head_dim"])
    for name, shape in expected.items():
        if arrays[name].shape != shape:
            raise ValueError(
                f"{path}: {name} has shape {arrays[name].shape}, the header says {shape}"
            )
    params = make_params(*(arrays[f] for f in JDBNParams._fields))
    check_params(params, where=str(path))
    return params, header["metadata"]
