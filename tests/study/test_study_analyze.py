"""hmjax.study.analyze: Dunn's test against scikit-posthocs, the other statistics against
scipy, the report files, and clear errors for bad ratings files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from hmjax.cli.study import analyze as analyze_command
from hmjax.study import analyze as an


def _groups(rng, sizes=(30, 25, 41, 12), shift=(0.0, 0.0, 0.0, 0.0)):
    return [
        np.clip(np.round(rng.normal(3 + s, 1.1, n)), 1, 5)
        for n, s in zip(sizes, shift, strict=True)
    ]


@pytest.mark.parametrize("correction", ["holm", "bonferroni", "none"])
def test_dunn_matches_scikit_posthocs(rng, correction):
    sp = pytest.importorskip("scikit_posthocs")
    worst = 0.0
    for trial in range(20):
        k = 2 + trial % 4
        groups = _groups(rng, rng.integers(3, 40, k), rng.normal(0, 0.6, k))
        z, p = an.dunn_test(groups, correction)
        frame = pd.DataFrame(
            {"v": np.concatenate(groups), "g": np.repeat(np.arange(k), [len(g) for g in groups])}
        )
        ref = sp.posthoc_dunn(
            frame, val_col="v", group_col="g", p_adjust=None if correction == "none" else correction
        ).to_numpy()
        worst = max(worst, float(np.abs(p - ref).max()))
        assert np.allclose(z, -z.T)
    assert worst < 1e-12, worst


def test_dunn_uses_the_tie_correction(rng):
    # Heavily tied Likert data: the uncorrected variance N(N+1)/12 gives other z values.
    groups = _groups(rng, (40, 40), (0.0, 0.5))
    z, _ = an.dunn_test(groups, "none")
    values = np.concatenate(groups)
    ranks = stats.rankdata(values)
    n1 = len(groups[0])
    diff = ranks[:n1].mean() - ranks[n1:].mean()
    _, t = np.unique(values, return_counts=True)
    n = values.size
    corrected = np.sqrt((n * (n + 1) / 12 - (t**3 - t).sum() / (12 * (n - 1))) * (2 / 40))
    assert z[0, 1] == pytest.approx(diff / corrected, rel=1e-12)
    assert abs(z[0, 1]) > abs(diff / np.sqrt(n * (n + 1) / 12 * (2 / 40))) * 1.01


def test_holm_is_step_down_and_monotone():
    p = np.array([0.01, 0.04, 0.03, 0.2])
    # Sorted 0.01, 0.03, 0.04, 0.2 times 4, 3, 2, 1 -> 0.04, 0.09, 0.08->0.09, 0.2
    assert np.allclose(an.p_adjust(p, "holm"), [0.04, 0.09, 0.09, 0.2])
    assert np.allclose(an.p_adjust(p, "bonferroni"), [0.04, 0.16, 0.12, 0.8])
    with pytest.raises(ValueError, match="unknown correction"):
        an.p_adjust(p, "fdr")


def _rows(groups, names, corpus="simulated"):
    rows = []
    for name, g in zip(names, groups, strict=True):
        for k, value in enumerate(g):
            rows.append(
                {"rater": f"r{k % 7}", "segment": f"seg{k % 5:02d}", "condition": name,
                 "rating": int(value), "position": 1 + k % 3, "corpus": corpus}
            )  # fmt: skip
    return rows


def _write(path: Path, rows) -> Path:
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def test_analysis_agrees_with_scipy_whatever_the_row_order(rng, tmp_path):
    groups = _groups(rng, (30, 28, 33), (0.0, 0.9, -0.2))
    names = ["C3-1", "C1", "C2"]
    rows = _rows(groups, names)
    rng.shuffle(rows)
    ratings = an.read_ratings(_write(tmp_path / "r.jsonl", rows))
    result = an.analyze(ratings)
    assert list(result.summary.condition) == ["C1", "C2", "C3-1"]  # Table 1 order
    ordered = [groups[names.index(c)] for c in ["C1", "C2", "C3-1"]]
    h = stats.kruskal(*ordered)
    assert result.kruskal_h == pytest.approx(h.statistic) and result.kruskal_p == pytest.approx(
        h.pvalue
    )
    for row, g in zip(result.summary.itertuples(), ordered, strict=True):
        ci = stats.ttest_1samp(g, 0).confidence_interval(0.95)
        assert row.n == g.size and row.mean == pytest.approx(g.mean())
        assert (row.ci_low, row.ci_high) == pytest.approx((ci.low, ci.high))
    tukey = stats.tukey_hsd(*ordered)
    pair = result.pairwise.set_index(["a", "b"])
    assert pair.loc[("C1", "C2"), "tukey_p"] == pytest.approx(tukey.pvalue[0, 1])
    assert pair.loc[("C2", "C3-1"), "tukey_p"] == pytest.approx(tukey.pvalue[1, 2])
    assert pair.loc[("C1", "C3-1"), "mean_diff"] == pytest.approx(
        ordered[0].mean() - ordered[2].mean()
    )
    _, p_holm = an.dunn_test(ordered, "holm")
    assert pair.loc[("C1", "C3-1"), "dunn_p_adj"] == pytest.approx(p_holm[0, 2])
    assert result.num_raters == 7 and result.num_segments == 5


def test_cli_writes_the_report_and_brackets_separated_pairs(rng, tmp_path, capsys):
    groups = [np.full(40, 2.0), np.full(40, 4.0), np.tile([2.0, 3.0, 4.0, 5.0], 10)]
    groups[0][:10] = 1
    path = _write(tmp_path / "ratings.jsonl", _rows(groups, ["C1", "C2", "C3-1"]))
    parser = __import__("argparse").ArgumentParser()
    analyze_command.add_arguments(parser)
    assert analyze_command.run(parser.parse_args([str(path), "--out", str(tmp_path / "out")])) == 0
    result = an.analyze(an.read_ratings(path))
    pairs = {(a, b) for a, b, _ in an.significant_pairs(result)}
    assert ("C1", "C2") in pairs and ("C1", "C3-1") in pairs
    out = tmp_path / "out"
    md = (out / "summary.md").read_text()
    assert "SIMULATED" in md and "Kruskal-Wallis" in md and "C1 vs C2" in md
    assert pd.read_csv(out / "summary.csv").condition.tolist() == ["C1", "C2", "C3-1"]
    assert len(pd.read_csv(out / "pairwise.csv")) == 3
    png = (out / "figure4.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert "figure4.png" in capsys.readouterr().out


@pytest.mark.parametrize(
    "line, message",
    [
        ("{not json", "line 2: not valid JSON"),
        ('["a"]', "line 2: expected a JSON object"),
        ('{"rater": "r", "segment": "s", "condition": "C1"}', "line 2: missing field(s) rating"),
        ('{"rater": "r", "segment": "s", "condition": "C1", "rating": 6}', "line 2: rating must"),
        ('{"rater": "r", "segment": "s", "condition": "C1", "rating": 2.5}', "line 2: rating"),
        ('{"rater": "r", "segment": "s", "condition": "C1", "rating": true}', "line 2: rating"),
        ('{"rater": "", "segment": "s", "condition": "C1", "rating": 3}', "line 2: rater must"),
    ],
)
def test_bad_lines_name_file_and_line(tmp_path, line, message):
    good = json.dumps({"rater": "r", "segment": "s", "condition": "C2", "rating": 3})
    path = tmp_path / "bad.jsonl"
    path.write_text(good + "\n" + line + "\n")
    with pytest.raises(an.StudyDataError) as err:
        an.read_ratings(path)
    assert str(path) in str(err.value) and message in str(err.value)


def test_empty_file_one_condition_and_cli_status(tmp_path, capsys):
    empty = tmp_path / "empty.jsonl"
    empty.write_text("\n  \n")
    with pytest.raises(an.StudyDataError, match="empty"):
        an.read_ratings(empty)
    one = _write(tmp_path / "one.jsonl", _rows([np.array([3, 4, 5])], ["C1"]))
    with pytest.raises(an.StudyDataError, match="at least two"):
        an.analyze(an.read_ratings(one))
    with pytest.raises(an.StudyDataError, match="no such"):
        an.read_ratings(tmp_path / "missing.jsonl")
    parser = __import__("argparse").ArgumentParser()
    analyze_command.add_arguments(parser)
    assert analyze_command.run(parser.parse_args([str(empty), "--out", str(tmp_path / "o")])) == 2
    assert "empty" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
