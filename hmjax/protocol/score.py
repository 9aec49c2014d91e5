"""Scoring synthesized head motion, and Table 1's rows of one CV fold.

- :class:`Scorer`: the metrics of synthesized motion against one test part, with that
  part's statistics computed once; :func:`evaluate` for a single use.
- :class:`ScoredPart` / :func:`scored_parts`: each kind of test speech (natural for M1, the
  parallel corpus for the other conditions) with its scorer.
- :func:`synthesize_many`: MMSE head motion of one speech set under several models at once.
- :func:`table1_rows`: train (:func:`~hmjax.protocol.train.train_conditions`) and score the
  conditions on one fold.

Every result is a long-format row ``condition, fold, num_states, iteration, metric, value``
(plus ``level``: ``fold`` aggregates or ``utterance`` values for paired tests). For C3 rows
``iteration`` counts adaptation iterations; ``num_states`` is the adapted model's K.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import jax
import numpy as np

from hmjax import metrics
from hmjax.protocol.config import Settings
from hmjax.protocol.folds import FoldData, Part, pack_fold
from hmjax.protocol.train import train_conditions

__all__ = [
    "Scorer",
    "ScoredPart",
    "Trajectory",
    "evaluate",
    "reference",
    "synthesize",
    "synthesize_many",
    "table1_rows",
    "scored_parts",
]


@jax.jit
def _mmse_many(stacked, batch):
    """MMSE head motion of one batch under each of a stack of models (vmapped: the
    models share every scan step, which amortises the per-step cost of small K)."""
    from hmjax.decode import smooth_batch

    return jax.vmap(lambda p: smooth_batch(p, batch).smoothed_probs @ p.head_means)(stacked)


def synthesize_many(models, speech, settings: Settings, *, packed=None) -> list[list[np.ndarray]]:
    """:func:`hmjax.synthesize` of the same speech under several models of one shape
    (``packed``: the speech already packed, reused)."""
    if settings.model.synthesis != "mmse":
        return [synthesize(p, speech, settings) for p in models]
    from hmjax.batching import unpack
    from hmjax.decode import prepare
    from hmjax.synthesis import lowpass

    stacked = jax.tree.map(lambda *xs: np.stack(xs), *jax.device_get(models))
    batch, layout = prepare(models[0], speech) if packed is None else packed[:2]
    out = np.asarray(_mmse_many(stacked, batch))
    heads = [unpack(o, layout) for o in out]
    if settings.model.smooth_hz is not None:
        heads = [[lowpass(h, settings.model.smooth_hz) for h in hs] for hs in heads]
    return heads


def synthesize(params, speech, settings: Settings):
    """:func:`hmjax.synthesize` with the settings' method, seed and smoothing."""
    import hmjax

    return hmjax.synthesize(
        params,
        speech,
        settings.model.synthesis,
        key=jax.random.key(settings.eval.seed),
        smooth_hz=settings.model.smooth_hz,
    )


class Scorer:
    """Metrics of synthesized head motion against one test part (its speech and original
    head), with that part's statistics (:func:`hmjax.metrics.reference`, the original
    head's Gaussian and kNN reference) computed once for every model scored on it."""

    def __init__(self, speech, head, settings: Settings, rng: np.random.Generator):
        self.speech, self.head, self.settings = speech, head, settings
        self.refs = {"sh": metrics.reference(speech), "h": metrics.reference(head)}
        h = self.refs["h"]
        self.head_gaussian = metrics.ridged(h.mean, h.cov)
        self.knn = metrics.knn_reference(
            head, k=settings.eval.knn_k, max_points=settings.eval.knn_max_points, rng=rng
        )

    def __call__(
        self, synth, rng: np.random.Generator, *, with_knn=True, with_baselines=True
    ) -> tuple[dict[str, float], dict[str, np.ndarray]]:
        """See :func:`evaluate`."""
        out, per = {}, {}
        pooled = metrics.pool(synth)
        for name, other in (("sh", self.speech), ("h", self.head)):
            values, glob = metrics.cca_against(pooled, self.refs[name])
            finite = values[np.isfinite(values)]
            out[f"cca_{name}_turn"] = float(finite.mean()) if finite.size else float("nan")
            per[f"cca_{name}_turn"] = values
            out[f"cca_{name}_global"] = glob
            if not with_baselines:
                continue
            mx, my = metrics.mismatched_pairs(synth, other, rng)
            out[f"cca_{name}_turn_mismatched"] = metrics.turn_cca(mx, my)[0]
            out[f"cca_{name}_global_mismatched"] = metrics.global_cca(mx, my)
        q = metrics.ridged(pooled.mean, pooled.cov)
        out["kld"] = metrics.gaussian_kl(*self.head_gaussian, *q)  # KL(p_orig || q_synth)
        if with_knn:
            frames = [pooled.centred + pooled.mean]
            out["kld_knn"] = metrics.kld_knn(self.head, frames, rng=rng, reference=self.knn)
        return out, per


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


def reference(fd: FoldData, rng) -> dict[str, float]:
    """CCA between original head and natural speech on the test part (the paper's 0.77)."""
    test = fd.natural.test
    mean, _ = metrics.turn_cca(test.head, test.speech)
    mx, my = metrics.mismatched_pairs(test.head, test.speech, rng)
    return {
        "cca_ref_turn": mean,
        "cca_ref_turn_mismatched": metrics.turn_cca(mx, my)[0],
        "cca_ref_global": metrics.global_cca(test.head, test.speech),
    }


def fold_rows(condition, fold, num_states, iteration, values, split, extra=None):
    """Long-format rows of one condition's aggregate metrics (``level="fold"``)."""
    base = dict(
        condition=condition,
        fold=fold,
        num_states=num_states,
        iteration=iteration,
        split=split,
        level="fold",
        utterance="",
        voice="",
    )
    rows = [dict(base, metric=m, value=float(v)) for m, v in values.items()]
    if extra:
        for row in rows:
            row.update(extra)
    return rows


def utterance_rows(condition, fold, num_states, iteration, per, part: Part):
    """Long-format rows of one condition's per-utterance metrics (``level="utterance"``)."""
    rows = []
    for metric, values in per.items():
        for utt, voice, v in zip(part.ids, part.voices, values, strict=True):
            rows.append(
                dict(
                    condition=condition,
                    fold=fold,
                    num_states=num_states,
                    iteration=iteration,
                    split="test",
                    level="utterance",
                    utterance=utt,
                    voice=voice,
                    metric=metric,
                    value=float(v),
                )
            )
    return rows


def table1_rows(
    fd: FoldData,
    fold: int,
    settings: Settings,
    key,
    choices: Mapping[str, tuple[int, int]] | None = None,
) -> tuple:
    """Train and score the requested conditions on one CV fold (Table 1).

    Args:
        fd: the fold's normalised data (packed here unless :func:`pack_fold` did it).
        fold: fold index (written to the rows).
        settings: stage settings (K and iteration counts: ``settings.conditions``).
        key: PRNG key of the LBG initialisations.
        choices: optional overrides ``{condition: (num_states, iterations)}`` from the grid
            (``model.select=grid``).

    Returns:
        ``(rows, examples)``: long-format rows and, per condition, a few
        :class:`Trajectory` for the figure.
    """
    cfg = settings
    conditions = cfg.eval.conditions
    rng = np.random.default_rng([cfg.eval.seed, fold])
    fd = pack_fold(fd, conditions)
    models = train_conditions(fd, conditions, cfg, key, choices)
    tests = scored_parts(fd, conditions, cfg)
    ref = reference(fd, rng)
    rows, examples = [], {}
    # Models of one size tested on the same speech are synthesized together.
    groups: dict[tuple, list[str]] = {}
    for condition in conditions:
        kind = "natural" if condition == "M1" else "synthetic"
        groups.setdefault((kind, models[condition].num_states), []).append(condition)
    synths = {}
    for group in groups.values():
        part = tests[group[0]].part
        out = synthesize_many(
            [models[c].params for c in group], part.speech, cfg, packed=part.packed
        )
        synths.update(zip(group, out, strict=True))
    for condition in conditions:
        _, k, it = models[condition]
        part, scorer = tests[condition]
        synth = synths[condition]
        values, per = scorer(synth, rng)
        values.update(ref)
        rows += fold_rows(condition, fold, k, it, values, "test")
        rows += utterance_rows(condition, fold, k, it, per, part)
        n = min(cfg.eval.trajectories, len(part.ids))
        examples[condition] = [
            Trajectory(part.ids[i], part.voices[i], part.head[i], synth[i]) for i in range(n)
        ]
    return rows, examples
