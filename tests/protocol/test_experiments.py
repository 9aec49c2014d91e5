"""Hydra configs, the protocol end to end on tiny data, multirun launchers, failures,
resuming, bad input."""

import importlib.util
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers.corpus_fixtures import harmonic, write_wav
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from hmjax.protocol import (
    Job,
    jobs,
    loading,
    make_folds,
    prepare_fold,
    simulate_feature_set,
    validation_split,
)
from hmjax.protocol import config as pconfig
from hmjax.protocol.apps import CONFIG_DIR
from hmjax.protocol.select import select_from_grid

ROOT = Path(__file__).resolve().parents[2]
GROUPS = {
    "data": pconfig.DataConfig,
    "features": pconfig.FeaturesConfig,
    "conditions": pconfig.ConditionsConfig,
    "model": pconfig.ModelConfig,
    "train": pconfig.TrainConfig,
    "adapt": pconfig.AdaptConfig,
    "eval": pconfig.EvalConfig,
    "launcher": pconfig.LauncherConfig,
}
PLUGINS = {
    "joblib": "hydra_plugins.hydra_joblib_launcher",
    "submitit_slurm": "hydra_plugins.hydra_submitit_launcher",
    "submitit_local": "hydra_plugins.hydra_submitit_launcher",
    "ray": "hydra_plugins.hydra_ray_launcher",
}
TINY = "experiment=tiny"  # conf/experiment/tiny.yaml; command-line overrides still win
#: Every key of a condition's K or iteration count: they live in the conditions group only.
CONDITION_KEYS = {
    "num_states",
    "num_iters",
    "c2_num_states",
    "c2_num_iters",
    "c31_iters",
    "c32_iters",
}


def _options(group):
    return sorted(p.stem for p in (Path(CONFIG_DIR) / group).glob("*.yaml"))


def _plugin_missing(option):
    module = PLUGINS.get(option)
    return module is not None and importlib.util.find_spec(module) is None


@pytest.mark.parametrize("app", ["reproduce", "sweep", "collect"])
def test_primary_configs_compose_and_instantiate(app):
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose(app, overrides=["paths.output_dir=/tmp/x"])
        hydra = compose(app, overrides=["paths.output_dir=/tmp/x"], return_hydra_config=True)
    for group, cls in GROUPS.items():
        assert isinstance(instantiate(cfg[group], _convert_="all"), cls)
    job = Job.from_hydra(cfg)
    assert job.conditions == pconfig.ConditionsConfig(18, 4, 16, 4, 4, 2)  # the paper's
    assert job.model.grid_states == tuple(range(8, 28, 2)) and job.train.grid_iters == 6
    assert cfg.task == app
    # conf/hydra/default.yaml: every app logs under its output folder, in the start folder.
    assert hydra.hydra.run.dir.startswith("/tmp/x/hydra/")
    assert hydra.hydra.sweep.dir.startswith("/tmp/x/hydra/multirun-")
    assert hydra.hydra.job.chdir is False


@pytest.mark.parametrize("experiment", [None, *_options("experiment")])
def test_condition_settings_live_only_in_the_conditions_group(experiment):
    overrides = [f"experiment={experiment}"] if experiment else []
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose("reproduce", overrides=overrides)
    for group in GROUPS:
        if group != "conditions":
            assert not CONDITION_KEYS & set(cfg[group]), group
    assert set(cfg.conditions) == CONDITION_KEYS | {"_target_"}


def test_the_tiny_experiment_is_tiny_and_overrides_still_win(tiny_config):
    job = Job.from_hydra(tiny_config())
    assert job.data.source == "simulated_features" and job.data.num_utterances == 60
    assert job.conditions == pconfig.ConditionsConfig(4, 2, 4, 2, 2, 1)
    assert job.model.grid_states == (3, 4) and job.eval.num_folds == 2
    assert not job.launcher.progress
    job = Job.from_hydra(
        tiny_config("sweep", "conditions.num_states=3", "data=folder", "data.root=/c")
    )
    assert job.conditions.num_states == 3 and job.data.source == "folder"


@pytest.mark.parametrize(
    "group,option", [(g, o) for g in [*GROUPS, "experiment"] for o in _options(g)]
)
def test_every_group_option_instantiates(group, option):
    if _plugin_missing(option):
        pytest.skip(f"hydra launcher plugin for {option} not installed")
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        needs_root = group == "data" and option not in ("demo", "simulated_features")
        extra = ["data.root=/tmp/corpus"] if needs_root else []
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


@pytest.mark.parametrize(
    "cls,kwargs,key",
    [
        (pconfig.ModelConfig, dict(select="best"), "model.select"),
        (pconfig.ConditionsConfig, dict(num_states=0), "conditions.num_states"),
        (pconfig.ConditionsConfig, dict(c2_num_states=0), "conditions.c2_num_states"),
        (pconfig.ConditionsConfig, dict(num_iters=-1), "conditions.num_iters"),
        (pconfig.ConditionsConfig, dict(c2_num_iters=0), "conditions.c2_num_iters"),
        (pconfig.ConditionsConfig, dict(c31_iters=-2), "conditions.c31_iters"),
        (pconfig.ConditionsConfig, dict(c32_iters=0), "conditions.c32_iters"),
        (pconfig.ModelConfig, dict(grid_states=(8, 0)), "model.grid_states"),
        (pconfig.ModelConfig, dict(synthesis="best"), "model.synthesis"),
        (pconfig.TrainConfig, dict(grid_iters=0), "train.grid_iters"),
        (pconfig.AdaptConfig, dict(grid_iters=0), "adapt.grid_iters"),
        (pconfig.AdaptConfig, dict(prior_weight=2.0), "prior_weight"),
        (pconfig.EvalConfig, dict(conditions=("M1", "C4")), "unknown conditions"),
        (pconfig.EvalConfig, dict(num_folds=0), "eval.num_folds"),
        (pconfig.EvalConfig, dict(num_folds=3, fold=3), "eval.fold"),
        (pconfig.EvalConfig, dict(validation_fraction=1.0), "eval.validation_fraction"),
        (pconfig.EvalConfig, dict(knn_k=0), "eval.knn_k"),
        (pconfig.DataConfig, dict(source="folder"), "data.root"),
        (pconfig.DataConfig, dict(source="simulated_features", num_utterances=0), "data.num"),
        (pconfig.LauncherConfig, dict(host_devices=0), "launcher.host_devices"),
    ],
)
def test_bad_settings_name_the_key(cls, kwargs, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        cls(**kwargs)


def _excluded_corpus(root):
    """A folder corpus (with a parallel voice) whose every utterance is excluded."""
    for i in range(3):
        write_wav(root / f"u{i}.wav", harmonic(150.0, 0.5)[0])
        (root / f"u{i}.headpose.csv").write_text("not,a,head,pose\n")
    voice = root / "parallel" / "voice-a"
    voice.mkdir(parents=True)
    (voice / "speakers.csv").write_text("name,speaker\n")
    return root


def test_bad_data_raises_an_input_error_naming_the_problem(tmp_path):
    def load(root):
        data = pconfig.DataConfig(source="folder", root=str(root))
        features = pconfig.FeaturesConfig(num_workers=1)
        job = Job(data=data, features=features, launcher=pconfig.LauncherConfig(progress=False))
        return loading.load_data(job)

    with pytest.raises(jobs.InputError, match="no such corpus folder"):
        load(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(jobs.InputError, match="the corpus is empty"):
        load(tmp_path / "empty")
    with pytest.raises(jobs.InputError, match="no utterance .* has both"):
        load(_excluded_corpus(tmp_path / "excluded"))
    fs = simulate_feature_set(0, num_utterances=40, median_s=1.0)  # 10 speakers, 5 sessions
    job = Job(eval=pconfig.EvalConfig(num_folds=7))  # more folds than sessions: by speaker
    loading.check_data(job, fs, validation=True, folds=True)
    job = Job(eval=pconfig.EvalConfig(num_folds=11))  # more folds than speakers
    with pytest.raises(jobs.InputError, match="eval.num_folds=11: .* need >= 11 speakers"):
        loading.check_data(job, fs, validation=True, folds=True)
    one = fs.subset([i for i, s in enumerate(fs.speakers) if s == fs.speakers[0]])
    with pytest.raises(jobs.InputError, match="validation split .* >= 2 speakers"):
        loading.check_data(job, one, validation=True, folds=False)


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
    stacked = np.concatenate(fd.natural.train.speech)
    np.testing.assert_allclose(stacked.std(0), 1.0, rtol=1e-6)  # global std of training data
    # The synthetic normaliser is fitted on the training voices only; both voices' items.
    assert len(fd.synthetic.train) == 2 * sum(len(f) for f in folds[1:])
    assert len(fd.synthetic.test) == 2 * len(folds[0])
    # Each item knows its utterance and voice; its head is that utterance's original head.
    test = fd.synthetic.test
    assert sorted(set(test.voices)) == fs.voices and "" not in test.voices
    for utt, head in zip(test.ids, test.head, strict=True):
        np.testing.assert_array_equal(head, fs.head[fs.ids.index(utt)])
    assert fd.natural.test.ids == [fs.ids[i] for i in folds[0]]
    assert set(fd.natural.test.voices) == {""}
    # Test normalisation uses training statistics: changing test speech changes nothing else.
    fs2 = fs.subset(range(len(fs)))
    for v in fs2.synthetic:
        for i in folds[0]:
            fs2.synthetic[v][i] = fs2.synthetic[v][i] * 3.0
    fd2 = prepare_fold(fs2, np.concatenate(folds[1:]), folds[0])
    np.testing.assert_array_equal(fd2.synthetic.train.speech[0], fd.synthetic.train.speech[0])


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
    """Run an app; on a timeout kill its whole process group (launchers' workers too)."""
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "experiments" / f"{name}.py"), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
        start_new_session=True,
    )
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    finally:  # nothing of the app outlives the test, even after a timeout
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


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


CACHE = f"paths.cache_dir={ROOT / '.cache' / 'hmjax-tests'}"


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The tiny experiment with its grid, run once: its output folder (tests copy it
    before changing anything)."""
    out = tmp_path_factory.mktemp("tiny") / "run"
    proc = _app("reproduce", TINY, "grid=true", f"paths.output_dir={out}", CACHE)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return out


@pytest.mark.slow
def test_tiny_reproduce_end_to_end(tiny_run):
    out = tiny_run
    parts = sorted((out / "results").glob("stage=*/part-*.parquet"))
    assert {p.parent.name for p in parts} == {"stage=cv", "stage=grid"}
    assert len([p for p in parts if p.parent.name == "stage=cv"]) == 2  # one per fold
    rows = pd.read_parquet(out / "results.parquet")
    required = {"condition", "fold", "num_states", "iteration", "metric", "value", "corpus"}
    assert required <= set(rows.columns)
    cv = rows[(rows.stage == "cv") & (rows.level == "fold")]
    assert set(cv.condition) == {"M1", "C1", "C2", "C3-1", "C3-2", *pconfig.BASELINES}
    assert set(cv.fold) == {0, 1}
    assert METRICS <= set(cv.metric)
    assert cv[cv.condition.isin(pconfig.CONDITIONS)].value.notna().all()  # still: CCA undefined
    assert (rows.corpus == "simulated-features").all()
    assert set(cv[cv.condition == "C3-2"].iteration) == {1}
    grid = rows[rows.stage == "grid"]
    assert set(grid.num_states) == {3, 4} and set(grid.iteration) == {1, 2}
    table = (out / "table1.md").read_text()
    for c in ("M1", "C1", "C2", "C3-1", "C3-2", "SIMULATED", "CCA_s&h turn", "KLD"):
        assert c in table
    assert (out / "figures" / "figure2.png").stat().st_size > 10_000
    assert (out / "figures" / "trajectories.png").stat().st_size > 10_000
    # A rerun that recomputes replaces its parts: same number of rows, no duplicates.
    proc = _app("reproduce", TINY, "resume=false", f"paths.output_dir={out}", CACHE)
    assert proc.returncode == 0, proc.stderr[-3000:]
    again = pd.read_parquet(out / "results.parquet")
    assert len(again) == len(rows)


@pytest.mark.slow
def test_joblib_multirun_two_jobs_and_a_failed_job_keeps_the_others(tmp_path):
    if _plugin_missing("joblib"):
        pytest.skip("hydra-joblib-launcher not installed")
    out = tmp_path / "sweep"
    proc = _app(
        "sweep",
        "-m",
        "launcher=joblib",
        "conditions.num_states=3,4",
        TINY,
        f"paths.output_dir={out}",
        CACHE,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    parts = sorted((out / "results" / "stage=grid").glob("part-*.parquet"))
    assert len(parts) == 2
    rows = pd.concat([pd.read_parquet(p) for p in parts])
    assert set(rows.num_states) == {3, 4}
    assert set(rows.condition) == {"M1", "C2", "C3-1", "C3-2"}  # eval.grid_conditions
    before = {p.name: p.stat().st_mtime_ns for p in parts}
    # A job that fails (more states than frames) records its error and leaves the parts.
    proc = _app(
        "sweep", "-m", "conditions.num_states=100000", TINY, f"paths.output_dir={out}", CACHE
    )
    assert proc.returncode != 0
    after = {
        p.name: p.stat().st_mtime_ns
        for p in (out / "results" / "stage=grid").glob("part-*.parquet")
    }
    assert after == before
    notes = list((out / "results" / "_failed").glob("*.json"))
    assert len(notes) == 1 and "K100000" in notes[0].name


@pytest.mark.parametrize(
    "case,message",
    [
        (["data=folder", "data.root=/nonexistent/corpus"], "no such corpus folder"),
        (["conditions.num_iters=-1"], "conditions.num_iters must be >= 1, got -1"),
        (["eval.num_folds=20"], "eval.num_folds=20: 20 speaker-disjoint folds need >= 20"),
    ],
)
def test_bad_input_ends_with_one_message_and_a_nonzero_exit(tmp_path, case, message):
    proc = _app("reproduce", TINY, *case, f"paths.output_dir={tmp_path}", timeout=120)
    assert proc.returncode == 1
    assert message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert not (tmp_path / "results").exists()  # nothing ran


@pytest.mark.slow
def test_a_bad_unit_is_reported_at_the_end_and_the_batch_goes_on(tmp_path):
    out = tmp_path / "run"
    args = [TINY, "grid=true", "model.grid_states=[100000,3]", f"paths.output_dir={out}", CACHE]
    proc = _app("reproduce", *args)
    assert proc.returncode == 1
    bad = "grid-validation-K100000-"
    assert "reproduce: 1 unit(s) failed" in proc.stderr, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert bad in proc.stderr and "exceeds the number of frames" in proc.stderr
    assert "Traceback" not in proc.stderr
    parts = sorted(p.name for p in (out / "results").glob("stage=*/part-*.parquet"))
    assert len(parts) == 3 and sum("-K3-" in p for p in parts) == 1  # K=3 and both folds
    notes = [n.name for n in (out / "results" / "_failed").glob("*.json")]
    assert len(notes) == 1 and notes[0].startswith(bad)
    rows = pd.read_parquet(out / "results.parquet")
    assert set(rows[rows.stage == "grid"].num_states) == {3} and set(rows.fold) >= {0, 1}
    # Resuming retries only the failed unit (it fails again) and keeps the rest.
    before = {n: m for n, (m, _) in _parts(out).items()}
    proc = _app("reproduce", *args)
    assert proc.returncode == 1 and "resume: 1 of 2 grid unit(s)" in proc.stdout
    assert "resume: 2 of 2 cv unit(s)" in proc.stdout
    assert {n: m for n, (m, _) in _parts(out).items()} == before


# ---- resuming a killed run ------------------------------------------------------------

KEY = [
    "stage",
    "condition",
    "fold",
    "split",
    "num_states",
    "iteration",
    "seed",
    "synthesis",
    "metric",
    "bin",
    "level",
    "utterance",
    "voice",
    "config_hash",
]


def _parts(out):
    """part file name -> (mtime_ns, bytes)"""
    return {
        p.name: (p.stat().st_mtime_ns, p.read_bytes())
        for p in sorted((out / "results").glob("stage=*/part-*.parquet"))
    }


def _merged(out):
    rows = pd.read_parquet(out / "results.parquet")
    assert not rows.duplicated(KEY).any()
    return rows.sort_values(KEY, ignore_index=True)


def _reproduce(out, *args):
    proc = _app("reproduce", TINY, "grid=true", f"paths.output_dir={out}", CACHE, *args)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc.stdout


@pytest.mark.slow
def test_a_rerun_skips_finished_parts_and_redoes_broken_ones(tiny_run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(tiny_run, out)
    parts, rows = _parts(out), _merged(out)
    assert len(parts) == 4  # grid K=3, 4; CV folds 0, 1

    # Everything finished: nothing recomputed or rewritten, the same results.
    text = _reproduce(out)
    assert "resume: 2 of 2 grid unit(s)" in text and "resume: 2 of 2 cv unit(s)" in text
    assert _parts(out) == parts
    pd.testing.assert_frame_equal(_merged(out), rows)

    # A deleted part and a truncated one are recomputed (with a message), only those.
    cv1 = next(n for n in parts if n.startswith("part-cv-seed0-fold1-"))
    k4 = next(n for n in parts if "-K4-" in n)
    (out / "results" / "stage=cv" / cv1).unlink()
    (out / "results" / "stage=grid" / k4).write_bytes(parts[k4][1][:200])
    text = _reproduce(out)
    assert f"resume: recomputing grid/{k4[5:-8]}: unreadable parquet part" in text
    assert "resume: 1 of 2 grid unit(s)" in text and "resume: 1 of 2 cv unit(s)" in text
    again = _parts(out)
    assert sorted(n for n in parts if again[n] != parts[n]) == sorted([cv1, k4])
    pd.testing.assert_frame_equal(_merged(out), rows)

    # A setting in the config hash: its units run, beside the old parts (kept).
    assert "resume: 0 of 2 cv unit(s)" in _reproduce(out, "grid=false", "eval.seed=1")
    now = _parts(out)
    assert len(now) == 6 and {n: now[n] for n in again} == again
    assert _merged(out).config_hash.nunique() == 3  # grid, cv, cv with eval.seed=1

    # resume=false recomputes every unit.
    _reproduce(out, "resume=false")
    last = _parts(out)
    assert all(last[n][0] != again[n][0] for n in again)
    merged = _merged(out)
    pd.testing.assert_frame_equal(
        merged[merged.config_hash.isin(set(rows.config_hash))].reset_index(drop=True), rows
    )


@pytest.mark.slow
def test_an_interrupted_run_resumes_where_it_stopped(tiny_run, tmp_path):
    """A real SIGINT right after the first part is written (the app runs with
    ``write_part`` wrapped to send it), so the interrupt lands at the same point on any
    machine, however fast. The app restores Python's SIGINT handler first: a suite run in
    the background by a non-interactive shell inherits SIGINT ignored (the old test's
    Ctrl-C was then lost, the run finished and the test skipped)."""
    out = tmp_path / "run"
    args = [TINY, "grid=true", f"paths.output_dir={out}", CACHE]
    code = (
        "import os, signal, sys\n"
        # a background job inherits SIGINT ignored: Ctrl-C must raise here
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "from hmjax.protocol import results\n"
        "write = results.write_part\n"
        "def write_then_interrupt(*args, **kwargs):\n"
        "    path = write(*args, **kwargs)\n"
        "    os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C once the part is on disk\n"
        "    return path\n"
        "results.write_part = write_then_interrupt\n"
        "from hmjax.protocol.apps import reproduce_main\n"
        f"sys.argv = ['reproduce', *{args!r}]\n"
        "reproduce_main()\n"
    )
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=300)  # fmt: skip
    assert proc.returncode != 0 and "KeyboardInterrupt" in proc.stderr, proc.stderr[-2000:]
    kept = _parts(out)  # the first part, and what the grid had trained (kept on interrupt)
    assert 1 <= len(kept) < 4 and not any(n.startswith("part-cv-") for n in kept), sorted(kept)
    assert not list(out.glob("results/**/.*.tmp"))  # no half-written part left visible
    text = _reproduce(out)
    for stage in ("grid", "cv"):
        done = sum(n.startswith(f"part-{stage}-") for n in kept)
        assert f"resume: {done} of 2 {stage} unit(s)" in text
    parts = _parts(out)
    assert len(parts) == 4 and {n: parts[n] for n in kept} == kept
    # The same rows as a run that was never interrupted, none twice.
    pd.testing.assert_frame_equal(_merged(out), _merged(tiny_run))


@pytest.mark.slow
def test_submitit_local_sweep_writes_the_parts_of_the_basic_launcher(tmp_path):
    if _plugin_missing("submitit_local"):
        pytest.skip("hydra-submitit-launcher not installed")
    sweep = ["-m", "conditions.num_states=3,4", TINY, CACHE, "launcher.host_devices=1"]
    local, basic = tmp_path / "local", tmp_path / "basic"
    proc = _app(
        "sweep",
        *sweep,
        "launcher=submitit_local",
        "hydra.launcher.timeout_min=4",  # submitit's own limit on each job
        f"paths.output_dir={local}",
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    # Two real submitit jobs (their own processes, pickled results) ran.
    assert len(list(local.glob("hydra/multirun-*/.submitit/*/*_result.pkl"))) == 2
    proc = _app("sweep", *sweep, f"paths.output_dir={basic}", timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]

    def rows(out):
        parts = sorted((out / "results" / "stage=grid").glob("part-*.parquet"))
        frame = pd.concat([pd.read_parquet(p) for p in parts]).drop(columns="job")
        return [p.name for p in parts], frame.sort_values(KEY[1:], ignore_index=True)

    (names, got), (expected_names, expected) = rows(local), rows(basic)
    assert names == expected_names and len(names) == 2
    pd.testing.assert_frame_equal(got, expected)


def test_scorer_equals_the_metric_functions(rng):
    from hmjax.eval import cca, kld
    from hmjax.protocol.config import Settings
    from hmjax.protocol.score import Scorer

    fs = simulate_feature_set(0, num_utterances=60, median_s=1.5)
    folds = make_folds(fs, 2)
    fd = prepare_fold(fs, folds[1], folds[0])
    speech, head = fd.synthetic.test.speech, fd.synthetic.test.head
    synth = [0.5 * h + rng.normal(size=h.shape) for h in head]
    settings = Settings(eval=pconfig.EvalConfig(knn_max_points=500))
    values, per = Scorer(speech, head, settings, np.random.default_rng(0))(
        synth, np.random.default_rng(1)
    )
    for name, other in (("sh", speech), ("h", head)):
        mean, each = cca.turn_cca(synth, other)
        assert values[f"cca_{name}_turn"] == pytest.approx(mean, abs=1e-10)
        np.testing.assert_allclose(per[f"cca_{name}_turn"], each, atol=1e-10)
        assert values[f"cca_{name}_global"] == pytest.approx(cca.global_cca(synth, other))
        assert np.isfinite(values[f"cca_{name}_turn_mismatched"])
    assert values["kld"] == pytest.approx(kld.kld_gaussian(head, synth), rel=1e-9)
    knn = kld.kld_knn(head, synth, max_points=500, rng=np.random.default_rng(2))
    assert values["kld_knn"] == pytest.approx(knn, abs=0.3)  # other subsamples, same estimate
