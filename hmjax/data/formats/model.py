"""Model files: ``.npz`` arrays plus a JSON header; never pickle.

A model file holds the six :class:`~hmjax.jdbn.params.JDBNParams` arrays and one ``header``
entry, a JSON string with the format name and version, the dimensions, the dtype and the
caller's metadata (by convention the feature normalisation goes in
``metadata["normalization"]``, so a model carries what its inputs must look like).

Reading trusts nothing in the file: the zip entries are read directly (no pickle), the
header is checked field by field, and each array's npy header (shape, dtype) is checked
against the JSON header and the entry's size before any of its data is read, so a damaged
or hostile file is a :class:`ModelFileError` naming the file and the problem, never a huge
allocation or a stray ``KeyError``.
"""

from __future__ import annotations

import json
import math
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from hmjax._util.files import atomic_file
from hmjax.jdbn.params import JDBNParams, check_params, make_params, param_shapes

__all__ = ["FORMAT", "FORMAT_VERSION", "ModelFileError", "load", "read_header", "save"]

FORMAT = "hmjax-jdbn"
FORMAT_VERSION = 1
_DIMS = ("num_states", "speech_dim", "head_dim")
# What zipfile raises on a damaged or foreign zip (RuntimeError: an encrypted entry). A
# compression method zipfile cannot read (a corrupt method field) is refused by _zip first.
_ZIP_ERRORS = (zipfile.BadZipFile, EOFError, OSError, RuntimeError, zlib.error)
_ZIP_METHODS = {zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA}
_MAX_DEFLATE_RATIO = 1032  # deflate cannot expand data more than this


class ModelFileError(ValueError):
    """A file that is not a readable model; ``str(err)`` is ``"<path>: <problem>"``."""

    def __init__(self, path, problem: str):
        super().__init__(f"{path}: {problem}")
        self.path = Path(path)
        self.problem = problem


def save(path, params: JDBNParams, metadata: dict | None = None) -> Path:
    """Write ``params`` and JSON-serialisable ``metadata`` to ``path`` (``.npz``), atomically.

    All arrays are stored with one float dtype (the header's ``dtype``). Returns the path
    written (``.npz`` is appended if missing).
    """
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    check_params(params, where=f"{path}: parameters to save")
    arrays = {name: np.asarray(value) for name, value in params._asdict().items()}
    dtype = np.result_type(*arrays.values(), np.float16)  # the widest float (ints promote)
    arrays = {name: value.astype(dtype, copy=False) for name, value in arrays.items()}
    header = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "num_states": int(arrays["initial_probs"].shape[0]),
        "speech_dim": int(arrays["speech_means"].shape[1]),
        "head_dim": int(arrays["head_means"].shape[1]),
        "dtype": str(dtype),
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
    """The checked JSON header of a model file.

    Raises:
        FileNotFoundError: no such file.
        ModelFileError: not a model file, another format version, or a malformed header.
    """
    path = Path(path)
    with _zip(path) as zf:
        return _header(path, zf)


def load(path) -> tuple[JDBNParams, dict]:
    """Read a model file written by :func:`save`; returns ``(params, metadata)``.

    Raises:
        FileNotFoundError: no such file.
        ModelFileError: (a ``ValueError``) anything else: a folder or a pipe, not a zip, a
            damaged zip entry, a malformed header (missing or mistyped fields, dimensions
            < 1), arrays missing, of another shape or dtype than the header says (complex
            and object arrays included), or invalid parameters (NaN/inf, probabilities that
            do not sum to one, covariances that are not positive definite).
    """
    path = Path(path)
    with _zip(path) as zf:
        header = _header(path, zf)
        missing = [f for f in JDBNParams._fields if f"{f}.npy" not in zf.namelist()]
        if missing:
            raise ModelFileError(path, f"model file lacks arrays {missing}")
        dtype = np.dtype(header["dtype"])
        shapes = param_shapes(*(header[d] for d in _DIMS))
        arrays = [_array(path, zf, f, shapes[f], dtype) for f in JDBNParams._fields]
    params = make_params(*arrays)
    try:
        check_params(params, where="invalid parameters")
    except ValueError as err:
        raise ModelFileError(path, str(err)) from None
    return params, header["metadata"]


@contextmanager
def _zip(path: Path) -> Iterator[zipfile.ZipFile]:
    """The open zip of ``path``; errors of the zip layer, here or in the block, become
    :class:`ModelFileError`."""
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such model file")
    if not path.is_file():  # a folder, or a pipe that would block the reader
        kind = "a folder" if path.is_dir() else "not a regular file"
        raise ModelFileError(path, f"is {kind}, not a model file")
    try:
        with zipfile.ZipFile(path) as zf:
            odd = [i for i in zf.infolist() if i.compress_type not in _ZIP_METHODS]
            if odd:
                raise ModelFileError(
                    path,
                    f"not an hmjax model file (entry {odd[0].filename!r} uses compression "
                    f"method {odd[0].compress_type}, which zipfile cannot read)",
                )
            yield zf
    except _ZIP_ERRORS as err:
        raise ModelFileError(path, f"not an hmjax model file (unreadable as .npz: {err})") from err


def _json_type(value) -> str:
    names = {dict: "object", list: "array", str: "string", bool: "boolean", type(None): "null"}
    return names.get(type(value), "number")


def _header(path: Path, zf: zipfile.ZipFile) -> dict:
    if "header.npy" not in zf.namelist():
        raise ModelFileError(path, "not an hmjax model file (no header entry)")

    def check(shape, dtype):
        if dtype.kind != "U" or shape != ():
            raise ModelFileError(
                path, f"not an hmjax model file (its header entry is a {dtype} array, not text)"
            )

    text = _entry(path, zf, "header", check)
    try:
        header = json.loads(str(text[()]))
    except (ValueError, RecursionError):
        raise ModelFileError(path, "not an hmjax model file (header is not JSON)") from None
    if not isinstance(header, dict):
        raise ModelFileError(
            path, f"not an hmjax model file (its header is a JSON {_json_type(header)})"
        )
    if header.get("format") != FORMAT:
        raise ModelFileError(path, f"not an hmjax model file (format {header.get('format')!r})")
    version = header.get("format_version")
    if type(version) is not int or version != FORMAT_VERSION:
        raise ModelFileError(
            path, f"model format version {version!r}; this hmjax reads version {FORMAT_VERSION}"
        )
    for name in _DIMS:
        if name not in header:
            raise ModelFileError(path, f"the header has no {name!r}")
        if type(header[name]) is not int or header[name] < 1:
            raise ModelFileError(
                path, f"header field {name} must be a positive integer, got {header[name]!r}"
            )
    dtype = header.get("dtype")
    try:
        real = isinstance(dtype, str) and np.dtype(dtype).kind == "f"
    except (TypeError, ValueError):
        real = False
    if not real:
        raise ModelFileError(
            path, f"header field dtype must name a real float dtype, got {dtype!r}"
        )
    if not isinstance(header.get("metadata"), dict):
        raise ModelFileError(
            path, f"header field metadata must be a JSON object, got {header.get('metadata')!r}"
        )
    return header


def _array(path: Path, zf: zipfile.ZipFile, name: str, shape: tuple, dtype: np.dtype):
    """Parameter array ``name``, refused unless it has ``shape`` and a float ``dtype``."""

    def check(got_shape, got_dtype):
        if got_dtype.hasobject:
            raise ModelFileError(path, f"{name} is an object array (it would need pickle)")
        if got_dtype.kind == "c":
            raise ModelFileError(path, f"{name} is complex ({got_dtype}); a model is real")
        if got_dtype.kind != "f" or got_dtype.itemsize != dtype.itemsize:
            raise ModelFileError(path, f"{name} has dtype {got_dtype}, the header says {dtype}")
        if got_shape != shape:
            raise ModelFileError(path, f"{name} has shape {got_shape}, the header says {shape}")

    return _entry(path, zf, name, check)


def _entry(path: Path, zf: zipfile.ZipFile, name: str, check) -> np.ndarray:
    """The array in entry ``name.npy``: its npy header is read first and passed to
    ``check(shape, dtype)``, and its data size must match the entry's, before the data is
    read (so a header claiming 10^12 floats allocates nothing)."""
    info = zf.getinfo(f"{name}.npy")
    ratio = 1 if info.compress_type == zipfile.ZIP_STORED else _MAX_DEFLATE_RATIO
    if (
        info.compress_size > path.stat().st_size
        or info.file_size > ratio * info.compress_size + 1024
    ):
        raise ModelFileError(path, f"{name}: impossible sizes in the zip directory (corrupt)")
    with zf.open(info) as f:
        try:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
            else:
                raise ValueError(f"npy format version {version}")
        except (ValueError, TypeError) as err:
            raise ModelFileError(path, f"{name} is not a readable npy array ({err})") from None
        check(shape, dtype)
        nbytes = math.prod(shape) * dtype.itemsize
        if f.tell() + nbytes != info.file_size:
            raise ModelFileError(
                path,
                f"{name} declares {nbytes} bytes of data, its entry holds "
                f"{info.file_size - f.tell()} (corrupt)",
            )
        data = f.read(nbytes + 1)  # reading to the end makes zipfile check the CRC
    if len(data) != nbytes:
        raise ModelFileError(path, f"{name}: {len(data)} of {nbytes} data bytes (truncated)")
    if nbytes == 0:
        return np.zeros(shape, dtype)
    return np.frombuffer(data, dtype).reshape(shape, order="F" if fortran else "C")
