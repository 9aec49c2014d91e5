"""One protocol job: its settings, where it writes, its config hash, the failures of its units
(:class:`Job`), and the refusal of input no unit can run with (:class:`InputError`)."""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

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
)
from hmjax.protocol.folds import make_folds, prepare_fold, validation_split

__all__ = ["Failure", "InputError", "Job"]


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
