"""The differentiable jDBN: unconstrained parameters, likelihood objectives, optax fitting."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from helpers.reference import brute_force, emission_table, random_params, sample
from jax.test_util import check_grads

import hmjax
from hmjax.jdbn.batching import Batch
from hmjax.jdbn.emissions import emission_log_probs
from hmjax.jdbn.inference import hmm_filter
from hmjax.jdbn.unconstrained import (
    UnconstrainedParams,
    batch_covariance_floor,
    conditional_loglik,
    fit_gradient,
    from_unconstrained,
    marginal_loglik,
    to_unconstrained,
)

pytestmark = pytest.mark.core  # strict dtype and rank promotion; rerun in float64

OBJECTIVES = {"marginal": marginal_loglik, "conditional": conditional_loglik}


def _model(rng, num_states=3, speech_dim=2, head_dim=1, lengths=(7, 4)):
    truth = random_params(rng, num_states, speech_dim, head_dim, separation=1.5, sticky=0.5)
    _, speech, head = sample(rng, truth, list(lengths))
    return hmjax.make_params(*truth), speech, head


def _one_lane(speech, head):
    """All sequences back to back in a single lane: no padded frame at all."""
    lengths = [len(x) for x in speech]
    starts = np.zeros((sum(lengths), 1), bool)
    starts[np.cumsum([0] + lengths[:-1]), 0] = True
    return Batch(
        jnp.asarray(np.concatenate(speech)[:, None]),
        jnp.asarray(np.concatenate(head)[:, None]),
        jnp.ones((sum(lengths), 1), bool),
        jnp.asarray(starts),
    )


def _adam(learning_rate):
    """``optax.adam`` whose own update runs under standard dtype promotion: it computes
    ``decay ** count`` (a float to an int32 power), which the strict promotion of the core
    tests (``conftest.strict_promotion``) refuses; hmjax's part of the step stays strict."""
    adam = optax.adam(learning_rate)

    def update(updates, state, params=None):
        with jax.numpy_dtype_promotion("standard"):
            return adam.update(updates, state, params)

    return optax.GradientTransformation(adam.init, update)


def test_round_trip_is_exact_in_float64(x64, rng):
    params, _, _ = _model(rng, num_states=4, speech_dim=6, head_dim=3)
    back = from_unconstrained(to_unconstrained(params))
    for name, a, b in zip(params._fields, params, back, strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-9, err_msg=name)


def test_every_real_vector_is_a_valid_model_and_maps_back(x64, rng):
    k, ds, dh = 4, 6, 3
    u = UnconstrainedParams(
        rng.normal(size=k),
        rng.normal(size=(k, k)),
        rng.normal(size=(k, ds)),
        rng.normal(size=(k, ds, ds)),
        rng.normal(size=(k, dh)),
        rng.normal(size=(k, dh, dh)),
    )
    params = from_unconstrained(jax.tree.map(jnp.asarray, u))
    hmjax.check_params(params)
    back = to_unconstrained(params)
    # Logits are defined up to a constant per row; the upper triangles are not used.
    np.testing.assert_allclose(back.initial_logits, jax.nn.log_softmax(u.initial_logits), 1e-9)
    np.testing.assert_allclose(
        back.transition_logits, jax.nn.log_softmax(u.transition_logits, axis=-1), 1e-9
    )
    for raw, raw_back in (
        (u.speech_scale_raw, back.speech_scale_raw),
        (u.head_scale_raw, back.head_scale_raw),
    ):
        np.testing.assert_allclose(raw_back, np.tril(raw), rtol=1e-8, atol=1e-10)


def test_floor_bounds_the_cholesky_diagonal_and_round_trips(x64, rng):
    params, speech, head = _model(rng, num_states=4, speech_dim=6, head_dim=3, lengths=(40, 30))
    batch, _ = hmjax.pack(speech, head)
    floor = batch_covariance_floor(batch, 1e-2)
    variance = np.concatenate(speech).var(0)
    np.testing.assert_allclose(floor.speech, 1e-2 * variance, rtol=1e-10)
    back = from_unconstrained(to_unconstrained(params, floor), floor)
    for name, a, b in zip(params._fields, params, back, strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-9, err_msg=name)
    # However negative the raw diagonal, every conditional variance stays above the floor.
    u = to_unconstrained(params, floor)
    u = u._replace(speech_scale_raw=u.speech_scale_raw - 50.0 * jnp.eye(6)[None])
    chol = np.linalg.cholesky(from_unconstrained(u, floor).speech_covs)
    diag = np.diagonal(chol, axis1=1, axis2=2) ** 2
    assert np.all(diag >= np.asarray(floor.speech) * (1 - 1e-9))
    np.testing.assert_allclose(diag, np.broadcast_to(floor.speech, diag.shape), rtol=1e-6)
    # Without a floor the same raw values give (near) singular covariances.
    assert np.linalg.eigvalsh(from_unconstrained(u).speech_covs).min() < 1e-12


@pytest.mark.parametrize("name", OBJECTIVES)
def test_gradients_match_central_differences(x64, rng, name):
    params, speech, head = _model(rng)
    batch, _ = hmjax.pack(speech, head, lane_length=16)
    objective = OBJECTIVES[name]
    u = to_unconstrained(params)
    f = jax.jit(lambda u: objective(from_unconstrained(u), batch))
    grads = jax.grad(f)(u)
    assert optax.tree.norm(grads) > 1e-3  # a non-trivial check
    check_grads(f, (u,), order=1, modes=["rev"], eps=1e-5, atol=1e-5, rtol=1e-5)


def _filter_objective(name):
    """The same objective by autodiff through the textbook scaled forward filter."""

    def loglik(params, batch, head):
        log_likelihoods = emission_log_probs(params, batch.speech, head)
        return hmm_filter(
            params.initial_probs,
            params.transition_matrix,
            log_likelihoods,
            batch.starts,
            batch.mask,
        ).marginal_loglik

    if name == "marginal":
        return lambda p, b: loglik(p, b, b.head)
    return lambda p, b: loglik(p, b, b.head) - loglik(p, b, None)


@pytest.mark.parametrize("name", OBJECTIVES)
def test_fisher_gradients_equal_autodiff_through_the_filter(x64, rng, name):
    params, speech, head = _model(rng, num_states=4, speech_dim=6, head_dim=3, lengths=(30, 17))
    batch, _ = hmjax.pack(speech, head)
    u = to_unconstrained(params)
    grad = lambda objective: jax.jit(
        jax.value_and_grad(lambda u: objective(from_unconstrained(u), batch))
    )(u)
    value, grads = grad(OBJECTIVES[name])
    value_ref, grads_ref = grad(_filter_objective(name))
    np.testing.assert_allclose(value, value_ref, rtol=1e-10)
    for field, a, b in zip(u._fields, grads, grads_ref, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-9, err_msg=field)


def test_objectives_equal_brute_force_enumeration(x64, rng):
    params, speech, head = _model(rng, num_states=3, lengths=(5, 3))
    batch, _ = hmjax.pack(speech, head)
    joint = speech_only = 0.0
    for s, h in zip(speech, head, strict=True):
        joint += brute_force(
            params.initial_probs, params.transition_matrix, emission_table(params, s, h)
        )[0]
        speech_only += brute_force(
            params.initial_probs, params.transition_matrix, emission_table(params, s)
        )[0]
    np.testing.assert_allclose(marginal_loglik(params, batch), joint, rtol=1e-10)
    np.testing.assert_allclose(conditional_loglik(params, batch), joint - speech_only, rtol=1e-9)
    speech_batch = batch._replace(head=None)
    np.testing.assert_allclose(marginal_loglik(params, speech_batch), speech_only, rtol=1e-10)
    with pytest.raises(ValueError, match="needs head motion"):
        conditional_loglik(params, speech_batch)


@pytest.mark.parametrize("name", OBJECTIVES)
def test_padded_frames_do_not_change_values_or_gradients(x64, rng, name):
    params, speech, head = _model(rng, lengths=(9, 6, 4))
    objective = OBJECTIVES[name]
    exact = _one_lane(speech, head)
    padded, _ = hmjax.pack(speech, head, lane_length=40)  # 8 lanes, mostly padding
    assert not np.asarray(padded.mask).all()
    # Garbage on the padded frames: masked frames must not be read at all.
    pad = ~padded.mask[..., None]
    padded = padded._replace(
        speech=jnp.where(pad, 50.0 * rng.normal(size=padded.speech.shape), padded.speech),
        head=jnp.where(pad, 50.0 * rng.normal(size=padded.head.shape), padded.head),
    )
    f = jax.value_and_grad(lambda u, batch: objective(from_unconstrained(u), batch))
    u = to_unconstrained(params)
    value_exact, grads_exact = f(u, exact)
    value_padded, grads_padded = f(u, padded)
    np.testing.assert_allclose(value_padded, value_exact, rtol=1e-12)
    for field, a, b in zip(u._fields, grads_padded, grads_exact, strict=True):
        assert np.all(np.isfinite(a)), field
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9, err_msg=field)


@pytest.mark.parametrize("name", OBJECTIVES)
def test_gradient_ascent_increases_the_objective(rng, name):
    params, speech, head = _model(rng, num_states=3, speech_dim=6, head_dim=3, lengths=(80, 60))
    start = jax.tree.map(
        lambda x: x + 0.3 * rng.normal(size=x.shape).astype(x.dtype), to_unconstrained(params)
    )
    start = from_unconstrained(start)
    batch, _ = hmjax.pack(speech, head)
    optimizer = _adam(optax.warmup_cosine_decay_schedule(0.0, 0.03, 5, 40))
    fitted, info = fit_gradient(start, batch, optimizer, 40, OBJECTIVES[name])
    hmjax.check_params(fitted)
    assert info.objectives.shape == info.wall_times.shape == info.grad_norms.shape == (40,)
    assert info.wall_times[0] == 0.0 and np.all(np.diff(info.wall_times) > 0)
    assert info.num_frames == 140
    assert info.final_objective > info.objectives[0] + 0.01
    # The per-frame objective is the library's own likelihood of the returned model.
    joint = hmjax.log_likelihood(fitted, speech, head)
    value = joint if name == "marginal" else joint - hmjax.log_likelihood(fitted, speech)
    np.testing.assert_allclose(info.final_objective, value / 140, rtol=1e-4)


def test_fit_gradient_checks_its_arguments(rng):
    params, speech, head = _model(rng)
    batch, _ = hmjax.pack(speech, head)
    with pytest.raises(ValueError, match="num_steps"):
        fit_gradient(params, batch, optax.adam(1e-2), 0)


def test_fit_gradient_compiles_once_per_shape(rng):
    params, speech, head = _model(rng)
    batch, _ = hmjax.pack(speech, head)
    traces = []

    def objective(params, batch, features):
        traces.append(1)  # runs only while JAX traces
        return marginal_loglik(params, batch, features)

    optimizer = _adam(1e-2)
    fit_gradient(params, batch, optimizer, 3, objective)
    first = len(traces)
    fitted, info = fit_gradient(params, batch, optimizer, 5, objective)
    assert first > 0 and len(traces) == first
    assert info.objectives.shape == (5,)
