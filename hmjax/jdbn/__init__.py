"""The jDBN model in JAX: parameters, emissions, batching, inference, EM, MAP
adaptation, LBG initialisation, decoding, synthesis, gradient fitting.

Its modules are imported on first use (``hmjax.jdbn.MODULE`` after ``import hmjax``).
"""

from hmjax._util.lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {}, globals(), submodules=True)
