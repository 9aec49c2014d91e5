"""Speech/head coupling by turn-level canonical correlation, against a mismatched baseline.

Short, smooth turns inflate CCA (few effective samples), so every number is reported with
the same statistic on mismatched pairs: the head motion of one utterance against the
speech of another, both cropped to the shorter length.

The statistic is :func:`hmjax.eval.cca.ridge_cca`, a ridge-regularised CCA (a ridge of
``ridge`` times each block's mean variance), not :func:`hmjax.eval.cca.first_cca`: the demo
measures raw, unnormalised prosody, whose six columns differ in scale by up to three
orders of magnitude, so the ridge matters (on the natural speech of a 1-minute corpus,
turn-level 0.777 against 0.791 unregularised). The coupling numbers in the manifest and
the README are this statistic's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from hmjax.eval.cca import ridge_cca

__all__ = ["CouplingStats", "turn_coupling"]


class CouplingStats(NamedTuple):
    """Turn-level first canonical correlations, matched vs mismatched pairs.

    Attributes:
        matched: mean over turns of CCA(speech_i, head_i).
        mismatched: mean over turns of CCA(speech_j, head_i), j a random other turn.
        margin: ``matched - mismatched``.
        matched_sem, mismatched_sem: standard errors of the means.
        num_turns: turns used.
    """

    matched: float
    mismatched: float
    margin: float
    matched_sem: float
    mismatched_sem: float
    num_turns: int

    def line(self, label: str) -> str:
        return (
            f"{label}: CCA {self.matched:.3f} +- {self.matched_sem:.3f} vs mismatched "
            f"{self.mismatched:.3f} +- {self.mismatched_sem:.3f}; margin {self.margin:+.3f} "
            f"({self.num_turns} turns)"
        )


def turn_coupling(
    speech: Sequence[np.ndarray],
    head: Sequence[np.ndarray],
    seed: int = 0,
    ridge: float = 1e-6,
) -> CouplingStats:
    """Mean turn-level CCA of (speech_i, head_i) and of mismatched pairs (speech_j, head_i).

    The mismatched partner of turn i is another turn drawn at random (seeded) among those at
    least as long as turn i (the longest others when there is none); both are cropped to the
    shorter of the two.

    Raises:
        ValueError: fewer than 2 turns, or a turn whose speech and head lengths differ.
    """
    n = len(speech)
    if n < 2 or len(head) != n:
        raise ValueError(f"need >= 2 turns with speech and head each, got {n} and {len(head)}")
    for i, (s, h) in enumerate(zip(speech, head, strict=True)):
        if len(s) != len(h):
            raise ValueError(f"turn {i}: speech has {len(s)} frames, head {len(h)}")
    rng = np.random.default_rng(seed)
    lengths = np.array([len(h) for h in head])
    partner = np.empty(n, dtype=np.int64)
    for i in range(n):
        # Prefer a partner at least as long, so only the partner is cropped and the
        # mismatched CCA uses as many frames as the matched one (shorter turns inflate CCA).
        longer = np.flatnonzero((lengths >= lengths[i]) & (np.arange(n) != i))
        pool = longer if longer.size else np.flatnonzero(np.arange(n) != i)
        partner[i] = pool[rng.integers(pool.size)]
    matched = np.array([ridge_cca(s, h, ridge) for s, h in zip(speech, head, strict=True)])
    mismatched = np.empty(n)
    for i in range(n):
        s = speech[partner[i]]
        m = min(len(s), len(head[i]))
        mismatched[i] = ridge_cca(s[:m], head[i][:m], ridge)

    def sem(v: np.ndarray) -> float:
        return float(np.std(v, ddof=1) / np.sqrt(v.size))

    return CouplingStats(
        float(matched.mean()),
        float(mismatched.mean()),
        float(matched.mean() - mismatched.mean()),
        sem(matched),
        sem(mismatched),
        n,
    )
