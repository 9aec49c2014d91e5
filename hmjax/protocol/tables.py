"""Table 1 of Sadoughi & Busso (2016) and its companions as Markdown, from result rows.

- :func:`table1`: one row per condition, the mean over CV units of each metric, with its
  mismatched-pairs baseline beside every CCA. Two-tailed paired t-tests of each condition
  against C1 mark the means: ``*`` p < 0.05, ``†`` p < 0.01. A second table gives the same
  tests across test utterances (turn-level CCAs; each utterance is in exactly one test fold,
  and a synthetic condition's value for a sentence is averaged over the voices when paired
  with M1), which has far more samples than 5 folds but treats utterances as independent.
- :func:`variants_table`, :func:`synthesis_table`, :func:`utterance_table`: the orderings
  under each configuration, the synthesis variants, the per-utterance tests.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from hmjax._util.markdown import table_row, table_rule
from hmjax.protocol.config import BASELINES, CONDITIONS
from hmjax.protocol.stats import (
    PAPER_ORDERINGS,
    ROWS,
    _mark,
    _units,
    compare,
    paired_tests,
    utterance_tests,
)

__all__ = ["synthesis_table", "table1", "variants_table"]


COLUMNS = (
    ("cca_sh_turn", "CCA_s&h turn"),
    ("cca_sh_global", "CCA_s&h global"),
    ("cca_h_turn", "CCA_h turn"),
    ("cca_h_global", "CCA_h global"),
    ("kld", "KLD"),
    ("amplitude_ratio", "amp. ratio"),
    ("kld_knn", "KLD kNN"),
)


#: Table 1b: the metrics beyond the paper's; ``better``: higher, lower or closer to the
#: recorded motion's value (``original``).
MODERN = (
    ("beat_consistency", "beat cons.", "closer"),
    ("fd_pose", "FD pose", "lower"),
    ("fd_velocity", "FD velocity", "lower"),
    ("hellinger_velocity", "Hellinger vel.", "lower"),
    ("hellinger_acceleration", "Hellinger acc.", "lower"),
    ("jerk", "jerk (deg/s³)", "closer"),
    ("amplitude_ratio", "amp. ratio", "closer"),
    ("cca_genea", "CCA GENEA", "higher"),
    ("diversity", "diversity", "higher"),
)


DESCRIPTION = {
    "M1": "train natural, test natural",
    "C1": "train natural, test synthetic",
    "C2": "train synthetic (parallel corpus), test synthetic",
    "C3-1": "natural model, MAP-adapted means, test synthetic",
    "C3-2": "natural model, MAP-adapted means + covariances, test synthetic",
    "still": "baseline: no motion (the training mean pose)",
    "wobbler": "baseline: loudness-gated sinusoids (conf/baselines)",
    "shuffled": "baseline: recorded motion of another test utterance",
    "original": "the recorded motion (the ceiling)",
}


#: How Table 1 names the corpus of a release (its rows say ``corpus=iemocap`` ...).
CORPUS_NAMES = {
    "iemocap": "IEMOCAP",
    "beat": "BEAT",
    "genea": "GENEA 2023 (Talking With Hands)",
    "zeggs": "ZEGGS",
    "beat2": "BEAT2 (SMPL-X)",
}


def _fold_words(rules: set[str]) -> str:
    if rules == {"session"}:
        return "leave-one-session-out (speaker-disjoint)"
    if rules == {"take"}:
        return "take-disjoint (one speaker: NOT speaker-disjoint)"
    return "speaker/session-disjoint"


def _cell(mean, std, key, mark="", digits=3) -> str:
    if key not in mean or not np.isfinite(mean[key]):
        return "–"
    sd = std.get(key, np.nan)
    value = mean[key]
    fmt = f"{{:.{digits}f}}" if abs(value) < 1e4 else "{:.3g}"
    cell = fmt.format(value)
    if np.isfinite(sd):
        cell += " ± " + (fmt.format(sd))
    return cell + mark


def _units_text(rows: pd.DataFrame, rules: set[str]) -> str:
    folds = sorted(set(rows.fold))
    seeds = sorted(set(rows.seed)) if "seed" in rows else [0]
    return (
        f"{len(seeds)} seed(s) x {len(folds)} {_fold_words(rules)} CV folds "
        f"({len(seeds) * len(folds)} units)"
    )


def table1(rows: pd.DataFrame, corpus: str | None = None) -> str:
    """Table 1 (Markdown) from CV rows of one configuration: the paper's metrics for the
    conditions and the baselines, then Table 1b with the metrics beyond the paper's."""
    rows = rows[rows.level == "fold"] if "level" in rows else rows
    corpus = corpus or ", ".join(sorted(set(rows.corpus)))
    present = set(rows.condition)
    conditions = [c for c in ROWS if c in present]
    mean = rows.groupby(["condition", "metric"]).value.mean()
    std = rows.groupby(["condition", "metric"]).value.std()
    tests = {m: paired_tests(rows, m) for m in {*dict(COLUMNS), *dict((m, 0) for m, *_ in MODERN)}}
    simulated = "simulated" in corpus.lower()
    rules = set(rows.fold_by.dropna()) if "fold_by" in rows else set()
    synthesis = (
        sorted(set(rows[rows.condition.isin(CONDITIONS)].synthesis)) if "synthesis" in rows else []
    )
    lines = [
        f"# Table 1 — {CORPUS_NAMES.get(corpus, corpus)}"
        + (" (SIMULATED data, not IEMOCAP)" if simulated else ""),
        "",
        f"Mean over {_units_text(rows, rules)}, ± std across them"
        + (f"; synthesis {', '.join(synthesis)}" if synthesis else "")
        + ". In brackets: the mismatched-pairs level (the same metric with utterances paired "
        "at random over every pairing, lengths matched). KLD = KL(p_orig ‖ q_synth) in nats "
        "(closed form between fitted Gaussians; kNN estimate beside it), lower is better, "
        "but read it with the amplitude ratio (std synthesized / std original, mean of the "
        "axes): a motion that is too small is penalised differently from one that is too "
        "large. Baselines are tested on the natural speech. Two-tailed paired t-test "
        "against C1 across the units: * p < 0.05, † p < 0.01.",
        "",
    ]
    header = ["Condition", "K", "iter"] + [label for _, label in COLUMNS]
    lines += [table_row(header), table_rule(3, len(COLUMNS))]
    meta = rows.groupby("condition")[["num_states", "iteration"]].first()
    for c in conditions:
        baseline = c in BASELINES
        k, it = (
            ("–", "–")
            if baseline
            else (str(int(meta.loc[c, "num_states"])), str(int(meta.loc[c, "iteration"])))
        )
        cells = [c, k, it]
        for metric, _ in COLUMNS:
            cell = _cell(mean, std, (c, metric), _mark(tests[metric].get(c, np.nan)))
            base = (c, f"{metric}_mismatched")
            if cell != "–" and base in mean and np.isfinite(mean[base]):
                cell += f" [{mean[base]:.3f}]"
            cells.append(cell)
        lines.append(table_row(cells))
    ref = rows[rows.metric == "cca_ref_turn"]
    if not ref.empty:
        refm = rows[rows.metric == "cca_ref_turn_mismatched"].value.mean()
        lines += [
            "",
            f"Reference: turn-level CCA between original head and natural speech "
            f"{ref.groupby(_units(ref)).value.first().mean():.3f} (mismatched {refm:.3f}); "
            "the paper reports 0.77 on IEMOCAP.",
        ]
    modern = [(m, label) for m, label, _ in MODERN if m in set(rows.metric)]
    if modern:
        lines += [
            "",
            "## Table 1b — metrics beyond the paper's",
            "",
            "Beat consistency: audio onsets vs local minima of head speed (EMAGE, σ = 0.3 s); "
            "FD: Fréchet distance between Gaussians of pose frames / of 0.5 s velocity windows; "
            "Hellinger: distance between speed (velocity) and acceleration-magnitude "
            "histograms (GENEA); jerk: mean |third derivative|; CCA GENEA: sklearn CCA "
            "between synthesized and original head; diversity: mean distance between draws "
            "for the same speech (0 for deterministic synthesis). The recorded motion "
            "(`original`) gives each metric's target.",
            "",
            table_row(["Condition", *(label for _, label in modern)]),
            table_rule(1, len(modern)),
        ]
        for c in conditions:
            cells = [c] + [
                _cell(mean, std, (c, m), _mark(tests[m].get(c, np.nan))) for m, _ in modern
            ]
            lines.append(table_row(cells))
    lines += ["", "Conditions: " + "; ".join(f"{c}: {DESCRIPTION[c]}" for c in conditions)]
    return "\n".join(lines) + "\n"


def _flatten(cfg: Mapping, prefix: str = "") -> dict[str, object]:
    out = {}
    for key, value in cfg.items():
        if isinstance(value, Mapping):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def variants_table(rows: pd.DataFrame, configs: Mapping[str, Mapping]) -> str:
    """Which of the paper's orderings hold under each configuration of ``rows``.

    Args:
        rows: CV rows of several configurations (``config_hash``), e.g. a sweep of the
            ``adapt`` group into one output folder.
        configs: ``{config_hash: resolved config}``; each configuration is named by the
            settings in which the configurations differ (paths and seeds ignored).

    Returns:
        Markdown: one row per configuration, one column per ordering with the mean
        difference, the paired p-value over (seed, fold) units and whether it holds.
    """
    flat = {h: _flatten(c) for h, c in configs.items() if h in set(rows.config_hash)}
    keys = sorted(
        k
        for k in set().union(*flat.values())
        if not k.startswith(("paths.", "hydra.", "launcher."))
        and k not in ("seeds", "resume")
        and len({repr(f.get(k)) for f in flat.values()}) > 1
    )
    orderings = [*PAPER_ORDERINGS, ("C3-2", "C1", "cca_sh_turn", "higher")]
    orderings += [("C3-1", "C1", "cca_h_turn", "higher"), ("C3-1", "C1", "kld", "lower")]
    header = [f"{a} vs {b} {m}" for a, b, m, _ in orderings]
    lines = [
        "# The paper's orderings under each configuration",
        "",
        "Each cell: mean of the first minus the second over the paired (seed, fold) units, "
        "the two-tailed paired t-test p-value, and ✓ where the paper's ordering holds with "
        "p < 0.05 (✗ where the opposite does; · neither).",
        "",
        table_row(["configuration", *header]),
        table_rule(1, len(header)),
    ]
    for h, cfg in flat.items():
        sub = rows[rows.config_hash == h]
        name = ", ".join(f"{k}={cfg.get(k)}" for k in keys) or h
        cells = [name]
        for a, b, metric, better in orderings:
            c = compare(sub, a, b, metric, better)
            if c is None:
                cells.append("–")
                continue
            mark = "·" if not c.p < 0.05 else "✓" if c.holds else "✗"
            cells.append(f"{c.mean_a - c.mean_b:+.3f} (p = {c.p:.2g}) {mark}")
        lines.append(table_row(cells))
    return "\n".join(lines) + "\n"


#: Columns of the synthesis-variant table.
SYNTHESIS_COLUMNS = (
    ("cca_sh_turn", "CCA_s&h turn"),
    ("cca_h_turn", "CCA_h turn"),
    ("kld", "KLD"),
    ("amplitude_ratio", "amp. ratio"),
    ("jerk", "jerk"),
    ("fd_velocity", "FD vel."),
    ("hellinger_velocity", "Hell. vel."),
    ("beat_consistency", "beat cons."),
    ("diversity", "diversity"),
)


def synthesis_table(rows: pd.DataFrame) -> str:
    """The synthesis variants of each compared condition (``level`` ``fold``/``variant``),
    with the recorded motion's values as the target."""
    if "synthesis" not in rows or not (rows.level == "variant").any():
        return ""
    compared = sorted(set(rows[rows.level == "variant"].condition), key=ROWS.index)
    sub = rows[rows.level.isin(["fold", "variant"])]
    mean = sub.groupby(["condition", "synthesis", "metric"]).value.mean()
    std = sub.groupby(["condition", "synthesis", "metric"]).value.std()
    lines = [
        "",
        "## Synthesis methods",
        "",
        "Each synthesis variant of the same trained models (mean ± std over the units). "
        "`lp4`: 4 Hz zero-phase low-pass; `scaled`: per-axis gain calibrated on the training "
        "speech so the synthesized std matches the training head's; `mmse_residual`: MMSE "
        "plus a smooth residual with the posterior's spread.",
        "",
        table_row(["Condition", "synthesis", *(label for _, label in SYNTHESIS_COLUMNS)]),
        table_rule(2, len(SYNTHESIS_COLUMNS)),
    ]
    for c in compared:
        for label in sorted(set(sub[sub.condition == c].synthesis)):
            cells = [c, label] + [_cell(mean, std, (c, label, m)) for m, _ in SYNTHESIS_COLUMNS]
            lines.append(table_row(cells))
    if "original" in set(sub.condition):
        cells = ["original", "recorded"] + [
            _cell(mean, std, ("original", "baseline", m)) for m, _ in SYNTHESIS_COLUMNS
        ]
        lines.append(table_row(cells))
    return "\n".join(lines) + "\n"


def utterance_table(rows: pd.DataFrame) -> str:
    """The across-utterance paired t-tests vs C1 as Markdown (empty without C1)."""
    if "C1" not in set(rows.condition):
        return ""
    lines = [
        "",
        "## Paired t-tests against C1 across test utterances",
        "",
        "Turn-level CCA per utterance, pooled over folds (each utterance is tested once). "
        "M1 is paired by sentence (C1's voices averaged); the synthetic conditions by "
        "(sentence, voice).",
        "",
        table_row(["Condition", "metric", "n", "mean diff vs C1", "p"]),
        table_rule(2, 3),
    ]
    for metric in ("cca_sh_turn", "cca_h_turn"):
        for c, (n, diff, p) in utterance_tests(rows, metric).items():
            lines.append(table_row([c, metric, n, f"{diff:+.4f}{_mark(p)}", f"{p:.2g}"]))
    return "\n".join(lines) + "\n"
