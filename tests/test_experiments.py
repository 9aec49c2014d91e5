"""Hydra configs, the protocol end to end on tiny data, multirun launchers, failures."""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from hmjax.protocol import Job, make_folds, prepare_fold, simulate_feature_set, validation_split
from hmjax.protocol import config as pconfig
from hmjax.protocol.apps import CONFIG_DIR
from hmjax.protocol.report import select_from_grid

ROOT = Path(__file__).resolve().parents[1]
GROUPS = {
    "data": pconfig.DataConfig,
    "features": pconfig.FeaturesConfig,
    "model": pconfig.ModelConfig,
    "train": pconfig.TrainConfig,
    "adapt": pconfig.AdaptConfig,
    "eval": pconfig.EvalConfig,
    "launcher": pconfig.LauncherConfig,
}
PLUGINS = {
    "joblib": "hydra_plugins.hydra_joblib_launcher",
    "submitit_slurm": "hydra_plugins.hydra_submitit_launcher",
    "ray": "hydra_plugins.hydra_ray_launcher",
}
TINY = [
    "data=simulated_features",
    "data.num_utterances=60",
    "data.median_s=1.5",
    "model.num_states=4",
    "model.c2_num_states=4",
    "model.grid_states=[3,4]",
    "train.num_iters=2",
    "train.c2_num_iters=2",
    "train.grid_iters=2",
    "adapt.c31_iters=2",
    "adapt.c32_iters=1",
    "adapt.grid_iters=2",
    "eval.num_folds=2",
    "eval.knn_max_points=1000",
    "launcher.progress=false",
]


def _options(group):
    return sorted(p.stem for p in (Path(CONFIG_DIR) / group).glob("*.yaml"))


def _plugin_missing(option):
    module = PLUGINS.get(option)
    return module is not None and importlib.util.find_spec(module) is None


@pytest.mark.parametrize("app", ["reproduce", "sweep", "collect"])
def test_primary_configs_compose_and_instantiate(app):
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose(app, overrides=["paths.output_dir=/tmp/x"])
    for group, cls in GROUPS.items():
        assert isinstance(instantiate(cfg[group], _convert_="all"), cls)
    job = Job.from_hydra(cfg)
    assert job.model.num_states == 18 and job.model.c2_num_states == 16
    assert job.adapt.c31_iters == 4 and job.adapt.c32_iters == 2
    assert job.model.grid_states == tuple(range(8, 28, 2)) and job.train.grid_iters == 6


@pytest.mark.parametrize(
    "group,option", [(g, o) for g in [*GROUPS, "experiment"] for o in _options(g)]
)
def test_every_group_option_instantiates(group, option):
    if _plugin_missing(option):
        pytest.skip(f"hydra launcher plugin for {option} not installed")
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        extra = ["data.root=/tmp/corpus"] if (group, option) == ("data", "folder") else []
        cfg = compose(
            "reproduce",
            overrides=[f"{group}={option}", *extra],
            return_hydra_config=group == "launcher",
        )
    for g, cls in GROUPS.items():
        assert isinstance(instantiate(cfg[g], _convert_="all"), cls)
    if group == "launcher":
        assert cfg.launcher.name == option
        if option in PLUGINS:
            assert option.split("_")[0] in cfg.hydra.launcher._target_.lower()


def test_bad_settings_name_the_key():
    with pytest.raises(ValueError, match="model.select"):
        pconfig.ModelConfig(select="best")
    with pytest.raises(ValueError, match="unknown conditions"):
        pconfig.EvalConfig(conditions=("M1", "C4"))
    with pytest.raises(ValueError, match="data.root"):
        pconfig.DataConfig(source="folder")


def test_folds_are_speaker_and_session_disjoint_and_normalised_on_train():
    fs = simulate_feature_set(0, num_utterances=80, median_s=1.0)
    folds = make_folds(fs, 5)
    assert sorted(np.concatenate(folds).tolist()) == list(range(len(fs)))
    for f in folds:
        assert len({fs.sessions[i] for i in f}) == 1
    train, val = validation_split(fs, 0.2, seed=0)
    assert not {fs.speakers[i] for i in train} & {fs.speakers[i] for i in val}
    share = sum(len(fs.natural[i]) for i in val) / fs.num_frames
    assert 0.15 <= share <= 0.45
    fd = prepare_fold(fs, np.concatenate(folds[1:]), folds[0])
    stacked = np.concatenate(fd.train_natural)
    np.testing.assert_allclose(stacked.std(0), 1.0, rtol=1e-6)  # global std of training data
    # The synthetic normaliser is fitted on the training voices only; both voices' items.
    assert len(fd.train_synthetic) == 2 * sum(len(f) for f in folds[1:])
    assert len(fd.test_synthetic) == 2 * len(folds[0])
    # Test normalisation uses training statistics: changing test speech changes nothing else.
    fs2 = fs.subset(range(len(fs)))
    for v in fs2.synthetic:
        for i in folds[0]:
            fs2.synthetic[v][i] = fs2.synthetic[v][i] * 3.0
    fd2 = prepare_fold(fs2, np.concatenate(folds[1:]), folds[0])
    np.testing.assert_array_equal(fd2.train_synthetic[0], fd.train_synthetic[0])


def test_select_from_grid_prefers_the_best_cell():
    rows = []
    for k in (4, 6):
        for it in (1, 2):
            good = k == 6 and it == 2
            for metric, value in (
                ("cca_sh_turn", 0.9 if good else 0.5),
                ("cca_sh_global", 0.8 if good else 0.4),
                ("kld", 0.1 if good else 1.0),
            ):
                rows.append(
                    dict(
                        condition="M1",
                        num_states=k,
                        iteration=it,
                        metric=metric,
                        value=value,
                        level="fold",
                    )
                )
    assert select_from_grid(pd.DataFrame(rows)) == {"M1": (6, 2), "C1": (6, 2)}


def _app(name, *args, timeout=600):
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1")
    return subprocess.run(
        [sys.executable, str(ROOT / "experiments" / f"{name}.py"), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=ROOT,
    )


METRICS = {
    "cca_sh_turn",
    "cca_h_turn",
    "cca_sh_global",
    "cca_h_global",
    "kld",
    "kld_knn",
    "cca_sh_turn_mismatched",
    "cca_h_turn_mismatched",
    "cca_sh_global_mismatched",
    "cca_h_global_mismatched",
    "cca_ref_turn",
}


@pytest.mark.slow
def test_tiny_reproduce_end_to_end(tmp_path):
    out = tmp_path / "run"
    cache = f"paths.cache_dir={ROOT / '.cache' / 'hmjax-tests'}"
    proc = _app("reproduce", *TINY, "grid=true", f"paths.output_dir={out}", cache)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    parts = sorted((out / "results").glob("stage=*/part-*.parquet"))
    assert {p.parent.name for p in parts} == {"stage=cv", "stage=grid"}
    assert len([p for p in parts if p.parent.name == "stage=cv"]) == 2  # one per fold
    rows = pd.read_parquet(out / "results.parquet")
    required = {"condition", "fold", "num_states", "iteration", "metric", "value", "corpus"}
    assert required <= set(rows.columns)
    cv = rows[(rows.stage == "cv") & (rows.level == "fold")]
    assert set(cv.condition) == {"M1", "C1", "C2", "C3-1", "C3-2"}
    assert set(cv.fold) == {0, 1}
    assert METRICS <= set(cv.metric)
    assert cv.value.notna().all()
    assert (rows.corpus == "simulated-features").all()
    assert set(cv[cv.condition == "C3-2"].iteration) == {1}
    grid = rows[rows.stage == "grid"]
    assert set(grid.num_states) == {3, 4} and set(grid.iteration) == {1, 2}
    table = (out / "table1.md").read_text()
    for c in ("M1", "C1", "C2", "C3-1", "C3-2", "SIMULATED", "CCA_s&h turn", "KLD"):
        assert c in table
    assert (out / "figures" / "figure2.png").stat().st_size > 10_000
    assert (out / "figures" / "trajectories.png").stat().st_size > 10_000
    # A rerun overwrites its parts: same number of rows, no duplicates.
    proc = _app("reproduce", *TINY, f"paths.output_dir={out}", cache)
    assert proc.returncode == 0, proc.stderr[-3000:]
    again = pd.read_parquet(out / "results.parquet")
    assert len(again) == len(rows)


@pytest.mark.slow
def test_joblib_multirun_two_jobs_and_a_failed_job_keeps_the_others(tmp_path):
    if _plugin_missing("joblib"):
        pytest.skip("hydra-joblib-launcher not installed")
    out = tmp_path / "sweep"
    cache = f"paths.cache_dir={ROOT / '.cache' / 'hmjax-tests'}"
    tiny = [o for o in TINY if not o.startswith("model.num_states")]
    proc = _app(
        "sweep",
        "-m",
        "launcher=joblib",
        "model.num_states=3,4",
        *tiny,
        f"paths.output_dir={out}",
        cache,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    parts = sorted((out / "results" / "stage=grid").glob("part-*.parquet"))
    assert len(parts) == 2
    rows = pd.concat([pd.read_parquet(p) for p in parts])
    assert set(rows.num_states) == {3, 4}
    assert set(rows.condition) == {"M1", "C2", "C3-1", "C3-2"}  # eval.grid_conditions
    before = {p.name: p.stat().st_mtime_ns for p in parts}
    # A job that fails (more states than frames) records its error and leaves the parts.
    proc = _app("sweep", "-m", "model.num_states=100000", *tiny, f"paths.output_dir={out}", cache)
    assert proc.returncode != 0
    after = {
        p.name: p.stat().st_mtime_ns
        for p in (out / "results" / "stage=grid").glob("part-*.parquet")
    }
    assert after == before
    notes = list((out / "results" / "_failed").glob("*.json"))
    assert len(notes) == 1 and "K100000" in notes[0].name


def test_scorer_equals_the_metric_functions(rng):
    from hmjax import metrics
    from hmjax.protocol.conditions import Scorer, Settings

    fs = simulate_feature_set(0, num_utterances=60, median_s=1.5)
    folds = make_folds(fs, 2)
    fd = prepare_fold(fs, folds[1], folds[0])
    speech, head = fd.test_synthetic, fd.test_synthetic_head
    synth = [0.5 * h + rng.normal(size=h.shape) for h in head]
    settings = Settings(eval=pconfig.EvalConfig(knn_max_points=500))
    values, per = Scorer(speech, head, settings, np.random.default_rng(0))(
        synth, np.random.default_rng(1)
    )
    for name, other in (("sh", speech), ("h", head)):
        mean, each = metrics.turn_cca(synth, other)
        assert values[f"cca_{name}_turn"] == pytest.approx(mean, abs=1e-10)
        np.testing.assert_allclose(per[f"cca_{name}_turn"], each, atol=1e-10)
        assert values[f"cca_{name}_global"] == pytest.approx(metrics.global_cca(synth, other))
        assert np.isfinite(values[f"cca_{name}_turn_mismatched"])
    assert values["kld"] == pytest.approx(metrics.kld_gaussian(head, synth), rel=1e-9)
    knn = metrics.kld_knn(head, synth, max_points=500, rng=np.random.default_rng(2))
    assert values["kld_knn"] == pytest.approx(knn, abs=0.3)  # other subsamples, same estimate
