"""File names made from ids: the one sanitiser every writer of per-id files uses."""

from __future__ import annotations

import re

__all__ = ["safe_name"]

_UNSAFE = re.compile(r"[^A-Za-z0-9_.+-]")


def safe_name(text: str) -> str:
    """``text`` with every character other than a letter, digit or ``_.+-`` replaced by ``_``.

    Utterance ids, voice folders (``espeak-en-us+f3``) and clip labels become file names
    this way; two different ids may give the same name, which callers that need unique
    names check.
    """
    return _UNSAFE.sub("_", str(text))
