"""hmjax: natural head motion for conversational agents that speak with synthetic speech.

The public API (documented in the README); everything here is a re-export. Names are
imported on first use, so ``import hmjax.data.features`` in a worker process does not pay for
starting JAX.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hmjax._util.lazy import lazy_exports
from hmjax._util.version import __version__

_EXPORTS = {
    "Batch": "hmjax.jdbn.batching",
    "Layout": "hmjax.jdbn.batching",
    "pack": "hmjax.jdbn.batching",
    "unpack": "hmjax.jdbn.batching",
    "log_likelihood": "hmjax.jdbn.decode",
    "most_likely_states": "hmjax.jdbn.decode",
    "posteriors": "hmjax.jdbn.decode",
    "lanes_mesh": "hmjax._util.devices",
    "set_host_device_count": "hmjax._util.devices",
    "FitInfo": "hmjax.jdbn.em",
    "SuffStats": "hmjax.jdbn.em",
    "e_step": "hmjax.jdbn.em",
    "em_step": "hmjax.jdbn.em",
    "fit": "hmjax.jdbn.em",
    "fit_batch": "hmjax.jdbn.em",
    "m_step": "hmjax.jdbn.em",
    "load": "hmjax.data.formats.model",
    "save": "hmjax.data.formats.model",
    "JDBNParams": "hmjax.jdbn.params",
    "check_params": "hmjax.jdbn.params",
    "make_params": "hmjax.jdbn.params",
    "speak": "hmjax.live.agent.api",
    "HeadMotionStream": "hmjax.live.stream.api",
    "synthesize": "hmjax.jdbn.synthesis",
    "CovarianceFloor": "hmjax.jdbn.unconstrained",
    "GradientFitInfo": "hmjax.jdbn.unconstrained",
    "UnconstrainedParams": "hmjax.jdbn.unconstrained",
    "conditional_loglik": "hmjax.jdbn.unconstrained",
    "fit_gradient": "hmjax.jdbn.unconstrained",
    "from_unconstrained": "hmjax.jdbn.unconstrained",
    "gradient_step": "hmjax.jdbn.unconstrained",
    "marginal_loglik": "hmjax.jdbn.unconstrained",
    "to_unconstrained": "hmjax.jdbn.unconstrained",
    "init_lbg": "hmjax.jdbn.vq",
    "lbg": "hmjax.jdbn.vq",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports("hmjax", _EXPORTS, globals(), submodules=True)


if TYPE_CHECKING:  # for type checkers and IDEs
    from hmjax._util.devices import lanes_mesh, set_host_device_count
    from hmjax.data.formats.model import load, save
    from hmjax.jdbn.batching import Batch, Layout, pack, unpack
    from hmjax.jdbn.decode import log_likelihood, most_likely_states, posteriors
    from hmjax.jdbn.em import FitInfo, SuffStats, e_step, em_step, fit, fit_batch, m_step
    from hmjax.jdbn.params import JDBNParams, check_params, make_params
    from hmjax.jdbn.synthesis import synthesize
    from hmjax.jdbn.unconstrained import (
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
    from hmjax.jdbn.vq import init_lbg, lbg
    from hmjax.live.agent.api import speak
    from hmjax.live.stream.api import HeadMotionStream
