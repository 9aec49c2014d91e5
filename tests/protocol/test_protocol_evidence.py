"""Evidence in the protocol: seeds, baselines, the metrics beyond the paper's, synthesis
variants, computed conclusions, natural-only corpora and the report."""

from pathlib import Path

import jax
import numpy as np
import pandas as pd
import pytest
from helpers.corpus_fixtures import harmonic, head_curves, write_headpose_csv, write_wav
from scipy import stats

from hmjax.eval import cca, motion
from hmjax.protocol import (
    Job,
    jobs,
    loading,
    make_folds,
    prepare_fold,
    reports,
    run,
    simulate_feature_set,
)
from hmjax.protocol import config as pconfig
from hmjax.protocol.score import table1_rows
from hmjax.protocol.stats import compare, conclusions, conclusions_text, strength
from hmjax.protocol.tables import table1
from hmjax.protocol.variants import SYNTHESIS_VARIANTS

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
VARIANTS = SYNTHESIS_VARIANTS


def _settings(**eval_options):
    options = dict(
        knn_max_points=500,
        synthesis_variants=VARIANTS,
        synthesis_conditions=("M1",),
        **eval_options,
    )
    return pconfig.Settings(
        conditions=pconfig.ConditionsConfig(4, 2, 4, 2, 2, 1),
        eval=pconfig.EvalConfig(**options),
        progress=False,
    )


@pytest.fixture(scope="module")
def scored():
    fs = simulate_feature_set(0, num_utterances=60, median_s=1.5)
    folds = make_folds(fs, 2)
    fd = prepare_fold(fs, folds[1], folds[0])
    rows, examples = table1_rows(fd, 0, _settings(), jax.random.key(0), seed=3)
    return fd, pd.DataFrame(rows), examples


def _value(rows, condition, metric, synthesis=None, level=("fold", "variant")):
    sub = rows[(rows.condition == condition) & (rows.metric == metric) & rows.level.isin(level)]
    if synthesis is not None:
        sub = sub[sub.synthesis == synthesis]
    assert len(sub) == 1, (condition, metric, synthesis, len(sub))
    return float(sub.value.iloc[0])


def test_original_is_the_ceiling_of_every_distance(scored):
    fd, rows, _ = scored
    test = fd.natural.test
    for metric in ("fd_pose", "fd_velocity", "hellinger_velocity", "hellinger_acceleration"):
        assert _value(rows, "original", metric) == pytest.approx(0.0, abs=1e-8), metric
    for metric in ("cca_h_turn", "cca_h_global", "amplitude_ratio", "cca_genea"):
        assert _value(rows, "original", metric) == pytest.approx(1.0, abs=1e-6), metric
    assert _value(rows, "original", "kld") == pytest.approx(0.0, abs=1e-9)
    # Beat consistency and jerk of the recorded motion are the data's own.
    onsets = [motion.speech_onsets(s) for s in test.speech]
    beats = [motion.motion_beats(h) for h in test.head]
    assert _value(rows, "original", "beat_consistency") == pytest.approx(
        motion.beat_consistency(onsets, beats)
    )
    assert _value(rows, "original", "jerk") == pytest.approx(motion.mean_jerk(test.head))
    # The reference CCA is the original head's coupling with the natural speech.
    assert _value(rows, "original", "cca_sh_turn") == pytest.approx(
        cca.turn_cca(test.head, test.speech)[0]
    )


def test_still_and_shuffled_sit_where_they_must(scored):
    fd, rows, _ = scored
    assert np.isnan(_value(rows, "still", "cca_sh_turn"))  # CCA of a constant: undefined
    assert _value(rows, "still", "amplitude_ratio") == pytest.approx(0.0, abs=1e-9)
    assert _value(rows, "still", "jerk") == pytest.approx(0.0, abs=1e-9)
    assert _value(rows, "still", "beat_consistency") == 0.0  # no motion beats at all
    # Shuffled motion is real motion: its speed histogram is close to the original's, its
    # match with the original head is at the mismatched level.
    assert _value(rows, "shuffled", "hellinger_velocity") < 0.2
    assert _value(rows, "shuffled", "cca_h_turn") < 0.9 * _value(rows, "M1", "cca_h_turn", "mmse")
    assert _value(rows, "still", "hellinger_velocity") > 0.9


def test_mismatched_levels_average_every_pairing(scored):
    fd, rows, _ = scored
    test = fd.natural.test
    assert len(test) * (len(test) - 1) <= 2000  # every pairing, no draw involved
    expected = cca.mismatched_cca(test.head, test.head, np.random.default_rng(99))[0]
    assert _value(rows, "original", "cca_h_turn_mismatched") == pytest.approx(expected)


def test_rows_carry_seed_and_synthesis_and_variants_of_the_compared_condition(scored):
    _, rows, examples = scored
    assert set(rows.seed) == {3}
    table = rows[rows.level == "fold"]
    assert set(table[table.condition.isin(pconfig.CONDITIONS)].synthesis) == {"mmse+lp4"}
    assert set(table[table.condition.isin(pconfig.BASELINES)].synthesis) == {"baseline"}
    variants = rows[rows.level == "variant"]
    assert set(variants.condition) == {"M1"}
    assert set(variants.synthesis) == set(VARIANTS) - {"mmse+lp4"}
    assert list(examples.synthesis) == list(VARIANTS)
    assert set(examples.conditions) == {*pconfig.CONDITIONS, *pconfig.BASELINES}
    # Diversity: 0 for deterministic synthesis, positive between random draws.
    assert _value(rows, "M1", "diversity", "mmse") == 0.0
    assert _value(rows, "M1", "diversity", "sample+lp4") > 0.0
    assert _value(rows, "M1", "diversity", "mmse_residual+lp4") > 0.0
    assert _value(rows, "M1", "diversity", "viterbi+lp4") == 0.0
    # The low-pass removes jerk; the calibrated gain undoes MMSE's shrinkage.
    assert _value(rows, "M1", "jerk", "mmse+lp4") < 0.2 * _value(rows, "M1", "jerk", "mmse")
    scaled = _value(rows, "M1", "amplitude_ratio", "mmse+lp4+scaled")
    assert scaled > _value(rows, "M1", "amplitude_ratio", "mmse+lp4")


def test_histogram_rows_are_normalised(scored):
    _, rows, _ = scored
    hist = rows[rows.level == "histogram"]
    sums = hist.groupby(["condition", "synthesis", "metric"]).value.sum()
    still = sums.loc[("still", "baseline")]
    np.testing.assert_allclose(still.to_numpy(), 1.0)
    np.testing.assert_allclose(sums.to_numpy(), 1.0, atol=1e-9)
    assert set(hist.metric) == {"hist_velocity", "hist_acceleration"}


def _rows(values: dict[str, list[float]], metric="m"):
    out = []
    for condition, vs in values.items():
        for u, v in enumerate(vs):
            out.append(
                dict(
                    condition=condition,
                    seed=u // 2,
                    fold=u % 2,
                    metric=metric,
                    value=v,
                    level="fold",
                    num_states=4,
                    iteration=1,
                    corpus="x",
                )
            )
    return pd.DataFrame(out)


def test_compare_is_a_paired_t_test_over_seed_fold_units():
    a, b = [0.8, 0.7, 0.9, 0.75], [0.6, 0.65, 0.7, 0.5]
    c = compare(_rows({"A": a, "B": b}), "A", "B", "m", "higher")
    assert c.p == pytest.approx(stats.ttest_rel(a, b).pvalue)
    assert c.holds and c.n == 4 and c.mean_a == pytest.approx(np.mean(a))
    assert "A beats B" in c.sentence and f"{c.p:.2g}" in c.sentence
    lower = compare(_rows({"A": a, "B": b}), "A", "B", "m", "lower")
    assert not lower.holds and lower.p == pytest.approx(c.p)
    # "closer": distance to the recorded motion's value, unit by unit.
    orig = [0.7, 0.7, 0.7, 0.7]
    closer = compare(_rows({"A": a, "B": b, "original": orig}), "B", "A", "m", "closer")
    da, db = np.abs(np.subtract(a, orig)), np.abs(np.subtract(b, orig))
    assert closer.p == pytest.approx(stats.ttest_rel(-db, -da).pvalue)
    assert closer.holds == (db.mean() < da.mean())
    assert compare(_rows({"A": a}), "A", "B", "m", "higher") is None


def test_conclusions_are_computed_from_the_numbers():
    rng = np.random.default_rng(0)
    base = rng.normal(0.6, 0.02, 6)
    rows = pd.concat(
        [
            _rows({"M1": base + 0.2, "C1": base, "C3-1": base - 0.01}, "cca_sh_turn"),
            _rows({"C2": [4.0] * 6, "C1": [5.0, 5.1, 4.9, 5.2, 5.0, 4.8]}, "kld"),
        ]
    )
    found = conclusions(rows)["paper orderings"]
    by = {(c.a, c.metric): c for c in found}
    assert by[("M1", "cca_sh_turn")].holds and by[("M1", "cca_sh_turn")].p < 1e-6
    assert not by[("C3-1", "cca_sh_turn")].holds
    assert by[("C2", "kld")].holds
    text = conclusions_text(rows)
    held = sum(c.holds and c.p < 0.05 for c in found)
    assert f"Of the paper's 3 orderings, {held} hold" in text
    assert "C1 beats C3-1" in text or "No significant difference between C3-1 and C1" in text


@pytest.mark.parametrize(
    "p, word",
    [
        (1e-4, "very strong evidence"),
        (0.005, "strong evidence"),
        (0.03, "moderate evidence"),
        (0.07, "weak evidence"),
        (0.4, "no significant difference"),
        (np.nan, "no test"),
    ],
)
def test_strength_words(p, word):
    assert strength(p) == word


def test_table1_lists_baselines_and_modern_metrics_with_seed_fold_units(scored):
    _, rows, _ = scored
    rows = rows.assign(corpus="simulated", fold_by="speaker")
    text = table1(rows[rows.level == "fold"])
    assert "1 seed(s) x 1 speaker/session-disjoint CV folds (1 units)" in text
    assert "## Table 1b" in text
    for name in ("| still |", "| wobbler |", "| shuffled |", "| original |"):
        assert text.count(name) == 2  # Table 1 and Table 1b


def _tiny_job(tmp_path, seeds, **eval_options):
    return Job(
        data=pconfig.DataConfig(source="simulated_features", num_utterances=40, median_s=1.2),
        conditions=pconfig.ConditionsConfig(3, 1, 3, 1, 1, 1),
        eval=pconfig.EvalConfig(
            num_folds=2,
            fold=0,
            knn_max_points=300,
            synthesis_variants=(),
            synthesis_conditions=("M1",),
            **eval_options,
        ),
        launcher=pconfig.LauncherConfig(progress=False, compilation_cache=None),
        output_dir=str(tmp_path / "out"),
        seeds=seeds,
        resume=True,
    )


@pytest.mark.slow
def test_seeds_are_units_of_their_own_and_a_rerun_adds_only_new_seeds(tmp_path, capsys):
    assert run.reproduce(_tiny_job(tmp_path, (0, 1))) == 0
    parts = sorted(p.name for p in (tmp_path / "out" / "results" / "stage=cv").glob("*.parquet"))
    assert [p.split("-")[2] for p in parts] == ["seed0", "seed1"]
    rows = pd.read_parquet(tmp_path / "out" / "results.parquet")
    table = rows[(rows.level == "fold") & (rows.metric == "cca_sh_turn")]
    by_seed = table.pivot_table(index="condition", columns="seed", values="value")
    assert by_seed.loc["M1", 0] != by_seed.loc["M1", 1]  # other LBG/EM draws
    assert by_seed.loc["original", 0] == by_seed.loc["original", 1]  # no draw involved
    capsys.readouterr()
    assert run.reproduce(_tiny_job(tmp_path, (0, 1, 2))) == 0
    assert "resume: 2 of 3 cv unit(s) already written" in capsys.readouterr().out
    # hmjax report rewrites the page from the parts alone.
    (tmp_path / "out" / "report.md").unlink()
    page = reports.report(tmp_path / "out").read_text()
    assert "3 seed(s) x 1" in page and "## Conclusions (computed)" in page
    for name in ("metrics.png", "histograms.png"):
        assert (tmp_path / "out" / "figures" / name).stat().st_size > 20_000
        assert f"figures/{name}" in page


def _natural_folder(root: Path, count: int = 6) -> Path:
    root.mkdir(parents=True)
    for i in range(count):
        x, _ = harmonic(120.0 + 15 * i, 1.6, seed=i)
        write_wav(root / f"clip{i}.wav", x)
        write_headpose_csv(root / f"clip{i}.headpose.csv", head_curves(40, fps=25.0)[:40])
    return root


def test_a_corpus_without_parallel_corpus_runs_m1_and_the_baselines(tmp_path):
    a = _natural_folder(tmp_path / "a", 3)
    b = _natural_folder(tmp_path / "b", 3)
    for path in b.iterdir():  # ids must be unique across the folders
        path.rename(path.with_name("b" + path.name))
    data = pconfig.DataConfig(source="folder", root=[str(a), str(b)], parallel=False)
    job = Job(
        data=data,
        features=pconfig.FeaturesConfig(num_workers=1),
        launcher=pconfig.LauncherConfig(progress=False),
        data_dir=str(tmp_path / "data"),
        eval=pconfig.EvalConfig(conditions=("M1",)),
    )
    fs = loading.load_data(job)
    assert len(fs) == 6 and fs.synthetic == {} and fs.corpus == "a+b"
    assert (tmp_path / "data" / "features-cache").is_dir()  # not inside the corpus folders
    fd = prepare_fold(fs, [0, 1, 2, 3], [4, 5])
    assert len(fd.synthetic.train) == 0 and fd.normalisers["synthetic"] is None
    with pytest.raises(jobs.InputError, match="only M1 and the baselines"):
        loading.load_data(Job(data=data, data_dir=str(tmp_path / "data")))


@pytest.mark.slow
@pytest.mark.skipif(not SHARED.is_dir(), reason=f"real clips not found at {SHARED}")
def test_the_protocol_on_the_real_clips(tmp_path, tiny_config):
    from hydra import compose, initialize_config_dir

    from hmjax.protocol.apps import CONFIG_DIR

    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose(
            "reproduce",
            overrides=[
                "experiment=real_clips",
                f"paths.shared_dir={SHARED.parent}",
                f"paths.output_dir={tmp_path / 'out'}",
                f"paths.data_dir={tmp_path / 'data'}",
                "seeds=[0]",
                "conditions.num_iters=2",
                "launcher.progress=false",
                "eval.synthesis_variants=[]",
            ],
        )
    job = Job.from_hydra(cfg)
    assert run.reproduce(job) == 0
    rows = pd.read_parquet(tmp_path / "out" / "results.parquet")
    table = rows[rows.level == "fold"]
    assert set(table.condition) == {"M1", *pconfig.BASELINES}
    assert set(table.fold) == set(range(5)) and set(table.corpus) == {"real-clips"}
    assert len(set(rows[rows.level == "utterance"].utterance)) == 33  # every clip tested once
    assert "Models against the baselines" in (tmp_path / "out" / "table1.md").read_text()
