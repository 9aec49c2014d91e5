"""hmjax: natural head motion for conversational agents that speak with synthetic speech.

The public API (documented in the README); everything here is a re-export. Names are
imported on first use, so ``import hmjax.features`` in a worker process does not pay for
starting JAX.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING

__version__ = "0.1.0"

_EXPORTS = {
    "Batch": "hmjax.batching",
    "Layout": "hmjax.batching",
    "pack": "hmjax.batching",
    "unpack": "hmjax.batching",
    "log_likelihood": "hmjax.decode",
    "most_likely_states": "hmjax.decode",
    "posteriors": "hmjax.decode",
    "set_host_device_count": "hmjax.devices",
    "FitInfo": "hmjax.em",
    "SuffStats": "hmjax.em",
    "e_step": "hmjax.em",
    "em_step": "hmjax.em",
    "fit": "hmjax.em",
    "fit_batch": "hmjax.em",
    "m_step": "hmjax.em",
    "load": "hmjax.io",
    "save": "hmjax.io",
    "JDBNParams": "hmjax.params",
    "check_params": "hmjax.params",
    "make_params": "hmjax.params",
    "speak": "hmjax.agent",
    "HeadMotionStream": "hmjax.stream",
    "synthesize": "hmjax.synthesis",
    "CovarianceFloor": "hmjax.unconstrained",
    "GradientFitInfo": "hmjax.unconstrained",
    "UnconstrainedParams": "hmjax.unconstrained",
    "conditional_loglik": "hmjax.unconstrained",
    "fit_gradient": "hmjax.unconstrained",
    "from_unconstrained": "hmjax.unconstrained",
    "gradient_step": "hmjax.unconstrained",
    "marginal_loglik": "hmjax.unconstrained",
    "to_unconstrained": "hmjax.unconstrained",
    "init_lbg": "hmjax.vq",
    "lbg": "hmjax.vq",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    if importlib.util.find_spec(f"hmjax.{name}") is not None:  # submodules, e.g. hmjax.em
        return importlib.import_module(f"hmjax.{name}")
    raise AttributeError(f"module 'hmjax' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)


if TYPE_CHECKING:  # for type checkers and IDEs
    from hmjax.batching import Batch, Layout, pack, unpack
    from hmjax.decode import log_likelihood, most_likely_states, posteriors
    from hmjax.devices import set_host_device_count
    from hmjax.em import FitInfo, SuffStats, e_step, em_step, fit, fit_batch, m_step
    from hmjax.io import load, save
    from hmjax.params import JDBNParams, check_params, make_params
    from hmjax.synthesis import synthesize
    from hmjax.unconstrained import (
        CovarianceFloor,
        GradientFitInfo,
        UnconstrainedParams,
        conditional_loglik,
        fit_gradient,
        from_unconstrained,
        gradient_step,
        marginal_loglik,
        to_unconstrained,
    )
    from hmjax.vq import init_lbg, lbg
