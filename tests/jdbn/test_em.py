"""EM and batch inference: hmmlearn agreement, monotonicity, recovery, compile-once."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers.reference import emission_table, hmmlearn_model, random_params, sample
from scipy.optimize import linear_sum_assignment

import hmjax
from hmjax.jdbn.em import MaximumLikelihood, StepInfo, step
from hmjax.jdbn.emissions import emission_log_probs

pytestmark = pytest.mark.core  # strict dtype and rank promotion; rerun in float64


@pytest.fixture
def data(rng):
    params = random_params(rng, num_states=3, speech_dim=6, head_dim=3, separation=1.5)
    lengths = rng.integers(2, 60, 12)
    _, speech, head = sample(rng, params, lengths)
    return params, speech, head


def test_emissions_match_scipy(x64, data):
    params, speech, head = data
    p = hmjax.make_params(*params)
    got = emission_log_probs(p, jnp.asarray(speech[0]), jnp.asarray(head[0]))
    np.testing.assert_allclose(got, emission_table(params, speech[0], head[0]), rtol=1e-10)
    got = emission_log_probs(p, jnp.asarray(speech[0]))
    np.testing.assert_allclose(got, emission_table(params, speech[0]), rtol=1e-10)


def test_loglik_and_posteriors_match_hmmlearn(x64, data):
    params, speech, head = data
    model = hmmlearn_model(params)
    x = np.concatenate([np.concatenate(speech), np.concatenate(head)], axis=1)
    lengths = [len(s) for s in speech]
    p = hmjax.make_params(*params)
    np.testing.assert_allclose(
        hmjax.log_likelihood(p, speech, head), model.score(x, lengths), rtol=1e-6
    )
    np.testing.assert_allclose(
        np.concatenate(hmjax.posteriors(p, speech, head)),
        model.predict_proba(x, lengths),
        atol=1e-6,
    )
    per_seq = hmjax.log_likelihood(p, speech, head, per_sequence=True)
    bounds = np.cumsum(lengths)[:-1]
    expected = [model.score(part) for part in np.split(x, bounds)]
    np.testing.assert_allclose(per_seq, expected, rtol=1e-6)
    states = np.concatenate(hmjax.most_likely_states(p, speech, head))
    np.testing.assert_array_equal(states, model.predict(x, lengths))


def test_speech_only_equals_joint_with_head_marginalised(x64, data):
    """Leaving out the head term = the joint model with the head dimensions integrated out."""
    params, speech, _ = data
    model = hmmlearn_model(params, with_head=False)
    x, lengths = np.concatenate(speech), [len(s) for s in speech]
    p = hmjax.make_params(*params)
    np.testing.assert_allclose(hmjax.log_likelihood(p, speech), model.score(x, lengths), rtol=1e-6)
    np.testing.assert_allclose(
        np.concatenate(hmjax.posteriors(p, speech)), model.predict_proba(x, lengths), atol=1e-6
    )


def test_em_step_matches_hmmlearn_update(x64, data):
    """One EM iteration equals hmmlearn's ML update (its covariance's diagonal blocks)."""
    params, speech, head = data
    model = hmmlearn_model(params)
    x = np.concatenate([np.concatenate(speech), np.concatenate(head)], axis=1)
    model.fit(x, [len(s) for s in speech])
    new, info = hmjax.fit(hmjax.make_params(*params), speech, head, 1, covariance_reg=0.0)
    ds = params.speech_means.shape[1]
    np.testing.assert_allclose(new.initial_probs, model.startprob_, atol=1e-6)
    np.testing.assert_allclose(new.transition_matrix, model.transmat_, atol=1e-6)
    np.testing.assert_allclose(new.speech_means, model.means_[:, :ds], atol=1e-6)
    np.testing.assert_allclose(new.head_means, model.means_[:, ds:], atol=1e-6)
    np.testing.assert_allclose(new.speech_covs, model.covars_[:, :ds, :ds], atol=1e-6)
    np.testing.assert_allclose(new.head_covs, model.covars_[:, ds:, ds:], atol=1e-6)


def test_em_step_is_the_shared_step_with_the_ml_update(x64, data):
    """``em_step`` = ``step`` with :class:`MaximumLikelihood` = one iteration of ``fit``; its
    :class:`StepInfo` is measured under the parameters entering the step."""
    params, speech, head = data
    p = hmjax.make_params(*params)
    batch, _ = hmjax.pack(speech, head)
    new, info = hmjax.em_step(p, batch, covariance_reg=1e-2)
    assert isinstance(info, StepInfo)
    same, same_info = step(p, batch, None, MaximumLikelihood(1e-2, 1e-3))
    fitted, fit_info = hmjax.fit(p, speech, head, 1, covariance_reg=1e-2)
    for name, a, b, c in zip(p._fields, new, same, fitted, strict=True):
        np.testing.assert_array_equal(a, b, err_msg=name)
        np.testing.assert_allclose(a, c, rtol=1e-12, atol=1e-14, err_msg=name)
    np.testing.assert_array_equal(info.marginal_loglik, same_info.marginal_loglik)
    np.testing.assert_allclose(fit_info.log_likelihoods, [info.marginal_loglik], rtol=1e-12)
    np.testing.assert_allclose(
        info.marginal_loglik, hmjax.log_likelihood(p, speech, head), rtol=1e-10
    )
    gamma = np.concatenate(hmjax.posteriors(p, speech, head))
    np.testing.assert_allclose(info.state_counts, gamma.sum(0), rtol=1e-10)


def test_em_never_decreases_log_likelihood(x64, rng):
    params = random_params(rng, num_states=4, speech_dim=3, head_dim=2, separation=1.0)
    _, speech, head = sample(rng, params, rng.integers(20, 80, 15))
    init = hmjax.init_lbg(jax.random.key(1), speech, head, 5)
    _, info = hmjax.fit(init, speech, head, 25, covariance_reg=0.0)
    steps = np.diff(info.log_likelihoods)
    assert np.all(steps >= -1e-8 * np.abs(info.log_likelihoods[1:])), steps
    assert info.log_likelihoods[-1] > info.log_likelihoods[0] + 1.0


def test_em_monotone_in_float32_with_default_regulariser(rng):
    params = random_params(rng, num_states=4, speech_dim=6, head_dim=3, separation=1.0)
    _, speech, head = sample(rng, params, rng.integers(50, 200, 20))
    init = hmjax.init_lbg(jax.random.key(0), speech, head, 6)
    _, info = hmjax.fit(init, speech, head, 15)
    assert info.log_likelihoods.dtype == np.float64  # reported as float64, computed in float32
    assert np.all(np.diff(info.log_likelihoods) >= -1e-5 * np.abs(info.log_likelihoods[1:]))


@pytest.mark.slow
def test_em_recovers_known_parameters(rng):
    truth = random_params(rng, num_states=3, speech_dim=2, head_dim=2, separation=4.0, sticky=0.7)
    _, speech, head = sample(rng, truth, [300] * 30)
    init = hmjax.init_lbg(jax.random.key(0), speech, head, 3)
    fitted, _ = hmjax.fit(init, speech, head, 40, covariance_reg=0.0)
    cost = np.linalg.norm(
        np.asarray(fitted.speech_means)[:, None] - truth.speech_means[None], axis=-1
    )
    rows, perm = linear_sum_assignment(cost)
    inv = np.argsort(perm)  # fitted state i = true state perm[i]
    np.testing.assert_allclose(np.asarray(fitted.speech_means)[inv], truth.speech_means, atol=0.1)
    np.testing.assert_allclose(np.asarray(fitted.head_means)[inv], truth.head_means, atol=0.1)
    np.testing.assert_allclose(np.asarray(fitted.speech_covs)[inv], truth.speech_covs, atol=0.1)
    a = np.asarray(fitted.transition_matrix)[np.ix_(inv, inv)]
    np.testing.assert_allclose(a, truth.transition_matrix, atol=0.04)


def test_padded_equals_unpadded(x64, data):
    """Packing many sequences into shared lanes changes nothing per sequence."""
    params, speech, head = data
    p = hmjax.make_params(*params)
    together = hmjax.posteriors(p, speech, head)
    together_ll = hmjax.log_likelihood(p, speech, head, per_sequence=True)
    for i in range(len(speech)):
        alone = hmjax.posteriors(p, [speech[i]], [head[i]])[0]
        np.testing.assert_allclose(together[i], alone, atol=1e-10)
        np.testing.assert_allclose(
            together_ll[i], hmjax.log_likelihood(p, [speech[i]], [head[i]]), rtol=1e-10
        )


def test_stats_of_packed_batch_equal_sum_over_sequences(x64, data):
    params, speech, head = data
    p = hmjax.make_params(*params)
    batch, _ = hmjax.pack(speech, head)
    total = hmjax.e_step(p, batch)
    parts = [hmjax.e_step(p, hmjax.pack([s], [h])[0]) for s, h in zip(speech, head, strict=True)]
    np.testing.assert_allclose(total.state_counts, sum(s.state_counts for s in parts), rtol=1e-9)
    np.testing.assert_allclose(total.trans_counts, sum(s.trans_counts for s in parts), rtol=1e-9)
    np.testing.assert_allclose(
        total.initial_counts, sum(s.initial_counts for s in parts), rtol=1e-9
    )
    assert np.isclose(float(total.state_counts.sum()), sum(len(s) for s in speech))


def test_em_step_compiles_once_per_shape(rng):
    params = random_params(rng, num_states=3, speech_dim=2, head_dim=1)
    _, speech, head = sample(rng, params, [30, 40, 25])
    init = hmjax.init_lbg(jax.random.key(0), speech, head, 3)
    step = hmjax.jdbn.em._step  # the one jitted step of EM and MAP
    before = step._cache_size()
    hmjax.fit(init, speech, head, 5)
    hmjax.fit(init, speech, head, 3, covariance_reg=1e-2)  # new values, same shapes
    assert step._cache_size() == before + 1
    _, speech2, head2 = sample(rng, params, [300])
    hmjax.fit(init, speech2, head2, 2)  # a new lane shape compiles once more
    assert step._cache_size() == before + 2


def test_history_gives_the_parameters_after_every_iteration(rng):
    params = random_params(rng, num_states=3, speech_dim=2, head_dim=1)
    _, speech, head = sample(rng, params, [50, 60])
    init = hmjax.init_lbg(jax.random.key(0), speech, head, 3)
    final, info = hmjax.fit(init, speech, head, 4, return_history=True)
    assert info.params_history.speech_means.shape == (4, 3, 2)
    two, info2 = hmjax.fit(init, speech, head, 2)
    np.testing.assert_allclose(info.params_history.speech_means[1], two.speech_means, rtol=1e-6)
    np.testing.assert_allclose(info.params_history.head_covs[-1], final.head_covs)
    np.testing.assert_allclose(info.log_likelihoods[:2], info2.log_likelihoods, rtol=1e-6)


def test_a_state_that_loses_all_frames_keeps_its_parameters(x64, rng):
    params = random_params(rng, num_states=3, speech_dim=2, head_dim=1)
    _, speech, head = sample(rng, params, [40, 40])
    far = params._replace(
        speech_means=params.speech_means.copy(), head_means=params.head_means.copy()
    )
    far.speech_means[2] = 1e4  # nothing is near state 2
    far.head_means[2] = 1e4
    new, info = hmjax.fit(hmjax.make_params(*far), speech, head, 3)
    for field in new:
        assert np.all(np.isfinite(field))
    np.testing.assert_allclose(new.speech_means[2], far.speech_means[2])
    np.testing.assert_allclose(new.head_covs[2], far.head_covs[2])
    hmjax.check_params(new)


@pytest.mark.parametrize(
    "speech_lengths,head_lengths,message",
    [
        ([5, 0, 4], [5, 0, 4], "sequence 1 is empty"),
        ([5, 6], [5, 7], "sequence 1: speech has 6 frames but head has 7"),
    ],
)
def test_bad_sequences_are_named(rng, speech_lengths, head_lengths, message):
    speech = [rng.normal(size=(n, 2)) for n in speech_lengths]
    head = [rng.normal(size=(n, 1)) for n in head_lengths]
    params = hmjax.make_params(*random_params(rng, 2, 2, 1))
    with pytest.raises(ValueError, match=message):
        hmjax.fit(params, speech, head, 1)


def test_nan_frames_are_named(rng):
    speech = [rng.normal(size=(5, 2)), rng.normal(size=(6, 2))]
    head = [rng.normal(size=(5, 1)), rng.normal(size=(6, 1))]
    head[1][3, 0] = np.inf
    with pytest.raises(ValueError, match="head sequence 1 has NaN or inf in 1 frame.*frame 3"):
        hmjax.init_lbg(jax.random.key(0), speech, head, 2)
    speech[0][2, 1] = np.nan
    params = hmjax.make_params(*random_params(rng, 2, 2, 1))
    with pytest.raises(ValueError, match="speech sequence 0 has NaN"):
        hmjax.log_likelihood(params, speech)


def test_more_states_than_frames_is_refused(rng):
    speech, head = [rng.normal(size=(3, 2))], [rng.normal(size=(3, 1))]
    with pytest.raises(ValueError, match="num_states=4 exceeds the number of frames"):
        hmjax.init_lbg(jax.random.key(0), speech, head, 4)


def test_single_frame_sequences_are_valid(x64, rng):
    params = random_params(rng, 2, 2, 1)
    speech = [rng.normal(size=(1, 2)), rng.normal(size=(1, 2))]
    head = [rng.normal(size=(1, 1)), rng.normal(size=(1, 1))]
    p = hmjax.make_params(*params)
    ll = hmjax.log_likelihood(p, speech, head)
    expected = sum(
        np.log(np.exp(emission_table(params, s, h)[0]) @ params.initial_probs)
        for s, h in zip(speech, head, strict=True)
    )
    np.testing.assert_allclose(ll, expected, rtol=1e-10)


def test_dimension_mismatch_is_refused(rng):
    params = hmjax.make_params(*random_params(rng, 2, 2, 1))
    with pytest.raises(ValueError, match="speech has 3 dimensions, the model 2"):
        hmjax.synthesize(params, [rng.normal(size=(4, 3))])
