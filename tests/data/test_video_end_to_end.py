"""Talking-head video to an agent: ``hmjax corpus from-video`` -> folder corpus ->
``hmjax corpus parallel`` -> ``experiments/reproduce.py data=folder`` (features, the five
conditions) -> ``hmjax corpus train`` -> ``hmjax speak --model`` (synthesis), on real
videos of ``../shared/data/real-pool``."""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers.optional_tools import missing, video_missing

import hmjax

ROOT = Path(__file__).resolve().parents[2]
REAL_POOL = ROOT.parent / "shared" / "data" / "real-pool"
#: English speech, one face each: five GRID sentences and 8 s of an interview.
CLIPS = ["LipNet-GRID_bbaf2n", "LipNet-GRID_brbk7n", "LipNet-GRID_lbax4n", "LipNet-GRID_pwij3p"]


def _run(*args, timeout=900):
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1")
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, env=env, cwd=ROOT, timeout=timeout
    )


def _hmjax(*args):
    return _run("-c", "import sys; from hmjax.cli import main; sys.exit(main())", *args)


def _ok(proc):
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


@pytest.mark.slow
def test_video_to_corpus_to_protocol_to_speak(tmp_path):
    missing(video_missing())
    for module in ("pocketsphinx", "espeakng_loader"):
        if importlib.util.find_spec(module) is None:
            missing(f"{module} is not installed (pip install 'hmjax[tts]')")
    if not REAL_POOL.is_dir():
        pytest.skip(f"real videos not found at {REAL_POOL} (a fresh clone has no ../shared)")
    from hmjax.data.features.video import ffmpeg_exe

    videos = tmp_path / "videos"
    videos.mkdir()
    for name in CLIPS:
        (videos / f"{name}.mp4").symlink_to(REAL_POOL / f"{name}.mp4")
    source = REAL_POOL / "EDTalk-uncrop_Obama.mp4"
    cut = [ffmpeg_exe(), "-loglevel", "error", "-i", str(source), "-t", "8", "-c", "copy"]
    subprocess.run([*cut, str(videos / "interview.mp4")], check=True)
    corpus = tmp_path / "corpus"
    _ok(_hmjax("corpus", "from-video", str(videos), "--out", str(corpus), "--quiet"))
    loaded = hmjax.data.corpus.load_folder(corpus, progress=False)
    assert len(loaded) >= 5 and not loaded.excluded
    assert len(loaded.speakers) == 5  # one per video (no --speaker)
    _ok(_hmjax("corpus", "parallel", str(corpus), "--quiet", "--num-workers", "2"))
    out = tmp_path / "out"
    cache = f"paths.cache_dir={ROOT / '.cache' / 'hmjax-tests'}"
    _ok(
        _run(
            str(ROOT / "experiments" / "reproduce.py"),
            "experiment=quick",
            "data=folder",
            f"data.root={corpus}",
            f"paths.output_dir={out}",
            "launcher.progress=false",
            cache,
        )
    )
    rows = pd.read_parquet(out / "results.parquet")
    cv = rows[(rows.stage == "cv") & (rows.level == "fold")]
    models_ = cv[cv.condition.isin(["M1", "C1", "C2", "C3-1", "C3-2"])]
    assert set(models_.condition) == {"M1", "C1", "C2", "C3-1", "C3-2"}
    assert models_.value.notna().all()
    models = tmp_path / "models"
    _ok(_hmjax("corpus", "train", str(corpus), "--out", str(models), "--quiet"))
    _, meta = hmjax.load(models / "C3-1.npz")
    assert meta["corpus"] == "corpus" and meta["layout"] == "folder"
    spoken = tmp_path / "spoken"
    model = str(models / "C3-1.npz")
    _ok(_hmjax("speak", "Place blue at f two now.", "--model", model, "--out", str(spoken)))
    head = np.load(spoken / "head.npz")
    angles = [head[k] for k in head.files if np.issubdtype(head[k].dtype, np.floating)]
    assert angles and all(np.isfinite(x).all() for x in angles)
    assert (spoken / "video.mp4").stat().st_size > 10_000
