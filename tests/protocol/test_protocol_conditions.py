"""Which condition trains which jDBN with which K and iterations, and the fold's records."""

import jax
import numpy as np
import pytest

import hmjax
from hmjax.jdbn.adapt import MAPOptions
from hmjax.protocol import Job, make_folds, pack_fold, prepare_fold, simulate_feature_set
from hmjax.protocol.config import CONDITIONS, Choice, ConditionsConfig
from hmjax.protocol.train import train_conditions

# Distinct values everywhere, so a condition reading another's setting shows.
SETTINGS = [
    "conditions.num_states=3",
    "conditions.num_iters=2",
    "conditions.c2_num_states=4",
    "conditions.c2_num_iters=3",
    "conditions.c31_iters=2",
    "conditions.c32_iters=1",
    "train.init_fraction=1.0",  # LBG on every utterance, as the oracle below
]


@pytest.fixture(scope="module")
def fold():
    fs = simulate_feature_set(0, num_utterances=40, median_s=1.0)
    folds = make_folds(fs, 2)
    return prepare_fold(fs, folds[1], folds[0])


@pytest.fixture
def settings(tiny_config):
    return Job.from_hydra(tiny_config("reproduce", *SETTINGS)).settings


def test_choices_give_each_condition_its_k_and_iterations():
    cfg = ConditionsConfig(
        num_states=18, num_iters=4, c2_num_states=16, c2_num_iters=5, c31_iters=3, c32_iters=2
    )
    assert cfg.choices() == {
        "M1": (18, 4),
        "C1": (18, 4),  # M1's model
        "C2": (16, 5),
        "C3-1": (18, 3),  # M1's K, MAP iterations
        "C3-2": (18, 2),
    }
    assert all(isinstance(c, Choice) for c in cfg.choices().values())
    # Overrides (the grid's selection): C1 follows M1, C3 keeps M1's K whatever it is given.
    picked = cfg.choices({"M1": (8, 2), "C1": (26, 6), "C3-1": (99, 6)})
    assert picked == {"M1": (8, 2), "C1": (8, 2), "C2": (16, 5), "C3-1": (8, 6), "C3-2": (8, 2)}


def _close(a, b, rtol=2e-4, atol=2e-4):
    for name, x, y in zip(a._fields, a, b, strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=atol, err_msg=name)


def test_train_conditions_trains_each_condition_as_the_paper_says(fold, settings):
    key = jax.random.key(7)
    models = train_conditions(fold, CONDITIONS, settings, key)
    assert list(models) == list(CONDITIONS)
    sizes = {c: (m.num_states, m.num_iters) for c, m in models.items()}
    assert sizes == {"M1": (3, 2), "C1": (3, 2), "C2": (4, 3), "C3-1": (3, 2), "C3-2": (3, 1)}
    assert models["C1"].params is models["M1"].params  # one model, two test sets
    for c, m in models.items():
        assert m.params.speech_means.shape[0] == m.num_states, c

    # The same models by the public API: LBG + EM on the natural part (M1) and on the
    # parallel corpus (C2), MAP on the parallel corpus from M1's model (C3).
    reg = settings.model.covariance_reg
    key_m1, key_c2 = jax.random.split(key)
    natural, parallel = fold.natural.train, fold.synthetic.train

    def em(key, part, k, iters):
        init = hmjax.init_lbg(jax.random.split(key)[0], part.speech, part.head, num_states=k)
        return hmjax.fit(init, part.speech, part.head, iters, covariance_reg=reg)[0]

    m1 = em(key_m1, natural, 3, 2)
    _close(models["M1"].params, m1)
    _close(models["C2"].params, em(key_c2, parallel, 4, 3))
    for condition, covs, iters in (("C3-1", False, 2), ("C3-2", True, 1)):
        options = MAPOptions(prior_weight=0.5, update_covs=covs, covariance_reg=reg)
        adapted, _ = hmjax.jdbn.adapt.adapt(m1, parallel.speech, parallel.head, iters, options)
        _close(models[condition].params, adapted)
    # C3-1 adapts the means only; C3-2 also the covariances.
    prior = models["M1"].params
    np.testing.assert_array_equal(models["C3-1"].params.speech_covs, prior.speech_covs)
    assert not np.allclose(models["C3-2"].params.speech_covs, prior.speech_covs)
    assert not np.allclose(models["C3-1"].params.speech_means, prior.speech_means)


def test_train_conditions_follows_choices_and_trains_only_what_is_asked(fold, settings):
    key = jax.random.key(7)
    full = train_conditions(fold, CONDITIONS, settings, key)
    # Only C2: the same model as in the full run (its key does not depend on M1).
    only = train_conditions(fold, ["C2"], settings, key)
    assert list(only) == ["C2"]
    np.testing.assert_array_equal(only["C2"].params.head_means, full["C2"].params.head_means)
    # C3-2 alone still adapts M1's model (trained for it, not returned).
    only = train_conditions(fold, ["C3-2"], settings, key)
    assert list(only) == ["C3-2"]
    np.testing.assert_array_equal(only["C3-2"].params.speech_covs, full["C3-2"].params.speech_covs)
    # The grid's choices override K and iterations; C3 keeps M1's K.
    chosen = train_conditions(fold, CONDITIONS, settings, key, {"M1": (4, 1), "C3-1": (9, 3)})
    sizes = {c: (m.num_states, m.num_iters) for c, m in chosen.items()}
    assert sizes == {"M1": (4, 1), "C1": (4, 1), "C2": (4, 3), "C3-1": (4, 3), "C3-2": (4, 1)}
    assert chosen["C3-1"].params.speech_means.shape[0] == 4


@pytest.mark.parametrize(
    "conditions,packed",
    [
        (["M1"], {"natural.train", "natural.test"}),
        (["C1"], {"natural.train", "synthetic.test"}),
        (["C2"], {"synthetic.train", "synthetic.test"}),
        (["C3-1"], {"natural.train", "synthetic.train", "synthetic.test"}),
        (list(CONDITIONS), {"natural.train", "natural.test", "synthetic.train", "synthetic.test"}),
    ],
)
def test_pack_fold_packs_what_the_conditions_use(fold, conditions, packed):
    fd = pack_fold(fold, conditions)
    parts = {
        "natural.train": fd.natural.train,
        "natural.test": fd.natural.test,
        "synthetic.train": fd.synthetic.train,
        "synthetic.test": fd.synthetic.test,
    }
    assert {name for name, part in parts.items() if part.packed is not None} == packed
    assert all(part.packed is None for part in (fold.natural.train, fold.synthetic.test))
    for name, part in parts.items():
        if part.packed is None:
            continue
        batch, layout, features, mesh = part.packed
        assert mesh is fold.mesh is None  # one device: unsharded
        assert layout.lane_length == fold.lane_length
        for x, y in zip(hmjax.unpack(batch.speech, layout), part.speech, strict=True):
            np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-6)
        training = name.endswith("train")
        assert (batch.head is not None) == training and (features is not None) == training
    # Packed parts are kept; test=False packs training parts only.
    again = pack_fold(fd, CONDITIONS, test=False)
    assert again.natural.train.packed is fd.natural.train.packed or "natural.train" not in packed
    assert pack_fold(fold, CONDITIONS, test=False).synthetic.test.packed is None
