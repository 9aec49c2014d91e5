"""Table 1's significance marks: the paired t-tests against C1 (across folds and across test
utterances) against scipy.stats oracles, and where the marks land in the tables."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats as scipy_stats

from hmjax.protocol import stats, tables
from hmjax.protocol.config import CONDITIONS

FOLDS = 5
# Differences from C1 per fold: p < 0.01, 0.01 <= p < 0.05, p >= 0.05, and none at all (the
# same values: no test; a constant nonzero offset is not constant after rounding).
DIFFS = {
    "M1": [0.30, 0.31, 0.29, 0.30, 0.32],
    "C2": [0.10, 0.30, 0.20, 0.05, 0.25],
    "C3-1": [0.10, -0.10, 0.05, -0.02, 0.0],
    "C3-2": [0.0] * FOLDS,
}


def _mark(p):
    return "" if not np.isfinite(p) else "†" if p < 0.01 else "*" if p < 0.05 else ""


def _fold_rows(rng):
    """Fold-level rows of two metrics (the second with the differences reversed in sign and
    shuffled across conditions) and the mismatched baseline of the first."""
    base = {m: rng.uniform(0.3, 0.6, FOLDS) for m in ("cca_sh_turn", "kld")}
    values = {("C1", m): base[m] for m in base}
    for c, d in DIFFS.items():
        values[(c, "cca_sh_turn")] = base["cca_sh_turn"] + np.asarray(d)
    for c, other in zip(DIFFS, ("C3-2", "C3-1", "M1", "C2"), strict=True):
        values[(c, "kld")] = base["kld"] - np.asarray(DIFFS[other])
    rows = []
    for (c, metric), vs in values.items():
        for f, v in enumerate(vs):
            for name, value in ((metric, v), (f"{metric}_mismatched", v / 2)):
                if name == "kld_mismatched":
                    continue
                rows.append(
                    dict(
                        condition=c,
                        fold=f,
                        metric=name,
                        value=float(value),
                        level="fold",
                        num_states=4,
                        iteration=2,
                        corpus="test-corpus",
                    )
                )
    # Utterance-level rows of the same run must not enter the fold-level tests.
    rows.append(dict(rows[0], level="utterance", value=100.0))
    return pd.DataFrame(rows), values


def test_paired_tests_are_scipy_paired_t_tests_across_folds(rng):
    rows, values = _fold_rows(rng)
    for metric in ("cca_sh_turn", "kld"):
        got = stats.paired_tests(rows, metric)
        assert set(got) == set(DIFFS)  # every condition but the baseline
        for c, p in got.items():
            a, b = values[(c, metric)], values[("C1", metric)]
            if np.ptp(a - b) == 0:
                assert np.isnan(p), c  # no variance: no test
                continue
            assert p == pytest.approx(scipy_stats.ttest_rel(a, b).pvalue, rel=1e-12)
            # The paired t-test is the one-sample t-test of the differences.
            assert p == pytest.approx(scipy_stats.ttest_1samp(a - b, 0.0).pvalue, rel=1e-9)
    marks = {c: _mark(p) for c, p in stats.paired_tests(rows, "cca_sh_turn").items()}
    assert marks == {"M1": "†", "C2": "*", "C3-1": "", "C3-2": ""}  # the data cover each mark
    # Another baseline, and a missing one.
    p = stats.paired_tests(rows, "cca_sh_turn", baseline="M1")["C1"]
    m1, c1 = values[("M1", "cca_sh_turn")], values[("C1", "cca_sh_turn")]
    assert p == pytest.approx(scipy_stats.ttest_rel(c1, m1).pvalue, rel=1e-12)
    assert stats.paired_tests(rows[rows.condition != "C1"], "cca_sh_turn") == {}


def _cells(table: str, condition: str) -> list[str]:
    line = next(x for x in table.splitlines() if x.startswith(f"| {condition} |"))
    return [c.strip() for c in line.strip("|").split("|")]


def test_table1_puts_each_metrics_mark_after_its_mean_and_std(rng):
    rows, values = _fold_rows(rng)
    table = tables.table1(rows)
    header = _cells(table, "Condition")
    for c in CONDITIONS:
        cells = dict(zip(header, _cells(table, c), strict=True))
        assert (cells["K"], cells["iter"]) == ("4", "2")
        for metric, label in (("cca_sh_turn", "CCA_s&h turn"), ("kld", "KLD")):
            v = values[(c, metric)]
            if c == "C1":
                p = np.nan  # the baseline is not tested against itself
            else:
                a, b = v, values[("C1", metric)]
                p = scipy_stats.ttest_rel(a, b).pvalue if np.ptp(a - b) > 0 else np.nan
            expected = f"{v.mean():.3f} ± {v.std(ddof=1):.3f}{_mark(p)}"
            if metric == "cca_sh_turn":  # the mismatched baseline follows the mark
                expected += f" [{(v / 2).mean():.3f}]"
            assert cells[label] == expected, (c, metric)
        assert cells["CCA_h turn"] == "–"  # no rows: no number, no mark
    assert "* p < 0.05, † p < 0.01" in table
    marked = [_cells(table, c)[3] for c in CONDITIONS]
    assert [("†" in x, "*" in x) for x in marked] == [
        (True, False),  # M1
        (False, False),  # C1
        (False, True),  # C2
        (False, False),  # C3-1
        (False, False),  # C3-2: C1's values, no test
    ]


def _utterance_rows(rng, n=12):
    """Per-utterance rows: natural M1 (no voice), synthetic conditions per (sentence, voice)."""
    voices = ("voice-a", "voice-b")
    rows = []
    shift = {"C1": 0.0, "C2": 0.15, "C3-1": 0.0, "C3-2": 0.0}
    noise = {"C1": 0.0, "C2": 0.03, "C3-1": 0.1, "C3-2": 0.0}
    base = rng.uniform(0.2, 0.8, (n, len(voices)))
    for metric in ("cca_sh_turn", "cca_h_turn"):
        for u in range(n):
            m1 = base[u].mean() + 0.05 + rng.normal(scale=0.05)
            rows.append(dict(condition="M1", utterance=f"u{u}", voice="", metric=metric, value=m1))
            for j, v in enumerate(voices):
                for c, s in shift.items():
                    if c == "C2" and (u, j) == (0, 0):
                        continue  # a missing item: that pair is left out
                    # C3-2 equals C1 (no difference, no test).
                    value = base[u, j] + s + rng.normal(scale=noise[c])
                    rows.append(dict(condition=c, utterance=f"u{u}", voice=v, metric=metric,
                                     value=value))  # fmt: skip
    frame = pd.DataFrame(rows)
    frame["level"] = "utterance"
    frame["fold"] = frame.utterance.str[1:].astype(int) % 2
    return pd.concat([frame, frame.assign(level="fold", value=9.0)], ignore_index=True)


def test_utterance_tests_pair_sentences_for_m1_and_items_for_the_rest(rng):
    rows = _utterance_rows(rng)
    utt = rows[(rows.level == "utterance") & (rows.metric == "cca_h_turn")]
    c1 = utt[utt.condition == "C1"].set_index(["utterance", "voice"]).value
    got = stats.utterance_tests(rows, "cca_h_turn")
    assert list(got) == ["M1", "C2", "C3-1", "C3-2"]  # Table 1's order
    # M1 (natural speech, no voice) against C1's mean over the voices of each sentence.
    m1 = utt[utt.condition == "M1"].set_index("utterance").value
    c1_sentence = c1.groupby(level="utterance").mean().loc[m1.index]
    n, diff, p = got["M1"]
    assert n == 12 and diff == pytest.approx((m1 - c1_sentence).mean(), rel=1e-12)
    assert p == pytest.approx(scipy_stats.ttest_rel(m1, c1_sentence).pvalue, rel=1e-12)
    # The synthetic conditions item by item; C2 lacks one item.
    for c, count in (("C2", 23), ("C3-1", 24)):
        x = utt[utt.condition == c].set_index(["utterance", "voice"]).value
        y = c1.loc[x.index]
        n, diff, p = got[c]
        assert n == count and diff == pytest.approx((x - y).mean(), rel=1e-12)
        assert p == pytest.approx(scipy_stats.ttest_rel(x, y).pvalue, rel=1e-12)
    n, diff, p = got["C3-2"]
    assert (n, diff, np.isnan(p)) == (24, 0.0, True)
    assert _mark(got["C2"][2]) == "†" and _mark(got["C3-1"][2]) == ""  # the data cover both
    # Fewer than two pairs: no test.
    few = rows[~((rows.condition == "C2") & ((rows.utterance != "u1") | (rows.voice != "voice-a")))]
    assert "C2" in stats.utterance_tests(rows, "cca_h_turn")
    assert "C2" not in stats.utterance_tests(few, "cca_h_turn")


def test_utterance_table_marks_the_mean_difference(rng):
    rows = _utterance_rows(rng)
    table = tables.utterance_table(rows)
    for metric in ("cca_sh_turn", "cca_h_turn"):
        for c, (n, diff, p) in stats.utterance_tests(rows, metric).items():
            line = f"| {c} | {metric} | {n} | {diff:+.4f}{_mark(p)} | {p:.2g} |"
            assert line in table.splitlines()
    assert "| C2 | cca_h_turn | 23 | +0.1" in table and "† |" in table
