"""Scoring synthesized head motion, and Table 1's rows of one CV fold.

- :class:`Scorer`: the metrics of synthesized motion against one test part, with that
  part's statistics computed once; :func:`evaluate` for a single use.
- :class:`ScoredPart` / :func:`scored_parts`: each kind of test speech (natural for M1, the
  parallel corpus for the other conditions) with its scorer.
- :func:`synthesize_many`: MMSE head motion of one speech set under several models at once;
  :func:`synthesize_spec`: one synthesis variant (:class:`~hmjax.protocol.variants.SynthesisSpec`).
- :func:`baseline_motion`: the trivial generators (still, wobbler, shuffled, original).
- :func:`table1_rows`: train (:func:`~hmjax.protocol.train.train_conditions`) and score the
  conditions, their synthesis variants and the baselines on one fold and seed.

Every result is a long-format row ``condition, fold, seed, num_states, iteration,
synthesis, metric, value`` plus ``level``: ``fold`` (Table 1's aggregates), ``variant``
(aggregates of the other synthesis variants), ``utterance`` (per-utterance values for
paired tests) or ``histogram`` (normalised speed/acceleration histograms, ``bin`` = left
edge). For C3 rows ``iteration`` counts adaptation iterations; ``num_states`` is the
adapted model's K; baselines have K = 0 and ``synthesis="baseline"``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import jax
import numpy as np

from hmjax.eval import baselines, cca, kld, motion
from hmjax.jdbn.batching import unpack
from hmjax.jdbn.decode import prepare, smooth_batch
from hmjax.jdbn.synthesis import calibrate_gain, lowpass
from hmjax.jdbn.synthesis import synthesize as synthesize_method
from hmjax.protocol.config import Settings
from hmjax.protocol.folds import FoldData, Part, pack_fold
from hmjax.protocol.rows import AXES, HISTOGRAMS, fold_rows, histogram_rows, utterance_rows
from hmjax.protocol.train import train_conditions
from hmjax.protocol.variants import SynthesisSpec, synthesis_label

__all__ = [
    "Examples",
    "ScoredPart",
    "Scorer",
    "Trajectory",
    "baseline_motion",
    "evaluate",
    "reference",
    "scored_parts",
    "synthesize",
    "synthesize_many",
    "synthesize_spec",
    "table1_rows",
]


@jax.jit
def _mmse_many(stacked, batch):
    """MMSE head motion of one batch under each of a stack of models (vmapped: the
    models share every scan step, which amortises the per-step cost of small K)."""
    return jax.vmap(lambda p: smooth_batch(p, batch).smoothed_probs @ p.head_means)(stacked)


def synthesize_many(models, speech, settings: Settings, *, packed=None) -> list[list[np.ndarray]]:
    """:func:`hmjax.synthesize` of the same speech under several models of one shape
    (``packed``: the speech already packed, reused)."""
    if settings.model.synthesis != "mmse":
        return [synthesize(p, speech, settings) for p in models]
    stacked = jax.tree.map(lambda *xs: np.stack(xs), *jax.device_get(models))
    batch, layout = prepare(models[0], speech) if packed is None else packed[:2]
    out = np.asarray(_mmse_many(stacked, batch))
    heads = [unpack(o, layout) for o in out]
    if settings.model.smooth_hz is not None:
        heads = [[lowpass(h, settings.model.smooth_hz) for h in hs] for hs in heads]
    return heads


def synthesize(params, speech, settings: Settings):
    """:func:`hmjax.synthesize` with the settings' method, seed and smoothing."""
    return synthesize_method(
        params,
        speech,
        settings.model.synthesis,
        key=jax.random.key(settings.eval.seed),
        smooth_hz=settings.model.smooth_hz,
    )


class Scorer:
    """Metrics of synthesized head motion against one test part (its speech and original
    head), with that part's statistics (the original head's Gaussian, kNN reference,
    velocity windows and histograms, the speech onsets) computed once for every model
    scored on it."""

    def __init__(self, speech, head, settings: Settings, rng: np.random.Generator):
        self.speech, self.head, self.settings = speech, head, settings
        self.refs = {"sh": cca.reference(speech), "h": cca.reference(head)}
        h = self.refs["h"]
        self.head_gaussian = kld.ridged(h.mean, h.cov)
        self.knn = kld.knn_reference(
            head, k=settings.eval.knn_k, max_points=settings.eval.knn_max_points, rng=rng
        )
        self._extended = None

    def _reference_stats(self):
        """The original side of the extended metrics (computed on first use)."""
        if self._extended is None:
            windows = motion.velocity_windows(self.head)
            self._extended = dict(
                onsets=[motion.speech_onsets(s) for s in self.speech],
                windows=_gaussian(windows),
                hist={k: motion.motion_histogram(self.head, k) for k in HISTOGRAMS},
            )
        return self._extended

    def histograms(self, synth) -> dict[str, np.ndarray]:
        """Normalised velocity and acceleration histograms of ``synth``
        (:func:`hmjax.eval.motion.motion_histogram`)."""
        return {k: motion.motion_histogram(synth, k) for k in HISTOGRAMS}

    def __call__(
        self,
        synth,
        rng: np.random.Generator,
        *,
        with_knn=True,
        with_baselines=True,
        histograms: dict[str, np.ndarray] | None = None,
    ) -> tuple[dict[str, float], dict[str, np.ndarray]]:
        """See :func:`evaluate`; ``histograms``: :meth:`histograms` of ``synth``, when the
        caller already has them."""
        out, per = {}, {}
        pooled = cca.pool(synth)
        max_pairs = self.settings.eval.mismatched_pairs
        for name, other in (("sh", self.speech), ("h", self.head)):
            values, glob = cca.cca_against(pooled, self.refs[name])
            finite = values[np.isfinite(values)]
            out[f"cca_{name}_turn"] = float(finite.mean()) if finite.size else float("nan")
            per[f"cca_{name}_turn"] = values
            out[f"cca_{name}_global"] = glob
            if not with_baselines:
                continue
            turn, glob = cca.mismatched_cca(synth, other, rng, max_pairs=max_pairs)
            out[f"cca_{name}_turn_mismatched"] = turn
            out[f"cca_{name}_global_mismatched"] = glob
        q = kld.ridged(pooled.mean, pooled.cov)
        out["kld"] = kld.gaussian_kl(*self.head_gaussian, *q)  # KL(p_orig || q_synth)
        if with_knn:
            frames = [pooled.centred + pooled.mean]
            out["kld_knn"] = kld.kld_knn(self.head, frames, rng=rng, reference=self.knn)
        if with_baselines:
            out.update(self._modern(synth, pooled, histograms or self.histograms(synth)))
        return out, per

    def _modern(self, synth, pooled, histograms) -> dict[str, float]:
        """The metrics beyond the paper's (:data:`MODERN_METRICS`)."""
        ref = self._reference_stats()
        beats = [motion.motion_beats(h) for h in synth]
        out = {"beat_consistency": motion.beat_consistency(ref["onsets"], beats)}
        h = self.refs["h"]
        out["fd_pose"] = motion.frechet_distance(h.mean, h.cov, pooled.mean, pooled.cov)
        windows = motion.velocity_windows(synth)
        if ref["windows"] is None or len(windows) < 2:
            out["fd_velocity"] = float("nan")
        else:
            out["fd_velocity"] = motion.frechet_distance(*ref["windows"], *_gaussian(windows))
        for kind in HISTOGRAMS:
            out[f"hellinger_{kind}"] = motion.hellinger(ref["hist"][kind], histograms[kind])
        out["jerk"] = motion.mean_jerk(synth)
        ratio = motion.amplitude_ratio(self.head, synth)
        out["amplitude_ratio"] = float(np.mean(ratio))
        for axis, value in zip(AXES, ratio, strict=True):
            out[f"amplitude_ratio_{axis}"] = float(value)
        out["cca_genea"] = cca.cca_genea(synth, self.head)
        return out


#: The metrics beyond the paper's, in report order.
MODERN_METRICS = (
    "beat_consistency",
    "fd_pose",
    "fd_velocity",
    "hellinger_velocity",
    "hellinger_acceleration",
    "jerk",
    "amplitude_ratio",
    "cca_genea",
    "diversity",
)


def _gaussian(windows: np.ndarray):
    """Mean and covariance of the rows of ``windows`` (``None`` with fewer than 2)."""
    if len(windows) < 2:
        return None
    return windows.mean(axis=0), np.cov(windows, rowvar=False)


def evaluate(
    synth: Sequence[np.ndarray],
    speech: Sequence[np.ndarray],
    head: Sequence[np.ndarray],
    rng: np.random.Generator,
    settings: Settings,
    *,
    with_knn: bool = True,
    with_baselines: bool = True,
) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Metrics of synthesized head motion against the driving speech and the original head.

    Returns ``(aggregates, per_item)``: aggregates keyed by the metric names of the output
    contract, and the per-utterance turn-level values (``cca_sh_turn``, ``cca_h_turn``).
    ``with_baselines=False`` skips the mismatched-pairs variants (the grid does not plot
    them). To score several models on one test part, build one :class:`Scorer`.
    """
    scorer = Scorer(speech, head, settings, rng)
    return scorer(synth, rng, with_knn=with_knn, with_baselines=with_baselines)


class ScoredPart(NamedTuple):
    """One kind of test speech of a fold and its scorer."""

    part: Part
    scorer: Scorer


class Trajectory(NamedTuple):
    """An example utterance's original and synthesized head angles ``(T, 3)``."""

    id: str
    voice: str
    original: np.ndarray
    synthesized: np.ndarray


def scored_parts(
    fd: FoldData, conditions: Sequence[str], settings: Settings
) -> dict[str, ScoredPart]:
    """The test sets ``conditions`` are scored on, keyed by condition (conditions tested on
    the same speech share one :class:`ScoredPart`). Pack ``fd`` first (:func:`pack_fold`) for
    batched synthesis."""
    built: dict[int, ScoredPart] = {}
    out = {}
    for condition in conditions:
        part = fd.tested_on(condition).test
        if id(part) not in built:
            rng = np.random.default_rng([settings.eval.seed, len(part.speech)])
            built[id(part)] = ScoredPart(part, Scorer(part.speech, part.head, settings, rng))
        out[condition] = built[id(part)]
    return out


def reference(fd: FoldData, rng, max_pairs: int = 2000) -> dict[str, float]:
    """CCA between original head and natural speech on the test part (the paper's 0.77),
    with its mismatched-pairs level over every pairing
    (:func:`hmjax.eval.cca.mismatched_cca`)."""
    test = fd.natural.test
    mean, _ = cca.turn_cca(test.head, test.speech)
    turn, _ = cca.mismatched_cca(test.head, test.speech, rng, max_pairs=max_pairs)
    return {
        "cca_ref_turn": mean,
        "cca_ref_turn_mismatched": turn,
        "cca_ref_global": cca.global_cca(test.head, test.speech),
    }


def synthesize_spec(
    params, speech, spec: SynthesisSpec, key, *, draws: int = 1, calibration: Part | None = None
) -> list[list[np.ndarray]]:
    """Head motion of ``speech`` by one synthesis variant (:class:`SynthesisSpec`).

    Returns ``draws`` independent draws for a random method (``sample``, ``mmse_residual``;
    one for a deterministic one). ``+scaled`` variants calibrate the per-axis gain on
    ``calibration`` (the model's training part, at most :data:`CALIBRATION_FRAMES` frames)
    with :func:`hmjax.jdbn.synthesis.calibrate_gain`.
    """
    options = dict(smooth_hz=spec.smooth_hz)
    if spec.scaled:
        if calibration is None:
            raise ValueError(f"synthesis {spec.label!r} needs training data to calibrate on")
        options["gain"] = calibrate_gain(
            params,
            calibration.speech,
            calibration.head,
            method=spec.method,
            key=jax.random.fold_in(key, 999),
            smooth_hz=spec.smooth_hz,
            max_frames=CALIBRATION_FRAMES,
        )
    count = draws if spec.method in RANDOM_METHODS else 1
    keys = jax.random.split(key, count)
    return [synthesize_method(params, speech, spec.method, key=k, **options) for k in keys]


#: Frames of the training part a ``+scaled`` variant calibrates its gain on.
CALIBRATION_FRAMES = 60_000


#: Synthesis methods that draw at random (diversity is measured between their draws).
RANDOM_METHODS = frozenset({"sample", "mmse_residual"})


def _trained_part(fd: FoldData, condition: str) -> Part:
    """The training part of a condition's model (natural for M1/C1, else the parallel corpus)."""
    return fd.natural.train if condition in ("M1", "C1") else fd.synthetic.train


class Examples(NamedTuple):
    """Example trajectories of one fold: per condition or baseline (Table 1's synthesis),
    and per synthesis variant of the first of ``eval.synthesis_conditions``."""

    conditions: dict[str, list[Trajectory]]
    synthesis: dict[str, list[Trajectory]]


def _trajectories(part: Part, synth, n: int) -> list[Trajectory]:
    n = min(n, len(part.ids))
    return [Trajectory(part.ids[i], part.voices[i], part.head[i], synth[i]) for i in range(n)]


def baseline_motion(
    name: str, part: Part, neutral: np.ndarray, rng: np.random.Generator, settings: Settings
) -> list[np.ndarray]:
    """The motion of one baseline (:data:`hmjax.protocol.config.BASELINES`) for ``part``:
    ``still`` (the training part's mean pose), ``wobbler`` (:func:`hmjax.eval.baselines.wobbler`
    with ``settings.baselines``), ``shuffled`` (another test utterance's recorded motion) or
    ``original`` (the recorded motion)."""
    if name == "still":
        return baselines.still(neutral, [len(h) for h in part.head])
    if name == "wobbler":
        params = baselines.WobblerParams(**settings.baselines.wobbler)
        return baselines.wobbler(part.speech, neutral, rng, params)
    if name == "shuffled":
        return baselines.shuffled(part.head, rng)
    if name == "original":
        return baselines.original(part.head)
    raise ValueError(f"unknown baseline {name!r}")


def table1_rows(
    fd: FoldData,
    fold: int,
    settings: Settings,
    key,
    choices: Mapping[str, tuple[int, int]] | None = None,
    *,
    seed: int = 0,
) -> tuple[list[dict], Examples]:
    """Train and score the requested conditions and baselines on one CV fold (Table 1).

    Args:
        fd: the fold's normalised data (packed here unless :func:`pack_fold` did it).
        fold: fold index (written to the rows).
        settings: stage settings (K and iteration counts: ``settings.conditions``).
        key: PRNG key of the LBG initialisations and random synthesis.
        choices: optional overrides ``{condition: (num_states, iterations)}`` from the grid
            (``model.select=grid``).
        seed: the protocol seed (written to the rows; seeds the mismatched pairings and
            the baselines' draws).

    Returns:
        ``(rows, examples)``: long-format rows (``synthesis`` names each row's variant:
        Table 1's is ``settings.model``'s, the ``eval.synthesis_variants`` are scored for the
        ``eval.synthesis_conditions``; baselines have ``synthesis="baseline"``) and
        :class:`Examples` for the figures.
    """
    cfg = settings
    conditions = cfg.eval.conditions
    rng = np.random.default_rng([cfg.eval.seed, fold, seed])
    fd = pack_fold(fd, conditions)
    models = train_conditions(fd, conditions, cfg, key, choices)
    tests = scored_parts(fd, [*conditions, "M1"] if cfg.eval.baselines else conditions, cfg)
    ref = reference(fd, rng, cfg.eval.mismatched_pairs)
    main = SynthesisSpec.parse(synthesis_label(cfg.model.synthesis, cfg.model.smooth_hz))
    rows: list[dict] = []
    examples = Examples({}, {})
    n_examples = cfg.eval.trajectories

    def score(condition, k, it, label, part, scorer, draws, *, variant=False):
        """Rows of one motion: aggregates (``level`` ``variant`` for a synthesis variant,
        which has no per-utterance rows), per-utterance values, histograms."""
        hists = scorer.histograms(draws[0])
        values, per = scorer(draws[0], rng, histograms=hists)
        if len(draws) > 1:  # draws[d][u]: utterance u of draw d
            samples = [np.stack(per_utt) for per_utt in zip(*draws, strict=True)]
            values["diversity"] = motion.diversity(samples)
        else:
            values["diversity"] = float("nan") if label == "baseline" else 0.0
        values.update(ref)
        extra = {"seed": seed, "synthesis": label}
        aggregate = dict(extra, level="variant") if variant else extra
        out = fold_rows(condition, fold, k, it, values, "test", aggregate)
        if not variant:
            out += utterance_rows(condition, fold, k, it, per, part, extra)
        out += histogram_rows(condition, fold, k, it, hists, extra)
        return out

    # Table 1's synthesis. Default MMSE: models of one size tested on the same speech are
    # synthesized together.
    synths: dict[str, list[list[np.ndarray]]] = {}
    if main.method == "mmse" and not main.scaled:
        groups: dict[tuple, list[str]] = {}
        for condition in conditions:
            kind = "natural" if condition == "M1" else "synthetic"
            groups.setdefault((kind, models[condition].num_states), []).append(condition)
        for group in groups.values():
            part = tests[group[0]].part
            out = synthesize_many(
                [models[c].params for c in group], part.speech, cfg, packed=part.packed
            )
            synths.update((c, [o]) for c, o in zip(group, out, strict=True))
    else:
        for i, condition in enumerate(conditions):
            synths[condition] = synthesize_spec(
                models[condition].params,
                tests[condition].part.speech,
                main,
                jax.random.fold_in(key, 100 + i),
                draws=cfg.eval.diversity_draws,
                calibration=_trained_part(fd, condition),
            )
    for condition in conditions:
        _, k, it = models[condition]
        part, scorer = tests[condition]
        rows += score(condition, k, it, main.label, part, scorer, synths[condition])
        examples.conditions[condition] = _trajectories(part, synths[condition][0], n_examples)

    # The other synthesis variants, for the conditions that compare them.
    compared = [c for c in cfg.eval.synthesis_conditions if c in conditions]
    for ci, condition in enumerate(compared):
        _, k, it = models[condition]
        part, scorer = tests[condition]
        for vi, label in enumerate(cfg.eval.synthesis_variants):
            spec = SynthesisSpec.parse(label)
            if spec.label == main.label:
                draws = synths[condition]
            else:
                draws = synthesize_spec(
                    models[condition].params,
                    part.speech,
                    spec,
                    jax.random.fold_in(key, 1000 * (ci + 1) + vi),
                    draws=cfg.eval.diversity_draws,
                    calibration=_trained_part(fd, condition),
                )
                rows += score(condition, k, it, spec.label, part, scorer, draws, variant=True)
            if ci == 0:
                examples.synthesis[spec.label] = _trajectories(part, draws[0], n_examples)

    # Baselines, on the natural test part (the recorded speech and motion).
    if cfg.eval.baselines:
        part, scorer = tests["M1"]
        neutral = np.concatenate(fd.natural.train.head).mean(axis=0)
        brng = np.random.default_rng([cfg.eval.seed, fold, seed, 1])
        for name in cfg.eval.baselines:
            moved = baseline_motion(name, part, neutral, brng, cfg)
            rows += score(name, 0, 0, "baseline", part, scorer, [moved])
            examples.conditions[name] = _trajectories(part, moved, n_examples)
    return rows, examples
