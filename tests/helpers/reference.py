"""Oracles for the core tests: brute-force enumeration, hmmlearn, and a model sampler."""

from __future__ import annotations

import itertools

import numpy as np
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

import hmjax


def random_params(rng, num_states=3, speech_dim=2, head_dim=1, separation=3.0, sticky=0.0):
    """A valid random jDBN (numpy float64 arrays in a JDBNParams)."""

    def covs(dim):
        a = rng.normal(size=(num_states, dim, dim)) * 0.5
        return a @ np.swapaxes(a, -1, -2) + 0.3 * np.eye(dim)

    transition = rng.dirichlet(np.ones(num_states), num_states)
    transition = (1 - sticky) * transition + sticky * np.eye(num_states)
    return hmjax.JDBNParams(
        initial_probs=rng.dirichlet(np.ones(num_states)),
        transition_matrix=transition,
        speech_means=rng.normal(size=(num_states, speech_dim)) * separation,
        speech_covs=covs(speech_dim),
        head_means=rng.normal(size=(num_states, head_dim)) * separation,
        head_covs=covs(head_dim),
    )


def sample(rng, params, lengths):
    """Sample ``(states, speech, head)`` lists from a jDBN with numpy."""
    p = hmjax.JDBNParams(*(np.asarray(x, np.float64) for x in params))
    k = p.initial_probs.shape[0]
    states, speech, head = [], [], []
    for n in lengths:
        z = np.empty(n, np.int64)
        z[0] = rng.choice(k, p=p.initial_probs)
        for t in range(1, n):
            z[t] = rng.choice(k, p=p.transition_matrix[z[t - 1]])
        s = np.stack([rng.multivariate_normal(p.speech_means[i], p.speech_covs[i]) for i in z])
        h = np.stack([rng.multivariate_normal(p.head_means[i], p.head_covs[i]) for i in z])
        states.append(z)
        speech.append(s)
        head.append(h)
    return states, speech, head


def emission_table(params, speech, head=None):
    """``(T, K)`` log-densities with scipy, the oracle for emissions."""
    p = hmjax.JDBNParams(*(np.asarray(x, np.float64) for x in params))
    cols = []
    for k in range(p.initial_probs.shape[0]):
        col = multivariate_normal(p.speech_means[k], p.speech_covs[k]).logpdf(speech)
        if head is not None:
            col = col + multivariate_normal(p.head_means[k], p.head_covs[k]).logpdf(head)
        cols.append(np.atleast_1d(col))
    return np.stack(cols, axis=-1)


def brute_force(initial_probs, transition_matrix, log_likelihoods):
    """Enumerate all K^T paths: log p(x), smoothed marginals, MAP path, expected transitions."""
    log_pi = np.log(initial_probs)
    log_a = np.log(transition_matrix)
    t_len, k = log_likelihoods.shape
    paths = np.array(list(itertools.product(range(k), repeat=t_len)))
    joint = log_pi[paths[:, 0]] + log_likelihoods[np.arange(t_len), paths].sum(1)
    if t_len > 1:
        joint = joint + log_a[paths[:, :-1], paths[:, 1:]].sum(1)
    log_z = logsumexp(joint)
    weights = np.exp(joint - log_z)
    marginals = np.zeros((t_len, k))
    for t in range(t_len):
        np.add.at(marginals[t], paths[:, t], weights)
    trans = np.zeros((k, k))
    for t in range(t_len - 1):
        np.add.at(trans, (paths[:, t], paths[:, t + 1]), weights)
    return log_z, marginals, paths[np.argmax(joint)], trans, paths, weights


def hmmlearn_model(params, with_head=True):
    """hmmlearn GaussianHMM with the same parameters (joint = block-diagonal Gaussian)."""
    from hmmlearn.hmm import GaussianHMM

    p = hmjax.JDBNParams(*(np.asarray(x, np.float64) for x in params))
    k, ds, dh = p.initial_probs.shape[0], p.speech_means.shape[1], p.head_means.shape[1]
    if with_head:
        means = np.concatenate([p.speech_means, p.head_means], axis=1)
        covs = np.zeros((k, ds + dh, ds + dh))
        covs[:, :ds, :ds] = p.speech_covs
        covs[:, ds:, ds:] = p.head_covs
    else:
        means, covs = p.speech_means, p.speech_covs
    model = GaussianHMM(
        k,
        covariance_type="full",
        init_params="",
        params="stmc",
        implementation="scaling",
        min_covar=0.0,
        covars_prior=0.0,
        covars_weight=0.0,
        n_iter=1,
        tol=-np.inf,
    )
    model.n_features = means.shape[1]
    model.startprob_ = p.initial_probs
    model.transmat_ = p.transition_matrix
    model.means_ = means
    model.covars_ = covs
    return model


def elementary_rotation(axis: str, deg) -> np.ndarray:
    """(N, 3, 3) rotations about one axis (``X``, ``Y``, ``Z``), written out by hand."""
    a = np.deg2rad(np.asarray(deg, dtype=np.float64))
    c, s, one, zero = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    rows = {
        "X": [[one, zero, zero], [zero, c, -s], [zero, s, c]],
        "Y": [[c, zero, s], [zero, one, zero], [-s, zero, c]],
        "Z": [[c, -s, zero], [s, c, zero], [zero, zero, one]],
    }[axis]
    return np.moveaxis(np.array(rows), [0, 1], [1, 2])


def pitch_yaw_roll(r: np.ndarray) -> np.ndarray:
    """(N, 3) degrees: the documented decomposition of R = Rz(roll) Ry(yaw) Rx(pitch)."""
    pitch = np.arctan2(r[:, 2, 1], r[:, 2, 2])
    yaw = np.arctan2(-r[:, 2, 0], np.hypot(r[:, 0, 0], r[:, 1, 0]))
    roll = np.arctan2(r[:, 1, 0], r[:, 0, 0])
    return np.rad2deg(np.stack([pitch, yaw, roll], axis=1))
