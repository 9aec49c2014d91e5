"""The protocol as jobs: load data, run the grid or the CV folds, write parts, render reports.

Entry points (the Hydra apps in ``experiments/`` are thin wrappers around them):

- :func:`reproduce` (``experiments/reproduce.py``): Table 1 by cross-validation; also the
  validation grid when ``eval.grid`` is on or ``model.select=grid``.
- :func:`sweep` (``experiments/sweep.py``): one state count of the Figure 2 grid per job.
- :func:`render` (``experiments/collect.py``): merge parts, write ``table1.md`` and figures.
- :func:`run_demo`: what ``make demo`` runs (``hmjax demo``).

Every unit of work (a CV fold, a grid state count) writes its own part atomically
(:mod:`hmjax.results`); a unit that fails is recorded under ``results/_failed`` and the job
goes on with the others, then exits non-zero naming them.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from hmjax import results as results_io
from hmjax.protocol.conditions import Settings, grid_rows, table1_rows
from hmjax.protocol.config import (
    AdaptConfig,
    DataConfig,
    EvalConfig,
    FeaturesConfig,
    LauncherConfig,
    ModelConfig,
    TrainConfig,
)
from hmjax.protocol.data import FeatureSet, load_feature_set, simulate_feature_set
from hmjax.protocol.folds import make_folds, prepare_fold, validation_split
from hmjax.protocol.report import (
    figure2,
    select_from_grid,
    table1,
    trajectory_figure,
    utterance_table,
)
from hmjax.protocol.runtime import code_version, setup_jax

__all__ = ["Job", "load_data", "render", "reproduce", "run_demo", "sweep"]


@dataclass
class Job:
    """Everything a protocol job needs, built from a Hydra config or by hand.

    Attributes:
        output_dir: ``DIR`` of the output contract (``DIR/results``, ``DIR/table1.md``,
            ``DIR/figures``).
        config: the resolved config as a plain dict (stored with every part).
        grid: also run the validation grid in :func:`reproduce` (for Figure 2).
        stages: timings in seconds, filled while running.
    """

    data: DataConfig = field(default_factory=DataConfig)
    features: FeaturesConfig = field(default_factory=FeaturesConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    adapt: AdaptConfig = field(default_factory=AdaptConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    launcher: LauncherConfig = field(default_factory=LauncherConfig)
    output_dir: str = "outputs/reproduce"
    data_dir: str = "outputs/data"
    config: dict = field(default_factory=dict)
    grid: bool = False
    stages: dict = field(default_factory=dict)

    @classmethod
    def from_hydra(cls, cfg) -> Job:
        """Instantiate every stage group of a composed config."""
        from hydra.utils import instantiate
        from omegaconf import OmegaConf

        groups = {
            name: instantiate(cfg[name], _convert_="all")
            for name in ("data", "features", "model", "train", "adapt", "eval", "launcher")
        }
        return cls(
            **groups,
            output_dir=str(cfg.paths.output_dir),
            data_dir=str(cfg.paths.data_dir),
            config=OmegaConf.to_container(cfg, resolve=True),
            grid=bool(cfg.get("grid", False)),
        )

    @property
    def settings(self) -> Settings:
        return Settings(self.model, self.train, self.adapt, self.eval, self.launcher.progress)

    @property
    def results_dir(self) -> Path:
        return Path(self.output_dir) / "results"

    def config_hash(self, *, drop: tuple[str, ...] = ()) -> str:
        """Hash of the experiment's stage settings (the instantiated groups, so a Hydra job
        and a hand-built :class:`Job` agree), without paths, launcher, ``eval.fold``,
        ``model.grid_states`` and the dotted keys in ``drop`` (multirun axes)."""
        cfg = {
            k: _plain(getattr(self, k))
            for k in ("data", "features", "model", "train", "adapt", "eval")
        }
        cfg = json.loads(json.dumps(cfg, default=str))
        cfg["eval"].pop("fold", None)
        cfg["model"].pop("grid_states", None)
        cfg["features"].pop("num_workers", None)  # speed only
        for dotted in drop:
            group, key = dotted.split(".")
            cfg.get(group, {}).pop(key, None)
        return hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()[:12]

    def config_yaml(self) -> str:
        from omegaconf import OmegaConf

        cfg = self.config or {
            k: _plain(getattr(self, k))
            for k in ("data", "features", "model", "train", "adapt", "eval")
        }
        return OmegaConf.to_yaml(OmegaConf.create(json.loads(json.dumps(cfg, default=str))))

    def timed(self, name: str, start: float) -> None:
        self.stages[name] = self.stages.get(name, 0.0) + time.perf_counter() - start


def _plain(obj):
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(obj).items()}


# ---- data ---------------------------------------------------------------------------


def load_data(job: Job) -> FeatureSet:
    """The job's :class:`FeatureSet` (generating the SIMULATED demo corpus if needed)."""
    d, f = job.data, job.features
    progress = job.launcher.progress
    if d.source == "simulated_features":
        fs = simulate_feature_set(d.seed, num_utterances=d.num_utterances, median_s=d.median_s)
        if d.label:
            fs.corpus = d.label
        return fs
    root = Path(d.root) if d.root else Path(job.data_dir) / "demo-corpus"
    if d.source == "demo":
        ensure_demo_corpus(root, d.minutes, d.seed, num_workers=f.num_workers, progress=progress)
    return load_feature_set(
        root,
        d.parallel_root,
        voices=d.voices or None,
        cache_dir=f.cache_dir,
        corpus_label=d.label,
        num_workers=f.num_workers,
        progress=progress,
    )


def ensure_demo_corpus(
    root: Path, minutes: float, seed: int, *, num_workers=None, progress=True
) -> None:
    """Generate the SIMULATED demo corpus at ``root`` unless a complete one with the same
    settings is there (its manifest says so)."""
    from hmjax.corpus.demo import MANIFEST, generate_demo_corpus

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


# ---- jobs -----------------------------------------------------------------------------


def _write(job: Job, rows: list[dict], corpus: str, stage: str, job_name: str, chash: str):
    frame = pd.DataFrame(rows)
    frame["corpus"] = corpus
    return results_io.write_part(
        frame,
        job.results_dir,
        stage=stage,
        job=job_name,
        config_yaml=job.config_yaml(),
        config_hash=chash,
        code_version=code_version(),
    )


def _unit(job: Job, name: str, fn, failures: list) -> Any:
    """Run one unit of work; on error record it (``_failed``) and go on."""
    try:
        return fn()
    except Exception as error:  # a batch job continues past a bad unit and reports it
        results_io.record_failure(job.results_dir, name, error)
        failures.append((name, f"{type(error).__name__}: {error}"))
        print(f"FAILED {name}: {type(error).__name__}: {error}")
        return None


def run_grid(job: Job, fs: FeatureSet, states=None, *, fold: int | None = None) -> list[str]:
    """The validation grid (or, with ``fold``, the grid on CV fold ``fold``); one part per K.

    Returns the failures.
    """
    import jax

    start = time.perf_counter()
    if fold is None:
        train, test = validation_split(fs, job.eval.validation_fraction, job.train.seed)
        split, fold_label = "validation", -1
    else:
        folds = make_folds(fs, job.eval.num_folds)
        test = folds[fold]
        train = np.concatenate([f for i, f in enumerate(folds) if i != fold])
        split, fold_label = "test", fold
    fd = prepare_fold(fs, train, test)
    job.timed("grid: normalise", start)
    chash = job.config_hash(drop=("model.num_states",))
    states = list(states if states is not None else job.model.grid_states)
    failures: list = []
    pending: list = []  # (name, future rows): scoring overlaps the next K's training

    def finish():
        name, rows = pending.pop(0)
        _unit(
            job, name, lambda: _write(job, rows.result(), fs.corpus, "grid", name, chash), failures
        )

    with ThreadPoolExecutor(1) as executor:
        for k in tqdm(states, desc="grid (states)", disable=not job.launcher.progress):
            tick = time.perf_counter()
            name = f"grid-{split}{'' if fold is None else fold}-K{k}-{chash}"

            def unit(k=k):
                key = jax.random.key(job.train.seed + 1000 * k)
                return grid_rows(
                    fd, fold_label, job.settings, key, k, split=split, executor=executor
                )

            rows = _unit(job, name, unit, failures)
            if rows is not None:
                pending.append((name, rows))
            while len(pending) > 1:
                finish()
            job.timed("grid: train + score", tick)
        tick = time.perf_counter()
        while pending:
            finish()
        job.timed("grid: train + score", tick)
    return failures


def run_cv(job: Job, fs: FeatureSet, choices=None) -> tuple[list, dict]:
    """Table 1's cross-validation: one part per fold; returns (failures, examples)."""
    import jax

    folds = make_folds(fs, job.eval.num_folds)
    wanted = range(job.eval.num_folds) if job.eval.fold is None else [job.eval.fold]
    chash = job.config_hash()
    failures, examples = [], {}
    for f in tqdm(wanted, desc="CV folds", disable=not job.launcher.progress):
        name = f"cv-fold{f}-{chash}"

        def unit(f=f, name=name):
            tick = time.perf_counter()
            train = np.concatenate([x for i, x in enumerate(folds) if i != f])
            fd = prepare_fold(fs, train, folds[f])
            job.timed("cv: normalise", tick)
            tick = time.perf_counter()
            rows, ex = table1_rows(fd, f, job.settings, jax.random.key(job.train.seed + f), choices)
            job.timed("cv: train + score", tick)
            _write(job, rows, fs.corpus, "cv", name, chash)
            return ex

        ex = _unit(job, name, unit, failures)
        if ex and not examples:
            examples = ex
    return failures, examples


def render(job: Job, examples: Mapping | None = None, *, quiet: bool = False) -> str | None:
    """Merge parts of this configuration; write ``table1.md`` and ``figures/*.png``.

    Returns the Table 1 text (``None`` when there are no CV rows yet).
    """
    out = Path(job.output_dir)
    rows, problems = results_io.read_parts(job.results_dir)
    for name, reason in problems:
        print(f"results: {name}: {reason}")
    if rows.empty:
        return None
    results_io.collect(job.results_dir, out / "results.parquet")
    text = None
    cv = rows[(rows.stage == "cv") & (rows.config_hash == job.config_hash())]
    grid = rows[
        (rows.stage == "grid") & (rows.config_hash == job.config_hash(drop=("model.num_states",)))
    ]
    corpus = ", ".join(sorted(set(rows.corpus)))
    chosen = None
    if not grid.empty:
        chosen = (
            select_from_grid(grid[grid.split == "validation"])
            if job.model.select == "grid"
            else {
                "M1": (job.model.num_states, job.train.num_iters),
                "C2": (job.model.c2_num_states, job.train.c2_num_iters),
                "C3-1": (job.model.num_states, job.adapt.c31_iters),
                "C3-2": (job.model.num_states, job.adapt.c32_iters),
            }
        )
        val = grid[grid.split == "validation"]
        figure2(
            val if not val.empty else grid,
            out / "figures" / "figure2.png",
            corpus=corpus,
            chosen=chosen,
        )
    if not cv.empty:
        text = table1(cv, corpus) + utterance_table(cv)
        if chosen and job.model.select == "grid":
            text += (
                "\nSelected on the validation grid: "
                + ", ".join(f"{c} K={k} iter={i}" for c, (k, i) in chosen.items())
                + "\n"
            )
        (out / "table1.md").write_text(text)
        if not quiet:
            print(text)
    if examples:
        trajectory_figure(examples, out / "figures" / "trajectories.png", corpus=corpus)
    return text


def reproduce(job: Job) -> int:
    """Table 1 (and with ``grid``/``model.select=grid`` the validation grid first)."""
    t0 = time.perf_counter()
    setup_jax(job.launcher)
    tick = time.perf_counter()
    fs = load_data(job)
    job.timed("load features", tick)
    print(fs.summary())
    failures = []
    choices = None
    if job.grid or job.model.select == "grid":
        failures += run_grid(job, fs)
        if job.model.select == "grid":
            rows, _ = results_io.read_parts(job.results_dir)
            chash = job.config_hash(drop=("model.num_states",))
            grid = (
                rows[
                    (rows.stage == "grid")
                    & (rows.config_hash == chash)
                    & (rows.split == "validation")
                ]
                if not rows.empty
                else rows
            )
            choices = select_from_grid(grid) if not grid.empty else None
            print(f"grid selection: {choices}")
    f2, examples = run_cv(job, fs, choices)
    failures += f2
    tick = time.perf_counter()
    render(job, examples)
    job.timed("reports", tick)
    job.stages["total"] = time.perf_counter() - t0
    print("stage times (s): " + ", ".join(f"{k} {v:.1f}" for k, v in job.stages.items()))
    if failures:
        print(f"{len(failures)} unit(s) failed (see {job.results_dir / '_failed'}):")
        for name, reason in failures:
            print(f"  {name}: {reason}")
        return 1
    return 0


def sweep(job: Job) -> int:
    """One job of the Figure 2 sweep: ``model.num_states`` on the validation split, or on
    CV fold ``eval.fold`` when set."""
    setup_jax(job.launcher)
    fs = load_data(job)
    failures = run_grid(job, fs, [job.model.num_states], fold=job.eval.fold)
    render(job, quiet=True)
    for name, reason in failures:
        print(f"FAILED {name}: {reason}")
    return 1 if failures else 0


def run_demo(
    out_dir: str | Path = "outputs/demo",
    *,
    minutes: float = 30.0,
    seed: int = 0,
    data_dir: str | Path = "outputs/data",
    grid: bool = True,
    progress: bool = True,
) -> int:
    """``make demo``: the five conditions with 5-fold CV on the SIMULATED demo corpus.

    Generates the demo corpus (``data_dir/demo-corpus``, ``minutes`` of audio, with its
    parallel corpus of the default espeak voices) unless it is there, runs the validation
    grid (Figure 2: K = 8-26 step 2 x 1-6 EM iterations, 1-6 MAP iterations) and Table 1 with the
    paper's settings, prints Table 1 and writes ``out_dir/results/``, ``table1.md`` and
    ``figures/*.png``. Returns the exit status.
    """
    job = Job(
        data=DataConfig(
            source="demo", root=str(Path(data_dir) / "demo-corpus"), minutes=minutes, seed=seed
        ),
        launcher=LauncherConfig(progress=progress),
        output_dir=str(out_dir),
        data_dir=str(data_dir),
        grid=grid,
    )
    status = reproduce(job)
    print(f"results: {Path(out_dir).resolve()} (SIMULATED corpus; not IEMOCAP)")
    return status
