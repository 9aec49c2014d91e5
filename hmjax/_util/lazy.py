"""Lazy re-exports for a package's ``__init__``: each name is imported from its module on
first use, so importing the package stays cheap (``import hmjax.data.formats`` in a TTS
worker does not pay for pandas; ``import hmjax`` does not start JAX)."""

from __future__ import annotations

import importlib
import importlib.util

__all__ = ["lazy_exports"]


def lazy_exports(package: str, exports: dict[str, str], namespace: dict, *, submodules=False):
    """``(__getattr__, __dir__)`` for the ``__init__`` of ``package``.

    Args:
        package: the package's dotted name.
        exports: public name -> the module that defines it.
        namespace: the package's ``globals()``; a resolved name is cached there.
        submodules: other names that are subpackages of ``package`` import them
            (``hmjax.jdbn`` after a bare ``import hmjax``).
    """

    def __getattr__(name: str):
        if name in exports:
            value = namespace[name] = getattr(importlib.import_module(exports[name]), name)
            return value
        if submodules and importlib.util.find_spec(f"{package}.{name}") is not None:
            return importlib.import_module(f"{package}.{name}")
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(namespace) | set(exports))

    return __getattr__, __dir__
