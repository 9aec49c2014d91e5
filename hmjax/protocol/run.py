"""The protocol as jobs: load data, run the grid or the CV folds, write parts, render reports.

Entry points (the Hydra apps in ``experiments/`` are thin wrappers around them):

- :func:`reproduce` (``experiments/reproduce.py``): Table 1 by cross-validation; also the
  validation grid when ``eval.grid`` is on or ``model.select=grid``.
- :func:`sweep` (``experiments/sweep.py``): one state count of the Figure 2 grid per job.
- :func:`render` (``experiments/collect.py``): merge parts, write ``table1.md`` and figures.
- :func:`run_demo`: what ``make demo`` runs (``hmjax demo``).

Every unit of work (a CV fold, a grid state count) writes its own part atomically
(:mod:`hmjax.protocol.results`); a unit that fails is recorded under ``results/_failed`` and the job
goes on with the others, then exits non-zero naming them. With ``Job.resume`` (the apps'
default, ``resume=true``) a unit whose part is already finished for the same config hash
is skipped (:func:`hmjax.protocol.results.check_part`), so a killed run or sweep picks up where it
stopped; the code version is not part of that identity (it is recorded in every row, and
a skipped part of another code version is pointed out). Bad input that no unit can run
with (a missing corpus, more folds than speakers) raises :class:`InputError` before any
work starts.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from hmjax.data.formats.names import safe_name
from hmjax.protocol import results as results_io
from hmjax.protocol.config import (
    AdaptConfig,
    BaselinesConfig,
    ConditionsConfig,
    DataConfig,
    EvalConfig,
    FeaturesConfig,
    LauncherConfig,
    ModelConfig,
    Settings,
    TrainConfig,
)
from hmjax.protocol.data import (
    FeatureSet,
    load_feature_set,
    merge_feature_sets,
    simulate_feature_set,
)
from hmjax.protocol.figures import figure2, histogram_figure, metric_figure, trajectory_figure
from hmjax.protocol.folds import make_folds, pack_fold, prepare_fold, validation_split
from hmjax.protocol.grid import grid_rows
from hmjax.protocol.runtime import code_version, setup_jax
from hmjax.protocol.score import scored_parts, table1_rows
from hmjax.protocol.select import select_from_grid
from hmjax.protocol.stats import conclusions_text
from hmjax.protocol.tables import synthesis_table, table1, utterance_table, variants_table

__all__ = [
    "Failure",
    "InputError",
    "Job",
    "check_data",
    "load_data",
    "write_excluded",
    "write_report",
    "render",
    "report",
    "reproduce",
    "run_demo",
    "sweep",
]


class InputError(ValueError):
    """The data or settings cannot run the protocol at all; the message names the problem.

    The Hydra apps print it without a traceback and exit non-zero.
    """


#: The config groups of an experiment's settings (its config hash covers them).
SETTING_GROUPS = (
    "data",
    "features",
    "conditions",
    "model",
    "train",
    "adapt",
    "eval",
    "baselines",
)
#: The protocol seeds of ``make demo``.
DEMO_SEEDS = (0, 1, 2, 3, 4)
#: The key a sweep job varies: one state count of the grid per job.
SWEEP_KEY = "conditions.num_states"


class Failure(NamedTuple):
    """A unit of work that failed (its error is also noted under ``results/_failed``)."""

    unit: str
    reason: str


@dataclass
class Job:
    """Everything a protocol job needs, built from a Hydra config or by hand.

    Attributes:
        output_dir: ``DIR`` of the output contract (``DIR/results``, ``DIR/table1.md``,
            ``DIR/figures``).
        config: the resolved config as a plain dict (stored with every part).
        grid: also run the validation grid in :func:`reproduce` (for Figure 2).
        seeds: the protocol seeds: every CV fold runs once per seed (the LBG subset of
            ``train.init_fraction``, random synthesis, mismatched pairings, baselines);
            Table 1 reports mean ± sd over seeds x folds. Not part of the config hash:
            each (seed, fold) is its own unit, so adding seeds reuses the finished ones.
        resume: skip units whose part is already finished for this config hash.
        stages: timings in seconds, filled while running.
        failures: the units that failed, filled while running.
    """

    data: DataConfig = field(default_factory=DataConfig)
    features: FeaturesConfig = field(default_factory=FeaturesConfig)
    conditions: ConditionsConfig = field(default_factory=ConditionsConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    adapt: AdaptConfig = field(default_factory=AdaptConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    baselines: BaselinesConfig = field(default_factory=BaselinesConfig)
    launcher: LauncherConfig = field(default_factory=LauncherConfig)
    output_dir: str = "outputs/reproduce"
    data_dir: str = "outputs/data"
    config: dict = field(default_factory=dict)
    grid: bool = False
    seeds: tuple[int, ...] = (0,)
    resume: bool = False
    stages: dict = field(default_factory=dict)
    failures: list[Failure] = field(default_factory=list)

    @classmethod
    def from_hydra(cls, cfg) -> Job:
        """Instantiate every stage group of a composed config."""
        from hydra.utils import instantiate
        from omegaconf import OmegaConf

        groups = {
            name: instantiate(cfg[name], _convert_="all") for name in (*SETTING_GROUPS, "launcher")
        }
        return cls(
            **groups,
            output_dir=str(cfg.paths.output_dir),
            data_dir=str(cfg.paths.data_dir),
            config=OmegaConf.to_container(cfg, resolve=True),
            grid=bool(cfg.get("grid", False)),
            seeds=tuple(int(s) for s in cfg.get("seeds", None) or (0,)),
            resume=bool(cfg.get("resume", False)),
        )

    @property
    def settings(self) -> Settings:
        return Settings(
            conditions=self.conditions,
            model=self.model,
            train=self.train,
            adapt=self.adapt,
            eval=self.eval,
            baselines=self.baselines,
            progress=self.launcher.progress,
        )

    @property
    def results_dir(self) -> Path:
        return Path(self.output_dir) / "results"

    def config_hash(self, *, drop: tuple[str, ...] = ()) -> str:
        """Hash of the experiment's stage settings (the instantiated groups, so a Hydra job
        and a hand-built :class:`Job` agree), without paths, launcher, ``eval.fold``,
        ``model.grid_states`` and the dotted keys in ``drop`` (multirun axes)."""
        cfg = self._groups()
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

        cfg = self.config or self._groups()
        return OmegaConf.to_yaml(OmegaConf.create(json.loads(json.dumps(cfg, default=str))))

    def _groups(self) -> dict:
        """The groups of :data:`SETTING_GROUPS` as plain dicts."""
        groups = (
            self.data,
            self.features,
            self.conditions,
            self.model,
            self.train,
            self.adapt,
            self.eval,
            self.baselines,
        )
        return {name: _plain(obj) for name, obj in zip(SETTING_GROUPS, groups, strict=True)}

    def folds(self, fs: FeatureSet) -> list[np.ndarray]:
        """The CV folds of ``fs`` under ``data.folds`` (test indices of each)."""
        return make_folds(fs, self.eval.num_folds, by=self.data.fold_rule)

    def validation(self, fs: FeatureSet) -> tuple[np.ndarray, np.ndarray]:
        """The (train, validation) split of the grid: speaker- (or take-) disjoint."""
        by = "take" if self.data.fold_rule == "take" else "speaker"
        return validation_split(fs, self.eval.validation_fraction, self.train.seed, by=by)

    def prepare(self, fs: FeatureSet, train, test):
        """:func:`prepare_fold` on all local devices, speakers shared only with folds by take."""
        from hmjax._util.devices import lanes_mesh

        shared = self.data.fold_rule == "take"
        return prepare_fold(fs, train, test, mesh=lanes_mesh(), shared_speakers=shared)

    def num_folds(self, fs: FeatureSet | None = None) -> int | None:
        """How many CV folds: ``eval.num_folds``, or with leave-one-session-out the sessions
        (``data.sessions``, else those of ``fs``; ``None`` while unknown)."""
        if self.data.fold_rule != "session":
            return self.eval.num_folds
        if self.data.sessions:
            return len(self.data.sessions)
        return None if fs is None else len(set(fs.sessions))

    def timed(self, name: str, start: float) -> None:
        self.stages[name] = self.stages.get(name, 0.0) + time.perf_counter() - start


def _plain(obj):
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(obj).items()}


# ---- data ---------------------------------------------------------------------------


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


# ---- jobs -----------------------------------------------------------------------------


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


def render(job: Job, examples=None, *, quiet: bool = False) -> str | None:
    """Merge parts of this configuration; write ``table1.md``, ``report.md`` and
    ``figures/*.png``.

    Returns the Table 1 text (``None`` when there are no CV rows yet).
    """
    out = Path(job.output_dir)
    rows, problems = results_io.read_parts(job.results_dir)
    for name, reason in problems:
        print(f"results: {name}: {reason}")
    if rows.empty:
        return None
    results_io.collect(job.results_dir, out / "results.parquet")
    cv = rows[(rows.stage == "cv") & (rows.config_hash == job.config_hash())]
    grid = rows[(rows.stage == "grid") & (rows.config_hash == job.config_hash(drop=(SWEEP_KEY,)))]
    corpus = ", ".join(sorted(set(rows.corpus)))
    chosen = None
    if not grid.empty:
        chosen = (
            select_from_grid(grid[grid.split == "validation"])
            if job.model.select == "grid"
            else job.conditions.choices()
        )
        val = grid[grid.split == "validation"]
        figure2(
            val if not val.empty else grid,
            out / "figures" / "figure2.png",
            corpus=corpus,
            chosen=chosen,
        )
    note = ""
    if chosen and job.model.select == "grid":
        note = (
            "\nSelected on the validation grid: "
            + ", ".join(f"{c} K={k} iter={i}" for c, (k, i) in chosen.items())
            + "\n"
        )
    text = write_report(cv, out, examples, corpus=corpus, note=note, with_grid=not grid.empty)
    if text is not None and not quiet:
        print(text)
    return text


def write_report(
    cv: pd.DataFrame,
    out: str | Path,
    examples=None,
    *,
    corpus: str = "",
    note: str = "",
    with_grid: bool = False,
) -> str | None:
    """``OUT/table1.md`` (Table 1 and 1b with the baselines, the computed conclusions, the
    synthesis methods, the per-utterance tests), its figures, and ``OUT/report.md``, the
    one page that shows them all. Returns the Table 1 text (``None`` without CV rows)."""
    if cv.empty:
        return None
    out = Path(out)
    figures = out / "figures"
    text = (
        table1(cv, corpus) + conclusions_text(cv) + synthesis_table(cv) + utterance_table(cv) + note
    )
    (out / "table1.md").write_text(text)
    pictures = [
        ("Metrics over seeds x folds", metric_figure(cv, figures / "metrics.png", corpus=corpus)),
        (
            "Speed and acceleration histograms",
            histogram_figure(cv, figures / "histograms.png", corpus=corpus),
        ),
    ]
    if examples is not None:
        path = trajectory_figure(examples.conditions, figures / "trajectories.png", corpus=corpus)
        pictures.append(("Example trajectories: conditions and baselines", path))
        if examples.synthesis:
            path = trajectory_figure(
                examples.synthesis,
                figures / "synthesis.png",
                corpus=corpus,
                title="One utterance under every synthesis method",
                order=list(examples.synthesis),
            )
            pictures.append(("Synthesis methods", path))
    if with_grid:
        pictures.append(("Figure 2: validation grid", figures / "figure2.png"))
    page = (
        text
        + "\n## Figures\n\n"
        + "".join(f"### {title}\n\n![{title}](figures/{Path(p).name})\n\n" for title, p in pictures)
    )
    (out / "report.md").write_text(page)
    return text


def report(output_dir: str | Path, config_hash: str | None = None, *, variants=False) -> Path:
    """``hmjax report OUT``: rewrite ``OUT/report.md``, ``table1.md`` and the figures from
    the parts in ``OUT/results`` (of ``config_hash``; default the configuration with the
    most CV rows). Example trajectories need the run itself, so they are kept as they are.
    With ``variants``, write ``OUT/variants.md`` instead: the paper's orderings under every
    configuration found (:func:`hmjax.protocol.tables.variants_table`).

    Raises:
        InputError: no CV rows (of that configuration) under ``OUT/results``.
    """
    out = Path(output_dir)
    rows, problems = results_io.read_parts(out / "results")
    for name, reason in problems:
        print(f"results: {name}: {reason}")
    cv = rows[rows.stage == "cv"] if not rows.empty else rows
    if cv.empty:
        raise InputError(f"{out / 'results'}: no CV result parts")
    if variants:
        configs = results_io.part_configs(out / "results", "cv")
        path = out / "variants.md"
        path.write_text(variants_table(cv, configs))
        return path
    hashes = cv.config_hash.value_counts()
    chosen = config_hash or str(hashes.index[0])
    if chosen not in hashes:
        raise InputError(f"config hash {chosen} not in {sorted(hashes.index)}")
    if len(hashes) > 1:
        others = ", ".join(h for h in hashes.index if h != chosen)
        print(f"report: config {chosen} (others: {others}; --variants compares them)")
    cv = cv[cv.config_hash == chosen]
    grid = (out / "figures" / "figure2.png").is_file()
    write_report(cv, out, corpus=", ".join(sorted(set(cv.corpus))), with_grid=grid)
    return out / "report.md"


def reproduce(job: Job) -> int:
    """Table 1 (and with ``grid``/``model.select=grid`` the validation grid first).

    Returns the exit status (1 when units failed, see ``job.failures``).

    Raises:
        InputError: bad data or settings (nothing is run).
    """
    t0 = time.perf_counter()
    setup_jax(job.launcher)
    grid_hash = job.config_hash(drop=(SWEEP_KEY,))
    states = []
    if job.grid or job.model.select == "grid":
        units = {k: _grid_unit(job, k) for k in job.model.grid_states}
        states = _todo(job, "grid", units, grid_hash)
    fs = None
    if job.num_folds() is None:  # leave-one-session-out over the sessions found
        fs = _load(job)
    num_folds = job.num_folds(fs)
    wanted = range(num_folds) if job.eval.fold is None else [job.eval.fold]
    units = {(s, f): _cv_unit(job, s, f) for f in wanted for s in job.seeds}
    folds = _todo(job, "cv", units, job.config_hash())
    if (states or folds) and fs is None:
        fs = _load(job)
    if fs is not None:
        check_data(job, fs, validation=bool(states), folds=True)
    if states:
        run_grid(job, fs, states)
    choices = None
    if job.model.select == "grid":
        rows, _ = results_io.read_parts(job.results_dir)
        grid = rows[
            (rows.stage == "grid") & (rows.config_hash == grid_hash) & (rows.split == "validation")
        ]
        choices = select_from_grid(grid) if not grid.empty else None
        print(f"grid selection: {choices}")
    examples = run_cv(job, fs, folds, choices) if folds else None
    tick = time.perf_counter()
    render(job, examples)
    job.timed("reports", tick)
    job.stages["total"] = time.perf_counter() - t0
    print("stage times (s): " + ", ".join(f"{k} {v:.1f}" for k, v in job.stages.items()))
    if job.failures:
        print(f"{len(job.failures)} unit(s) failed (see {job.results_dir / '_failed'}):")
        for name, reason in job.failures:
            print(f"  {name}: {reason}")
        return 1
    return 0


def _load(job: Job) -> FeatureSet:
    tick = time.perf_counter()
    fs = load_data(job)
    job.timed("load features", tick)
    print(fs.summary())
    write_excluded(job, fs)
    return fs


def sweep(job: Job) -> int:
    """One job of the Figure 2 sweep: ``conditions.num_states`` on the validation split, or
    on CV fold ``eval.fold`` when set. Returns the exit status (as :func:`reproduce`)."""
    setup_jax(job.launcher)
    k, fold = job.conditions.num_states, job.eval.fold
    units = {k: _grid_unit(job, k, fold)}
    if _todo(job, "grid", units, job.config_hash(drop=(SWEEP_KEY,))):
        fs = _load(job)
        check_data(job, fs, validation=fold is None, folds=fold is not None)
        run_grid(job, fs, [k], fold=fold)
    render(job, quiet=True)
    for name, reason in job.failures:
        print(f"FAILED {name}: {reason}")
    return 1 if job.failures else 0


def run_demo(
    out_dir: str | Path = "outputs/demo",
    *,
    minutes: float = 30.0,
    seed: int = 0,
    data_dir: str | Path = "outputs/data",
    grid: bool = True,
    progress: bool = True,
    seeds: Sequence[int] = DEMO_SEEDS,
) -> int:
    """``make demo``: the five conditions and the baselines with 5-fold CV x ``seeds`` on
    the SIMULATED demo corpus.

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
        seeds=tuple(int(s) for s in seeds),
    )
    status = reproduce(job)
    print(f"results: {Path(out_dir).resolve()} (SIMULATED corpus; not IEMOCAP)")
    return status
