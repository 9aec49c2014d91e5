"""``hmjax serve``: head motion as a service for agents, and a page with a live 3-D head.

:class:`ServeConfig` (binding, token, limits), :class:`ModelRegistry` (models loaded and
warmed once), :func:`make_app` (the Starlette app), :class:`Server` / :func:`serve`
(uvicorn). The WebSocket protocol and its close codes: :mod:`hmjax.serve.session`.
"""

from hmjax.serve.app import make_app
from hmjax.serve.config import Limits, ServeConfig, ServeError
from hmjax.serve.models import ModelRegistry, speak_arrays
from hmjax.serve.server import Server, serve

__all__ = [
    "Limits",
    "ModelRegistry",
    "ServeConfig",
    "ServeError",
    "Server",
    "make_app",
    "serve",
    "speak_arrays",
]
