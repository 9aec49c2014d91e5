r"""jDBN-3 parameters as a NamedTuple pytree, with constructors and validity checks.

jDBN-3 (Mariooryad & Busso 2012; Sadoughi & Busso 2016) is a hidden Markov chain over
``num_states`` joint states. In state $k$ the speech vector is drawn from
$\mathcal{N}(\mu^s_k, \Sigma^s_k)$ and the head pose from $\mathcal{N}(\mu^h_k, \Sigma^h_k)$,
independently given the state.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from hmjax._util.types import HeadCovs, HeadMeans, Probs, SpeechCovs, SpeechMeans, TransitionMatrix


class JDBNParams(NamedTuple):
    r"""Parameters of a jDBN-3 model (a pytree; update with ``_replace``).

    Attributes:
        initial_probs: $p(z_1 = k)$, shape ``(num_states,)``.
        transition_matrix: $A_{ij} = p(z_{t+1} = j \mid z_t = i)$, ``(num_states, num_states)``.
        speech_means: ``(num_states, speech_dim)``.
        speech_covs: full covariances, ``(num_states, speech_dim, speech_dim)``.
        head_means: ``(num_states, head_dim)``.
        head_covs: full covariances, ``(num_states, head_dim, head_dim)``.
    """

    initial_probs: Probs
    transition_matrix: TransitionMatrix
    speech_means: SpeechMeans
    speech_covs: SpeechCovs
    head_means: HeadMeans
    head_covs: HeadCovs

    @property
    def num_states(self) -> int:
        return self.initial_probs.shape[-1]

    @property
    def speech_dim(self) -> int:
        return self.speech_means.shape[-1]

    @property
    def head_dim(self) -> int:
        return self.head_means.shape[-1]


def default_dtype():
    """float64 when ``JAX_ENABLE_X64`` is on, else float32."""
    return jnp.zeros(()).dtype


def make_params(
    initial_probs, transition_matrix, speech_means, speech_covs, head_means, head_covs, dtype=None
) -> JDBNParams:
    """Build :class:`JDBNParams` from array-likes, cast to ``dtype`` (default float dtype)."""
    dtype = dtype or default_dtype()
    fields = (initial_probs, transition_matrix, speech_means, speech_covs, head_means, head_covs)
    return JDBNParams(*(jnp.asarray(np.asarray(f), dtype=dtype) for f in fields))


def param_shapes(num_states: int, speech_dim: int, head_dim: int) -> dict[str, tuple]:
    """The shape of every :class:`JDBNParams` field."""
    k, ds, dh = num_states, speech_dim, head_dim
    return {
        "initial_probs": (k,),
        "transition_matrix": (k, k),
        "speech_means": (k, ds),
        "speech_covs": (k, ds, ds),
        "head_means": (k, dh),
        "head_covs": (k, dh, dh),
    }


def check_params(params: JDBNParams, *, where: str = "parameters", atol: float = 1e-4) -> None:
    """Raise ``ValueError`` naming the field if ``params`` is not a valid jDBN-3 model.

    Checks shapes against each other, finiteness, that probabilities are non-negative and sum
    to one (within ``atol``), and that every covariance is symmetric positive definite.
    """
    p = JDBNParams(*(np.asarray(f, dtype=np.float64) for f in params))
    k = p.initial_probs.shape[0] if p.initial_probs.ndim == 1 else -1
    ds, dh = p.speech_means.shape[-1], p.head_means.shape[-1]
    for name, shape in param_shapes(k, ds, dh).items():
        value = getattr(p, name)
        if value.shape != shape or k < 1:
            raise ValueError(f"{where}: {name} has shape {value.shape}, expected {shape}")
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{where}: {name} has non-finite values")
    for name in ("initial_probs", "transition_matrix"):
        value = getattr(p, name)
        if np.any(value < -atol) or not np.allclose(value.sum(-1), 1.0, atol=atol):
            raise ValueError(f"{where}: {name} rows must be probabilities summing to one")
    for name in ("speech_covs", "head_covs"):
        covs = getattr(p, name)
        if not np.allclose(covs, np.swapaxes(covs, -1, -2), rtol=1e-4, atol=1e-8):
            raise ValueError(f"{where}: {name} are not symmetric")
        eig = np.linalg.eigvalsh(covs)
        bad = np.flatnonzero(eig.min(-1) <= 0)
        if bad.size:
            raise ValueError(
                f"{where}: {name} of state(s) {bad.tolist()} are not positive definite "
                "(degenerate covariance; raise covariance_reg)"
            )
