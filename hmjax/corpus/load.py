"""Load a corpus whatever its layout: IEMOCAP release or folder, detected from the root."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from hmjax.corpus.folder import load_folder
from hmjax.corpus.iemocap import load_iemocap
from hmjax.corpus.records import Corpus

__all__ = ["LAYOUTS", "detect_layout", "load_corpus"]

#: Layouts :func:`load_corpus` reads.
LAYOUTS = ("folder", "iemocap")


def detect_layout(root: str | Path) -> str:
    """``"iemocap"`` when ``root`` holds ``SessionN`` entries, else ``"folder"``."""
    return "iemocap" if any(Path(root).glob("Session[0-9]*")) else "folder"


def load_corpus(
    root: str | Path,
    layout: str = "auto",
    *,
    sessions: Iterable[int | str] | None = None,
    exclude: Iterable[str] | str | Path | None = None,
    **options,
) -> Corpus:
    """Load the corpus at ``root`` with :func:`~hmjax.corpus.load_iemocap` or
    :func:`~hmjax.corpus.load_folder`.

    Args:
        root: the corpus directory.
        layout: ``"auto"`` (:func:`detect_layout`), ``"folder"`` or ``"iemocap"``.
        sessions: IEMOCAP sessions (the IEMOCAP layout only; ignored for a folder).
        exclude: IEMOCAP utterance ids or an exclusion file (the IEMOCAP layout only).
        **options: options both readers take (``max_gap_s``, ``max_length_mismatch_s``,
            ``num_workers``, ``progress``, ``keep_head``) or the chosen reader's own.

    Returns:
        The corpus; ``corpus.layout`` says which layout was read.

    Raises:
        ValueError: an unknown layout, or a bad option value of the reader.
        FileNotFoundError: what the reader raises for a missing directory or list.
    """
    if layout == "auto":
        layout = detect_layout(root)
    if layout == "iemocap":
        return load_iemocap(root, sessions, exclude=exclude, **options)
    if layout == "folder":
        return load_folder(root, **options)
    raise ValueError(f"unknown corpus layout {layout!r}; expected 'auto' or one of {LAYOUTS}")
