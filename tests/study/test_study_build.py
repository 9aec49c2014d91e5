"""hmjax.study.build: segments of two consecutive turns, a real build on a tiny folder
corpus (protocol training, rendering, opaque layout), and refusals of bad settings."""

from __future__ import annotations

import argparse
import json
import re

import numpy as np
import pytest
import soundfile
from helpers.study_fixtures import chromium, play, serving, write_folder_corpus

from hmjax.cli.study import build as build_command
from hmjax.protocol import simulate_feature_set
from hmjax.protocol.config import ConditionsConfig, Settings, TrainConfig
from hmjax.study import build
from hmjax.study.layout import StudyError, load_study

CONDITIONS = ["original", "C1", "C2", "C3-1"]
# ffmpeg and Playwright's driver run as subprocesses (fork + exec at once), which JAX's fork
# warning cannot tell from a bare fork.

TINY = Settings(
    conditions=ConditionsConfig(
        num_states=3, num_iters=2, c2_num_states=3, c2_num_iters=2, c31_iters=1, c32_iters=1
    ),
    train=TrainConfig(init_max_frames=None),
    progress=False,
)


def _rank(fs, i):
    same = [j for j in range(len(fs)) if fs.speakers[j] == fs.speakers[i]]
    return sorted(same, key=lambda j: int(fs.ids[j].rsplit("_", 1)[1])).index(i)


def test_consecutive_pairs_are_adjacent_turns_of_one_speaker():
    fs = simulate_feature_set(1, num_utterances=60)
    pairs = build.consecutive_pairs(fs, range(len(fs)))
    used = [i for p in pairs for i in p]
    assert len(used) == len(set(used))  # no utterance in two segments
    for a, b in pairs:
        assert fs.speakers[a] == fs.speakers[b] and fs.sessions[a] == fs.sessions[b]
        assert _rank(fs, b) == _rank(fs, a) + 1 and _rank(fs, a) % 2 == 0
    # 10 speakers x 6 utterances: 3 pairs each.
    assert len(pairs) == 30


def test_select_segments_prefers_the_speakers_gender_and_needs_both_turns():
    fs = simulate_feature_set(2, num_utterances=40)
    genders = {s: s[-1] for s in fs.speakers}
    voices = {"voice-a": "M", "voice-b": "F"}
    pairs = build.consecutive_pairs(fs, range(len(fs)))
    a, b = pairs[0]
    fs.synthetic["voice-a"][b] = None  # no voice has both turns of this pair in ...
    fs.synthetic["voice-b"][a] = None  # ... the same voice: it cannot be a segment
    rng = np.random.default_rng(0)
    plans = build.select_segments(fs, range(len(fs)), len(pairs) - 1, rng, voices, genders)
    assert (a, b) not in [p.utterances for p in plans]
    assert [p.id for p in plans] == [f"seg{k:02d}" for k in range(1, len(pairs))]
    for p in plans:
        assert voices[p.voice] == genders[fs.speakers[p.utterances[0]]]
    with pytest.raises(StudyError, match=f"only {len(pairs) - 1} pairs"):
        build.select_segments(fs, range(len(fs)), len(pairs), rng, voices, genders)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("study-build")
    corpus = write_folder_corpus(tmp / "corpus")
    study = build.build_study(
        tmp / "study", CONDITIONS, 2, corpus_root=corpus, settings=TINY, size=96, progress=False
    )
    return corpus, study


def _heads(corpus, ids):
    return [
        np.loadtxt(corpus / f"{i}.headpose.csv", delimiter=",", skiprows=1)[:, 1:4] for i in ids
    ]


def test_build_makes_one_opaque_video_per_segment_and_condition(built):
    import imageio_ffmpeg

    corpus, study = built
    root = study.root
    assert load_study(root).conditions == CONDITIONS
    manifest = json.loads((root / "manifest.json").read_text())
    assert manifest["corpus"] == "corpus" and manifest["settings"]["num_states"] == 3
    held_out = set(manifest["held_out_speakers"])
    assert not (root / ".render").exists()
    for seg in manifest["segments"]:
        a, b = seg["utterances"]
        assert seg["speaker"] in held_out and a.startswith(seg["speaker"])
        assert int(b[-5:]) == int(a[-5:]) + 1  # consecutive turns of that speaker
        assert seg["voice"] == ("tts-f" if seg["speaker"].endswith("F") else "tts-m")
        heads = _heads(corpus, seg["utterances"])
        frames = sum(len(h) for h in heads)
        wave, sr = soundfile.read(root / seg["audio"])
        assert abs(len(wave) - frames * sr / 120) <= 1
        motion = np.load(root / seg["motion"])
        assert sorted(motion.files) == sorted(CONDITIONS)
        # The recording is the original; the models' motions differ from it and each other.
        assert np.allclose(motion["original"], np.concatenate(heads), atol=1e-3)
        for c in CONDITIONS:
            assert motion[c].shape == (frames, 3) and np.isfinite(motion[c]).all()
        for i, c in enumerate(CONDITIONS):
            for d in CONDITIONS[i + 1 :]:
                assert np.abs(motion[c] - motion[d]).max() > 1e-3, (c, d)
        assert sorted(v["condition"] for v in seg["videos"]) == sorted(CONDITIONS)
        for v in seg["videos"]:
            assert re.fullmatch(r"videos/[0-9a-f]{16}\.mp4", v["file"])
            _, seconds = imageio_ffmpeg.count_frames_and_secs(str(study.site / v["file"]))
            assert seconds == pytest.approx(len(wave) / sr, abs=0.1)
    served = "".join(p.name for p in study.site.rglob("*"))
    assert not any(c in served for c in CONDITIONS)


def test_build_refusals(built, tmp_path, capsys):
    corpus, study = built
    for conditions, message in [
        (["C1", "M1"], "unknown condition"),
        (["C1"], "at least two"),
        (["C1", "C1"], "repeated"),
    ]:
        with pytest.raises(StudyError, match=message):
            build.build_study(tmp_path / "x", conditions, 1, corpus_root=corpus, settings=TINY)
    with pytest.raises(StudyError, match="already holds a study"):
        build.build_study(study.root, ["C1", "C2"], 1, corpus_root=corpus, settings=TINY)
    with pytest.raises(StudyError, match="only 2 pairs"):
        build.build_study(tmp_path / "y", ["C1", "C2"], 3, corpus_root=corpus, settings=TINY,
                          progress=False)  # fmt: skip
    parser = argparse.ArgumentParser()
    build_command.add_arguments(parser)
    args = parser.parse_args(
        ["--conditions", "C1,C9", "--segments", "1", "--out", str(tmp_path / "z"),
         "--corpus", str(corpus), "--quiet"]
    )  # fmt: skip
    assert build_command.run(args) == 2
    assert "unknown condition(s) ['C9']" in capsys.readouterr().err


@pytest.mark.slow
def test_built_videos_play_in_chromium(built, tmp_path):
    _, study = built
    with chromium() as browser, serving(study.root, tmp_path / "r.jsonl", per_rater=1) as server:
        page = browser.new_page()
        video = study.segments[0].videos[0].file
        page.goto(server.url)  # same origin as the video
        page.evaluate(
            "src => { const v = document.createElement('video'); v.src = src;"
            " document.body.prepend(v); }",
            video,
        )
        duration = play(page, 0, rate=4.0, muted=False)  # not the study page: no rate lock
        assert duration == pytest.approx(study.segments[0].info["duration_s"], abs=0.1)
        page.close()
