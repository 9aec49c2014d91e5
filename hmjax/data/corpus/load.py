"""Load a corpus whatever its layout, detected from the root: IEMOCAP, BEAT, BEAT2, GENEA,
ZEGGS or a plain folder."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from hmjax.data.corpus.beat import find_beat_root, load_beat
from hmjax.data.corpus.beat2 import find_beat2_root, load_beat2
from hmjax.data.corpus.folder import load_folder
from hmjax.data.corpus.genea import find_genea_root, load_genea
from hmjax.data.corpus.iemocap import load_iemocap
from hmjax.data.corpus.records import Corpus
from hmjax.data.corpus.zeggs import find_zeggs_root, load_zeggs

__all__ = ["LAYOUTS", "detect_layout", "load_corpus"]

#: Layouts :func:`load_corpus` reads.
LAYOUTS = ("beat", "beat2", "folder", "genea", "iemocap", "zeggs")

_READERS = {
    "beat": load_beat,
    "beat2": load_beat2,
    "folder": load_folder,
    "genea": load_genea,
    "zeggs": load_zeggs,
}
#: Layouts whose readers make each speaker a session (so folds hold whole speakers out).
_SESSION_IS_SPEAKER = frozenset({"beat", "beat2", "genea"})


def detect_layout(root: str | Path) -> str:
    """The layout of the corpus at ``root``, by the first rule that matches:

    1. ``"iemocap"``: ``root`` holds ``SessionN`` entries;
    2. ``"beat2"``: a ``smplxflame_30`` folder (in ``root``, ``root/beat_english_v2.0.0``
       or ``root/BEAT2/beat_english_v2.0.0``; :func:`~hmjax.data.corpus.beat2.find_beat2_root`);
    3. ``"genea"``: a ``trn``/``val``/``tst`` folder with ``main-agent/`` (2023) or
       ``wav/`` + ``tsv/`` (2022) (:func:`~hmjax.data.corpus.genea.find_genea_root`);
    4. ``"beat"``: a numeric speaker folder with ``<id>_<name>_<type>_<a>_<b>.bvh``
       (:func:`~hmjax.data.corpus.beat.find_beat_root`);
    5. ``"zeggs"``: ``<NNN>_<Style>_<k>_x_<r>_<d>.bvh`` in ``root``, ``root/clean`` or
       ``root/data/clean`` (:func:`~hmjax.data.corpus.zeggs.find_zeggs_root`);
    6. else ``"folder"``.
    """
    root = Path(root)
    if any(root.glob("Session[0-9]*")):
        return "iemocap"
    if find_beat2_root(root) is not None:
        return "beat2"
    if find_genea_root(root) is not None:
        return "genea"
    if find_beat_root(root) is not None:
        return "beat"
    if find_zeggs_root(root) is not None:
        return "zeggs"
    return "folder"


def load_corpus(
    root: str | Path,
    layout: str = "auto",
    *,
    sessions: Iterable[int | str] | None = None,
    exclude: Iterable[str] | str | Path | None = None,
    **options,
) -> Corpus:
    """Load the corpus at ``root`` with the reader of its layout.

    Args:
        root: the corpus directory.
        layout: ``"auto"`` (:func:`detect_layout`) or one of :data:`LAYOUTS`.
        sessions: sessions to keep: IEMOCAP session numbers or names; for BEAT, BEAT2 and
            GENEA their speakers (a session is a speaker there, and only those are read);
            for the others, session names kept after reading. ``None``: all.
        exclude: IEMOCAP utterance ids or an exclusion file (the IEMOCAP layout only).
        **options: options every reader takes (``max_gap_s``, ``max_length_mismatch_s``,
            ``num_workers``, ``progress``, ``keep_head``) or the chosen reader's own
            (:func:`~hmjax.data.corpus.load_beat`, :func:`~hmjax.data.corpus.load_beat2`,
            :func:`~hmjax.data.corpus.load_folder`, :func:`~hmjax.data.corpus.load_genea`,
            :func:`~hmjax.data.corpus.load_iemocap`, :func:`~hmjax.data.corpus.load_zeggs`).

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
    if layout not in _READERS:
        raise ValueError(f"unknown corpus layout {layout!r}; expected 'auto' or one of {LAYOUTS}")
    if sessions is None:
        return _READERS[layout](root, **options)
    if layout in _SESSION_IS_SPEAKER:
        return _READERS[layout](root, speakers=list(sessions), **options)
    wanted = {str(s) for s in sessions}
    return _READERS[layout](root, **options).select(lambda u: u.session in wanted)
