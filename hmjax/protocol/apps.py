"""Hydra entry points: ``reproduce`` (Table 1), ``sweep`` (Figure 2), ``collect``.

``experiments/*.py`` call these, and so do the console scripts. The configs are the
repository's ``conf/`` (or ``$HMJAX_CONF``). A job whose units failed raises
:class:`ProtocolFailure` after writing everything else, so the process exits non-zero
while the other parts stay on disk; a job whose data or settings cannot run at all raises
:class:`ProtocolInputError` before doing anything. Both are Hydra's compact exceptions:
the message, no traceback (``HYDRA_FULL_ERROR=1`` shows it), exit status 1. A misspelt or
invalid setting fails earlier, when the config groups are instantiated.
"""

from __future__ import annotations

import os
from pathlib import Path

import hydra
from hydra.errors import CompactHydraException
from omegaconf import DictConfig

__all__ = [
    "CONFIG_DIR",
    "ProtocolFailure",
    "ProtocolInputError",
    "collect_main",
    "reproduce_main",
    "sweep_main",
]


def _config_dir() -> str:
    env = os.environ.get("HMJAX_CONF")
    candidates = ([Path(env)] if env else []) + [
        Path(__file__).resolve().parents[2] / "conf",  # a clone / editable install
        Path(__file__).resolve().parents[1] / "conf",  # packaged as hmjax/conf
    ]
    for c in candidates:
        if (c / "reproduce.yaml").is_file():
            return str(c)
    raise FileNotFoundError(
        "hmjax Hydra configs not found (looked in "
        + ", ".join(str(c) for c in candidates)
        + "); set HMJAX_CONF to the conf/ folder"
    )


CONFIG_DIR = _config_dir()


class ProtocolFailure(CompactHydraException):
    """Some units of a job failed (their errors are under ``results/_failed``)."""


class ProtocolInputError(CompactHydraException):
    """The job's data or settings cannot run the protocol (nothing was run)."""


def _run(protocol, cfg: DictConfig, what: str) -> None:
    """Run ``protocol`` (:func:`~hmjax.protocol.run.reproduce` or ``sweep``) on ``cfg``;
    turn bad input and failed units into one message each."""
    from hmjax.protocol.jobs import InputError, Job

    job = Job.from_hydra(cfg)
    try:
        status = protocol(job)
    except InputError as error:
        raise ProtocolInputError(f"{what}: {error}") from error
    if status:
        lines = [f"{what}: {len(job.failures)} unit(s) failed ({job.results_dir / '_failed'}):"]
        raise ProtocolFailure("\n".join(lines + [f"  {u}: {r}" for u, r in job.failures]))


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="reproduce")
def reproduce_main(cfg: DictConfig) -> None:
    """Table 1: ``python experiments/reproduce.py [experiment=quick] [paths.output_dir=DIR]``."""
    from hmjax.protocol.run import reproduce

    _run(reproduce, cfg, "reproduce")


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="sweep")
def sweep_main(cfg: DictConfig) -> None:
    """Figure 2 grid: ``python experiments/sweep.py -m model.num_states=range(8,28,2)``."""
    from hmjax.protocol.run import sweep

    _run(sweep, cfg, "sweep")


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="collect")
def collect_main(cfg: DictConfig) -> None:
    """Merge parts, write ``results.parquet``, ``table1.md`` and figures."""
    from hmjax.protocol.jobs import Job
    from hmjax.protocol.reports import render

    job = Job.from_hydra(cfg)
    if render(job) is None:
        print(f"no CV rows of this configuration under {job.results_dir}")
