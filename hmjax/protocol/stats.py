"""The tests behind Table 1 and its conclusions: paired t-tests against C1 over CV units and over
test utterances, and the orderings of the paper checked on the rows (:class:`Conclusion`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pandas as pd
from scipy import stats

from hmjax._util.markdown import table_row, table_rule
from hmjax.protocol.config import BASELINES, CONDITIONS

__all__ = [
    "ROWS",
    "Conclusion",
    "compare",
    "conclusions",
    "conclusions_text",
    "paired_tests",
    "strength",
]

#: Table 1's rows: the conditions, then the baselines.
ROWS = CONDITIONS + BASELINES


def _mark(p: float) -> str:
    if not np.isfinite(p):
        return ""
    return "†" if p < 0.01 else "*" if p < 0.05 else ""


def _units(rows: pd.DataFrame) -> list[str]:
    """The columns that identify a CV unit: ``fold`` and, when present, ``seed``."""
    return ["seed", "fold"] if "seed" in rows else ["fold"]


def paired_tests(rows: pd.DataFrame, metric: str, baseline: str = "C1") -> dict[str, float]:
    """Two-tailed paired t-test p-values of each condition vs ``baseline`` across the CV
    units (folds, or seeds x folds)."""
    agg = rows[(rows.level == "fold") & (rows.metric == metric)]
    wide = agg.pivot_table(index=_units(agg), columns="condition", values="value", aggfunc="mean")
    out = {}
    if baseline not in wide:
        return out
    for c in wide.columns:
        if c == baseline:
            continue
        pair = wide[[c, baseline]].dropna()
        if len(pair) >= 2 and np.ptp(pair[c].to_numpy() - pair[baseline].to_numpy()) > 0:
            out[c] = float(stats.ttest_rel(pair[c], pair[baseline]).pvalue)
        else:
            out[c] = float("nan")
    return out


def utterance_tests(rows: pd.DataFrame, metric: str, baseline: str = "C1") -> dict:
    """Paired t-tests across test utterances: ``{condition: (n, mean diff, p)}``."""
    utt = rows[(rows.level == "utterance") & (rows.metric == metric)]
    if utt.empty:
        return {}
    by_item = utt.groupby(["condition", "utterance", "voice"]).value.mean()
    by_sentence = utt.groupby(["condition", "utterance"]).value.mean()
    out = {}
    conditions = set(utt.condition)
    if baseline not in conditions:
        return out
    rank = {c: i for i, c in enumerate(CONDITIONS + BASELINES)}  # a total order, not a set's
    for c in sorted(conditions - {baseline}, key=lambda c: (rank.get(c, len(rank)), c)):
        if c == "M1" or c in BASELINES:  # natural speech: pair sentences (voices averaged)
            a, b = by_sentence[c], by_sentence[baseline]
        else:
            a, b = by_item[c], by_item[baseline]
        joined = pd.concat([a, b], axis=1, keys=["c", "b"], join="inner").dropna()
        if len(joined) < 2:
            continue
        diff = joined.c - joined.b
        p = float(stats.ttest_rel(joined.c, joined.b).pvalue) if diff.std() > 0 else np.nan
        out[c] = (len(joined), float(diff.mean()), p)
    return out


class Conclusion(NamedTuple):
    """One comparison computed from the rows (:func:`conclusions`).

    Attributes:
        a, b: the two conditions compared (``a`` is claimed to beat ``b``).
        metric: the metric; ``better``: ``higher``, ``lower`` or ``closer`` (to the recorded
            motion's value, ``original``).
        mean_a, mean_b: their means over the paired units.
        p: two-tailed paired t-test p-value over the (seed, fold) units (NaN: no test).
        n: paired units.
        holds: ``a`` is better than ``b`` on average.
        strength: a word for the evidence from ``p``.
    """

    a: str
    b: str
    metric: str
    better: str
    mean_a: float
    mean_b: float
    p: float
    n: int
    holds: bool
    strength: str

    @property
    def sentence(self) -> str:
        """The conclusion in words, computed from the numbers."""
        word = {"higher": "higher", "lower": "lower", "closer": "closer to the recorded"}
        numbers = f"{self.mean_a:.3f} vs {self.mean_b:.3f}"
        evidence = f"p = {self.p:.2g}, n = {self.n}" if np.isfinite(self.p) else "no test"
        on = f"on {self.metric} ({word[self.better]} is better)"
        if not self.p < 0.05:
            between = f"No significant difference between {self.a} and {self.b}"
            return f"{between} {on}: {numbers} ({evidence})"
        if self.holds:
            return f"{self.a} beats {self.b} {on}: {numbers} ({evidence}, {self.strength})"
        return (
            f"{self.b} beats {self.a} {on}, the reverse of the claim: {numbers} "
            f"({evidence}, {self.strength})"
        )


def strength(p: float) -> str:
    """A word for the evidence of a p-value."""
    if not np.isfinite(p):
        return "no test"
    if p < 0.001:
        return "very strong evidence"
    if p < 0.01:
        return "strong evidence"
    if p < 0.05:
        return "moderate evidence"
    if p < 0.1:
        return "weak evidence"
    return "no significant difference"


#: The paper's orderings (Sadoughi & Busso 2016, Table 1): M1 > C1 and C3-1 > C1 on
#: turn-level CCA_s&h, C2's KLD below C1's.
PAPER_ORDERINGS = (
    ("M1", "C1", "cca_sh_turn", "higher"),
    ("C3-1", "C1", "cca_sh_turn", "higher"),
    ("C2", "C1", "kld", "lower"),
)


#: Does a model beat the trivial generators? (a few metrics, never one).
BASELINE_METRICS = (
    ("cca_sh_turn", "higher"),
    ("cca_h_turn", "higher"),
    ("fd_velocity", "lower"),
    ("hellinger_velocity", "lower"),
    ("beat_consistency", "closer"),
)


def compare(rows: pd.DataFrame, a: str, b: str, metric: str, better: str) -> Conclusion | None:
    """``a`` vs ``b`` on ``metric`` over the paired (seed, fold) units of Table 1's rows;
    ``None`` if either is missing or undefined (e.g. CCA of a still head)."""
    rows = rows[rows.level == "fold"] if "level" in rows else rows
    sub = rows[rows.metric == metric]
    wide = sub.pivot_table(index=_units(sub), columns="condition", values="value", aggfunc="mean")
    if a not in wide or b not in wide:
        return None
    pair = wide[[a, b]].replace([np.inf, -np.inf], np.nan).dropna()
    if pair.empty:
        return None
    x, y = pair[a].to_numpy(), pair[b].to_numpy()
    if better == "closer":
        if "original" not in wide:
            return None
        target = wide.loc[pair.index, "original"].to_numpy()
        x, y = -np.abs(x - target), -np.abs(y - target)
    elif better == "lower":
        x, y = -x, -y
    diff = x - y
    p = float(stats.ttest_rel(x, y).pvalue) if len(diff) >= 2 and np.ptp(diff) > 0 else np.nan
    if len(diff) >= 2 and np.ptp(diff) == 0 and diff[0] != 0:
        p = 0.0  # the same nonzero difference in every unit
    return Conclusion(
        a,
        b,
        metric,
        better,
        float(pair[a].mean()),
        float(pair[b].mean()),
        p,
        len(pair),
        bool(diff.mean() > 0),
        strength(p),
    )


#: Is speech coupled to head motion in the data at all? The recorded motion against the
#: recorded motion of other utterances, by each coupling measure.
COUPLING_METRICS = (
    ("cca_sh_turn", "higher"),
    ("cca_sh_global", "higher"),
    ("beat_consistency", "higher"),
)


def conclusions(rows: pd.DataFrame) -> dict[str, list[Conclusion]]:
    """The paper's orderings, each model condition against the baselines, and the
    coupling in the data itself (``original`` vs ``shuffled``), computed."""
    out = {"paper orderings": [], "models vs baselines": [], "coupling in the data": []}
    for metric, better in COUPLING_METRICS:
        c = compare(rows, "original", "shuffled", metric, better)
        if c is not None:
            out["coupling in the data"].append(c)
    for a, b, metric, better in PAPER_ORDERINGS:
        c = compare(rows, a, b, metric, better)
        if c is not None:
            out["paper orderings"].append(c)
    present = set(rows.condition)
    for model in ("M1", "C1", "C2", "C3-1"):
        if model not in present:
            continue
        for baseline in ("shuffled", "wobbler", "still"):
            for metric, better in BASELINE_METRICS:
                c = compare(rows, model, baseline, metric, better)
                if c is not None:
                    out["models vs baselines"].append(c)
    return out


def conclusions_text(rows: pd.DataFrame) -> str:
    """:func:`conclusions` as Markdown, every sentence computed from the numbers."""
    found = conclusions(rows)
    lines = ["", "## Conclusions (computed)", ""]
    orderings = found["paper orderings"]
    if orderings:
        held = sum(c.holds and c.p < 0.05 for c in orderings)
        lines.append(
            f"Of the paper's {len(orderings)} orderings, {held} "
            + ("holds" if held == 1 else "hold")
            + " here with p < 0.05 "
            "(paired over seeds x folds):"
        )
        lines += [f"- {c.sentence}" for c in orderings]
    coupling = found["coupling in the data"]
    if coupling:
        lines += [
            "",
            "Is head motion coupled to speech in this data? The recorded motion against the "
            "recorded motion of other utterances (`shuffled`), per coupling measure:",
        ]
        lines += [f"- {c.sentence}" for c in coupling]
    vs = found["models vs baselines"]
    if vs:
        metrics_ = list(dict.fromkeys(c.metric for c in vs))
        lines += [
            "",
            "Models against the baselines (paired over seeds x folds; **better** / worse: "
            "p < 0.05, else n.s.; the means are in Table 1):",
            "",
            table_row(["model vs baseline", *metrics_, "verdict"]),
            table_rule(len(metrics_) + 2),
        ]
        pairs = dict.fromkeys((c.a, c.b) for c in vs)
        for a, b in pairs:
            these = {c.metric: c for c in vs if (c.a, c.b) == (a, b)}
            cells = []
            for m in metrics_:
                c = these.get(m)
                if c is None:
                    cells.append("–")
                    continue
                word = "n.s." if not c.p < 0.05 else "**better**" if c.holds else "worse"
                cells.append(f"{word} (p = {c.p:.2g})")
            wins = sum(c.holds and c.p < 0.05 for c in these.values())
            losses = sum(not c.holds and c.p < 0.05 for c in these.values())
            verdict = f"better on {wins}, worse on {losses} of {len(these)}"
            lines.append(table_row([f"{a} vs {b}", *cells, verdict]))
    return "\n".join(lines) + "\n"
