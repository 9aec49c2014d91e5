"""Validators shared by every entry point that takes numbers from users (the service's
fields, the stream's arguments, ``hmjax speak``'s options), so a value gets the same
message wherever it comes in."""

from __future__ import annotations

import numbers

__all__ = ["check_number"]


def check_number(value, name: str, low=None, high=None, *, integer=False, error=ValueError):
    """``value`` if it is a real (``integer``: whole) number, not a bool or a string, and
    within ``[low, high]`` when either is given (which also refuses NaN); else ``error``
    with a message that names ``name``."""
    kinds = numbers.Integral if integer else numbers.Real
    if isinstance(value, bool) or not isinstance(value, kinds):
        kind = "a whole number" if integer else "a number"
        raise error(f"{name} must be {kind}, got {value!r}")
    if (low is not None or high is not None) and not (
        (-float("inf") if low is None else low) <= value <= (float("inf") if high is None else high)
    ):
        raise error(f"{name} must be in [{low:g}, {high:g}], got {value:g}")
    return value
