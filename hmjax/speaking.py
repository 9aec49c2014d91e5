"""Re-exports of :mod:`hmjax.agent`, where ``hmjax speak`` moved (its command line, formerly
``add_arguments``/``run`` here, is :mod:`hmjax.cli.speak`)."""

from hmjax.agent import SpeakError, SpeakResult, load_speak_model, speak
from hmjax.agent.options import FPS, MAX_MINUTES, MAX_SIZE

__all__ = [
    "FPS",
    "MAX_MINUTES",
    "MAX_SIZE",
    "SpeakError",
    "SpeakResult",
    "load_speak_model",
    "speak",
]
