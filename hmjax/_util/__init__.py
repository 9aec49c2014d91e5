"""Plumbing below every layer: errors, atomic files, devices, array types,
worker processes.

Its modules are imported on first use (``hmjax._util.MODULE`` after ``import hmjax``).
"""

from hmjax._util.lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {}, globals(), submodules=True)
