"""The state a rerun of ``hmjax corpus from-video`` reads: each video's input key and outputs
(``video-tracks/STEM.state.json``), so that an unchanged video is skipped; ``speakers.csv``
and ``video_report.json`` of the folder."""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from hmjax._util.errors import BadInputError
from hmjax._util.files import atomic_file
from hmjax.data.formats.speakers_csv import read_speakers, write_speakers
from hmjax.data.video.records import (
    _UTTERANCE_SUFFIXES,
    _VERSION,
    REPORT,
    TRACKS,
    FileReport,
    UtteranceRecord,
    _Job,
    _Options,
)

__all__ = []


def _options_dict(options: _Options) -> dict[str, Any]:
    d = options._asdict()
    d["limits"] = options.limits._asdict()
    return d


def _stat(path: str | None) -> list[Any] | None:
    if path is None:
        return None
    st = os.stat(path)
    return [str(Path(path).resolve()), st.st_size, st.st_mtime_ns]


def _input_key(job: _Job) -> str:
    try:
        stats = [_stat(job.video), _stat(job.transcript)]
    except OSError:
        stats = [job.video, job.transcript, time.time()]  # unreadable: never matches
    blob = json.dumps([_VERSION, stats, _options_dict(job.options)], sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _read_state(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _write_state(path: Path, key: str, report: FileReport) -> None:
    with atomic_file(path, "w") as f:
        json.dump({"key": key, "report": asdict(report)}, f, indent=1)


def _complete(out: Path, state: dict[str, Any]) -> bool:
    names = [u["name"] for u in state.get("report", {}).get("utterances", [])]
    return all((out / f"{n}{s}").is_file() for n in names for s in _UTTERANCE_SUFFIXES)


def _remove_outputs(out: Path, state: dict[str, Any]) -> None:
    for u in state.get("report", {}).get("utterances", []):
        for suffix in _UTTERANCE_SUFFIXES:
            (out / f"{u['name']}{suffix}").unlink(missing_ok=True)


def _report_from_state(state: dict[str, Any], status: str) -> FileReport:
    r = dict(state["report"])
    r["utterances"] = tuple(UtteranceRecord(**u) for u in r.get("utterances", []))
    r["problems"] = tuple(r.get("problems", []))
    r["status"] = status
    r["seconds"] = 0.0
    return FileReport(**r)


def _write_speakers_and_report(out: Path, options: _Options) -> None:
    """``speakers.csv`` and ``video_report.json`` of every video built into ``out``."""
    files = []
    for path in sorted((out / TRACKS).glob("*.state.json")):
        state = _read_state(path)
        if state is not None and _complete(out, state):
            files.append(_report_from_state(state, state["report"]["status"]))
    rows = []
    ours = {u.name for f in files for u in f.utterances}
    if (out / "speakers.csv").is_file():  # keep rows of utterances not made from video
        try:
            for name, row in read_speakers(out / "speakers.csv").items():
                if name not in ours and (out / f"{name}.wav").is_file():
                    rows.append({"name": name, **row})
        except BadInputError:
            pass
    for f in files:
        # Session: the source video, so folds never split one video's utterances.
        for u in f.utterances:
            rows.append({"name": u.name, "speaker": f.speaker or f.stem, "session": f.stem})
    if rows or (out / "speakers.csv").exists():
        write_speakers(out / "speakers.csv", rows)
    report = {
        "options": _options_dict(options),
        "files": [{**asdict(f), "utterances": [u.name for u in f.utterances]} for f in files],
        "utterances": [asdict(u) for f in files for u in f.utterances],
    }
    with atomic_file(out / REPORT, "w") as f:
        json.dump(report, f, indent=1)
