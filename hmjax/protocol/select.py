"""Parameter selection: the (K, iterations) of each condition from the validation grid."""

from __future__ import annotations

import pandas as pd

__all__ = ["select_from_grid"]


def select_from_grid(rows: pd.DataFrame) -> dict[str, tuple[int, int]]:
    """(num_states, iterations) per condition from validation-grid rows.

    The criterion combines the three panels of Figure 2: each cell's mean rank over
    ``cca_sh_turn`` (higher better), ``cca_sh_global`` (higher better) and ``kld`` (lower
    better); ties go to fewer states, then fewer iterations. C1 uses M1's choice (the same
    model); C3-1/C3-2 choose only the adaptation iterations at the natural model's K.
    """
    rows = rows[rows.level == "fold"] if "level" in rows else rows
    out = {}
    for condition in ("M1", "C2", "C3-1", "C3-2"):
        sub = rows[rows.condition == condition]
        if sub.empty:
            continue
        if condition.startswith("C3") and "M1" in out:
            sub = sub[sub.num_states == out["M1"][0]]
        wide = sub.pivot_table(
            index=["num_states", "iteration"], columns="metric", values="value", aggfunc="mean"
        )
        needed = [m for m in ("cca_sh_turn", "cca_sh_global", "kld") if m in wide]
        if not needed:
            continue
        ranks = pd.concat([wide[m].rank(ascending=(m == "kld")) for m in needed], axis=1).mean(
            axis=1
        )
        best = ranks[ranks == ranks.min()].index.sort_values()[0]
        out[condition] = (int(best[0]), int(best[1]))
    if "M1" in out:
        out["C1"] = out["M1"]
    return out
