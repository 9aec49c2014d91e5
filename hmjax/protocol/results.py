"""Experiment results as hive-partitioned parquet parts: one atomic file per job, merged later.

Layout under a results directory::

    RESULTS/stage=<stage>/part-<job>.parquet   one file per Hydra job (long format)
    RESULTS/_failed/<job>.json                 the error of a job that failed (no part)

Each job writes its rows to a hidden temporary file in the target folder and renames it
into place (``os.replace``, atomic on POSIX), so a reader never sees a half-written part, a
rerun of the same job (same ``job`` id) replaces its own part instead of adding duplicates,
and a job that fails writes nothing but its ``_failed`` note, leaving every other part
intact. Nothing relies on Hydra's ``on_multirun_end`` (skipped after a failure): merging
is a separate, idempotent :func:`collect`. Readers (pyarrow datasets) skip names that
start with ``.`` or ``_``.

A rerun can resume instead: :func:`check_part` says whether a job's part is already there,
complete (it reads back in full) and of the same ``config_hash``, so the job can be skipped.

Rows are long format: one row per (condition, fold, seed, num_states, iteration, synthesis,
metric) and the columns of :data:`COLUMNS` (``bin``: the left edge of a histogram row's bin,
``level="histogram"``; NaN otherwise); the job's resolved config (YAML) and the code version are
stored in the file's schema metadata and as the ``config_hash`` / ``code_version`` columns.
"""

from __future__ import annotations

import hashlib
import json
import re
import traceback
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from hmjax._util.files import atomic_file, atomic_path

__all__ = [
    "COLUMNS",
    "PartCheck",
    "check_part",
    "collect",
    "job_id",
    "part_configs",
    "part_path",
    "read_parts",
    "record_failure",
    "write_part",
]

COLUMNS = (
    "stage",
    "corpus",
    "fold_by",
    "condition",
    "fold",
    "split",
    "num_states",
    "iteration",
    "seed",
    "synthesis",
    "metric",
    "bin",
    "value",
    "level",
    "utterance",
    "voice",
    "job",
    "config_hash",
    "code_version",
)
_PARTITION = "stage"


def job_id(identity: Mapping | str) -> str:
    """A stable, filename-safe id of a job from what identifies it (e.g. its overrides)."""
    text = identity if isinstance(identity, str) else json.dumps(identity, sort_keys=True)
    slug = re.sub(r"[^A-Za-z0-9_.=-]+", "_", text)[:60].strip("_") or "job"
    return f"{slug}-{hashlib.sha256(text.encode()).hexdigest()[:10]}"


def part_path(results_dir: str | Path, stage: str, job: str) -> Path:
    """Where the part of ``job`` in ``stage`` lives."""
    return Path(results_dir) / f"{_PARTITION}={stage}" / f"part-{job}.parquet"


def write_part(
    rows: pd.DataFrame,
    results_dir: str | Path,
    *,
    stage: str,
    job: str,
    config_yaml: str = "",
    config_hash: str | None = None,
    code_version: str = "",
) -> Path:
    """Write one job's rows atomically (temp file + rename), replacing its previous part.

    Args:
        rows: long-format rows (at least ``condition, fold, num_states, iteration, metric,
            value, corpus``); missing optional columns are added empty.
        results_dir: the hive-partitioned results root.
        stage: partition (``"cv"`` for Table 1, ``"grid"`` for the sweep).
        job: the job's id (:func:`job_id`).
        config_yaml: resolved config, stored in the schema metadata.
        config_hash: the ``config_hash`` column (default: a hash of ``config_yaml``); jobs
            of one experiment that differ only in a multirun axis should share it.
        code_version: stored in the metadata and as a column.

    Returns:
        The part's path.
    """
    required = {"condition", "fold", "num_states", "iteration", "metric", "value", "corpus"}
    missing = required - set(rows.columns)
    if missing:
        raise ValueError(f"result rows lack columns {sorted(missing)}")
    frame = rows.copy()
    frame["job"] = job
    frame["config_hash"] = config_hash or hashlib.sha256(config_yaml.encode()).hexdigest()[:12]
    frame["code_version"] = code_version
    defaults = {
        "split": "test",
        "level": "fold",
        "utterance": "",
        "voice": "",
        "fold_by": "",
        "seed": 0,
        "synthesis": "",
        "bin": float("nan"),
    }
    for column, default in defaults.items():
        if column not in frame:
            frame[column] = default
    frame = frame.drop(columns=[_PARTITION], errors="ignore")
    ordered = [c for c in COLUMNS if c in frame] + [c for c in frame if c not in COLUMNS]
    table = pa.Table.from_pandas(frame[ordered], preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta.update(
        {b"hmjax.config": config_yaml.encode(), b"hmjax.code_version": code_version.encode()}
    )
    table = table.replace_schema_metadata(meta)
    target = part_path(results_dir, stage, job)
    with atomic_file(target, fsync=True) as handle:
        pq.write_table(table, handle)
    failed = Path(results_dir) / "_failed" / f"{job}.json"
    failed.unlink(missing_ok=True)  # a successful rerun clears an old failure note
    return target


def record_failure(results_dir: str | Path, job: str, error: BaseException) -> Path:
    """Note a failed job under ``_failed/`` (atomically); its old part, if any, is kept."""
    folder = Path(results_dir) / "_failed"
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{job}.json"
    text = json.dumps(
        {
            "job": job,
            "error": f"{type(error).__name__}: {error}",
            "traceback": "".join(traceback.format_exception(error)),
        },
        indent=2,
    )
    with atomic_file(target, "w") as handle:
        handle.write(text)
    return target


class PartCheck(NamedTuple):
    """Whether a job's part is finished (:func:`check_part`).

    Attributes:
        done: the part reads back in full, has rows, and every row has the config hash.
        reason: why it is not done (``missing``, ``unreadable ...``, ...); ``""`` if done.
        code_versions: the ``code_version`` values of its rows (when done).
    """

    done: bool
    reason: str
    code_versions: tuple[str, ...] = ()


def check_part(results_dir: str | Path, stage: str, job: str, config_hash: str) -> PartCheck:
    """Is the part of ``job`` in ``stage`` finished for ``config_hash``?

    The whole file is read (a truncated or corrupt file fails here; parts are small), so a
    resumed run skips only parts :func:`collect` will read.
    """
    path = part_path(results_dir, stage, job)
    if not path.is_file():
        return PartCheck(False, "missing")
    try:
        table = pq.read_table(path)
    except Exception as error:  # truncated, corrupt or foreign
        return PartCheck(False, f"unreadable parquet part ({type(error).__name__}: {error})")
    if table.num_rows == 0:
        return PartCheck(False, "no rows")
    if "config_hash" not in table.column_names:
        return PartCheck(False, "no config_hash column")
    hashes = set(table.column("config_hash").to_pylist())
    if hashes != {config_hash}:
        return PartCheck(False, f"config_hash {sorted(map(str, hashes))} is not {config_hash}")
    versions = (
        table.column("code_version").to_pylist() if "code_version" in table.column_names else []
    )
    return PartCheck(True, "", tuple(sorted(set(map(str, versions)))))


def read_parts(results_dir: str | Path) -> tuple[pd.DataFrame, list[tuple[str, str]]]:
    """Read every part; returns ``(rows, problems)`` where problems are (file, reason).

    An unreadable part is reported and skipped, never fatal; failed jobs recorded under
    ``_failed/`` are reported too.
    """
    root = Path(results_dir)
    frames, problems = [], []
    for path in sorted(root.glob(f"{_PARTITION}=*/part-*.parquet")):
        try:
            frame = pq.read_table(path).to_pandas()
        except Exception as error:  # a corrupt or foreign file
            problems.append((str(path), f"unreadable parquet part: {error}"))
            continue
        frame.insert(0, _PARTITION, path.parent.name.split("=", 1)[1])
        frames.append(frame)
    for note in sorted((root / "_failed").glob("*.json")):
        try:
            problems.append((str(note), json.loads(note.read_text())["error"]))
        except (OSError, ValueError, KeyError) as error:
            problems.append((str(note), f"unreadable failure note: {error}"))
    if not frames:
        return pd.DataFrame(columns=list(COLUMNS)), problems
    return pd.concat(frames, ignore_index=True), problems


def part_configs(results_dir: str | Path, stage: str) -> dict[str, dict]:
    """``{config_hash: resolved config}`` of the parts of ``stage``, from their metadata
    (one part per configuration is read; unreadable parts are skipped)."""
    import yaml

    out: dict[str, dict] = {}
    for path in sorted(Path(results_dir).glob(f"{_PARTITION}={stage}/part-*.parquet")):
        try:
            meta = pq.read_schema(path).metadata or {}
            chash = set(pq.read_table(path, columns=["config_hash"]).column(0).to_pylist())
        except Exception:  # a corrupt part: read_parts reports it
            continue
        for h in chash - set(out):
            out[h] = yaml.safe_load(meta.get(b"hmjax.config", b"{}").decode()) or {}
    return out


def collect(results_dir: str | Path, out: str | Path | None = None) -> pd.DataFrame:
    """Merge all parts into one DataFrame (and, with ``out``, one parquet file, atomically).

    Idempotent: parts are the source of truth; ``out`` is rewritten from them each time.
    """
    rows, problems = read_parts(results_dir)
    for name, reason in problems:
        print(f"collect: {name}: {reason}")
    if out is not None:
        with atomic_path(out) as tmp:
            rows.to_parquet(tmp, index=False)
    return rows
