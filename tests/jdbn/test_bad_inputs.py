"""Bad arrays at every public entry point of the model: a ``ValueError`` naming the
sequence (and frame) and the problem, or a documented finite result; never NaN, never an
unrelated exception. (File readers have theirs beside their own tests: test_io,
test_corpus_*, test_features_*, test_speak, test_study_serve, test_experiments.)"""

from __future__ import annotations

import jax
import numpy as np
import pytest
from helpers.reference import brute_force, emission_table, random_params

import hmjax
from hmjax.jdbn.adapt import adapt
from hmjax.jdbn.em import NumericalError, fit_batch


@pytest.fixture(scope="module")
def model():
    rng = np.random.default_rng(0)
    speech = [rng.normal(size=(200, 6)) for _ in range(4)]
    head = [x[:, :3] + rng.normal(size=(200, 3)) for x in speech]
    return hmjax.init_lbg(jax.random.key(0), speech, head, 4), speech, head


def _good(rng, n=3, t=40):
    speech = [rng.normal(size=(t, 6)) for _ in range(n)]
    return speech, [rng.normal(size=(t, 3)) for _ in range(n)]


def _with(seqs, i, value):
    out = [np.array(x) for x in seqs]
    out[1][7, i] = value
    return out


# (name, make (speech, head) from good ones, expected message)
TD = r"sequence 1: expected a \(T, D\)"
NAN = "sequence 1 has NaN or inf .* frame 7"
BAD_ARRAYS = [
    ("no sequences", lambda s, h: ([], []), "no sequences"),
    ("one 2-D array", lambda s, h: (s[0], h[0]), "list of .* arrays, got one 2-D array"),
    ("a string", lambda s, h: ("speech.npy", h), "list of .* arrays, got str"),
    ("a number", lambda s, h: (3.0, h), "list of .* arrays, got float"),
    ("empty sequence", lambda s, h: ([s[0], s[1][:0], s[2]], [h[0], h[1][:0], h[2]]),
     "sequence 1 is empty"),
    ("1-D sequence", lambda s, h: ([s[0], s[1][:, 0], s[2]], h), TD),
    ("3-D sequence", lambda s, h: ([s[0], s[1][None], s[2]], h), TD),
    ("None item", lambda s, h: ([s[0], None, s[2]], h), TD),
    ("ragged dimension", lambda s, h: ([s[0], s[1][:, :5], s[2]], h), "sequence 1 has dimension 5"),
    ("wrong dimension", lambda s, h: ([x[:, :5] for x in s], h), "speech has 5 dimensions"),
    ("NaN frame", lambda s, h: (_with(s, 2, np.nan), h), "speech " + NAN),
    ("inf frame", lambda s, h: (_with(s, 0, -np.inf), h), "speech " + NAN),
    ("NaN head", lambda s, h: (s, _with(h, 1, np.nan)), "head " + NAN),
    ("1e200 frame", lambda s, h: (_with(s, 3, 1e200), h), "sequence 1 .* too large .* frame 7"),
    ("complex", lambda s, h: ([s[0], s[1] + 1j, s[2]], h), "sequence 1 is not a real numeric"),
    ("strings", lambda s, h: ([s[0], np.full((40, 6), "a"), s[2]], h), "sequence 1 is not a real"),
    ("head count", lambda s, h: (s, h[:2]), "3 speech sequences but 2 head sequences"),
    ("length mismatch", lambda s, h: (s, [h[0], h[1][:-1], h[2]]),
     "sequence 1: speech has 40 frames but head has 39"),
]  # fmt: skip
NEEDS_HEAD = {"NaN head", "head count", "length mismatch"}


def _entry_points(params):
    key = jax.random.key(1)
    return {
        "init_lbg": lambda s, h: hmjax.init_lbg(key, s, h, 2),
        "fit": lambda s, h: hmjax.fit(params, s, h, 1),
        "adapt": lambda s, h: adapt(params, s, h, 1),
        "log_likelihood": lambda s, h: hmjax.log_likelihood(params, s, h),
        "posteriors": lambda s, h: hmjax.posteriors(params, s),
        "most_likely_states": lambda s, h: hmjax.most_likely_states(params, s),
        "synthesize mmse": lambda s, h: hmjax.synthesize(params, s),
        "synthesize viterbi": lambda s, h: hmjax.synthesize(params, s, "viterbi"),
        "synthesize sample": lambda s, h: hmjax.synthesize(params, s, "sample", key),
        "pack": lambda s, h: hmjax.pack(s, h),
    }


SPEECH_ONLY = {"posteriors", "most_likely_states", "synthesize mmse", "synthesize viterbi",
               "synthesize sample"}  # fmt: skip
NO_MODEL = {"init_lbg", "pack"}  # no model dimensions to mismatch


def _applies(entry: str, name: str) -> bool:
    if name in NEEDS_HEAD and entry in SPEECH_ONLY:
        return False  # the speech-only entry points take no head
    return not (name == "wrong dimension" and entry in NO_MODEL)


CASES = [(e, c) for e in _entry_points(None) for c in BAD_ARRAYS if _applies(e, c[0])]


@pytest.mark.parametrize("entry, case", CASES, ids=[f"{e}-{c[0]}" for e, c in CASES])
def test_bad_arrays_are_clear_errors(model, rng, entry, case):
    _, make, message = case
    speech, head = make(*_good(rng))
    with pytest.raises(ValueError, match=message):
        _entry_points(model[0])[entry](speech, head)


# ---- extreme finite frames (issue: all-NaN synthesis from one frame of 1e25 ... 1e35) ----


@pytest.mark.parametrize("value", [1e25, 1e30, 1e35])
def test_extreme_frame_float32_is_refused_naming_sequence_and_frame(model, rng, value):
    params = model[0]
    x = rng.normal(size=(100, 6))
    x[50, 0] = value
    for call in (hmjax.synthesize, hmjax.posteriors, hmjax.log_likelihood,
                 hmjax.most_likely_states):  # fmt: skip
        with pytest.raises(ValueError, match=r"speech sequence 1 .* too large .* frame 50"):
            call(params, [rng.normal(size=(30, 6)), x])


def test_frame_whose_density_underflows_every_state_is_refused(rng):
    # |x| < 1.8e19, so its square fits float32, but every state's log-density is below
    # -3.4e38: the posterior would be 0/0.
    params = hmjax.make_params(
        np.full(2, 0.5), np.full((2, 2), 0.5), np.zeros((2, 6)),
        np.broadcast_to(1e-2 * np.eye(6), (2, 6, 6)), np.zeros((2, 3)),
        np.broadcast_to(np.eye(3), (2, 3, 3)),
    )  # fmt: skip
    x = rng.normal(size=(20, 6))
    x[4, 1] = 1.5e19
    with pytest.raises(ValueError, match=r"sequence 0, frame 4: its log-density .* float32"):
        hmjax.synthesize(params, [x])


@pytest.mark.parametrize("value", [1e25, 1e30, 1e35])
def test_extreme_frame_float64_is_finite_and_exact(x64, rng, value):
    """In float64 the frame's log-density (about -1e70) is representable: the result is
    finite and agrees with brute-force enumeration over scipy densities."""
    p = random_params(rng, num_states=3, speech_dim=6, head_dim=3)
    params = hmjax.JDBNParams(*(np.asarray(a, np.float64) for a in p))
    x = rng.normal(size=(6, 6))
    x[3, 0] = value
    # Per-frame shift first: the oracle's path sums of -1e70 would lose every other term.
    table = emission_table(p, x)
    shift = table.max(1, keepdims=True)
    log_z, marginals, *_ = brute_force(p.initial_probs, p.transition_matrix, table - shift)
    log_z += shift.sum()
    assert np.isfinite(log_z)
    ours = hmjax.log_likelihood(params, [x])
    np.testing.assert_allclose(ours, log_z, rtol=1e-9)
    post = hmjax.posteriors(params, [x])[0]
    np.testing.assert_allclose(post, marginals, atol=1e-9)
    motion = hmjax.synthesize(params, [x])[0]
    assert np.isfinite(motion).all()
    np.testing.assert_allclose(motion, marginals @ p.head_means, atol=1e-8)


def test_moderate_outlier_float32_is_finite(model, rng):
    """1e15 is far from the data but its density fits float32: a finite result."""
    params = model[0]
    x = rng.normal(size=(100, 6))
    x[50, 0] = 1e15
    post = hmjax.posteriors(params, [x])[0]
    assert np.isfinite(post).all()
    np.testing.assert_allclose(post.sum(1), 1.0, rtol=1e-5)
    assert np.isfinite(hmjax.synthesize(params, [x])[0]).all()


# ---- training: more states than frames, iterations, degenerate covariances -------------


def test_fit_with_more_states_than_frames_is_refused(model, rng):
    params = model[0]  # 4 states
    speech, head = [rng.normal(size=(3, 6))], [rng.normal(size=(3, 3))]
    with pytest.raises(ValueError, match=r"num_states=4 exceeds the number of frames \(3\)"):
        hmjax.fit(params, speech, head, 2)
    batch, _ = hmjax.pack(speech, head)
    with pytest.raises(ValueError, match=r"num_states=4 exceeds the number of frames \(3\)"):
        fit_batch(params, batch, 2)
    with pytest.raises(ValueError, match=r"num_states=8 exceeds the number of frames \(3\)"):
        hmjax.init_lbg(jax.random.key(0), speech, head, 8)


@pytest.mark.parametrize("num_iters", [0, -1, 1.5, "4", None, True])
def test_bad_iteration_counts(model, num_iters):
    params, speech, head = model
    with pytest.raises(ValueError, match="num_iters must be an integer >= 1"):
        hmjax.fit(params, speech, head, num_iters)
    with pytest.raises(ValueError, match="num_iters must be an integer >= 1"):
        adapt(params, speech, head, num_iters)


@pytest.mark.parametrize("num_states", [0, -3, 2.5, "18"])
def test_bad_state_counts(model, num_states):
    _, speech, head = model
    with pytest.raises(ValueError, match="num_states"):
        hmjax.init_lbg(jax.random.key(0), speech, head, num_states)


def test_constant_dimension_trains_on_the_floor(rng):
    """A dimension that never changes (a dead sensor) has zero variance: the covariance
    floor keeps every state's variance positive, EM stays finite and monotone, and a
    frame off that constant still gets finite posteriors."""
    speech = [rng.normal(size=(150, 6)) for _ in range(3)]
    head = [rng.normal(size=(150, 3)) for _ in range(3)]
    for x in speech:
        x[:, 2] = 1.0
    params = hmjax.init_lbg(jax.random.key(0), speech, head, 3)
    params, info = hmjax.fit(params, speech, head, 3)
    assert np.isfinite(info.log_likelihoods).all()
    assert (np.diff(info.log_likelihoods) >= -1e-3 * np.abs(info.log_likelihoods[1:])).all()
    assert (np.asarray(params.speech_covs)[:, 2, 2] > 0).all()
    off = speech[0].copy()
    off[:, 2] = 1.5
    post = hmjax.posteriors(params, [off])[0]
    assert np.isfinite(post).all()
    np.testing.assert_allclose(post.sum(1), 1.0, rtol=1e-5)


def test_numerical_error_is_a_value_error():
    assert issubclass(NumericalError, ValueError) and issubclass(NumericalError, FloatingPointError)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("transition_matrix", np.full((4, 4), 0.5), "transition_matrix"),
        ("initial_probs", np.array([1.0, 0.5, -0.5, 0.0]), "initial_probs"),
        ("speech_covs", -np.broadcast_to(np.eye(6), (4, 6, 6)), "speech_covs"),
        ("head_means", np.full((4, 3), np.nan), "head_means"),
        ("head_covs", np.zeros((4, 3, 3)), "head_covs"),
    ],
)
def test_invalid_parameters_are_refused_before_use(model, field, value, message):
    params, speech, head = model
    bad = params._replace(**{field: value})
    with pytest.raises(ValueError, match=message):
        hmjax.fit(bad, speech, head, 1)
