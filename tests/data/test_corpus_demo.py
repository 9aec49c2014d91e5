"""The SIMULATED demo corpus: layout, determinism, size, coupling, bad input; CCA and head model."""

from __future__ import annotations

import argparse
import importlib.util
import json
import os

import numpy as np
import pytest
import soundfile as sf

from hmjax.cli.simulated import add_arguments, run
from hmjax.data.corpus import load_folder
from hmjax.data.simulated import (
    EMOTIONS,
    MANIFEST,
    SPEAKERS,
    DemoCorpusError,
    generate_demo_corpus,
    generate_utterance,
    plan,
)
from hmjax.data.simulated.coupling import turn_coupling
from hmjax.data.simulated.headmodel import HeadStyle, simulate_head
from hmjax.data.tts import synthesize, tokenize

if importlib.util.find_spec("espeakng_loader") is None:
    if os.environ.get("CI"):
        raise ImportError("CI must install espeakng_loader (pip install -e '.[tts,dev]')")
    pytest.skip(
        "espeakng_loader is not installed (pip install 'hmjax[tts]')", allow_module_level=True
    )

FPS = 120.0


def _parse(argv):
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(argv)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A tiny corpus (half a minute, no parallel corpus), built in this process."""
    out = tmp_path_factory.mktemp("demo") / "tiny"
    demo = generate_demo_corpus(out, minutes=0.5, seed=3, parallel_voices=(), num_workers=1,
                                progress=False)  # fmt: skip
    return demo


# ---- CCA helper -----------------------------------------------------------------------


def test_turn_coupling_separates_coupled_from_independent(rng):
    speech = [rng.standard_normal((int(rng.integers(150, 400)), 6)) for _ in range(30)]
    coupled = [s[:, :3] + 0.7 * rng.standard_normal((len(s), 3)) for s in speech]
    independent = [rng.standard_normal((len(s), 3)) for s in speech]
    c = turn_coupling(speech, coupled)
    i = turn_coupling(speech, independent)
    assert c.margin > 0.5 and c.num_turns == 30
    assert abs(i.margin) < 0.05
    with pytest.raises(ValueError, match="turn 0"):
        turn_coupling([speech[0][:-1], speech[1]], coupled[:2])


# ---- head model -----------------------------------------------------------------------


def _measures(n, peak_at=None, f0_shift=0.0):
    t = np.arange(n) / FPS
    f0 = 120.0 * 2 ** ((f0_shift * (t > 1.0)) / 12.0)
    if peak_at is not None:
        f0 = f0 * 2 ** (6.0 * np.exp(-0.5 * ((t - peak_at) / 0.06) ** 2) / 12.0)
    intensity = np.where((t > 0.2) & (t < t[-1] - 0.2), 70.0, 30.0)
    return {"f0_hz": f0, "intensity_db": intensity, "voiced": intensity > 50}


STILL = HeadStyle(1.5, 0.0, 0.5, 0.0, 0.08, (0.0, 0.0, 0.0))


def test_head_model_nods_after_an_f0_peak_with_a_lag():
    n = int(3 * FPS)
    rng = np.random.default_rng(0)
    flat = simulate_head(_measures(n), STILL, 1.0, np.random.default_rng(0))
    peaked = simulate_head(_measures(n, peak_at=1.5), STILL, 1.0, rng)
    diff = peaked[:, 0] - flat[:, 0]
    effect = np.abs(diff - diff[int(1.0 * FPS)])  # the random rest offsets differ
    assert effect.max() > 0.5  # a nod of the pitch angle, degrees
    lag_s = np.argmax(effect) / FPS - 1.5
    assert 0.1 <= lag_s <= 0.3  # pure delay 80 ms + the second-order response
    assert effect[: int(1.5 * FPS)].max() < 0.05 * effect.max()  # nothing before the cause


def test_head_model_roll_follows_f0_level_and_respects_speed_limit():
    n = int(3 * FPS)
    low = simulate_head(_measures(n), STILL, 1.0, np.random.default_rng(1))
    high = simulate_head(_measures(n, f0_shift=4.0), STILL, 1.0, np.random.default_rng(1))
    early, late = slice(int(0.5 * FPS), int(0.9 * FPS)), slice(int(2.0 * FPS), int(2.6 * FPS))

    def change(head):
        return head[late, 2].mean() - head[early, 2].mean()

    # +4 semitones after 1 s -> roll moves by about roll_gain * 4 (signed by the gain)
    assert change(high) - change(low) == pytest.approx(0.5 * 4.0, rel=0.25)
    loud = HeadStyle(40.0, 20.0, 5.0, 1.0, 0.1, (0.0, 0.0, 0.0))
    wild = simulate_head(_measures(n, peak_at=1.5, f0_shift=8), loud, 2.0, np.random.default_rng(2))
    speed = np.linalg.norm(np.diff(wild, axis=0), axis=1) * FPS
    assert speed.max() <= 90.0 + 1e-6


# ---- TTS SSML -------------------------------------------------------------------------


def test_espeak_ssml_words_are_the_text_between_tags():
    ssml = (
        '<speak><prosody pitch="+10%" rate="90%">The old <prosody pitch="+40%" volume="+50%">'
        'garden</prosody>, <break time="300ms"/> was quiet.</prosody></speak>'
    )
    wave, sr, words = synthesize(ssml, "en-us+f1", ssml=True)
    assert [w for w, _, _ in words] == ["The", "old", "garden", "was", "quiet"]
    starts = [s for _, s, _ in words]
    assert starts == sorted(starts) and words[-1][2] <= wave.size / sr
    assert words[3][1] - words[2][2] > 0.25  # the break is a pause before "was"


# ---- the corpus -------------------------------------------------------------------------


def test_tiny_corpus_loads_with_speakers_sessions_emotions_words(tiny):
    corpus = load_folder(tiny.root, progress=False)
    assert len(corpus) == len(tiny.corpus) >= 10 and not corpus.excluded and not tiny.failed
    assert corpus.speakers == tuple(sorted(s.speaker for s in SPEAKERS))
    assert corpus.sessions == tuple(f"Session{k}" for k in range(1, 6))
    by_session = {}
    for u in corpus:
        by_session.setdefault(u.session, set()).add(u.gender)
        assert u.emotion in EMOTIONS
        assert u.speaker.startswith(f"Sim0{u.session[-1]}") and u.speaker.endswith(u.gender)
        assert 1.0 <= u.duration_s <= 8.0
        assert [w.word for w in u.words] == [t.word for t in tokenize(u.transcript)]
        assert all(w.end_s > w.start_s for w in u.words)
        assert u.words[0].start_s > 0.1  # noise-only lead-in before the first word
        head = u.head
        assert head.shape == (u.num_frames, 3) and np.all(np.isfinite(head))
        assert 0.1 < head.std(axis=0).max() < 8.0
        assert np.max(np.abs(np.diff(head, axis=0))) * FPS < 100.0
        audio, sr = sf.read(u.wav_path)
        lead = audio[: int(0.05 * sr)]  # before the first word: room noise, not silence
        assert np.count_nonzero(lead) > 0.5 * lead.size and np.abs(lead).max() < 0.01
    assert all(g == {"F", "M"} for g in by_session.values())
    manifest = json.loads((tiny.root / MANIFEST).read_text())
    assert manifest["simulated"] is True and manifest["complete"] is True
    assert "SIMULATED" in manifest["label"] and "SIMULATED" in tiny.summary()
    assert "SIMULATED" in (tiny.root / "README_SIMULATED.txt").read_text()
    assert len(manifest["utterances"]) == len(corpus)
    assert "natural speech" in tiny.coupling  # printed in the summary
    assert "natural speech: CCA" in tiny.summary()


@pytest.mark.slow
def test_same_seed_same_files_other_seed_other_files(tiny, tmp_path):
    again = generate_demo_corpus(tmp_path / "a", minutes=0.5, seed=3, parallel_voices=(),
                                 num_workers=1, progress=False)  # fmt: skip
    names = sorted(p.name for p in tiny.root.iterdir() if p.is_file() and p.name != MANIFEST)
    assert names == sorted(
        p.name for p in again.root.iterdir() if p.is_file() and p.name != MANIFEST
    )
    for name in names:
        assert (tiny.root / name).read_bytes() == (again.root / name).read_bytes(), name
    first, second = (json.loads((d / MANIFEST).read_text()) for d in (tiny.root, again.root))
    first.pop("timings_s"), second.pop("timings_s")
    assert first == second
    other = generate_demo_corpus(tmp_path / "b", minutes=0.5, seed=4, parallel_voices=(),
                                 num_workers=1, progress=False)  # fmt: skip
    a = sorted(p.read_bytes() for p in tiny.root.glob("*.headpose.csv"))
    b = sorted(p.read_bytes() for p in other.root.glob("*.headpose.csv"))
    assert a != b


def test_size_scales_with_minutes(tiny):
    for minutes in (2.0, 10.0, 30.0):
        planned = plan(minutes, 0)
        total = sum(t for *_, t in planned)
        assert minutes * 60 <= total < minutes * 60 + 8
    assert len(plan(30.0, 0)) == pytest.approx(3 * len(plan(10.0, 0)), rel=0.1)
    assert len(plan(0.1, 0)) == len(SPEAKERS)  # tiny: one utterance per speaker at least
    # the written corpus has about the requested audio
    assert 0.5 * 60 <= tiny.corpus.duration_s <= 0.5 * 60 * 2.5 + 8 * 10


def test_a_failing_utterance_is_reported_and_skipped(tiny, tmp_path):
    from hmjax.data.simulated.recipe import UtteranceJob, head_styles

    bad = SPEAKERS[0]._replace(voice="xx-no-such-voice")
    job = UtteranceJob(0, "Sim01F_neu_00000", bad, head_styles(0)[0], "neu", 3.0, 0, str(tmp_path))
    row = generate_utterance(job)
    assert row["id"] == "Sim01F_neu_00000" and "xx-no-such-voice" in row["error"]
    assert not list(tmp_path.iterdir())


# ---- bad input --------------------------------------------------------------------------


@pytest.mark.parametrize("minutes", [0, -1.0, float("nan"), "many"])
def test_bad_minutes(tmp_path, minutes):
    with pytest.raises(DemoCorpusError, match="minutes"):
        generate_demo_corpus(tmp_path / "x", minutes=minutes, parallel_voices=(), progress=False)
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("seed", [1.5, "3", True, -2])
def test_bad_seed(tmp_path, seed):
    with pytest.raises(DemoCorpusError, match="seed"):
        generate_demo_corpus(tmp_path / "x", minutes=0.1, seed=seed, parallel_voices=())
    assert not (tmp_path / "x").exists()


def test_unknown_voice(tmp_path):
    with pytest.raises(DemoCorpusError, match="xx-nope"):
        generate_demo_corpus(tmp_path / "x", minutes=0.1, parallel_voices=("xx-nope",))
    with pytest.raises(DemoCorpusError, match="also play"):
        generate_demo_corpus(tmp_path / "x", minutes=0.1, parallel_voices=(SPEAKERS[0].voice,))
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_output_dir_holding_a_corpus(tiny, tmp_path, capsys):
    with pytest.raises(DemoCorpusError, match="already holds an hmjax demo corpus.*--overwrite"):
        generate_demo_corpus(tiny.root, minutes=0.1, parallel_voices=())
    foreign = tmp_path / "real"
    foreign.mkdir()
    (foreign / "take1.wav").write_bytes(b"RIFF")
    with pytest.raises(DemoCorpusError, match="already holds a corpus"):
        generate_demo_corpus(foreign, minutes=0.1, parallel_voices=())
    with pytest.raises(DemoCorpusError, match="not an hmjax demo corpus"):
        generate_demo_corpus(foreign, minutes=0.1, parallel_voices=(), overwrite=True)
    assert (foreign / "take1.wav").read_bytes() == b"RIFF"
    # --overwrite replaces a demo corpus: a smaller one leaves no file of the old behind
    again = tmp_path / "again"
    generate_demo_corpus(again, minutes=1.2, seed=1, parallel_voices=(), num_workers=1,
                         progress=False)  # fmt: skip
    before = {p.name for p in again.iterdir()}
    args = _parse(["--out", str(again), "--minutes", "0.1", "--seed", "1", "--overwrite",
                   "--parallel-voices", "--num-workers", "1", "--quiet"])  # fmt: skip
    assert run(args) == 0
    after = {p.name for p in again.iterdir()}
    assert after < before and "SIMULATED" in capsys.readouterr().out
    args = _parse(["--out", str(again), "--minutes", "0.1", "--parallel-voices", "--quiet"])
    assert run(args) == 2
    assert "--overwrite" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv,message",
    [(["--seed", "1.5"], "seed must be an integer"), (["--minutes", "0"], "minutes must be")],
)
def test_cli_rejects_bad_numbers(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit):
        _parse(["--out", str(tmp_path / "x"), *argv])
    assert message in capsys.readouterr().err


# ---- coupling (the property the paper's story needs) ------------------------------------


@pytest.mark.slow
def test_coupling_natural_above_baseline_and_parallel_margin_smaller(tmp_path, capsys):
    args = _parse(["--out", str(tmp_path / "c"), "--minutes", "3", "--seed", "0",
                   "--parallel-voices", "en-us", "--num-workers", "2", "--quiet"])  # fmt: skip
    assert run(args) == 0
    printed = capsys.readouterr().out
    manifest = json.loads((tmp_path / "c" / MANIFEST).read_text())
    natural = manifest["coupling"]["natural speech"]
    synthetic = manifest["coupling"]["synthetic espeak-en-us (time-aligned)"]
    assert natural["num_turns"] == synthetic["num_turns"] == manifest["num_utterances"] >= 35
    # natural coupling clearly above the mismatched-pairs baseline (several standard errors)
    assert natural["margin"] > 0.1
    assert natural["margin"] > 4 * np.hypot(natural["matched_sem"], natural["mismatched_sem"])
    # with the time-aligned TTS speech the margin is clearly smaller
    assert synthetic["margin"] < 0.7 * natural["margin"]
    assert natural["margin"] - synthetic["margin"] > 0.05
    assert f"margin {natural['margin']:+.3f}" in printed
    assert f"margin {synthetic['margin']:+.3f}" in printed
    # size scales: 3 minutes is several times the tiny corpus
    assert 2.5 * 60 <= manifest["duration_s"] <= 4.5 * 60
