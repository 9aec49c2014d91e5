"""Real-corpus layouts through the whole protocol: parallel corpus, folds, Table 1.

IEMOCAP (official release layout, :func:`corpus_fixtures.write_iemocap_sessions`):
leave-one-session-out over 5 sessions, rows labelled ``corpus=iemocap``, every excluded
utterance in ``OUT/excluded.csv``. The full-body layouts (BEAT, GENEA 2023, ZEGGS, BEAT2;
:mod:`fullbody_fixtures`) through ``hmjax corpus parallel ROOT`` and ``experiment=quick``.
The fold rules themselves are checked on simulated features.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import fullbody_fixtures
from helpers.corpus_fixtures import write_iemocap_sessions
from helpers.optional_tools import require_tts_wheels

from hmjax.data.features import fit_speaker_normaliser
from hmjax.protocol import Job, jobs, loading, make_folds, prepare_fold, simulate_feature_set
from hmjax.protocol import config as pconfig

ROOT = Path(__file__).resolve().parents[2]
CONDITIONS = {"M1", "C1", "C2", "C3-1", "C3-2", "still", "wobbler", "shuffled", "original"}


def _run(*args, timeout=900):
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1")
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, env=env, cwd=ROOT, timeout=timeout
    )


def _hmjax(*args):
    return _run("-c", "import sys; from hmjax.cli import main; sys.exit(main())", *args)


def _reproduce(*overrides):
    cache = f"paths.cache_dir={ROOT / '.cache' / 'hmjax-tests'}"
    return _run(
        str(ROOT / "experiments" / "reproduce.py"), *overrides, cache, "launcher.progress=false"
    )


def test_leave_one_session_out_has_one_fold_per_session():
    fs = simulate_feature_set(0, num_utterances=60, median_s=1.0)  # 5 sessions, 10 speakers
    folds = make_folds(fs, 2, by="session")  # eval.num_folds is not used
    assert len(folds) == 5
    assert sorted(np.concatenate(folds).tolist()) == list(range(len(fs)))
    for f, session in zip(folds, sorted(set(fs.sessions)), strict=True):
        assert {fs.sessions[i] for i in f} == {session}
        assert len({fs.speakers[i] for i in f}) == 2


def test_folds_by_take_of_one_speaker_share_the_speaker_but_not_takes():
    fs = simulate_feature_set(1, num_utterances=40, median_s=1.0)
    fs.speakers = ["actor"] * len(fs)  # one speaker; sessions stand for takes
    with pytest.raises(ValueError, match="need >= 3 speakers"):
        make_folds(fs, 3, by="speaker")
    folds = make_folds(fs, 3, by="take")
    assert sorted(np.concatenate(folds).tolist()) == list(range(len(fs)))
    takes = [{fs.sessions[i] for i in f} for f in folds]
    assert all(a.isdisjoint(b) for i, a in enumerate(takes) for b in takes[i + 1 :])
    train = np.concatenate(folds[1:])
    with pytest.raises(ValueError, match="share speakers"):
        prepare_fold(fs, train, folds[0])
    fd = prepare_fold(fs, train, folds[0], shared_speakers=True)
    # The shared speaker keeps the statistics of its training speech (not its test speech).
    trained = fit_speaker_normaliser([fs.natural[i] for i in train], ["actor"] * len(train))
    assert fd.normalisers["natural"] == trained.to_dict()
    x = fs.natural[folds[0][0]]
    assert np.allclose(fd.natural.test.speech[0], trained.apply(x, "actor"))


@pytest.fixture(scope="module")
def iemocap(tmp_path_factory):
    """An IEMOCAP-layout release of 5 sessions and its parallel corpus, built by the CLI."""
    require_tts_wheels()
    root = write_iemocap_sessions(tmp_path_factory.mktemp("iemocap") / "IEMOCAP_full_release")
    proc = _hmjax("corpus", "parallel", str(root), "--quiet", "--num-workers", "2")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert (root.parent / "IEMOCAP_full_release-parallel" / "espeak-en-us").is_dir()
    return root


@pytest.mark.slow
def test_iemocap_quick_experiment_has_five_session_folds(iemocap, tmp_path):
    out = tmp_path / "out"
    proc = _reproduce(
        "experiment=quick", "data=iemocap", f"data.root={iemocap}", f"paths.output_dir={out}"
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    rows = pd.read_parquet(out / "results.parquet")
    cv = rows[(rows.stage == "cv") & (rows.level == "fold")]
    assert set(cv.condition) == CONDITIONS
    assert set(cv.fold) == {0, 1, 2, 3, 4}  # experiment=quick's eval.num_folds=2 is not used
    assert (rows.corpus == "iemocap").all() and (rows.fold_by == "session").all()
    assert (out / "table1.md").read_text().startswith("# Table 1 — IEMOCAP\n")
    assert "leave-one-session-out" in (out / "table1.md").read_text()
    per = rows[(rows.stage == "cv") & (rows.level == "utterance") & (rows.condition == "M1")]
    assert per.utterance.nunique() == 60  # 6 per speaker, 10 speakers
    excluded = pd.read_csv(out / "excluded.csv")
    assert len(excluded) == 10 and set(excluded.category) == {"not the marker wearer"}
    assert all(i.rsplit("_", 1)[1][0] != i[5] for i in excluded["item"])


def test_iemocap_sessions_and_max_utterances_for_quick_runs(iemocap, tmp_path):
    data = pconfig.DataConfig(
        source="iemocap", root=str(iemocap), sessions=(1, 2), max_utterances=10
    )
    job = Job(
        data=data,
        features=pconfig.FeaturesConfig(num_workers=1),
        launcher=pconfig.LauncherConfig(progress=False),
        output_dir=str(tmp_path),
    )
    fs = loading.load_data(job)
    assert fs.corpus == "iemocap" and len(fs) == 10
    assert sorted(set(fs.sessions)) == ["Session1", "Session2"]
    speakers = ("Ses01F", "Ses01M", "Ses02F", "Ses02M")
    assert [fs.speakers.count(s) for s in speakers] == [3, 3, 2, 2]  # dealt in turn
    assert job.num_folds(fs) == 2 and [len(f) for f in job.folds(fs)] == [6, 4]
    loading.write_excluded(job, fs)
    excluded = pd.read_csv(tmp_path / "excluded.csv")
    capped = excluded[excluded.reason.str.contains("data.max_utterances=10")]
    assert len(capped) == 24 - 10  # 12 utterances of the wearers per session
    assert len(excluded) == len(capped) + 4  # and the non-wearers of sessions 1-2


def test_iemocap_without_its_parallel_corpus_names_the_command(tmp_path):
    root = write_iemocap_sessions(tmp_path / "IEMOCAP", per_speaker=1, sessions=1)
    job = Job(data=pconfig.DataConfig(source="iemocap", root=str(root), sessions=(1,)))
    with pytest.raises(jobs.InputError, match=f"hmjax corpus parallel {root} --sessions 1"):
        loading.load_data(job)


#: data= group, corpus label, fold rule and Table 1 title of each full-body layout.
FULL_BODY = {
    "beat": ("beat", "beat", "speaker", "BEAT"),
    "genea": ("genea", "genea", "speaker", "GENEA 2023"),
    "zeggs": ("zeggs", "zeggs", "take", "ZEGGS"),
    "beat2": ("smplx", "beat2", "speaker", "BEAT2 (SMPL-X)"),
}


@pytest.mark.slow
@pytest.mark.parametrize("layout", sorted(FULL_BODY))
def test_full_body_layout_runs_the_quick_experiment(layout, tmp_path):
    require_tts_wheels()
    group, label, rule, title = FULL_BODY[layout]
    fixture = getattr(fullbody_fixtures, f"write_{layout}")(tmp_path / "release")
    proc = _hmjax("corpus", "parallel", str(fixture.root), "--quiet", "--num-workers", "2")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert f"({layout} layout)" in _hmjax("corpus", "info", str(fixture.root)).stdout
    out = tmp_path / "out"
    proc = _reproduce(
        "experiment=quick", f"data={group}", f"data.root={fixture.root}", f"paths.output_dir={out}"
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    rows = pd.read_parquet(out / "results.parquet")
    cv = rows[(rows.stage == "cv") & (rows.level == "fold")]
    assert set(cv.condition) == CONDITIONS and set(cv.fold) == {0, 1}
    assert (rows.corpus == label).all() and (rows.fold_by == rule).all()
    # Every utterance the reader kept is tested once: nothing is lost on the way.
    per = rows[(rows.stage == "cv") & (rows.level == "utterance") & (rows.condition == "M1")]
    assert per.utterance.nunique() == fixture.kept
    assert (out / "table1.md").read_text().startswith(f"# Table 1 — {title}")
    excluded = pd.read_csv(out / "excluded.csv")
    assert len(excluded) == sum(fixture.excluded.values())


def test_a_listed_session_without_usable_utterances_is_an_input_error():
    fs = simulate_feature_set(0, num_utterances=60, median_s=1.0)
    two = fs.subset([i for i, s in enumerate(fs.sessions) if s in ("Session1", "Session2")])
    data = pconfig.DataConfig(source="iemocap", root="/r", sessions=(1, 2, 6))
    message = r"data.sessions=\[1, 2, 6\]: only \['Session1', 'Session2'\] have usable"
    with pytest.raises(jobs.InputError, match=message):
        loading.check_data(Job(data=data), two, validation=False, folds=True)
    data = pconfig.DataConfig(source="iemocap", root="/r", sessions=(1, 2))
    loading.check_data(Job(data=data), two, validation=False, folds=True)
    job = Job(data=data, eval=pconfig.EvalConfig(fold=3))
    with pytest.raises(jobs.InputError, match="eval.fold=3: the corpus has 2 folds"):
        loading.check_data(job, two, validation=False, folds=True)
