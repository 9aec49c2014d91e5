"""The rating study's state: assignments, played reports and ratings, kept in append-only
JSONL files so that a reload or a restarted server gets the same ones (see
:mod:`hmjax.study.serve` for the API they answer and the file formats)."""

from __future__ import annotations

import fcntl
import json
import os
import random
import re
import secrets
import threading
from collections import Counter
from datetime import UTC, datetime
from pathlib import Path

from hmjax.study.layout import Study, StudyError

__all__ = ["ApiError", "RatingStore", "read_assignments"]


MAX_RATERS = 10_000


RATER = re.compile(r"^[A-Za-z0-9._-]{1,64}$")


class ApiError(Exception):
    """A refused request: an HTTP status and the message the page shows."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status
        self.message = message


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def _fields(body, required: tuple[str, ...]) -> dict:
    if not isinstance(body, dict):
        raise ApiError(400, "the request body must be a JSON object")
    missing = [k for k in required if k not in body]
    if missing:
        raise ApiError(400, f"missing field(s): {', '.join(missing)}")
    extra = sorted(set(body) - set(required))
    if extra:
        raise ApiError(400, f"unexpected field(s): {', '.join(extra)}")
    for k in required:
        if k != "ratings" and not isinstance(body[k], str):
            raise ApiError(400, f"{k} must be a string")
    return body


def _append(path: Path, data: bytes) -> None:
    """Append ``data`` with one ``write`` under ``flock`` (also against another process on
    the file), then ``fsync``."""
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)


def _replay(assignments: dict[str, dict], record: dict) -> None:
    """Apply one record of the assignment log (KeyError, TypeError, ValueError if bad)."""
    if record["event"] == "assign":
        rater = record["rater"]
        if not isinstance(rater, str) or rater in assignments:
            raise ValueError(f"rater {rater!r} assigned twice")
        segments = [
            {"segment": str(i["segment"]), "order": [str(v) for v in i["order"]]}
            for i in record["segments"]
        ]
        assignments[rater] = {"created": record["created"], "segments": segments, "played": {}}
    elif record["event"] == "played":
        played = assignments[record["rater"]]["played"].setdefault(record["segment"], {})
        played.setdefault(record["video"], record["at"])
    else:
        raise ValueError(f"unknown event {record['event']!r}")


def _legacy_records(raters: dict):
    """The records of the log that an old ``RATINGS.assignments.json`` amounts to."""
    for rater, a in raters.items():
        yield {
            "event": "assign",
            "rater": rater,
            "created": a["created"],
            "segments": a["segments"],
        }
        for segment, videos in a["played"].items():
            for video, at in videos.items():
                yield {
                    "event": "played",
                    "rater": rater,
                    "segment": segment,
                    "video": video,
                    "at": at,
                }


def read_assignments(ratings: str | Path) -> dict[str, dict]:
    """The assignments stored beside the ratings file ``ratings``: ``{rater: {"created",
    "segments": [{"segment", "order"}], "played": {segment: {video: time}}}}``, from an
    old ``RATINGS.assignments.json`` (if any) and the log ``RATINGS.assignments.jsonl``.

    Raises:
        StudyError: an unreadable file or log line; the message names it.
    """
    ratings = Path(ratings)
    legacy = ratings.with_name(ratings.name + ".assignments.json")
    assignments: dict[str, dict] = {}
    if legacy.is_file():
        try:
            for record in _legacy_records(json.loads(legacy.read_text())["raters"]):
                _replay(assignments, record)
        except (ValueError, KeyError, TypeError, AttributeError) as err:
            raise StudyError(f"{legacy}: unreadable assignments ({err!r})") from None
    log = ratings.with_name(ratings.name + ".assignments.jsonl")
    if log.is_file():
        with log.open(encoding="utf-8") as f:
            for number, line in enumerate(f, start=1):
                if not line.strip():
                    continue
                try:
                    _replay(assignments, json.loads(line))
                except (ValueError, KeyError, TypeError) as err:
                    raise StudyError(
                        f"{log}, line {number}: not an assignment record ({err!r}); the "
                        "server only appends to this file: fix or remove that line"
                    ) from None
    return assignments


class RatingStore:
    """Assignments, played reports and ratings of one study; thread-safe, persisted.

    Args:
        study: the study (:func:`hmjax.study.layout.load_study`).
        ratings: the JSONL file ratings are appended to (created if missing; existing
            lines count as already rated).
        per_rater: segments per rater (the paper: 10 of 20).
        seed: seed of the random assignment and placement (``None``: unpredictable).
        max_raters: raters taken at most, those of earlier runs included.
    """

    def __init__(
        self,
        study: Study,
        ratings: str | Path,
        per_rater: int,
        seed: int | None = None,
        max_raters: int = MAX_RATERS,
    ):
        if max_raters < 1:
            raise StudyError(f"--max-raters must be >= 1, got {max_raters}")
        if per_rater < 1:
            raise StudyError(f"--per-rater must be >= 1, got {per_rater}")
        if per_rater > len(study.segments):
            raise StudyError(
                f"--per-rater {per_rater} exceeds the {len(study.segments)} segments of the study"
            )
        self.study = study
        self.per_rater = per_rater
        self.max_raters = max_raters
        self.ratings = Path(ratings)
        site = study.site.resolve()
        if self.ratings.resolve().is_relative_to(site):
            raise StudyError(f"the ratings file {self.ratings} must not be inside {site}")
        self.log_path = self.ratings.with_name(self.ratings.name + ".assignments.jsonl")
        self._lock = threading.Lock()
        self._rng = random.Random(seed if seed is not None else secrets.randbits(64))
        self.assignments = read_assignments(self.ratings)
        self._counts = Counter({s.id: 0 for s in study.segments})
        for a in self.assignments.values():
            self._counts.update(item["segment"] for item in a["segments"])
        self.rated: set[tuple[str, str]] = set()
        if self.ratings.is_file():
            with self.ratings.open(encoding="utf-8") as f:
                for number, line in enumerate(f, start=1):
                    if not line.strip():
                        continue
                    try:
                        row = json.loads(line)
                        self.rated.add((row["rater"], row["segment"]))
                    except (ValueError, KeyError, TypeError):
                        raise StudyError(
                            f"{self.ratings}, line {number}: not a rating line; refusing to append "
                            "to a file this server did not write"
                        ) from None
        else:
            self.ratings.parent.mkdir(parents=True, exist_ok=True)
            self.ratings.touch()

    # -- state -------------------------------------------------------------------------

    def counts(self) -> Counter:
        """How many raters each segment is assigned to."""
        with self._lock:
            return Counter(self._counts)

    def _store(self, record: dict) -> None:
        """Append ``record`` to the log, then apply it (so nothing is applied unstored)."""
        _append(self.log_path, (json.dumps(record) + "\n").encode())
        _replay(self.assignments, record)

    def _assign(self, rater: str) -> dict:
        ids = [s.id for s in self.study.segments]
        self._rng.shuffle(ids)  # random among equally used segments
        chosen = sorted(ids, key=lambda s: self._counts[s])[: self.per_rater]
        self._rng.shuffle(chosen)  # presentation order
        items = []
        for seg in chosen:
            videos = [v.id for v in self.study.segment(seg).videos]
            self._rng.shuffle(videos)  # placement on the page
            items.append({"segment": seg, "order": videos})
        return {"event": "assign", "rater": rater, "created": _now(), "segments": items}

    def _view(self, rater: str) -> dict:
        a = self.assignments[rater]
        segments = []
        for index, item in enumerate(a["segments"], start=1):
            played = a["played"].get(item["segment"], {})
            segments.append(
                {
                    "segment": item["segment"],
                    "index": index,
                    "done": (rater, item["segment"]) in self.rated,
                    "videos": [
                        {
                            "video": vid,
                            "url": f"videos/{vid}.mp4",
                            "position": pos,
                            "played": vid in played,
                        }
                        for pos, vid in enumerate(item["order"], start=1)
                    ],
                }
            )
        return {
            "rater": rater,
            "question": self.study.question,
            "scale": [{"value": v, "label": label} for v, label in self.study.scale],
            "segments": segments,
        }

    def _item(self, rater: str, segment: str) -> dict:
        if rater not in self.assignments:
            raise ApiError(403, f"unknown rater {rater!r}: start the study first")
        if self.study.segment(segment) is None:
            raise ApiError(404, f"unknown segment {segment!r}")
        for item in self.assignments[rater]["segments"]:
            if item["segment"] == segment:
                return item
        raise ApiError(403, f"segment {segment} is not assigned to rater {rater}")

    # -- API ---------------------------------------------------------------------------

    def start(self, body) -> dict:
        rater = _fields(body, ("rater",))["rater"].strip()
        if rater and not RATER.match(rater):
            raise ApiError(400, "a rater id has 1-64 letters, digits, '.', '_' or '-'")
        with self._lock:
            if rater not in self.assignments and len(self.assignments) >= self.max_raters:
                raise ApiError(
                    403, f"the study is full: it takes {self.max_raters} raters, no more"
                )
            if not rater:
                rater = "r-" + secrets.token_hex(4)
                while rater in self.assignments:
                    rater = "r-" + secrets.token_hex(4)
            if rater not in self.assignments:
                record = self._assign(rater)
                self._store(record)
                self._counts.update(item["segment"] for item in record["segments"])
            return self._view(rater)

    def played(self, body) -> dict:
        b = _fields(body, ("rater", "segment", "video"))
        with self._lock:
            item = self._item(b["rater"], b["segment"])
            if b["video"] not in item["order"]:
                raise ApiError(400, f"unknown video {b['video']!r} for segment {b['segment']}")
            if b["video"] not in self.assignments[b["rater"]]["played"].get(b["segment"], {}):
                self._store({"event": "played", **b, "at": _now()})
            played = self.assignments[b["rater"]]["played"][b["segment"]]
            return {"played": sorted(played), "complete": set(played) >= set(item["order"])}

    def rate(self, body) -> dict:
        b = _fields(body, ("rater", "segment", "ratings"))
        rater, segment, ratings = b["rater"], b["segment"], b["ratings"]
        if not isinstance(ratings, dict):
            raise ApiError(400, "ratings must be an object {video id: rating}")
        with self._lock:
            item = self._item(rater, segment)
            if (rater, segment) in self.rated:
                raise ApiError(409, f"rater {rater} has already rated segment {segment}")
            order = item["order"]
            unknown = sorted(set(ratings) - set(order))
            if unknown:
                raise ApiError(400, f"unknown video(s) {unknown} for segment {segment}")
            missing = [v for v in order if v not in ratings]
            if missing:
                places = [order.index(v) + 1 for v in missing]
                raise ApiError(400, f"missing rating for video(s) at position(s) {places}")
            lo, hi = self.study.scale[0][0], self.study.scale[-1][0]
            for vid, value in ratings.items():
                if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
                    raise ApiError(
                        400,
                        f"the rating of video {order.index(vid) + 1} must be an integer from "
                        f"{lo} to {hi}, got {value!r}",
                    )
            played = self.assignments[rater]["played"].get(segment, {})
            unplayed = [order.index(v) + 1 for v in order if v not in played]
            if unplayed:
                raise ApiError(
                    409, f"play every video to the end before rating (not yet: {unplayed})"
                )
            seg = self.study.segment(segment)
            index = [i["segment"] for i in self.assignments[rater]["segments"]].index(segment)
            stamp = _now()
            lines = "".join(
                json.dumps(
                    {
                        "rater": rater,
                        "segment": segment,
                        "video": vid,
                        "condition": seg.video(vid).condition,
                        "rating": ratings[vid],
                        "position": pos,
                        "segment_index": index + 1,
                        "timestamp": stamp,
                        "played_at": played[vid],
                        "corpus": self.study.corpus,
                    }
                )
                + "\n"
                for pos, vid in enumerate(order, start=1)
            ).encode()
            _append(self.ratings, lines)
            self.rated.add((rater, segment))
            mine = self.assignments[rater]["segments"]
            left = sum((rater, i["segment"]) not in self.rated for i in mine)
            return {"ok": True, "remaining": left}
