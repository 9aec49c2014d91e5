"""Evaluation in numpy: CCA, KLD, motion statistics, baselines.

Its modules are imported on first use (``hmjax.eval.MODULE`` after ``import hmjax``).
"""

from hmjax._util.lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(__name__, {}, globals(), submodules=True)
