"""The units of a job, each writing its own parquet part: one state count of the validation
grid, one (seed, fold) of the cross-validation; finished units are skipped on a resume."""

from __future__ import annotations

import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from hmjax.protocol import results as results_io
from hmjax.protocol.data import (
    FeatureSet,
)
from hmjax.protocol.folds import pack_fold
from hmjax.protocol.grid import grid_rows
from hmjax.protocol.jobs import SWEEP_KEY, Failure, Job
from hmjax.protocol.runtime import code_version
from hmjax.protocol.score import scored_parts, table1_rows

__all__ = []


def _write(job: Job, rows: list[dict], corpus: str, stage: str, job_name: str, chash: str):
    frame = pd.DataFrame(rows)
    frame["corpus"] = corpus
    frame["fold_by"] = job.data.fold_rule
    return results_io.write_part(
        frame,
        job.results_dir,
        stage=stage,
        job=job_name,
        config_yaml=job.config_yaml(),
        config_hash=chash,
        code_version=code_version(),
    )


def _unit(job: Job, name: str, fn) -> Any:
    """Run one unit of work; on error record it (``_failed``, ``job.failures``) and go on."""
    try:
        return fn()
    except Exception as error:  # a batch job continues past a bad unit and reports it
        results_io.record_failure(job.results_dir, name, error)
        job.failures.append(Failure(name, f"{type(error).__name__}: {error}"))
        print(f"FAILED {name}: {type(error).__name__}: {error}")
        return None


def _grid_unit(job: Job, k: int, fold: int | None = None) -> str:
    split = "validation" if fold is None else f"test{fold}"
    return f"grid-{split}-K{k}-{job.config_hash(drop=(SWEEP_KEY,))}"


def _cv_unit(job: Job, seed: int, fold: int) -> str:
    return f"cv-seed{seed}-fold{fold}-{job.config_hash()}"


def _todo(job: Job, stage: str, units: Mapping[Any, str], chash: str) -> list:
    """The keys of ``units`` (key -> part name) still to run: all of them, or with
    ``job.resume`` those without a finished part of config ``chash`` (a missing, corrupt or
    foreign part is run again)."""
    if not job.resume:
        return list(units)
    todo, versions = [], set()
    for key, name in units.items():
        check = results_io.check_part(job.results_dir, stage, name, chash)
        if check.done:
            versions.update(check.code_versions)
            continue
        todo.append(key)
        if check.reason != "missing":
            print(f"resume: recomputing {stage}/{name}: {check.reason}")
    skipped = len(units) - len(todo)
    print(
        f"resume: {skipped} of {len(units)} {stage} unit(s) already written for config "
        f"{chash}, skipped" + (" (resume=false recomputes them)" if skipped else "")
    )
    others = sorted(versions - {code_version()})
    if others:
        print(f"resume: skipped parts were written by {', '.join(others)}, not {code_version()}")
    return todo


def run_grid(job: Job, fs: FeatureSet, states, *, fold: int | None = None) -> None:
    """The validation grid (or, with ``fold``, the grid on CV fold ``fold``); one part per
    K in ``states``. Failed units go to ``job.failures``."""
    import jax

    start = time.perf_counter()
    if fold is None:
        train, test = job.validation(fs)
        split, fold_label = "validation", -1
    else:
        folds = job.folds(fs)
        test = folds[fold]
        train = np.concatenate([f for i, f in enumerate(folds) if i != fold])
        split, fold_label = "test", fold
    conditions = job.eval.grid_conditions
    fd = pack_fold(job.prepare(fs, train, test), conditions)
    tests = scored_parts(fd, conditions, job.settings)  # shared by every state count
    job.timed("grid: normalise", start)
    chash = job.config_hash(drop=(SWEEP_KEY,))
    pending: list = []  # (name, future rows): scoring overlaps the next K's training

    def finish():
        name, rows = pending.pop(0)
        _unit(job, name, lambda: _write(job, rows.result(), fs.corpus, "grid", name, chash))

    with ThreadPoolExecutor(1) as executor:
        try:
            for k in tqdm(states, desc="grid (states)", disable=not job.launcher.progress):
                tick = time.perf_counter()
                name = _grid_unit(job, k, fold)

                def unit(k=k):
                    key = jax.random.key(job.train.seed + 1000 * k)
                    return grid_rows(
                        fd,
                        fold_label,
                        job.settings,
                        key,
                        k,
                        split=split,
                        executor=executor,
                        tests=tests,
                    )

                rows = _unit(job, name, unit)
                if rows is not None:
                    pending.append((name, rows))
                while len(pending) > 1:
                    finish()
                job.timed("grid: train + score", tick)
        finally:  # also when interrupted: keep the state counts already trained
            tick = time.perf_counter()
            while pending:
                finish()
            job.timed("grid: train + score", tick)


def run_cv(job: Job, fs: FeatureSet, wanted, choices=None):
    """Table 1's cross-validation of the ``(seed, fold)`` units ``wanted``: one part per
    unit; returns the example trajectories of the first that ran (failed units go to
    ``job.failures``)."""
    import jax

    folds = job.folds(fs)
    chash = job.config_hash()
    examples = None
    prepared: dict[int, object] = {}
    for seed, f in tqdm(wanted, desc="CV (seed, fold)", disable=not job.launcher.progress):
        name = _cv_unit(job, seed, f)

        def unit(seed=seed, f=f, name=name):
            tick = time.perf_counter()
            if f not in prepared:  # normalised once per fold, reused by every seed
                prepared.clear()
                train = np.concatenate([x for i, x in enumerate(folds) if i != f])
                prepared[f] = job.prepare(fs, train, folds[f])
            job.timed("cv: normalise", tick)
            tick = time.perf_counter()
            key = jax.random.key(job.train.seed + 1000 * seed + f)
            rows, ex = table1_rows(prepared[f], f, job.settings, key, choices, seed=seed)
            job.timed("cv: train + score", tick)
            _write(job, rows, fs.corpus, "cv", name, chash)
            return ex

        ex = _unit(job, name, unit)
        if ex is not None and examples is None:
            examples = ex
    return examples
