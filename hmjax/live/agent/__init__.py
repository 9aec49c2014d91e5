"""``hmjax speak``: speak text with a TTS voice and write its head motion and a head video.

::

    result = hmjax.speak("Any text you like.", "out/", voice="female")   # SpeakResult
    from hmjax.live.agent import speak, SpeakError, load_speak_model, speak_metadata

Modules: :mod:`~hmjax.live.agent.api` (:func:`speak`, its steps), :mod:`~hmjax.live.agent.options`
(the checks made before any work), :mod:`~hmjax.live.agent.model` (what a model file for
``hmjax speak`` holds), :mod:`~hmjax.live.agent.motion` (features, synthesis, the ``.npz``),
:mod:`~hmjax.live.agent.cache` (where default models are cached),
:mod:`~hmjax.live.agent.train` (the
recipe that trains them on the SIMULATED corpus) and :mod:`~hmjax.live.agent.defaults` (cached
or trained on first use). The command line is :mod:`hmjax.cli.speak`.

``hmjax.speak`` (the public API) is :func:`speak` from here.
"""

from hmjax.live.agent.api import SpeakResult, speak
from hmjax.live.agent.cache import CONDITIONS, DEFAULT_MINUTES, cache_dir, model_path
from hmjax.live.agent.defaults import default_model
from hmjax.live.agent.model import MODEL_KIND, SpeakModel, load_speak_model, speak_metadata
from hmjax.live.agent.options import SpeakError
from hmjax.live.agent.train import train_voice_models

__all__ = [
    "CONDITIONS",
    "DEFAULT_MINUTES",
    "MODEL_KIND",
    "SpeakError",
    "SpeakModel",
    "SpeakResult",
    "cache_dir",
    "default_model",
    "load_speak_model",
    "model_path",
    "speak",
    "speak_metadata",
    "train_voice_models",
]
