"""The experiments of Sadoughi & Busso (2016), Sec. 5: conditions, folds, grid, reports.

::

    from hmjax.protocol import Job, reproduce, run_demo
    job = Job(output_dir="outputs/x")           # paper defaults; or Job.from_hydra(cfg)
    reproduce(job)                               # Table 1 -> outputs/x/{results,table1.md}
    run_demo("outputs/demo")                     # what `make demo` runs

Modules, in data-flow order: :mod:`~hmjax.protocol.config` (the typed stage settings the
Hydra groups instantiate; each condition's K and iterations), :mod:`~hmjax.protocol.data`
(FeatureSet: natural, head, aligned synthetic), :mod:`~hmjax.protocol.folds`
(speaker-disjoint folds, validation split, per-fold normalisation into
``FoldData(natural=Split(train=Part, test=Part), synthetic=Split(...))``),
:mod:`~hmjax.protocol.train` (which condition trains which jDBN),
:mod:`~hmjax.protocol.variants` (the synthesis variants), :mod:`~hmjax.protocol.score` (metrics,
Table 1's rows of a fold), :mod:`~hmjax.protocol.rows` (long-format result rows),
:mod:`~hmjax.protocol.grid` (Figure 2's grid), :mod:`~hmjax.protocol.results` (parquet
parts), :mod:`~hmjax.protocol.tables` (Table 1), :mod:`~hmjax.protocol.stats` (t-tests,
conclusions), :mod:`~hmjax.protocol.figures` (Figure 2, trajectories),
:mod:`~hmjax.protocol.select` (K and iterations from the grid),
:mod:`~hmjax.protocol.jobs`, :mod:`~hmjax.protocol.loading`, :mod:`~hmjax.protocol.units`,
:mod:`~hmjax.protocol.reports` and :mod:`~hmjax.protocol.run` (jobs writing parquet parts and
the entry points), :mod:`~hmjax.protocol.apps`
(the Hydra entry points). The five conditions are listed in
:data:`hmjax.protocol.config.CONDITIONS`.
"""

from hmjax.protocol.config import ConditionsConfig, Settings
from hmjax.protocol.data import FeatureSet, load_feature_set, simulate_feature_set
from hmjax.protocol.folds import (
    FoldData,
    Part,
    Split,
    make_folds,
    pack_fold,
    prepare_fold,
    validation_split,
)
from hmjax.protocol.jobs import Job
from hmjax.protocol.loading import load_data
from hmjax.protocol.reports import render
from hmjax.protocol.run import reproduce, run_demo, sweep
from hmjax.protocol.select import select_from_grid
from hmjax.protocol.tables import table1
from hmjax.protocol.train import train_conditions

__all__ = [
    "ConditionsConfig",
    "FeatureSet",
    "FoldData",
    "Job",
    "Part",
    "Settings",
    "Split",
    "load_data",
    "load_feature_set",
    "make_folds",
    "pack_fold",
    "prepare_fold",
    "render",
    "reproduce",
    "run_demo",
    "select_from_grid",
    "simulate_feature_set",
    "sweep",
    "table1",
    "train_conditions",
    "validation_split",
]
