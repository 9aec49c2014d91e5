"""jaxtyping aliases with named dimensions used across hmjax signatures."""

from jaxtyping import Array, Bool, Float, Int

Scalar = Float[Array, ""]
Probs = Float[Array, " num_states"]
TransitionMatrix = Float[Array, "num_states num_states"]
SpeechMeans = Float[Array, "num_states speech_dim"]
SpeechCovs = Float[Array, "num_states speech_dim speech_dim"]
HeadMeans = Float[Array, "num_states head_dim"]
HeadCovs = Float[Array, "num_states head_dim head_dim"]
LogLikelihoods = Float[Array, "num_timesteps num_states"]
StateProbs = Float[Array, "num_timesteps num_states"]
Mask = Bool[Array, " num_timesteps"]
States = Int[Array, " num_timesteps"]

__all__ = [
    "Array",
    "Bool",
    "Float",
    "Int",
    "Scalar",
    "Probs",
    "TransitionMatrix",
    "SpeechMeans",
    "SpeechCovs",
    "HeadMeans",
    "HeadCovs",
    "LogLikelihoods",
    "StateProbs",
    "Mask",
    "States",
]
