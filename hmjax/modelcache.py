"""Re-exports of the default models of ``hmjax speak``, moved to :mod:`hmjax.agent`
(:mod:`~hmjax.agent.cache`, :mod:`~hmjax.agent.defaults`, :mod:`~hmjax.agent.train`,
:mod:`~hmjax.agent.model`)."""

from hmjax.agent.cache import (
    CONDITIONS,
    DEFAULT_MINUTES,
    RECIPE_VERSION,
    cache_dir,
    corpus_path,
    model_path,
)
from hmjax.agent.defaults import default_model
from hmjax.agent.model import MODEL_KIND, speak_metadata
from hmjax.agent.train import train_voice_models

__all__ = [
    "CONDITIONS",
    "DEFAULT_MINUTES",
    "MODEL_KIND",
    "RECIPE_VERSION",
    "cache_dir",
    "corpus_path",
    "default_model",
    "model_path",
    "speak_metadata",
    "train_voice_models",
]
