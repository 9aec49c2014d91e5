"""Bad input: the error type that names the file and the problem, and the report line.

Shared by the file formats (:mod:`hmjax.data.formats`), the feature readers and the corpus
builders, so it sits below all of them.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import NamedTuple

__all__ = ["BadInputError", "Exclusion", "exclusion_from_error", "reason_category"]


class BadInputError(ValueError):
    """A source file that cannot give features; ``str(err)`` is ``"<path>: <reason>"``.

    Corpus builds catch it, record ``(file or utterance, reason)`` and go on.
    """

    def __init__(self, path: str | Path | None, reason: str):
        self.path = None if path is None else Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}" if self.path is not None else reason)

    def __reduce__(self):
        # Picklable across worker processes (multiprocessing only, never on disk).
        return (type(self), (self.path, self.reason))


class Exclusion(NamedTuple):
    """One report line: an utterance id (or a file, when no id is known) and why."""

    item: str
    reason: str

    def __str__(self) -> str:
        return f"{self.item}: {self.reason}"


def exclusion_from_error(item: str, err: BaseException) -> Exclusion:
    """An :class:`Exclusion` whose reason names the problem, then the file in brackets."""
    if isinstance(err, BadInputError):
        where = f" [{err.path}]" if err.path is not None else ""
        return Exclusion(item, f"{err.reason}{where}")
    return Exclusion(item, f"unexpected error: {type(err).__name__}: {err}")


def reason_category(reason: str) -> str:
    """The kind of problem: the reason up to its first ':', ' (' or ' ['."""
    return re.split(r":| \(| \[", reason, maxsplit=1)[0].strip()
