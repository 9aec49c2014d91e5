"""The experiments of Sadoughi & Busso (2016), Sec. 5: conditions, folds, grid, reports.

::

    from hmjax.protocol import Job, reproduce, run_demo
    job = Job(output_dir="outputs/x")           # paper defaults; or Job.from_hydra(cfg)
    reproduce(job)                               # Table 1 -> outputs/x/{results,table1.md}
    run_demo("outputs/demo")                     # what `make demo` runs

Modules: :mod:`~hmjax.protocol.data` (FeatureSet: natural, head, aligned synthetic),
:mod:`~hmjax.protocol.folds` (speaker-disjoint folds, validation split, per-fold
normalisation), :mod:`~hmjax.protocol.conditions` (M1/C1/C2/C3-1/C3-2 and the grid),
:mod:`~hmjax.protocol.report` (Table 1, t-tests, Figure 2, trajectories),
:mod:`~hmjax.protocol.run` (jobs writing parquet parts), :mod:`~hmjax.protocol.config`
(the typed stage settings the Hydra groups instantiate).
"""

from hmjax.protocol.data import FeatureSet, load_feature_set, simulate_feature_set
from hmjax.protocol.folds import make_folds, prepare_fold, validation_split
from hmjax.protocol.report import select_from_grid, table1
from hmjax.protocol.run import Job, load_data, render, reproduce, run_demo, sweep

__all__ = [
    "FeatureSet",
    "Job",
    "load_data",
    "load_feature_set",
    "make_folds",
    "prepare_fold",
    "render",
    "reproduce",
    "run_demo",
    "select_from_grid",
    "simulate_feature_set",
    "sweep",
    "table1",
    "validation_split",
]
