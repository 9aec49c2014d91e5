"""The protocol's entry points: :func:`reproduce` (Table 1 by cross-validation, and the validation
grid when ``eval.grid`` is on or ``model.select=grid``; ``experiments/reproduce.py``),
:func:`sweep` (one state count of the Figure 2 grid per job; ``experiments/sweep.py``) and
:func:`run_demo` (what ``make demo`` runs, ``hmjax demo``). The units they run are in
:mod:`hmjax.protocol.units`, the data in :mod:`hmjax.protocol.loading`, the reports in
:mod:`hmjax.protocol.reports`.

Every unit of work (a CV fold, a grid state count) writes its own part atomically
(:mod:`hmjax.protocol.results`); a unit that fails is recorded under ``results/_failed`` and the job
goes on with the others, then exits non-zero naming them. With ``Job.resume`` (the apps'
default, ``resume=true``) a unit whose part is already finished for the same config hash
is skipped (:func:`hmjax.protocol.results.check_part`), so a killed run or sweep picks up where it
stopped; the code version is not part of that identity (it is recorded in every row, and
a skipped part of another code version is pointed out). Bad input that no unit can run
with (a missing corpus, more folds than speakers) raises :class:`~hmjax.protocol.jobs.InputError`
before any work starts.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

from hmjax.protocol import results as results_io
from hmjax.protocol.config import DataConfig, LauncherConfig
from hmjax.protocol.jobs import DEMO_SEEDS, SWEEP_KEY, Job
from hmjax.protocol.loading import _load, check_data
from hmjax.protocol.reports import render
from hmjax.protocol.runtime import setup_jax
from hmjax.protocol.select import select_from_grid
from hmjax.protocol.units import _cv_unit, _grid_unit, _todo, run_cv, run_grid

__all__ = ["reproduce", "run_demo", "sweep"]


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
