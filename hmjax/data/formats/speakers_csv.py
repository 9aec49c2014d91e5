"""Speaker table of a folder corpus (``speakers.csv``): ``name,speaker[,session,gender,emotion]``.

One row per utterance ``name`` (the file stem); further columns (e.g. ``source_speaker`` of
a parallel corpus) are kept by the writer and ignored by the reader. Cells with a comma,
a quote or a line break are quoted (RFC 4180), others are written as they are.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from hmjax._util.errors import BadInputError
from hmjax._util.files import atomic_file

__all__ = ["SPEAKER_COLUMNS", "read_speakers", "write_speakers"]

#: The columns of a corpus speaker table, in order.
SPEAKER_COLUMNS = ("name", "speaker", "session", "gender", "emotion")


def read_speakers(path: str | Path) -> dict[str, dict[str, Any]]:
    """``name -> {speaker, session, gender, emotion}`` from a ``speakers.csv``.

    Raises:
        BadInputError: unreadable file, or no ``name`` / ``speaker`` column.
    """
    path = Path(path)
    try:
        table = pd.read_csv(path, dtype=str, keep_default_na=False)
    except Exception as err:
        raise BadInputError(path, f"unreadable speakers.csv ({err})") from err
    if "name" not in table.columns or "speaker" not in table.columns:
        raise BadInputError(path, f"needs columns name,speaker; found {list(table.columns)}")
    out = {}
    for row in table.to_dict("records"):
        out[row["name"]] = {
            "speaker": row["speaker"],
            "session": row.get("session", "") or "",
            "gender": row.get("gender") or None,
            "emotion": row.get("emotion") or None,
        }
    return out


def write_speakers(
    path: str | Path,
    rows: Iterable[Mapping[str, Any]],
    columns: Sequence[str] = SPEAKER_COLUMNS,
) -> Path:
    """Write one line per row (``columns`` of each; None is empty), atomically.

    Returns:
        the path written.
    """
    lines = [",".join(columns)]
    for row in rows:
        lines.append(",".join(_cell(row.get(c)) for c in columns))
    with atomic_file(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return Path(path)


def _cell(value: Any) -> str:
    text = "" if value is None else str(value)
    return '"' + text.replace('"', '""') + '"' if any(c in text for c in ',"\n') else text
