"""Analysis of the naturalness ratings: ``hmjax study analyze ratings.jsonl --out DIR``.

Per condition: the mean rating with a 95 % confidence interval (Student's t on the ratings
of that condition), the median and the count. Across conditions: the Kruskal-Wallis H test
(:func:`scipy.stats.kruskal`); pairwise: Tukey's HSD (:func:`scipy.stats.tukey_hsd`) and
Dunn's test on the pooled ranks (Dunn 1964, with the tie correction of Glantz 2012),
adjusted for the number of pairs by Holm's step-down method or Bonferroni. Writes
``summary.csv`` (per condition), ``pairwise.csv`` (per pair), ``summary.md`` and
``figure4.png`` (bars with CI whiskers and brackets over the pairs that Dunn's test finds
different, like Figure 4 of Sadoughi & Busso 2016).

Every rating is treated as an independent observation, as Kruskal-Wallis, Tukey's HSD and
Dunn's test assume; ratings of one rater are not modelled as repeated measures.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from itertools import combinations
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

__all__ = [
    "Analysis",
    "StudyDataError",
    "analyze",
    "condition_order",
    "dunn_test",
    "figure4",
    "p_adjust",
    "read_ratings",
    "significant_pairs",
    "write_report",
]

REQUIRED = ("rater", "segment", "condition", "rating")
SCALE = (1, 5)
#: Conditions in the order of Table 1; others follow alphabetically.
KNOWN_ORDER = ("original", "M1", "C1", "C2", "C3-1", "C3-2")


class StudyDataError(ValueError):
    """A ratings file that cannot be analysed (names the file, and the line if one is bad)."""


class Analysis(NamedTuple):
    """Results of :func:`analyze`.

    Attributes:
        summary: one row per condition: ``condition, n, mean, sd, ci_low, ci_high, median``.
        pairwise: one row per pair ``a, b``: ``mean_diff`` (a - b), Tukey ``tukey_p``,
            ``tukey_ci_low``/``tukey_ci_high``, Dunn ``dunn_z`` (mean rank a - b, scaled),
            ``dunn_p`` (unadjusted) and ``dunn_p_adj``.
        kruskal_h, kruskal_p: the Kruskal-Wallis statistic and p-value.
        correction: ``holm`` or ``bonferroni`` (Dunn's adjustment).
        num_raters, num_segments: distinct raters and segments in the file.
        corpus: corpus labels found in the rows (``simulated`` for the demo corpus).
    """

    summary: pd.DataFrame
    pairwise: pd.DataFrame
    kruskal_h: float
    kruskal_p: float
    correction: str
    num_raters: int
    num_segments: int
    corpus: tuple[str, ...]


# ---- reading --------------------------------------------------------------------------


def read_ratings(path: str | Path) -> pd.DataFrame:
    """The ratings of a JSONL file (one JSON object per line; blank lines are skipped).

    Raises:
        StudyDataError: the file is missing or empty, a line is not a JSON object, lacks
            one of ``rater, segment, condition, rating``, or has a rating that is not an
            integer in 1..5 (the message names the file and the line number).
    """
    path = Path(path)
    if not path.is_file():
        raise StudyDataError(f"{path}: no such ratings file")
    rows = []
    with path.open(encoding="utf-8") as f:
        for number, line in enumerate(f, start=1):
            if not line.strip():
                continue
            where = f"{path}, line {number}"
            try:
                row = json.loads(line)
            except json.JSONDecodeError as err:
                raise StudyDataError(f"{where}: not valid JSON ({err.msg})") from None
            if not isinstance(row, dict):
                raise StudyDataError(f"{where}: expected a JSON object, got {type(row).__name__}")
            missing = [k for k in REQUIRED if k not in row]
            if missing:
                raise StudyDataError(f"{where}: missing field(s) {', '.join(missing)}")
            rating = row["rating"]
            if (
                isinstance(rating, bool)
                or not isinstance(rating, int)
                or not SCALE[0] <= rating <= SCALE[1]
            ):
                raise StudyDataError(
                    f"{where}: rating must be an integer in {SCALE[0]}..{SCALE[1]}, got {rating!r}"
                )
            for key in ("rater", "segment", "condition"):
                if not isinstance(row[key], str) or not row[key]:
                    raise StudyDataError(f"{where}: {key} must be a non-empty string")
            row["line"] = number
            rows.append(row)
    if not rows:
        raise StudyDataError(f"{path}: no ratings (the file is empty)")
    return pd.DataFrame(rows)


def condition_order(conditions) -> list[str]:
    """Conditions in Table 1 order (``original, M1, C1, C2, C3-1, C3-2``), others after."""
    present = set(conditions)
    known = [c for c in KNOWN_ORDER if c in present]
    return known + sorted(present - set(known))


# ---- statistics -----------------------------------------------------------------------


def p_adjust(pvalues: Sequence[float], method: str = "holm") -> np.ndarray:
    """Family-wise adjusted p-values: ``holm`` (step-down Bonferroni), ``bonferroni``, or
    ``none``."""
    p = np.asarray(pvalues, dtype=float)
    m = p.size
    if method == "none" or m == 0:
        return p.copy()
    if method == "bonferroni":
        return np.minimum(1.0, p * m)
    if method != "holm":
        raise ValueError(f"unknown correction {method!r}; use holm, bonferroni or none")
    order = np.argsort(p, kind="stable")
    # Holm 1979: p_(j) * (m - j + 1), made monotone by a running maximum.
    stepped = np.maximum.accumulate(p[order] * (m - np.arange(m)))
    out = np.empty(m)
    out[order] = np.minimum(1.0, stepped)
    return out


def dunn_test(
    groups: Sequence[Sequence[float]], correction: str = "holm"
) -> tuple[np.ndarray, np.ndarray]:
    """Dunn's pairwise test on the ranks of all observations pooled (Dunn 1964).

    With $N$ observations, average ranks, $\\bar R_i$ the mean rank of group $i$ ($n_i$
    observations) and $t$ the sizes of the groups of tied values,

    $$z_{ij} = \\frac{\\bar R_i - \\bar R_j}{\\sqrt{\\left(\\frac{N(N+1)}{12} -
    \\frac{\\sum (t^3 - t)}{12 (N - 1)}\\right)\\left(\\frac{1}{n_i} + \\frac{1}{n_j}\\right)}}$$

    and the two-sided $p_{ij} = 2\\,\\Phi(-|z_{ij}|)$, adjusted over the $k(k-1)/2$ pairs.

    Returns:
        ``(z, p)``: ``(k, k)`` arrays; ``z`` is antisymmetric, ``p`` symmetric (adjusted,
        ones on the diagonal).
    """
    from scipy.stats import norm, rankdata

    sizes = np.array([len(g) for g in groups])
    if len(groups) < 2 or (sizes < 1).any():
        raise ValueError("Dunn's test needs at least two non-empty groups")
    values = np.concatenate([np.asarray(g, dtype=float) for g in groups])
    n = values.size
    ranks = rankdata(values)  # average ranks for ties
    labels = np.repeat(np.arange(len(groups)), sizes)
    mean_ranks = np.bincount(labels, weights=ranks) / sizes
    _, ties = np.unique(values, return_counts=True)
    tie_term = float(np.sum(ties.astype(float) ** 3 - ties)) / (12.0 * (n - 1)) if n > 1 else 0.0
    variance = n * (n + 1) / 12.0 - tie_term
    k = len(groups)
    z = np.zeros((k, k))
    p = np.ones((k, k))
    pairs = list(combinations(range(k), 2))
    raw = []
    for i, j in pairs:
        scale = math.sqrt(variance * (1.0 / sizes[i] + 1.0 / sizes[j])) if variance > 0 else 0.0
        diff = mean_ranks[i] - mean_ranks[j]
        zij = diff / scale if scale > 0 else 0.0  # every value tied: no evidence either way
        z[i, j], z[j, i] = zij, -zij
        raw.append(2.0 * norm.sf(abs(zij)))
    adjusted = p_adjust(raw, correction)
    for (i, j), value in zip(pairs, adjusted, strict=True):
        p[i, j] = p[j, i] = value
    return z, p


def _mean_ci(x: np.ndarray, level: float = 0.95) -> tuple[float, float, float, float]:
    from scipy.stats import t

    mean = float(np.mean(x))
    if x.size < 2:
        return mean, float("nan"), float("nan"), float("nan")
    sd = float(np.std(x, ddof=1))
    half = float(t.ppf(0.5 + level / 2, x.size - 1)) * sd / math.sqrt(x.size)
    return mean, sd, mean - half, mean + half


def analyze(ratings: pd.DataFrame, correction: str = "holm") -> Analysis:
    """Summary per condition, Kruskal-Wallis, Tukey HSD and Dunn's test.

    Raises:
        StudyDataError: fewer than two conditions, or a condition with fewer than two
            ratings (Tukey's HSD needs a variance in every group).
    """
    from scipy.stats import kruskal, tukey_hsd

    if correction not in ("holm", "bonferroni"):
        raise ValueError(f"correction must be holm or bonferroni, got {correction!r}")
    conditions = condition_order(ratings["condition"])
    if len(conditions) < 2:
        raise StudyDataError(
            f"ratings of {len(conditions)} condition(s) ({', '.join(conditions)}): "
            "comparisons need at least two"
        )
    groups = [ratings.loc[ratings.condition == c, "rating"].to_numpy(float) for c in conditions]
    small = [c for c, g in zip(conditions, groups, strict=True) if g.size < 2]
    if small:
        raise StudyDataError(f"condition(s) {', '.join(small)} have fewer than two ratings")
    summary = []
    for c, g in zip(conditions, groups, strict=True):
        mean, sd, low, high = _mean_ci(g)
        summary.append(
            dict(condition=c, n=g.size, mean=mean, sd=sd, ci_low=low, ci_high=high,
                 median=float(np.median(g)))
        )  # fmt: skip
    pooled = np.concatenate(groups)
    if np.all(pooled == pooled[0]):
        h, p_kw = 0.0, 1.0  # scipy refuses all-identical values; there is nothing to detect
    else:
        result = kruskal(*groups)
        h, p_kw = float(result.statistic), float(result.pvalue)
    if all(np.all(g == g[0]) for g in groups):
        tukey_p = np.where(np.eye(len(groups)) == 1, 1.0, np.nan)
        tukey_low = tukey_high = np.full((len(groups),) * 2, np.nan)
    else:
        tukey = tukey_hsd(*groups)
        ci = tukey.confidence_interval(0.95)
        tukey_p, tukey_low, tukey_high = tukey.pvalue, ci.low, ci.high
    z, p_dunn = dunn_test(groups, correction)
    _, p_raw = dunn_test(groups, "none")
    pairwise = []
    for i, j in combinations(range(len(conditions)), 2):
        pairwise.append(
            dict(
                a=conditions[i],
                b=conditions[j],
                mean_diff=float(groups[i].mean() - groups[j].mean()),
                tukey_p=float(tukey_p[i, j]),
                tukey_ci_low=float(tukey_low[i, j]),
                tukey_ci_high=float(tukey_high[i, j]),
                dunn_z=float(z[i, j]),
                dunn_p=float(p_raw[i, j]),
                dunn_p_adj=float(p_dunn[i, j]),
            )
        )
    corpus = ()
    if "corpus" in ratings:
        corpus = tuple(sorted({str(c) for c in ratings["corpus"].dropna()}))
    return Analysis(
        pd.DataFrame(summary),
        pd.DataFrame(pairwise),
        h,
        p_kw,
        correction,
        int(ratings["rater"].nunique()),
        int(ratings["segment"].nunique()),
        corpus,
    )


def significant_pairs(analysis: Analysis, alpha: float = 0.05) -> list[tuple[str, str, float]]:
    """``(a, b, adjusted p)`` of the pairs Dunn's test separates at ``alpha``."""
    rows = analysis.pairwise[analysis.pairwise.dunn_p_adj < alpha]
    return [(r.a, r.b, float(r.dunn_p_adj)) for r in rows.itertuples()]


def _stars(p: float) -> str:
    return "***" if p < 0.001 else "**" if p < 0.01 else "*"


def _simulated(analysis: Analysis) -> bool:
    return any("simulated" in c.lower() for c in analysis.corpus)


# ---- outputs --------------------------------------------------------------------------


def figure4(analysis: Analysis, path: str | Path, alpha: float = 0.05) -> Path:
    """Bar plot of the mean ratings with 95 % CI whiskers and significance brackets."""
    from matplotlib.figure import Figure  # no pyplot: no global backend switch

    s = analysis.summary
    x = np.arange(len(s))
    fig = Figure(figsize=(1.3 * len(s) + 2.0, 3.8))
    ax = fig.subplots()
    err = np.vstack([s["mean"] - s["ci_low"], s["ci_high"] - s["mean"]])
    ax.bar(x, s["mean"] - SCALE[0], bottom=SCALE[0], color="#8fb3d9", edgecolor="#2b4c70",
           yerr=err, capsize=6, error_kw={"elinewidth": 1.2})  # fmt: skip
    ax.set_xticks(x, s["condition"])
    ax.set_ylabel("naturalness (1-5), mean and 95 % CI")
    ax.set_ylim(SCALE[0], SCALE[1])
    index = {c: i for i, c in enumerate(s["condition"])}
    top = float(np.nanmax(s["ci_high"]))
    level = max(top, float(s["mean"].max())) + 0.15
    pairs = sorted(significant_pairs(analysis, alpha), key=lambda t: abs(index[t[0]] - index[t[1]]))
    for a, b, p in pairs:
        i, j = sorted((index[a], index[b]))
        ax.plot([i, i, j, j], [level, level + 0.08, level + 0.08, level], color="black", lw=1)
        ax.text((i + j) / 2, level + 0.1, _stars(p), ha="center", va="bottom")
        level += 0.35
    ax.set_ylim(SCALE[0], max(SCALE[1], level + 0.2))
    title = (
        f"{analysis.num_raters} raters, {analysis.num_segments} segments; "
        f"Kruskal-Wallis p = {analysis.kruskal_p:.3g}"
    )
    if _simulated(analysis):
        title = "SIMULATED corpus stimuli\n" + title
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(
        f"brackets: Dunn's test, {analysis.correction}-adjusted "
        "(* p < .05, ** p < .01, *** p < .001)",
        fontsize=8,
    )
    ax.spines[["top", "right"]].set_visible(False)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    return path


def markdown(analysis: Analysis, source: str = "") -> str:
    """The summary as markdown: per condition, the Kruskal-Wallis test, the pairs."""
    lines = ["# Perceptual study: naturalness of the head motion", ""]
    if _simulated(analysis):
        lines += [
            "Stimuli built from the SIMULATED corpus (synthetic speech, simulated head "
            "motion); not IEMOCAP.",
            "",
        ]
    lines += [
        f"{int(analysis.summary.n.sum())} ratings from "
        f"{analysis.num_raters} raters on {analysis.num_segments} segments"
        + (f" ({source})" if source else "")
        + ".",
        "",
        "| condition | n | mean | 95 % CI | sd | median |",
        "| --- | ---: | ---: | --- | ---: | ---: |",
    ]
    for r in analysis.summary.itertuples():
        lines.append(
            f"| {r.condition} | {r.n} | {r.mean:.2f} | [{r.ci_low:.2f}, {r.ci_high:.2f}] "
            f"| {r.sd:.2f} | {r.median:g} |"
        )
    lines += [
        "",
        f"Kruskal-Wallis: H = {analysis.kruskal_h:.3f}, p = {analysis.kruskal_p:.3g}.",
        "",
        f"| pair | mean diff | Tukey HSD p | Dunn z | Dunn p ({analysis.correction}) |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for r in analysis.pairwise.itertuples():
        lines.append(
            f"| {r.a} vs {r.b} | {r.mean_diff:+.2f} | {r.tukey_p:.3g} | {r.dunn_z:+.2f} "
            f"| {r.dunn_p_adj:.3g} |"
        )
    lines += ["", "Each rating is treated as an independent observation.", ""]
    return "\n".join(lines)


def write_report(analysis: Analysis, out: str | Path, source: str = "") -> dict[str, Path]:
    """``summary.csv``, ``pairwise.csv``, ``summary.md`` and ``figure4.png`` in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "summary": out / "summary.csv",
        "pairwise": out / "pairwise.csv",
        "markdown": out / "summary.md",
        "figure": out / "figure4.png",
    }
    analysis.summary.to_csv(paths["summary"], index=False)
    analysis.pairwise.to_csv(paths["pairwise"], index=False)
    paths["markdown"].write_text(markdown(analysis, source))
    figure4(analysis, paths["figure"])
    return paths
