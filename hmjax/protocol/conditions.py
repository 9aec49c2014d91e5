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

__all__ = ["Settings", "evaluate", "grid_rows", "table1_rows", "train_natural"]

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


def train_natural(key, speech, head, num_states: int, num_iters: int, settings: Settings):
    """LBG initialisation (on at most ``train.init_max_frames`` frames of whole utterances)
    + EM on all frames with per-iteration snapshots; returns the list of models."""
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
    _, info = hmjax.fit(
        params,
        speech,
        head,
        num_iters,
        covariance_reg=settings.model.covariance_reg,
        return_history=True,
    )
    return _history(info, num_iters)


def adapt_history(prior, speech, head, num_iters: int, update_covs: bool, settings: Settings):
    """MAP adaptation of ``prior`` with per-iteration snapshots (Sec. 4.3)."""
    from hmjax.adapt import adapt

    _, info = adapt(
        prior, speech, head, num_iters, settings.map_options(update_covs), return_history=True
    )
    return _history(info, num_iters)


@jax.jit
def _mmse_many(stacked, batch):
    """MMSE head motion of one batch under each of a stack of models (vmapped: the
    models share every scan step, which amortises the per-step cost of small K)."""
    from hmjax.decode import smooth_batch

    return jax.vmap(lambda p: smooth_batch(p, batch).smoothed_probs @ p.head_means)(stacked)


def synthesize_many(models, speech, settings: Settings) -> list[list[np.ndarray]]:
    """:func:`hmjax.synthesize` of the same speech under several models of one shape."""
    if settings.model.synthesis != "mmse" or len(models) == 1:
        return [synthesize(p, speech, settings) for p in models]
    from hmjax.batching import unpack
    from hmjax.decode import prepare
    from hmjax.synthesis import lowpass

    stacked = jax.tree.map(lambda *xs: jax.numpy.stack(xs), *models)
    batch, layout = prepare(models[0], speech)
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
    them).
    """
    out, per = {}, {}
    for name, other in (("sh", speech), ("h", head)):
        mean, values = metrics.turn_cca(synth, other)
        out[f"cca_{name}_turn"] = mean
        per[f"cca_{name}_turn"] = values
        out[f"cca_{name}_global"] = metrics.global_cca(synth, other)
        if not with_baselines:
            continue
        mx, my = metrics.mismatched_pairs(synth, other, rng)
        out[f"cca_{name}_turn_mismatched"] = metrics.turn_cca(mx, my)[0]
        out[f"cca_{name}_global_mismatched"] = metrics.global_cca(mx, my)
    out["kld"] = metrics.kld_gaussian(head, synth)  # KL(p_orig || q_synth)
    if with_knn:
        out["kld_knn"] = metrics.kld_knn(
            head, synth, k=settings.eval.knn_k, max_points=settings.eval.knn_max_points, rng=rng
        )
    return out, per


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


def _tests(fd: FoldData, condition: str):
    if condition == "M1":
        return fd.test_natural, fd.test_head, fd.test_ids, [""] * len(fd.test_ids)
    return (
        fd.test_synthetic,
        fd.test_synthetic_head,
        fd.test_synthetic_ids,
        fd.test_synthetic_voices,
    )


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
    choices = dict(choices or {})
    k_nat, it_nat = choices.get("M1", (cfg.model.num_states, cfg.train.num_iters))
    k_c2, it_c2 = choices.get("C2", (cfg.model.c2_num_states, cfg.train.c2_num_iters))
    it_31 = choices.get("C3-1", (k_nat, cfg.adapt.c31_iters))[1]
    it_32 = choices.get("C3-2", (k_nat, cfg.adapt.c32_iters))[1]
    rng = np.random.default_rng([cfg.eval.seed, fold])
    key_nat, key_c2 = jax.random.split(key)
    models = {}
    need_nat = {"M1", "C1", "C3-1", "C3-2"} & set(conditions)
    if need_nat:
        natural = train_natural(key_nat, fd.train_natural, fd.train_head, k_nat, it_nat, cfg)
        models["M1"] = models["C1"] = (natural[-1], k_nat, it_nat)
    if "C2" in conditions:
        c2 = train_natural(key_c2, fd.train_synthetic, fd.train_synthetic_head, k_c2, it_c2, cfg)
        models["C2"] = (c2[-1], k_c2, it_c2)
    if "C3-1" in conditions:
        h = adapt_history(
            models["M1"][0], fd.train_synthetic, fd.train_synthetic_head, it_31, False, cfg
        )
        models["C3-1"] = (h[-1], k_nat, it_31)
    if "C3-2" in conditions:
        h = adapt_history(
            models["M1"][0], fd.train_synthetic, fd.train_synthetic_head, it_32, True, cfg
        )
        models["C3-2"] = (h[-1], k_nat, it_32)
    ref = reference(fd, rng)
    rows, examples = [], {}
    # Models of one size tested on the same speech are synthesized together.
    groups: dict[tuple, list[str]] = {}
    for condition in conditions:
        kind = "natural" if condition == "M1" else "synthetic"
        groups.setdefault((kind, models[condition][1]), []).append(condition)
    synths = {}
    for group in groups.values():
        speech = _tests(fd, group[0])[0]
        for c, out in zip(
            group, synthesize_many([models[c][0] for c in group], speech, cfg), strict=True
        ):
            synths[c] = out
    for condition in conditions:
        _, k, it = models[condition]
        speech, head, ids, voices = _tests(fd, condition)
        synth = synths[condition]
        values, per = evaluate(synth, speech, head, rng, cfg)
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
) -> list[dict]:
    """One state count of the Figure 2 grid: metrics after every iteration 1..N.

    ``natural``: a jDBN trained on natural speech, scored as M1 (natural validation speech)
    and C1 (synthetic); ``synthetic``: trained on the parallel corpus, scored as C2;
    ``adapt``: the natural model after ``train.num_iters`` EM iterations MAP-adapted, scored
    as C3-1 and C3-2 after every adaptation iteration 1..``adapt.grid_iters``.
    """
    cfg = settings
    rng = np.random.default_rng([cfg.eval.seed, fold + 1, num_states])
    key_nat, key_c2 = jax.random.split(key)
    rows = []
    iters = cfg.train.grid_iters
    jobs = []
    natural = None
    wanted = set(cfg.eval.grid_conditions)
    parts = [p for p in parts if p != "synthetic" or "C2" in wanted]
    parts = [p for p in parts if p != "adapt" or {"C3-1", "C3-2"} & wanted]
    if "natural" in parts or "adapt" in parts:
        natural = train_natural(
            key_nat,
            fd.train_natural,
            fd.train_head,
            num_states,
            max(iters, cfg.train.num_iters),
            cfg,
        )
    if "natural" in parts:
        for condition in ("M1", "C1"):
            if condition in wanted:
                jobs += [(condition, i + 1, natural[i]) for i in range(iters)]
    if "synthetic" in parts:
        c2 = train_natural(
            key_c2, fd.train_synthetic, fd.train_synthetic_head, num_states, iters, cfg
        )
        jobs += [("C2", i + 1, c2[i]) for i in range(iters)]
    if "adapt" in parts:
        prior = natural[cfg.train.num_iters - 1]
        for condition, covs in (("C3-1", False), ("C3-2", True)):
            if condition not in wanted:
                continue
            h = adapt_history(
                prior, fd.train_synthetic, fd.train_synthetic_head, cfg.adapt.grid_iters, covs, cfg
            )
            jobs += [(condition, i + 1, h[i]) for i in range(len(h))]
    groups: dict[str, list] = {}
    for condition, iteration, params in jobs:
        groups.setdefault(condition, []).append((iteration, params))
    for condition, items in tqdm(
        groups.items(), desc=f"grid K={num_states}", disable=not cfg.progress, leave=False
    ):
        speech, head, _, _ = _tests(fd, condition)
        synths = synthesize_many([p for _, p in items], speech, cfg)
        for (iteration, _), synth in zip(items, synths, strict=True):
            values, _ = evaluate(synth, speech, head, rng, cfg, with_baselines=False)
            rows += _rows(condition, fold, num_states, iteration, values, split)
    return rows
