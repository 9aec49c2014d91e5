"""Markdown tables, written one way by every report: ``| a | b |`` rows under a rule of
left-aligned then right-aligned columns."""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["table_row", "table_rule"]


def table_row(cells: Iterable) -> str:
    """One row: ``| a | b |``."""
    return "| " + " | ".join(str(c) for c in cells) + " |"


def table_rule(left: int, right: int = 0) -> str:
    """The rule under the header: ``left`` left-aligned columns, then ``right`` right-aligned."""
    return "|" + "|".join(["---"] * left + ["---:"] * right) + "|"
