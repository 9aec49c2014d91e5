"""Typed settings of each pipeline stage, the ``_target_`` of the Hydra groups in ``conf/``.

Every group of ``conf/`` (data, features, conditions, model, train, adapt, eval, launcher)
instantiates one of these frozen dataclasses, so a misspelt key fails at composition time
with the file and key named, an invalid value (negative iterations, too few folds) fails
when the group is instantiated with the key and value named, and library code never reads
an ``omegaconf`` object. :class:`Settings` bundles the groups a protocol run reads.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import NamedTuple

from hmjax.eval.baselines import WobblerParams
from hmjax.protocol.variants import SYNTHESIS_VARIANTS, SynthesisSpec

__all__ = [
    "AdaptConfig",
    "BASELINES",
    "BaselinesConfig",
    "CONDITIONS",
    "Choice",
    "ConditionsConfig",
    "DataConfig",
    "EvalConfig",
    "FOLD_RULES",
    "FeaturesConfig",
    "LauncherConfig",
    "ModelConfig",
    "RELEASES",
    "Settings",
    "TrainConfig",
]


RELEASES = ("iemocap", "beat", "genea", "zeggs", "beat2")


SOURCES = ("demo", "folder", "simulated_features", *RELEASES)


#: How CV folds are made (:func:`hmjax.protocol.folds.make_folds`).
FOLD_RULES = ("session", "speaker", "take")


#: The fold rule of ``data.folds=auto``, by source (others: ``speaker``).
DEFAULT_FOLDS = {"iemocap": "session", "zeggs": "take"}


CONDITIONS = ("M1", "C1", "C2", "C3-1", "C3-2")


#: Trivial generators scored beside the conditions (:func:`hmjax.protocol.score.baseline_motion`).
BASELINES = ("still", "wobbler", "shuffled", "original")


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
            ``folder`` (a folder corpus and its parallel corpus), a release read by its
            own reader (``iemocap``, ``beat``, ``genea``, ``zeggs``, ``beat2`` for BEAT2's
            SMPL-X release), or ``simulated_features`` (features sampled from a random
            jDBN, no audio: tests and benchmarks).
        root: corpus folder (all but ``simulated_features``; demo: where it is generated);
            for ``folder`` also a list of folders, read as one corpus (e.g. two folders of
            real clips).
        parallel_root: parallel corpus folder; default ``ROOT/parallel`` or ``ROOT-parallel``
            (where ``hmjax corpus parallel ROOT`` writes it).
        voices: voice folders of the parallel corpus to use (empty: all).
        parallel: read the parallel corpus; ``false``: natural speech only (a corpus
            without TTS versions, e.g. real clips): only M1 and the baselines can run.
        sessions: keep these sessions only (IEMOCAP: ``[1, 2]``; other layouts: their
            session names); empty: all.
        max_utterances: keep at most this many utterances, taken in turn from each
            speaker (quick runs); ``None``: all.
        folds: how CV folds are made: ``session`` (leave one session out: one fold per
            session, ``eval.num_folds`` is not used; IEMOCAP's 5 sessions of 2 speakers),
            ``speaker`` (``eval.num_folds`` speaker-disjoint folds), ``take`` (whole
            sessions, i.e. takes or styles, dealt to ``eval.num_folds`` folds that are NOT
            speaker-disjoint: for a one-speaker corpus such as ZEGGS), or ``auto``
            (:data:`DEFAULT_FOLDS`, else ``speaker``).
        reader: more options of the corpus reader (e.g. IEMOCAP ``exclude: FILE``,
            ``max_gap_s``).
        minutes, seed: size and seed of a generated demo corpus.
        num_utterances, median_s: size of ``simulated_features``.
        label: corpus label of the rows (default: ``simulated`` for demo data, the source
            for a release, else the folder name).
    """

    source: str = "demo"
    root: str | tuple[str, ...] | None = None
    parallel_root: str | None = None
    voices: tuple[str, ...] = ()
    parallel: bool = True
    sessions: tuple[int | str, ...] = ()
    max_utterances: int | None = None
    folds: str = "auto"
    reader: dict = field(default_factory=dict)
    minutes: float = 30.0
    seed: int = 0
    num_utterances: int = 400
    median_s: float = 3.5
    label: str | None = None

    def __post_init__(self):
        if isinstance(self.root, list | tuple):
            roots = tuple(str(r) for r in self.root)
            object.__setattr__(self, "root", roots[0] if len(roots) == 1 else roots)
            if len(roots) > 1 and self.source != "folder":
                raise ValueError(f"data.root: several folders need data.source=folder, got {roots}")
        object.__setattr__(self, "voices", tuple(self.voices or ()))
        object.__setattr__(self, "sessions", tuple(self.sessions or ()))
        object.__setattr__(self, "reader", dict(self.reader or {}))
        if self.source not in SOURCES:
            raise ValueError(f"data.source must be one of {SOURCES}, got {self.source!r}")
        if self.source in ("folder", *RELEASES) and not self.root:
            raise ValueError(f"data.source={self.source} needs data.root")
        if self.folds != "auto" and self.folds not in FOLD_RULES:
            raise ValueError(f"data.folds must be 'auto' or one of {FOLD_RULES}: {self.folds!r}")
        _at_least("data", 1, num_utterances=self.num_utterances, max_utterances=self.max_utterances)
        if self.minutes <= 0 or self.median_s <= 0:
            raise ValueError("data.minutes and data.median_s must be > 0")

    @property
    def roots(self) -> tuple[str, ...]:
        """``root`` as a tuple of folders (empty when unset)."""
        if self.root is None:
            return ()
        return self.root if isinstance(self.root, tuple) else (self.root,)

    @property
    def fold_rule(self) -> str:
        """``folds`` with ``auto`` resolved: ``session``, ``speaker`` or ``take``."""
        return self.folds if self.folds != "auto" else DEFAULT_FOLDS.get(self.source, "speaker")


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


class Choice(NamedTuple):
    """The size and training length of one condition's model."""

    num_states: int
    num_iters: int


@dataclass(frozen=True)
class ConditionsConfig:
    """K and iteration counts of each condition's model (Table 1; the paper's, Sec. 5.1).

    M1 and C1 are one model (natural speech + head; tested on natural / synthetic speech);
    C3-1 and C3-2 MAP-adapt that model on the parallel corpus, so they have its K and
    count adaptation iterations; C2 is a model of its own, trained on the parallel corpus.
    :meth:`choices` is the per-condition view every reader uses.

    Attributes:
        num_states: K of M1/C1, hence of C3-1/C3-2 (paper 18); a sweep job's K.
        num_iters: EM iterations of that model (paper 4); the grid adapts it after as many.
        c2_num_states: K of C2 (paper 16).
        c2_num_iters: EM iterations of C2 (paper 4).
        c31_iters: MAP iterations of C3-1, means only (paper 4).
        c32_iters: MAP iterations of C3-2, means and covariances (paper 2).
    """

    num_states: int = 18
    num_iters: int = 4
    c2_num_states: int = 16
    c2_num_iters: int = 4
    c31_iters: int = 4
    c32_iters: int = 2

    def __post_init__(self):
        _at_least("conditions", 1, **asdict(self))

    def choices(self, overrides: Mapping[str, tuple[int, int]] | None = None) -> dict[str, Choice]:
        """``{condition: Choice(num_states, num_iters)}`` of all five conditions.

        Args:
            overrides: ``{condition: (num_states, iterations)}`` replacing these settings
                (e.g. the validation grid's selection). C1 is always M1's model, and C3-1
                and C3-2 always have M1's K: only their iteration counts are taken.
        """
        given = dict(overrides or {})
        m1 = Choice(*given.get("M1", (self.num_states, self.num_iters)))
        c2 = Choice(*given.get("C2", (self.c2_num_states, self.c2_num_iters)))
        c31 = given.get("C3-1", (m1.num_states, self.c31_iters))[1]
        c32 = given.get("C3-2", (m1.num_states, self.c32_iters))[1]
        return {
            "M1": m1,
            "C1": m1,
            "C2": c2,
            "C3-1": Choice(m1.num_states, c31),
            "C3-2": Choice(m1.num_states, c32),
        }


@dataclass(frozen=True)
class ModelConfig:
    """How the jDBNs are chosen and used (Sec. 5.1); their K is in :class:`ConditionsConfig`.

    Attributes:
        select: ``paper`` (the K and iterations of ``conditions``) or ``grid`` (the
            validation grid's best, see :func:`hmjax.protocol.select_from_grid`).
        grid_states: state counts of the grid (paper's Figure 2: 8-26 step 2).
        covariance_reg: covariance floor scale (:func:`hmjax.jdbn.em.m_step`).
        synthesis: Table 1's synthesis method, one of :data:`hmjax.jdbn.synthesis.METHODS`
            (``mmse``, the paper's; ``viterbi``, ``sample``, ``mmse_residual``).
        smooth_hz: the zero-phase low-pass of Table 1's synthesized angles (default 4 Hz,
            as ``hmjax speak``; ``None``: raw, a step function at state changes).
    """

    select: str = "paper"
    grid_states: tuple[int, ...] = tuple(range(8, 28, 2))
    covariance_reg: float = 1e-3
    synthesis: str = "mmse"
    smooth_hz: float | None = 4.0

    def __post_init__(self):
        object.__setattr__(self, "grid_states", tuple(int(k) for k in self.grid_states))
        if self.select not in ("paper", "grid"):
            raise ValueError(f"model.select must be 'paper' or 'grid', got {self.select!r}")
        from hmjax.jdbn.synthesis import METHODS

        if not self.grid_states or min(self.grid_states) < 1:
            raise ValueError(f"model.grid_states must be state counts >= 1, got {self.grid_states}")
        _at_least("model", 0, covariance_reg=self.covariance_reg)
        if self.synthesis not in METHODS:
            raise ValueError(f"model.synthesis must be one of {METHODS}, got {self.synthesis!r}")
        if self.smooth_hz is not None and self.smooth_hz <= 0:
            raise ValueError(f"model.smooth_hz must be > 0 or null, got {self.smooth_hz}")


@dataclass(frozen=True)
class TrainConfig:
    """EM training: the grid's iterations, the seed, LBG's subset (the iterations of each
    condition's model are in :class:`ConditionsConfig`).

    Attributes:
        grid_iters: EM iterations of the grid (1..``grid_iters`` from one run per K).
        seed: seed of the LBG initialisations and the validation split.
        init_max_frames: LBG initialisation runs on a random subset of whole training
            utterances with about this many frames (``None``: all); EM always uses every
            frame. 300,000 frames are ample for 8-26 codewords and keep initialisation
            from dominating the protocol's time at IEMOCAP scale.
        init_fraction: LBG grows its codebook on this random share of the training
            utterances (EM then uses all): LBG's splitting is deterministic, so this draw
            is what a protocol seed varies in the initialisation; 1.0 makes LBG
            deterministic (every utterance; the paper does not say).
    """

    grid_iters: int = 6
    seed: int = 0
    init_max_frames: int | None = 300_000
    init_fraction: float = 0.8

    def __post_init__(self):
        _at_least("train", 1, grid_iters=self.grid_iters, init_max_frames=self.init_max_frames)
        if not 0 < self.init_fraction <= 1:
            raise ValueError(f"train.init_fraction must lie in (0, 1], got {self.init_fraction}")


@dataclass(frozen=True)
class AdaptConfig:
    r"""MAP adaptation (Sec. 4.3; :class:`hmjax.jdbn.adapt.MAPOptions`); the iterations of C3-1
    and C3-2 are in :class:`ConditionsConfig`.

    Attributes:
        prior_weight: $n_p/(n_p + n)$ (paper 0.5).
        relevance: relevance factor $\tau$ instead of a fixed weight.
        covariance_form: ``paper`` (Eq. 2) or ``normal_wishart``.
        estep: ``joint`` (state posteriors from the synthetic speech and the original
            head, the jDBN E-step) or ``speech`` (from the synthetic speech alone).
        adapt_head: MAP-adapt the head means too (Eq. 1 with the same weights).
        grid_iters: adaptation iterations of the grid.
    """

    prior_weight: float = 0.5
    relevance: float | None = None
    covariance_form: str = "paper"
    estep: str = "joint"
    adapt_head: bool = False
    grid_iters: int = 6

    def __post_init__(self):
        from hmjax.jdbn.adapt import MAPOptions

        MAPOptions(
            self.prior_weight,
            self.relevance,
            False,
            self.covariance_form,
            estep=self.estep,
            adapt_head=self.adapt_head,
        ).check()
        _at_least("adapt", 1, grid_iters=self.grid_iters)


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
        baselines: trivial generators scored on the natural test part beside the
            conditions (:data:`BASELINES`).
        synthesis_variants: the synthesis variants (:class:`SynthesisSpec` labels) scored
            for ``synthesis_conditions`` beside Table 1's (``model.synthesis``).
        synthesis_conditions: the conditions whose synthesis variants are compared.
        mismatched_pairs: the mismatched-pairs baselines average over every ordered
            pairing of test utterances, or over this many random ones when there are more
            (:func:`hmjax.eval.cca.mismatched_cca`).
        diversity_draws: draws of a random synthesis per test part, for ``diversity``.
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
    baselines: tuple[str, ...] = BASELINES
    synthesis_variants: tuple[str, ...] = SYNTHESIS_VARIANTS
    synthesis_conditions: tuple[str, ...] = ("M1", "C1")
    mismatched_pairs: int = 2000
    diversity_draws: int = 3

    def __post_init__(self):
        for name in (
            "conditions",
            "grid_conditions",
            "baselines",
            "synthesis_variants",
            "synthesis_conditions",
        ):
            object.__setattr__(self, name, tuple(getattr(self, name) or ()))
        bad = set(self.baselines) - set(BASELINES)
        if bad:
            raise ValueError(f"unknown eval.baselines {sorted(bad)}; choose from {BASELINES}")
        bad = set(self.synthesis_conditions) - set(CONDITIONS)
        if bad:
            raise ValueError(f"unknown eval.synthesis_conditions {sorted(bad)}")
        for label in self.synthesis_variants:
            try:
                SynthesisSpec.parse(label)
            except ValueError as error:
                raise ValueError(f"eval.synthesis_variants: {error}") from None
        _at_least("eval", 2, diversity_draws=self.diversity_draws)
        _at_least("eval", 1, mismatched_pairs=self.mismatched_pairs)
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
class BaselinesConfig:
    """Settings of the baselines (``conf/baselines/``).

    Attributes:
        wobbler: the fields of :class:`hmjax.eval.baselines.WobblerParams` (the procedural
            wobbler's amplitudes, frequencies and speech gate); missing ones keep their
            defaults.
    """

    wobbler: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "wobbler", dict(self.wobbler or {}))
        bad = set(self.wobbler) - set(WobblerParams._fields)
        if bad:
            raise ValueError(
                f"unknown baselines.wobbler keys {sorted(bad)}; choose from {WobblerParams._fields}"
            )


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


@dataclass(frozen=True)
class Settings:
    """The stage settings a protocol run needs (from the Hydra groups)."""

    conditions: ConditionsConfig = ConditionsConfig()
    model: ModelConfig = ModelConfig()
    train: TrainConfig = TrainConfig()
    adapt: AdaptConfig = AdaptConfig()
    eval: EvalConfig = EvalConfig()
    baselines: BaselinesConfig = BaselinesConfig()
    progress: bool = True

    def map_options(self, update_covs: bool):
        """The :class:`hmjax.jdbn.adapt.MAPOptions` of C3-1 (``update_covs=False``) or C3-2."""
        from hmjax.jdbn.adapt import MAPOptions

        return MAPOptions(
            prior_weight=self.adapt.prior_weight,
            relevance=self.adapt.relevance,
            update_covs=update_covs,
            covariance_form=self.adapt.covariance_form,
            covariance_reg=self.model.covariance_reg,
            estep=self.adapt.estep,
            adapt_head=self.adapt.adapt_head,
        )
