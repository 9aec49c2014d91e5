"""A job's data: the feature set of its corpus (the SIMULATED demo corpus generated on first
use), checked against what the job needs, with its excluded utterances written out."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pandas as pd

from hmjax.data.formats.names import safe_name
from hmjax.protocol.data import (
    FeatureSet,
    load_feature_set,
    merge_feature_sets,
    simulate_feature_set,
)
from hmjax.protocol.jobs import InputError, Job

__all__ = ["check_data", "load_data", "write_excluded"]


def load_data(job: Job) -> FeatureSet:
    """The job's :class:`FeatureSet` (generating the SIMULATED demo corpus if needed).

    Raises:
        InputError: the corpus folder is missing or empty, its parallel corpus is missing,
            or no utterance is usable.
    """
    d, f = job.data, job.features
    progress = job.launcher.progress
    if d.source == "simulated_features":
        fs = simulate_feature_set(d.seed, num_utterances=d.num_utterances, median_s=d.median_s)
        if d.label:
            fs.corpus = d.label
        return fs
    roots = [Path(r) for r in d.roots] or [Path(job.data_dir) / "demo-corpus"]
    if not d.parallel and set(job.eval.conditions) - {"M1"}:
        raise InputError(
            "data.parallel=false (natural speech only): only M1 and the baselines can run; "
            f"set eval.conditions=[M1] (got {list(job.eval.conditions)})"
        )
    sets = []
    for root in roots:
        if d.source == "demo":
            ensure_demo_corpus(
                root, d.minutes, d.seed, num_workers=f.num_workers, progress=progress
            )
        elif not root.is_dir():
            raise InputError(f"data.root={root}: no such corpus folder")
        elif d.source == "folder" and not any(root.glob("*.wav")):
            raise InputError(f"data.root={root}: the corpus is empty (no NAME.wav files)")
        cache = f.cache_dir
        if cache is None and not d.parallel:  # the corpus folder may be read-only
            cache = Path(job.data_dir) / "features-cache" / safe_name(root.resolve().as_posix())
        elif cache is not None and len(roots) > 1:
            cache = Path(cache) / root.name
        try:
            sets.append(
                load_feature_set(
                    root,
                    d.parallel_root,
                    layout="folder" if d.source == "demo" else d.source,
                    reader_options=d.reader,
                    sessions=d.sessions,
                    max_utterances=None if len(roots) > 1 else d.max_utterances,
                    voices=d.voices or None,
                    cache_dir=cache,
                    corpus_label=d.label,
                    num_workers=f.num_workers,
                    progress=progress,
                    parallel=d.parallel,
                )
            )
        except (FileNotFoundError, ValueError) as error:  # missing parts, nothing usable
            raise InputError(f"data.root={root}: {error}") from error
    if len(sets) == 1:
        return sets[0]
    try:
        return merge_feature_sets(sets, label=d.label or "+".join(r.name for r in roots))
    except ValueError as error:
        raise InputError(f"data.root={[str(r) for r in roots]}: {error}") from error


def check_data(job: Job, fs: FeatureSet, *, validation: bool, folds: bool) -> None:
    """Raise :class:`InputError` if ``fs`` cannot give the job's splits: the validation
    split (two speakers at least) and/or ``eval.num_folds`` speaker-disjoint folds."""
    if not len(fs):
        raise InputError(f"{fs.corpus}: no utterances")
    if validation:
        try:
            job.validation(fs)
        except ValueError as error:
            raise InputError(f"validation split of {fs.corpus}: {error}") from error
    if folds:
        try:
            count = len(job.folds(fs))
        except ValueError as error:
            what = f"data.folds={job.data.fold_rule}, eval.num_folds={job.eval.num_folds}"
            raise InputError(f"{what}: {error}") from error
        if count != job.num_folds(fs):  # a listed session without usable utterances
            raise InputError(
                f"data.sessions={list(job.data.sessions)}: only {sorted(set(fs.sessions))} "
                "have usable utterances (see excluded.csv)"
            )
        if job.eval.fold is not None and job.eval.fold >= count:
            raise InputError(f"eval.fold={job.eval.fold}: the corpus has {count} folds")


def write_excluded(job: Job, fs: FeatureSet) -> Path:
    """``OUTPUT/excluded.csv``: every utterance or file left out while loading, and why."""
    from hmjax._util.errors import reason_category
    from hmjax._util.files import atomic_path

    frame = pd.DataFrame(fs.excluded, columns=["item", "reason"])
    frame.insert(1, "category", [reason_category(r) for r in frame.reason])
    path = Path(job.output_dir) / "excluded.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False)
    print(f"{len(frame)} excluded utterance(s)/file(s) with their reasons: {path}")
    return path


def ensure_demo_corpus(
    root: Path, minutes: float, seed: int, *, num_workers=None, progress=True
) -> None:
    """Generate the SIMULATED demo corpus at ``root`` unless a complete one with the same
    settings is there (its manifest says so)."""
    from hmjax.data.simulated import MANIFEST, generate_demo_corpus

    manifest = root / MANIFEST
    if manifest.is_file():
        try:
            m = json.loads(manifest.read_text())
        except ValueError:
            m = {}
        if (
            m.get("complete")
            and m.get("seed") == seed
            and float(m.get("minutes", -1)) == float(minutes)
            and (root / "parallel").is_dir()
        ):
            return
        overwrite = True
    else:
        overwrite = False
    print(f"generating the SIMULATED demo corpus in {root} ({minutes:g} min, seed {seed})")
    generate_demo_corpus(
        root, minutes, seed, overwrite=overwrite, num_workers=num_workers, progress=progress
    )


def _load(job: Job) -> FeatureSet:
    tick = time.perf_counter()
    fs = load_data(job)
    job.timed("load features", tick)
    print(fs.summary())
    write_excluded(job, fs)
    return fs
