"""One state count of the states x iterations grid of Figure 2 (Sec. 5.1)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import jax
import numpy as np
from tqdm.auto import tqdm

from hmjax.protocol.config import Settings
from hmjax.protocol.folds import FoldData, pack_fold
from hmjax.protocol.rows import fold_rows
from hmjax.protocol.score import ScoredPart, scored_parts, synthesize_many
from hmjax.protocol.train import adapt_c3, train_c2, train_m1

__all__ = ["grid_rows"]


def grid_rows(
    fd: FoldData,
    fold: int,
    settings: Settings,
    key,
    num_states: int,
    parts: Sequence[str] = ("natural", "synthetic", "adapt"),
    split: str = "validation",
    executor=None,
    *,
    tests: Mapping[str, ScoredPart] | None = None,
):
    """One state count of the Figure 2 grid: metrics after every iteration 1..N.

    ``natural``: a jDBN trained on natural speech, scored as M1 (natural validation speech)
    and C1 (synthetic); ``synthetic``: trained on the parallel corpus, scored as C2;
    ``adapt``: the natural model after ``conditions.num_iters`` EM iterations MAP-adapted,
    scored as C3-1 and C3-2 after every adaptation iteration 1..``adapt.grid_iters``. Only
    the conditions of ``eval.grid_conditions`` are trained and scored.

    ``fd`` is packed here unless :func:`~hmjax.protocol.folds.pack_fold` did it, and
    ``tests`` (:func:`~hmjax.protocol.score.scored_parts` of ``eval.grid_conditions``)
    built here unless given: pass both to share them between the state counts of a fold.

    Returns the rows; with an ``executor`` (``concurrent.futures``), a future of them: the
    models are trained and their motion synthesized here, the (numpy) scoring runs in the
    executor, so it overlaps the next state count's training.
    """
    cfg = settings
    wanted = set(cfg.eval.grid_conditions)
    fd = pack_fold(fd, cfg.eval.grid_conditions)
    if tests is None:
        tests = scored_parts(fd, cfg.eval.grid_conditions, cfg)
    rng = np.random.default_rng([cfg.eval.seed, fold + 1, num_states])
    key_m1, key_c2 = jax.random.split(key)
    iters = cfg.train.grid_iters
    prior_iters = cfg.conditions.num_iters
    score_natural = "natural" in parts and bool({"M1", "C1"} & wanted)
    score_c2 = "synthetic" in parts and "C2" in wanted
    score_c3 = "adapt" in parts and bool({"C3-1", "C3-2"} & wanted)
    jobs = []
    if score_natural or score_c3:
        natural = train_m1(key_m1, fd, num_states, max(iters, prior_iters), cfg)
    if score_natural:
        for condition in ("M1", "C1"):
            if condition in wanted:
                jobs += [(condition, i + 1, natural[i]) for i in range(iters)]
    if score_c2:
        c2 = train_c2(key_c2, fd, num_states, iters, cfg)
        jobs += [("C2", i + 1, c2[i]) for i in range(iters)]
    if score_c3:
        prior = natural[prior_iters - 1]
        for condition, covs in (("C3-1", False), ("C3-2", True)):
            if condition not in wanted:
                continue
            h = adapt_c3(prior, fd, cfg.adapt.grid_iters, covs, cfg)
            jobs += [(condition, i + 1, h[i]) for i in range(len(h))]
    groups: dict[str, list] = {}
    for condition, iteration, params in jobs:
        groups.setdefault(condition, []).append((iteration, params))
    scored = []
    for condition, items in tqdm(
        groups.items(), desc=f"grid K={num_states}", disable=not cfg.progress, leave=False
    ):
        part, scorer = tests[condition]
        synths = synthesize_many([p for _, p in items], part.speech, cfg, packed=part.packed)
        scored += [
            (condition, i, synth, scorer) for (i, _), synth in zip(items, synths, strict=True)
        ]

    def score():
        rows = []
        for condition, iteration, synth, scorer in scored:
            values, _ = scorer(synth, rng, with_baselines=False)
            rows += fold_rows(condition, fold, num_states, iteration, values, split)
        return rows

    return score() if executor is None else executor.submit(score)
