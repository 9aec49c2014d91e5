"""The five conditions of Table 1 (Sec. 5); the names of the protocol's training and scoring.

- **M1**: jDBN trained on natural speech + head, tested with natural speech.
- **C1**: the same model tested with synthetic speech (the mismatch baseline).
- **C2**: a jDBN trained on the aligned synthetic speech of the parallel corpus (both
  voices) + the original head, tested with synthetic speech.
- **C3-1 / C3-2**: M1's model MAP-adapted on the parallel corpus (Sec. 4.3), means only /
  means and covariances, tested with synthetic speech.

Each condition's K and iteration counts: :class:`~hmjax.protocol.config.ConditionsConfig`
(the ``conditions`` config group). Training lives in :mod:`hmjax.protocol.train`, scoring
and Table 1's rows in :mod:`hmjax.protocol.score`, the grid in :mod:`hmjax.protocol.grid`;
this module re-exports them under the names used before (``train_natural`` and
``adapt_history`` are the old names of :func:`~hmjax.protocol.train.train_jdbn` and
:func:`~hmjax.protocol.train.adapt_jdbn`).
"""

from hmjax.protocol.config import CONDITIONS, Choice, ConditionsConfig, Settings
from hmjax.protocol.grid import grid_rows
from hmjax.protocol.score import (
    ScoredPart,
    Scorer,
    Trajectory,
    evaluate,
    reference,
    scored_parts,
    synthesize,
    synthesize_many,
    table1_rows,
)
from hmjax.protocol.train import (
    TrainedModel,
    adapt_c3,
    adapt_jdbn,
    train_c2,
    train_conditions,
    train_jdbn,
    train_m1,
)

train_natural = train_jdbn  # the old name: it trains on any sequences (also C2's)
adapt_history = adapt_jdbn  # the old name

__all__ = [
    "CONDITIONS",
    "Choice",
    "ConditionsConfig",
    "ScoredPart",
    "Scorer",
    "Settings",
    "TrainedModel",
    "Trajectory",
    "adapt_c3",
    "adapt_history",
    "adapt_jdbn",
    "evaluate",
    "grid_rows",
    "reference",
    "scored_parts",
    "synthesize",
    "synthesize_many",
    "table1_rows",
    "train_c2",
    "train_conditions",
    "train_jdbn",
    "train_m1",
    "train_natural",
]
