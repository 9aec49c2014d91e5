"""Normalisation: per-speaker means zero, global std one, train-only stats, JSON, TTS mode."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hmjax.data.features import (
    SpeechNormaliser,
    fit_parallel_normaliser,
    fit_speaker_normaliser,
    fit_synthetic_normaliser,
)


def _speakers(rng, n_speakers=3, n_utts=4, dim=6):
    feats, spk = [], []
    for s in range(n_speakers):
        offset = rng.normal(0, 50, dim)  # e.g. a speaker's F0 level
        scale = rng.uniform(0.5, 3.0, dim)
        for _ in range(n_utts):
            feats.append(offset + scale * rng.normal(size=(int(rng.integers(50, 200)), dim)))
            spk.append(f"spk{s}")
    return feats, spk


def test_training_data_per_speaker_means_zero_global_std_one():
    rng = np.random.default_rng(0)
    feats, spk = _speakers(rng)
    norm = fit_speaker_normaliser(feats, spk)
    z = [norm.apply(x, s) for x, s in zip(feats, spk, strict=True)]
    for s in set(spk):
        frames = np.concatenate([zi for zi, si in zip(z, spk, strict=True) if si == s])
        np.testing.assert_allclose(frames.mean(axis=0), 0.0, atol=1e-10)
    np.testing.assert_allclose(np.concatenate(z).std(axis=0), 1.0, rtol=1e-10)
    np.testing.assert_allclose(norm.invert(z[0], spk[0]), feats[0])


def test_train_only_statistics_are_applied_to_test():
    rng = np.random.default_rng(1)
    feats, spk = _speakers(rng, n_utts=6)
    train = [i for i in range(len(feats)) if i % 3]
    test = [i for i in range(len(feats)) if i % 3 == 0]
    norm = fit_speaker_normaliser([feats[i] for i in train], [spk[i] for i in train])
    # numpy oracle from the training fold only
    means = {
        s: np.concatenate([feats[i] for i in train if spk[i] == s]).mean(axis=0) for s in set(spk)
    }
    centred = np.concatenate([feats[i] - means[spk[i]] for i in train])
    std = centred.std(axis=0)
    for i in test:
        np.testing.assert_allclose(norm.apply(feats[i], spk[i]), (feats[i] - means[spk[i]]) / std)
    # Fitting on everything would give different statistics: the test fold did not leak.
    leaky = fit_speaker_normaliser(feats, spk)
    assert not np.allclose(leaky.global_std, norm.global_std)


def test_unknown_speaker_needs_its_own_mean():
    rng = np.random.default_rng(2)
    feats, spk = _speakers(rng)
    norm = fit_speaker_normaliser(feats, spk)
    new = [rng.normal(7.0, 2.0, size=(100, 6)) for _ in range(2)]
    with pytest.raises(KeyError, match="with_group"):
        norm.apply(new[0], "stranger")
    norm2 = norm.with_group("stranger", new)
    z = np.concatenate([norm2.apply(x, "stranger") for x in new])
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-10)
    np.testing.assert_array_equal(norm2.scales["stranger"], norm.global_std)
    assert "stranger" not in norm.groups  # the original is unchanged


def test_json_round_trip():
    rng = np.random.default_rng(3)
    feats, spk = _speakers(rng)
    norm = fit_speaker_normaliser(feats, spk)
    text = json.dumps({"normaliser": norm.to_dict()})  # travels in a model file's metadata
    back = SpeechNormaliser.from_dict(json.loads(text)["normaliser"])
    np.testing.assert_array_equal(back.apply(feats[0], spk[0]), norm.apply(feats[0], spk[0]))
    assert back.feature_names == norm.feature_names and back.mode == "speaker"
    assert SpeechNormaliser.from_json(norm.to_json()).groups == norm.groups
    with pytest.raises(ValueError, match="not a speech normaliser"):
        SpeechNormaliser.from_dict({"format": "something else"})


def test_synthetic_mode_matches_neutral_natural_std():
    rng = np.random.default_rng(4)
    feats, spk = _speakers(rng, n_utts=6)
    natural = fit_speaker_normaliser(feats, spk)
    neutral = [i for i in range(len(feats)) if i % 2 == 0]  # the "neutral" sentences
    neu_x, neu_s = [feats[i] for i in neutral], [spk[i] for i in neutral]
    target = np.concatenate([natural.apply(x, s) for x, s in zip(neu_x, neu_s, strict=True)]).std(
        axis=0
    )
    tts, voices = [], []
    for v, (level, spread) in enumerate([(100.0, 0.3), (-20.0, 5.0)]):
        for _ in range(3):
            tts.append(level + spread * rng.normal(size=(120, 6)))
            voices.append(f"voice{v}")
    syn = fit_synthetic_normaliser(tts, voices, natural, neu_x, neu_s)
    assert syn.mode == "synthetic"
    for v in ("voice0", "voice1"):
        z = np.concatenate([syn.apply(x, g) for x, g in zip(tts, voices, strict=True) if g == v])
        np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-10)
        np.testing.assert_allclose(z.std(axis=0), target, rtol=1e-10)
    back = SpeechNormaliser.from_dict(json.loads(json.dumps(syn.to_dict())))
    np.testing.assert_allclose(back.apply(tts[0], "voice0"), syn.apply(tts[0], "voice0"))
    # A new voice added later is matched to the same target.
    extra = [3.0 + 0.1 * rng.normal(size=(200, 6))]
    z = back.with_group("voice2", extra).apply(extra[0], "voice2")
    np.testing.assert_allclose(z.std(axis=0), target, rtol=1e-10)
    with pytest.raises(ValueError, match="speaker-mode"):
        fit_synthetic_normaliser(tts, voices, syn, neu_x, neu_s)


def test_parallel_normaliser_targets_the_neutral_or_unlabelled_sentences():
    rng = np.random.default_rng(7)
    feats, spk = _speakers(rng, n_utts=6)
    emotions = [("neu", None, "ang", "neutral", "hap", "Neu")[i % 6] for i in range(len(feats))]
    tts = [50.0 + rng.normal(size=(150, 6)) for _ in range(4)]
    voices = ["v0", "v1", "v0", "v1"]
    syn = fit_parallel_normaliser(tts, voices, feats, spk, emotions)
    natural = fit_speaker_normaliser(feats, spk)
    neutral = [i for i, e in enumerate(emotions) if e in (None, "neu", "neutral")]
    assert len(neutral) == 9  # labels compare exactly: "Neu" is not neutral here
    expected = fit_synthetic_normaliser(
        tts, voices, natural, [feats[i] for i in neutral], [spk[i] for i in neutral]
    )
    assert syn.to_dict() == expected.to_dict()
    # No neutral sentence at all: every natural sentence is the target.
    angry = fit_parallel_normaliser(tts, voices, feats, spk, ["ang"] * len(feats))
    everything = fit_synthetic_normaliser(tts, voices, natural, feats, spk)
    assert angry.to_dict() == everything.to_dict() != syn.to_dict()


def test_bad_fits():
    with pytest.raises(ValueError, match="no training"):
        fit_speaker_normaliser([], [])
    with pytest.raises(ValueError, match="group labels"):
        fit_speaker_normaliser([np.zeros((3, 6))], ["a", "b"])


# ---- bad input -------------------------------------------------------------------------
# Every refusal is a ValueError naming the utterance (index and group) or the statistic.

_X = np.random.default_rng(0).normal(size=(50, 6))


@pytest.mark.parametrize(
    "features, speakers, message",
    [
        ([], [], "no training utterances"),
        ([np.zeros((0, 6))], ["a"], "speaker 'a': no frames"),
        ([_X, np.zeros((0, 6))], ["a", "b"], "speaker 'b': no frames"),
        ([_X, np.r_[_X, np.full((1, 6), np.nan)]], ["a", "b"], r"utterance 1 \('b'\): holds NaN"),
        ([np.r_[_X, np.full((1, 6), np.inf)]], ["a"], r"utterance 0 \('a'\): holds NaN or inf"),
        ([_X * 1e300], ["a"], "overflows: feature values too large"),
        ([_X[:, 0]], ["a"], r"expected \(T, 6\) numbers, got float64 \(50,\)"),
        ([_X[None]], ["a"], r"expected \(T, 6\) numbers, got float64 \(1, 50, 6\)"),
        ([_X, _X[:, :5]], ["a", "b"], r"utterance 1 \('b'\): expected \(T, 6\)"),
        ([np.array([["a"] * 6])], ["a"], "expected .* numbers, got <U1"),
        ([None], ["a"], "expected .* numbers, got object"),
        ([[[1.0] * 6, [1.0]]], ["a"], "utterance 0"),  # ragged
        ([_X], ["a", "b"], "1 feature arrays but 2 group labels"),
    ],
)
def test_bad_speaker_fits(features, speakers, message):
    with pytest.raises(ValueError, match=message):
        fit_speaker_normaliser(features, speakers)


def test_documented_finite_fits():
    # Constant or tiny features are left unscaled; extreme finite values still fit.
    for x in (np.ones((50, 6)), _X * 1e-30):
        norm = fit_speaker_normaliser([x], ["a"])
        np.testing.assert_array_equal(norm.global_std, 1.0)
        assert np.isfinite(norm.apply(x, "a")).all()
    big = fit_speaker_normaliser([_X * 1e30], ["a"])
    np.testing.assert_allclose(big.apply(_X * 1e30, "a").std(axis=0), 1.0)


def test_bad_apply_and_with_group():
    norm = fit_speaker_normaliser([_X], ["a"])
    for bad, message in [
        (_X[:, :5], r"features of 'a': expected \(T, 6\)"),
        (_X[0], r"expected \(T, 6\) numbers, got float64 \(6,\)"),
        (np.full((2, 6), np.nan), "holds NaN"),
    ]:
        with pytest.raises(ValueError, match=message):
            norm.apply(bad, "a")
    with pytest.raises(ValueError, match="group 'b': no frames"):
        norm.with_group("b", [])
    with pytest.raises(ValueError, match="group 'b': holds NaN"):
        norm.with_group("b", [np.full((3, 6), np.nan)])


@pytest.mark.parametrize(
    "change, message",
    [
        ({"mode": "other"}, "mode must be 'speaker' or 'synthetic'"),
        ({"global_std": [float("nan")] * 6}, "global_std must be positive and finite"),
        ({"scales": {"a": [0.0] * 6}}, r"scales\['a'\] must be positive"),
        ({"scales": {"a": [1.0] * 5}}, r"scales\['a'\] must be 6 numbers"),
        ({"offsets": {"a": [float("inf")] * 6}}, r"offsets\['a'\] must be finite"),
        ({"offsets": {"b": [0.0] * 6}}, "offsets and scales name different groups"),
        ({"offsets": None}, "bad speech normaliser dict"),
        ({"global_std": "x"}, "bad speech normaliser dict"),
    ],
)
def test_bad_stored_normaliser(change, message):
    data = {**fit_speaker_normaliser([_X], ["a"]).to_dict(), **change}
    with pytest.raises(ValueError, match=message):
        SpeechNormaliser.from_dict(data)


def test_bad_stored_normaliser_text():
    data = fit_speaker_normaliser([_X], ["a"]).to_dict()
    del data["mode"]
    with pytest.raises(ValueError, match="bad speech normaliser dict .*KeyError.*mode"):
        SpeechNormaliser.from_dict(data)
    with pytest.raises(ValueError, match="not a speech normaliser dict"):
        SpeechNormaliser.from_dict([1, 2])
    with pytest.raises(ValueError, match="does not parse"):
        SpeechNormaliser.from_json("{not json")


def test_bad_synthetic_fits():
    natural = fit_speaker_normaliser([_X], ["a"])
    cases = [
        (([_X], ["v"], natural, [], []), "no neutral natural utterances"),
        (([_X], ["v"], natural, [_X], ["zz"]), r"neutral speakers \['zz'\] have no statistics"),
        (([], [], natural, [_X], ["a"]), "no synthetic utterances"),
        (
            ([np.full((5, 6), np.nan)], ["v"], natural, [_X], ["a"]),
            r"synthetic utterance 0 \('v'\): holds NaN",
        ),
        (([_X], ["v"], natural, [_X[:, :2]], ["a"]), r"neutral natural utterance 0 \('a'\)"),
    ]
    for args, message in cases:
        with pytest.raises(ValueError, match=message):
            fit_synthetic_normaliser(*args)
    # Constant neutral speech: its std is left at 1, the fit stays finite.
    syn = fit_synthetic_normaliser([_X], ["v"], natural, [np.ones((5, 6))], ["a"])
    assert np.isfinite(syn.apply(_X, "v")).all()
