"""Typed settings of each pipeline stage, the ``_target_`` of the Hydra groups in ``conf/``.

Every group of ``conf/`` (data, features, model, train, adapt, eval, launcher) instantiates
one of these frozen dataclasses, so a misspelt key fails at composition time with the
file and key named, an invalid value (negative iterations, too few folds) fails when the
group is instantiated with the key and value named, and library code never reads an
``omegaconf`` object.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = [
    "AdaptConfig",
    "DataConfig",
    "EvalConfig",
    "FeaturesConfig",
    "LauncherConfig",
    "ModelConfig",
    "TrainConfig",
]

SOURCES = ("demo", "folder", "simulated_features")
CONDITIONS = ("M1", "C1", "C2", "C3-1", "C3-2")


def _at_least(group: str, minimum: float, **values) -> None:
    """Raise naming ``group.key`` for the first of ``values`` below ``minimum`` (None: unset)."""
    for key, value in values.items():
        if value is not None and value < minimum:
            raise ValueError(f"{group}.{key} must be >= {minimum}, got {value}")


@dataclass(frozen=True)
class DataConfig:
    """Where the corpus comes from.

    Attributes:
        source: ``demo`` (generate the SIMULATED demo corpus if missing, then load it),
            ``folder`` (a folder corpus and its parallel corpus), or ``simulated_features``
            (features sampled from a random jDBN, no audio: tests and benchmarks).
        root: corpus folder (demo/folder).
        parallel_root: parallel corpus folder; default ``ROOT/parallel`` or ``ROOT-parallel``.
        voices: voice folders of the parallel corpus to use (empty: all).
        minutes, seed: size and seed of a generated demo corpus.
        num_utterances, median_s: size of ``simulated_features``.
        label: corpus label of the rows (default: ``simulated`` for demo data).
    """

    source: str = "demo"
    root: str | None = None
    parallel_root: str | None = None
    voices: tuple[str, ...] = ()
    minutes: float = 30.0
    seed: int = 0
    num_utterances: int = 400
    median_s: float = 3.5
    label: str | None = None

    def __post_init__(self):
        object.__setattr__(self, "voices", tuple(self.voices or ()))
        if self.source not in SOURCES:
            raise ValueError(f"data.source must be one of {SOURCES}, got {self.source!r}")
        if self.source == "folder" and not self.root:
            raise ValueError("data.source=folder needs data.root")
        _at_least("data", 1, num_utterances=self.num_utterances)
        if self.minutes <= 0 or self.median_s <= 0:
            raise ValueError("data.minutes and data.median_s must be > 0")


@dataclass(frozen=True)
class FeaturesConfig:
    """Feature extraction and normalisation (Sec. 3.2, 4.1).

    Attributes:
        cache_dir: feature cache; default the parallel corpus's ``features-cache``.
        num_workers: extraction processes (``None``: all cores).
        normalisation: ``speaker`` (Sec. 3.2; the only one implemented).
        synthetic_normalisation: ``voice`` (Sec. 4.1, per-voice, refitted per fold).
    """

    cache_dir: str | None = None
    num_workers: int | None = None
    normalisation: str = "speaker"
    synthetic_normalisation: str = "voice"

    def __post_init__(self):
        if self.normalisation != "speaker" or self.synthetic_normalisation != "voice":
            raise ValueError("only speaker / per-voice normalisation (the paper's) is built")


@dataclass(frozen=True)
class ModelConfig:
    """jDBN size and how it is chosen (Sec. 5.1).

    Attributes:
        num_states: K for M1/C1/C3 (paper 18); a sweep job's K.
        c2_num_states: K for C2 (paper 16).
        select: ``paper`` (the values here and in ``train``/``adapt``) or ``grid`` (the
            validation grid's best, see :func:`hmjax.protocol.select_from_grid`).
        grid_states: state counts of the grid (paper's Figure 2: 8-26 step 2).
        covariance_reg: covariance floor scale (:func:`hmjax.em.m_step`).
        synthesis: ``mmse``, ``viterbi`` or ``sample`` (:func:`hmjax.synthesize`).
        smooth_hz: optional low-pass of the synthesized angles.
    """

    num_states: int = 18
    c2_num_states: int = 16
    select: str = "paper"
    grid_states: tuple[int, ...] = tuple(range(8, 28, 2))
    covariance_reg: float = 1e-3
    synthesis: str = "mmse"
    smooth_hz: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "grid_states", tuple(int(k) for k in self.grid_states))
        if self.select not in ("paper", "grid"):
            raise ValueError(f"model.select must be 'paper' or 'grid', got {self.select!r}")
        from hmjax.synthesis import METHODS

        _at_least("model", 1, num_states=self.num_states, c2_num_states=self.c2_num_states)
        if not self.grid_states or min(self.grid_states) < 1:
            raise ValueError(f"model.grid_states must be state counts >= 1, got {self.grid_states}")
        _at_least("model", 0, covariance_reg=self.covariance_reg)
        if self.synthesis not in METHODS:
            raise ValueError(f"model.synthesis must be one of {METHODS}, got {self.synthesis!r}")
        if self.smooth_hz is not None and self.smooth_hz <= 0:
            raise ValueError(f"model.smooth_hz must be > 0 or null, got {self.smooth_hz}")


@dataclass(frozen=True)
class TrainConfig:
    """EM iterations (paper: 4 for the natural model and for C2) and the grid's range.

    Attributes:
        init_max_frames: LBG initialisation runs on a random subset of whole training
            utterances with about this many frames (``None``: all); EM always uses every
            frame. 300,000 frames are ample for 8-26 codewords and keep initialisation
            from dominating the protocol's time at IEMOCAP scale.
    """

    num_iters: int = 4
    c2_num_iters: int = 4
    grid_iters: int = 6
    seed: int = 0
    init_max_frames: int | None = 300_000

    def __post_init__(self):
        _at_least(
            "train",
            1,
            num_iters=self.num_iters,
            c2_num_iters=self.c2_num_iters,
            grid_iters=self.grid_iters,
            init_max_frames=self.init_max_frames,
        )


@dataclass(frozen=True)
class AdaptConfig:
    """MAP adaptation (Sec. 4.3; :class:`hmjax.adapt.MAPOptions`).

    Attributes:
        prior_weight: $n_p/(n_p + n)$ (paper 0.5).
        relevance: relevance factor $\\tau$ instead of a fixed weight.
        covariance_form: ``paper`` (Eq. 2) or ``normal_wishart``.
        c31_iters: C3-1 (means only) iterations, paper 4.
        c32_iters: C3-2 (means and covariances) iterations, paper 2.
        grid_iters: adaptation iterations of the grid.
    """

    prior_weight: float = 0.5
    relevance: float | None = None
    covariance_form: str = "paper"
    c31_iters: int = 4
    c32_iters: int = 2
    grid_iters: int = 6

    def __post_init__(self):
        from hmjax.adapt import MAPOptions

        MAPOptions(self.prior_weight, self.relevance, False, self.covariance_form).check()
        _at_least(
            "adapt",
            1,
            c31_iters=self.c31_iters,
            c32_iters=self.c32_iters,
            grid_iters=self.grid_iters,
        )


@dataclass(frozen=True)
class EvalConfig:
    """Cross-validation and metrics (Sec. 5.1-5.2).

    Attributes:
        num_folds: speaker/session-disjoint folds (paper 5).
        fold: run only this fold (a multirun axis); ``None``: all folds in one job; in the
            sweep, ``None`` is the 80/20 validation split and an integer the CV fold.
        validation_fraction: held-out share of the validation split (0.2).
        conditions: which of M1, C1, C2, C3-1, C3-2 to run.
        knn_k, knn_max_points: the kNN KL estimator's k and subsample size.
        seed: seed of the mismatched pairing and the kNN subsample.
        trajectories: utterances per condition in the example-trajectory figure.
        grid_conditions: conditions scored at every grid cell (C1 shares M1's model; add
            it to also see the mismatch over the grid).
    """

    num_folds: int = 5
    fold: int | None = None
    validation_fraction: float = 0.2
    conditions: tuple[str, ...] = CONDITIONS
    knn_k: int = 5
    knn_max_points: int = 10000
    seed: int = 0
    trajectories: int = 2
    grid_conditions: tuple[str, ...] = ("M1", "C2", "C3-1", "C3-2")

    def __post_init__(self):
        object.__setattr__(self, "conditions", tuple(self.conditions))
        object.__setattr__(self, "grid_conditions", tuple(self.grid_conditions))
        bad = (set(self.conditions) | set(self.grid_conditions)) - set(CONDITIONS)
        if bad:
            raise ValueError(f"unknown conditions {sorted(bad)}; choose from {CONDITIONS}")
        if not self.conditions:
            raise ValueError("eval.conditions is empty")
        _at_least("eval", 2, num_folds=self.num_folds)
        _at_least("eval", 1, knn_k=self.knn_k)
        _at_least("eval", self.knn_k + 1, knn_max_points=self.knn_max_points)
        _at_least("eval", 0, trajectories=self.trajectories)
        if not 0 < self.validation_fraction < 1:
            raise ValueError(
                f"eval.validation_fraction must lie in (0, 1), got {self.validation_fraction}"
            )
        if self.fold is not None and not 0 <= self.fold < self.num_folds:
            raise ValueError(f"eval.fold={self.fold} is not in 0..{self.num_folds - 1}")


@dataclass(frozen=True)
class LauncherConfig:
    """Process setup of one job (before JAX starts).

    Attributes:
        name: the Hydra launcher this pairs with (``basic``, ``joblib``, ...), informative.
        jax_platforms: ``cpu`` unless a GPU is requested (``cuda``).
        host_devices: CPU devices to split batches over (``None``: the cores available,
            divided by ``jobs_per_host``).
        jobs_per_host: parallel jobs sharing this machine (joblib ``n_jobs``).
        compilation_cache: persistent JAX compilation cache shared by all jobs.
        progress: tqdm bars.
    """

    name: str = "basic"
    jax_platforms: str = "cpu"
    host_devices: int | None = None
    jobs_per_host: int = 1
    compilation_cache: str | None = ".cache/hmjax/jax"
    progress: bool = True
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        _at_least("launcher", 1, host_devices=self.host_devices, jobs_per_host=self.jobs_per_host)
