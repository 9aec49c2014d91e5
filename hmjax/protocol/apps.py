"""Hydra entry points: ``reproduce`` (Table 1), ``sweep`` (Figure 2), ``collect``.

``experiments/*.py`` call these, and so do the console scripts. The configs are the
repository's ``conf/`` (or ``$HMJAX_CONF``). A job whose units failed raises
:class:`ProtocolFailure` after writing everything else, so the process exits non-zero
while the other parts stay on disk.
"""

from __future__ import annotations

import os
from pathlib import Path

import hydra
from omegaconf import DictConfig

__all__ = ["CONFIG_DIR", "ProtocolFailure", "collect_main", "reproduce_main", "sweep_main"]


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


class ProtocolFailure(RuntimeError):
    """Some units of a job failed (their errors are under ``results/_failed``)."""


def _finish(status: int, what: str) -> None:
    if status:
        raise ProtocolFailure(f"{what}: some units failed; see results/_failed")


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="reproduce")
def reproduce_main(cfg: DictConfig) -> None:
    """Table 1: ``python experiments/reproduce.py [experiment=quick] [paths.output_dir=DIR]``."""
    from hmjax.protocol.run import Job, reproduce

    _finish(reproduce(Job.from_hydra(cfg)), "reproduce")


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="sweep")
def sweep_main(cfg: DictConfig) -> None:
    """Figure 2 grid: ``python experiments/sweep.py -m model.num_states=range(8,28,2)``."""
    from hmjax.protocol.run import Job, sweep

    _finish(sweep(Job.from_hydra(cfg)), "sweep")


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="collect")
def collect_main(cfg: DictConfig) -> None:
    """Merge parts, write ``results.parquet``, ``table1.md`` and figures."""
    from hmjax.protocol.run import Job, render

    job = Job.from_hydra(cfg)
    if render(job) is None:
        print(f"no CV rows of this configuration under {job.results_dir}")
