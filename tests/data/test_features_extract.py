"""Corpus feature extraction with bad input: bad utterances are reported, the rest go on."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers.corpus_fixtures import harmonic, head_curves, write_headpose_csv, write_wav

from hmjax.data.corpus import Corpus, load_folder
from hmjax.data.features import FeatureConfig, ProsodyConfig, extract_corpus


@pytest.fixture
def corpus(tmp_path):
    for name in ("good", "shorter_wav", "shorter_head", "garbage_head", "gone", "noise"):
        write_wav(tmp_path / f"{name}.wav", harmonic(150.0, 1.0)[0])
        write_headpose_csv(tmp_path / f"{name}.headpose.csv", head_curves(25, fps=25.0))
    return load_folder(tmp_path, progress=False, keep_head=False)


# ---- bad input -------------------------------------------------------------------------


def test_files_spoiled_after_the_build_are_reported_and_the_rest_kept(corpus, tmp_path):
    write_wav(tmp_path / "shorter_wav.wav", harmonic(150.0, 0.5)[0])
    write_headpose_csv(tmp_path / "shorter_head.headpose.csv", head_curves(12, fps=25.0))
    (tmp_path / "garbage_head.headpose.csv").write_text("time_s,face_found,pitch_deg\nabc,1,2\n")
    (tmp_path / "gone.wav").unlink()
    write_wav(tmp_path / "noise.wav", np.random.default_rng(0).normal(0, 1e-4, 16000))
    zero = dataclasses.replace(corpus["good"], id="zero_frames", num_frames=0)
    feats = extract_corpus(Corpus([*corpus, zero], corpus.excluded), num_workers=1, progress=False)
    assert feats.ids == ["good"]
    reasons = dict(feats.excluded)
    expected = {
        "shorter_wav": ("60 audio frames, expected 120 (file changed", "shorter_wav.wav"),
        "shorter_head": ("58 motion frames, expected 120", "shorter_head.headpose.csv"),
        "garbage_head": ("missing column(s)", "garbage_head.headpose.csv"),
        "gone": ("missing file", "gone.wav"),
        "noise": ("no voiced frame", "noise.wav"),
        "zero_frames": ("num_frames must be a positive whole number, got 0", "good.wav"),
    }
    assert set(reasons) == set(expected)
    for name, (why, file) in expected.items():
        assert why in reasons[name] and file in reasons[name], (name, reasons[name])


@pytest.mark.parametrize(
    "options, message",
    [
        ({"fps": 0.0}, r"fps must be in \(0, 1000\]"),
        ({"fps": float("nan")}, "fps must be"),
        ({"fps": 1e6}, "fps must be"),
        ({"pitch_ceiling_by_gender": {"M": 0.0}}, "pitch_floor < pitch_ceiling"),
        ({"pitch_ceiling_by_speaker": {"s": float("nan")}}, "pitch_floor < pitch_ceiling"),
        ({"prosody": ProsodyConfig(), "pitch_ceiling_by_gender": {"F": 50.0}}, "pitch_ceiling"),
    ],
)
def test_bad_feature_options_fail_once_before_any_utterance(options, message):
    with pytest.raises(ValueError, match=message):
        FeatureConfig(**options)
