"""hmjax: natural head motion for conversational agents that speak with synthetic speech.

The public API (documented in the README); everything here is a re-export.
"""

from hmjax.batching import Batch, Layout, pack, unpack
from hmjax.decode import log_likelihood, most_likely_states, posteriors
from hmjax.devices import set_host_device_count
from hmjax.em import FitInfo, SuffStats, e_step, em_step, fit, fit_batch, m_step
from hmjax.io import load, save
from hmjax.params import JDBNParams, check_params, make_params
from hmjax.synthesis import synthesize
from hmjax.vq import init_lbg, lbg

__version__ = "0.1.0"

__all__ = [
    "Batch",
    "FitInfo",
    "JDBNParams",
    "Layout",
    "SuffStats",
    "check_params",
    "e_step",
    "em_step",
    "fit",
    "fit_batch",
    "init_lbg",
    "lbg",
    "load",
    "log_likelihood",
    "m_step",
    "make_params",
    "most_likely_states",
    "pack",
    "posteriors",
    "save",
    "set_host_device_count",
    "synthesize",
    "unpack",
]
