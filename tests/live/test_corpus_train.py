"""``hmjax corpus train``: the models of ``hmjax speak`` trained on your own corpus (here a
BEAT-layout release, whose utterances are segments of long takes), then used by
``hmjax speak --model``."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import fullbody_fixtures
from helpers.optional_tools import require_tts_wheels

import hmjax
from hmjax.live.agent import MODEL_KIND

ROOT = Path(__file__).resolve().parents[2]


def _hmjax(*args):
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1")
    code = "import sys; from hmjax.cli import main; sys.exit(main())"
    return subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, cwd=ROOT
    )


@pytest.mark.slow
def test_models_trained_on_a_corpus_drive_hmjax_speak(tmp_path):
    require_tts_wheels()
    fixture = fullbody_fixtures.write_beat(tmp_path / "release")
    proc = _hmjax("corpus", "parallel", str(fixture.root), "--voices", "en-us+f3", "--quiet")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    proc = _hmjax("corpus", "train", str(fixture.root), "--out", str(tmp_path / "m"), "--quiet")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    params, meta = hmjax.load(tmp_path / "m" / "C3-1.npz")
    assert meta["kind"] == MODEL_KIND and meta["voice"] == "espeak:en-us+f3"
    assert meta["corpus"] == "beat" and meta["layout"] == "beat"
    assert meta["corpus_frames"] == sum(
        u.num_frames for u in hmjax.data.corpus.load_corpus(fixture.root, progress=False)
    )
    c1, _ = hmjax.load(tmp_path / "m" / "C1.npz")
    assert np.abs(params.speech_means - c1.speech_means).max() > 1e-3  # adapted
    out = tmp_path / "spoken"
    model = str(tmp_path / "m" / "C3-1.npz")
    proc = _hmjax("speak", "Nice to meet you.", "--model", model, "--out", str(out), "--no-video")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    motion = np.load(out / "head.npz")
    assert np.isfinite(motion[motion.files[0]]).all()
    assert (out / "head.bvh").is_file() and (out / "speech.wav").is_file()


def test_train_without_a_parallel_corpus_names_the_command(tmp_path):
    fixture = fullbody_fixtures.write_zeggs(tmp_path / "release")
    proc = _hmjax("corpus", "train", str(fixture.root), "--out", str(tmp_path / "m"))
    assert proc.returncode == 2
    assert f"hmjax corpus parallel {fixture.root}" in proc.stderr
