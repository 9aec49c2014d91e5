"""The five conditions of Table 1 and the states x iterations grid of Figure 2.

Conditions (Sec. 5):

- **M1**: jDBN trained on natural speech + head, tested with natural speech.
- **C1**: the same model tested with synthetic speech (the mismatch baseline).
- **C2**: a jDBN trained on the aligned synthetic speech of the parallel corpus (both
  voices) + the original head, tested with synthetic speech.
- **C3-1 / C3-2**: M1's model MAP-adapted on the parallel corpus (Sec. 4.3), means only /
  means and covariances, tested with synthetic speech.

Every result is a long-format row ``condition, fold, num_states, iteration, metric, value``
(plus ``level``: ``fold`` aggregates or ``utterance`` values for paired tests). For C3 rows
``iteration`` counts adaptation iterations; ``num_states`` is the adapted model's K.

Per-iteration metrics come from one training run per state count
(:func:`hmjax.fit` with ``return_history=True``; :func:`hmjax.adapt.adapt` likewise).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import jax
import numpy as np
from tqdm.auto import tqdm

from hmjax import metrics
from hmjax.protocol.config import AdaptConfig, EvalConfig, ModelConfig, TrainConfig
from hmjax.protocol.folds import FoldData

__all__ = [
    "Settings",
    "evaluate",
    "grid_rows",
    "table1_rows",
    "train_conditions",
    "train_natural",
]

TURN_METRICS = ("cca_sh_turn", "cca_h_turn")


@dataclass(frozen=True)
class Settings:
    """The stage settings a protocol run needs (from the Hydra groups)."""

    model: ModelConfig = ModelConfig()
    train: TrainConfig = TrainConfig()
    adapt: AdaptConfig = AdaptConfig()
    eval: EvalConfig = EvalConfig()
    progress: bool = True

    def map_options(self, update_covs: bool):
        from hmjax.adapt import MAPOptions

        return MAPOptions(
            prior_weight=self.adapt.prior_weight,
            relevance=self.adapt.relevance,
            update_covs=update_covs,
            covariance_form=self.adapt.covariance_form,
            covariance_reg=self.model.covariance_reg,
        )


def _history(info, n):
    return [jax.tree.map(lambda x, i=i: x[i], info.params_history) for i in range(n)]


def train_natural(
    key, speech, head, num_states: int, num_iters: int, settings: Settings, *, packed=None
):
    """LBG initialisation (on at most ``train.init_max_frames`` frames of whole utterances)
    + EM on all frames with per-iteration snapshots; returns the list of models.

    ``packed``: the same sequences already packed (:meth:`FoldData.packed`), reused.
    """
    import hmjax

    key, key_subset = jax.random.split(key)
    limit = settings.train.init_max_frames
    init_speech, init_head = speech, head
    if limit is not None and sum(len(x) for x in speech) > limit:
        order = np.random.default_rng(np.asarray(jax.random.key_data(key_subset))).permutation(
            len(speech)
        )
        take = order[: int(np.searchsorted(np.cumsum([len(speech[i]) for i in order]), limit)) + 1]
        init_speech = [speech[i] for i in take]
        init_head = [head[i] for i in take]
    params = hmjax.init_lbg(key, init_speech, init_head, num_states=num_states)
    options = dict(covariance_reg=settings.model.covariance_reg, return_history=True)
    if packed is None:
        _, info = hmjax.fit(params, speech, head, num_iters, **options)
    else:
        _, info = hmjax.fit_batch(
            params, packed.batch, num_iters, features=packed.features, **options
        )
    return _history(info, num_iters)


def adapt_history(
    prior, speech, head, num_iters: int, update_covs: bool, settings: Settings, *, packed=None
):
    """MAP adaptation of ``prior`` with per-iteration snapshots (Sec. 4.3)."""
    from hmjax.adapt import adapt, adapt_batch

    options = settings.map_options(update_covs)
    if packed is None:
        _, info = adapt(prior, speech, head, num_iters, options, return_history=True)
    else:
        _, info = adapt_batch(
            prior, packed.batch, num_iters, options, features=packed.features, return_history=True
        )
    return _history(info, num_iters)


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


def reference(fd: FoldData, rng) -> dict[str, float]:
    """CCA between original head and natural speech on the test part (the paper's 0.77)."""
    mean, _ = metrics.turn_cca(fd.test_head, fd.test_natural)
    mx, my = metrics.mismatched_pairs(fd.test_head, fd.test_natural, rng)
    return {
        "cca_ref_turn": mean,
        "cca_ref_turn_mismatched": metrics.turn_cca(mx, my)[0],
        "cca_ref_global": metrics.global_cca(fd.test_head, fd.test_natural),
    }


def _rows(condition, fold, num_states, iteration, values, split, extra=None):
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


def _utterance_rows(condition, fold, num_states, iteration, per, ids, voices):
    rows = []
    for metric, values in per.items():
        for utt, voice, v in zip(ids, voices, values, strict=True):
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


def _tests(fd: FoldData, condition: str, cfg: Settings):
    """``(speech, head, ids, voices, packed speech, scorer)`` of the condition's test part."""
    if condition == "M1":
        part = (fd.test_natural, fd.test_head, fd.test_ids, [""] * len(fd.test_ids))
        name = "test_natural"
    else:
        part = (
            fd.test_synthetic,
            fd.test_synthetic_head,
            fd.test_synthetic_ids,
            fd.test_synthetic_voices,
        )
        name = "test_synthetic"
    speech, head = part[:2]
    rng = np.random.default_rng([cfg.eval.seed, len(speech)])
    key = ("scorer", name, cfg.eval.knn_k, cfg.eval.knn_max_points)
    scorer = fd.cached(key, lambda: Scorer(speech, head, cfg, rng))
    return (*part, fd.packed(name), scorer)


_NATURAL = ("train_natural", "train_head")
_SYNTHETIC = ("train_synthetic", "train_synthetic_head")


def _train(key, fd: FoldData, part, num_states, num_iters, cfg):
    """:func:`train_natural` on a training part of ``fd`` (packed once per fold)."""
    speech, head = (getattr(fd, name) for name in part)
    packed = fd.packed(*part)
    return train_natural(key, speech, head, num_states, num_iters, cfg, packed=packed)


def _adapt(prior, fd: FoldData, num_iters, update_covs, cfg):
    """:func:`adapt_history` on the fold's parallel corpus (packed once per fold)."""
    speech, head = (getattr(fd, name) for name in _SYNTHETIC)
    packed = fd.packed(*_SYNTHETIC)
    return adapt_history(prior, speech, head, num_iters, update_covs, cfg, packed=packed)


def train_conditions(
    fd: FoldData, conditions: Sequence[str], settings: Settings, key, choices=None
) -> dict[str, tuple]:
    """The jDBN of each condition, trained on the fold's training part.

    M1 and C1 share the natural-speech model; C2 is trained on the parallel corpus; C3-1 /
    C3-2 are the natural model MAP-adapted on it. K and iteration counts are the paper's
    (``settings``) unless ``choices`` overrides them (``{condition: (num_states,
    iterations)}``, e.g. from the grid).

    Returns:
        ``{condition: (params, num_states, iterations)}`` for the requested conditions.
    """
    cfg = settings
    choices = dict(choices or {})
    k_nat, it_nat = choices.get("M1", (cfg.model.num_states, cfg.train.num_iters))
    k_c2, it_c2 = choices.get("C2", (cfg.model.c2_num_states, cfg.train.c2_num_iters))
    it_31 = choices.get("C3-1", (k_nat, cfg.adapt.c31_iters))[1]
    it_32 = choices.get("C3-2", (k_nat, cfg.adapt.c32_iters))[1]
    key_nat, key_c2 = jax.random.split(key)
    models = {}
    if {"M1", "C1", "C3-1", "C3-2"} & set(conditions):
        natural = _train(key_nat, fd, _NATURAL, k_nat, it_nat, cfg)[-1]
        models["M1"] = models["C1"] = (natural, k_nat, it_nat)
    if "C2" in conditions:
        models["C2"] = (_train(key_c2, fd, _SYNTHETIC, k_c2, it_c2, cfg)[-1], k_c2, it_c2)
    if "C3-1" in conditions:
        models["C3-1"] = (_adapt(models["M1"][0], fd, it_31, False, cfg)[-1], k_nat, it_31)
    if "C3-2" in conditions:
        models["C3-2"] = (_adapt(models["M1"][0], fd, it_32, True, cfg)[-1], k_nat, it_32)
    return {c: models[c] for c in conditions}


def table1_rows(fd: FoldData, fold: int, settings: Settings, key, choices=None) -> tuple:
    """Train and score the requested conditions on one CV fold (Table 1).

    Args:
        fd: the fold's normalised data.
        fold: fold index (written to the rows).
        settings: stage settings (K and iteration counts: the paper's by default).
        key: PRNG key of the LBG initialisations.
        choices: optional overrides ``{condition: (num_states, iterations)}`` from the grid
            (``model.select=grid``).

    Returns:
        ``(rows, examples)``: long-format rows and, per condition, a few
        ``(id, original, synthesized)`` trajectories for the figure.
    """
    cfg = settings
    conditions = cfg.eval.conditions
    rng = np.random.default_rng([cfg.eval.seed, fold])
    models = train_conditions(fd, conditions, cfg, key, choices)
    ref = reference(fd, rng)
    rows, examples = [], {}
    # Models of one size tested on the same speech are synthesized together.
    groups: dict[tuple, list[str]] = {}
    for condition in conditions:
        kind = "natural" if condition == "M1" else "synthetic"
        groups.setdefault((kind, models[condition][1]), []).append(condition)
    synths = {}
    for group in groups.values():
        speech, *_, packed, _ = _tests(fd, group[0], cfg)
        out = synthesize_many([models[c][0] for c in group], speech, cfg, packed=packed)
        synths.update(zip(group, out, strict=True))
    for condition in conditions:
        _, k, it = models[condition]
        speech, head, ids, voices, _, scorer = _tests(fd, condition, cfg)
        synth = synths[condition]
        values, per = scorer(synth, rng)
        values.update(ref)
        rows += _rows(condition, fold, k, it, values, "test")
        rows += _utterance_rows(condition, fold, k, it, per, ids, voices)
        n = min(cfg.eval.trajectories, len(ids))
        examples[condition] = [(ids[i], voices[i], head[i], synth[i]) for i in range(n)]
    return rows, examples


def grid_rows(
    fd: FoldData,
    fold: int,
    settings: Settings,
    key,
    num_states: int,
    parts: Sequence[str] = ("natural", "synthetic", "adapt"),
    split: str = "validation",
    executor=None,
):
    """One state count of the Figure 2 grid: metrics after every iteration 1..N.

    ``natural``: a jDBN trained on natural speech, scored as M1 (natural validation speech)
    and C1 (synthetic); ``synthetic``: trained on the parallel corpus, scored as C2;
    ``adapt``: the natural model after ``train.num_iters`` EM iterations MAP-adapted, scored
    as C3-1 and C3-2 after every adaptation iteration 1..``adapt.grid_iters``.

    Returns the rows; with an ``executor`` (``concurrent.futures``), a future of them: the
    models are trained and their motion synthesized here, the (numpy) scoring runs in the
    executor, so it overlaps the next state count's training.
    """
    cfg = settings
    rng = np.random.default_rng([cfg.eval.seed, fold + 1, num_states])
    key_nat, key_c2 = jax.random.split(key)
    iters = cfg.train.grid_iters
    jobs = []
    natural = None
    wanted = set(cfg.eval.grid_conditions)
    parts = [p for p in parts if p != "synthetic" or "C2" in wanted]
    parts = [p for p in parts if p != "adapt" or {"C3-1", "C3-2"} & wanted]
    if "natural" in parts or "adapt" in parts:
        natural = _train(key_nat, fd, _NATURAL, num_states, max(iters, cfg.train.num_iters), cfg)
    if "natural" in parts:
        for condition in ("M1", "C1"):
            if condition in wanted:
                jobs += [(condition, i + 1, natural[i]) for i in range(iters)]
    if "synthetic" in parts:
        c2 = _train(key_c2, fd, _SYNTHETIC, num_states, iters, cfg)
        jobs += [("C2", i + 1, c2[i]) for i in range(iters)]
    if "adapt" in parts:
        prior = natural[cfg.train.num_iters - 1]
        for condition, covs in (("C3-1", False), ("C3-2", True)):
            if condition not in wanted:
                continue
            h = _adapt(prior, fd, cfg.adapt.grid_iters, covs, cfg)
            jobs += [(condition, i + 1, h[i]) for i in range(len(h))]
    groups: dict[str, list] = {}
    for condition, iteration, params in jobs:
        groups.setdefault(condition, []).append((iteration, params))
    scored = []
    for condition, items in tqdm(
        groups.items(), desc=f"grid K={num_states}", disable=not cfg.progress, leave=False
    ):
        speech, _, _, _, packed, scorer = _tests(fd, condition, cfg)
        synths = synthesize_many([p for _, p in items], speech, cfg, packed=packed)
        scored += [
            (condition, i, synth, scorer) for (i, _), synth in zip(items, synths, strict=True)
        ]

    def score():
        rows = []
        for condition, iteration, synth, scorer in scored:
            values, _ = scorer(synth, rng, with_baselines=False)
            rows += _rows(condition, fold, num_states, iteration, values, split)
        return rows

    return score() if executor is None else executor.submit(score)
