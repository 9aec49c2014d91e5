"""The rating server: ``hmjax study serve DIR --port P --ratings ratings.jsonl --per-rater 10``.

Serves ``DIR/site`` (the page and the videos, nothing else) and a JSON API on 127.0.0.1
only:

- ``POST /api/start {"rater": ID}``: the rater's assignment (``ID`` empty: a new id is
  made). A new rater gets ``--per-rater`` segments, those assigned least often so far
  (ties at random), so every segment is rated about equally often; segment order and the
  placement of the videos on the page are random per rater. Assignments are stored
  (``RATINGS.assignments.json``) before they are returned, so a reload gets the same ones.
- ``POST /api/played {"rater", "segment", "video"}``: the page reports that a video played
  to its end; the server records the time.
- ``POST /api/rate {"rater", "segment", "ratings": {video id: 1..5}}``: one rating per
  video of the segment. Refused with a 4xx status and a message (and nothing written)
  when a field is missing or unexpected, a rating is not an integer in 1..5, the rater or
  segment is unknown, the segment is not assigned to that rater, a video is unknown or
  unrated, a video was not reported played to the end, or the rater already rated it.
  Accepted ratings are appended to the JSONL file, one line per video: ``rater, segment,
  video, condition, rating, position`` (1-based place on the page), ``segment_index``
  (1-based place in the rater's sequence), ``timestamp`` (UTC, ISO 8601) and ``corpus``,
  written with one ``write`` under a lock (a thread lock and ``flock``), so concurrent
  submissions never interleave.

The "played to the end" check rests on the page's reports: it stops a rater who skips a
video in the page, not someone who forges requests; the timestamps are kept for that.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import mimetypes
import os
import random
import re
import secrets
import sys
import threading
from collections import Counter
from datetime import UTC, datetime
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

from hmjax.study.layout import Study, StudyError, _write_json, load_study

__all__ = ["ApiError", "RatingStore", "StudyServer", "add_arguments", "make_server", "run"]

HOST = "127.0.0.1"
MAX_BODY = 64 * 1024
RATER = re.compile(r"^[A-Za-z0-9._-]{1,64}$")
TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
         ".css": "text/css; charset=utf-8", ".mp4": "video/mp4"}  # fmt: skip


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


class RatingStore:
    """Assignments, played reports and ratings of one study; thread-safe, persisted.

    Args:
        study: the study (:func:`hmjax.study.layout.load_study`).
        ratings: the JSONL file ratings are appended to (created if missing; existing
            lines count as already rated).
        per_rater: segments per rater (the paper: 10 of 20).
        seed: seed of the random assignment and placement (``None``: unpredictable).
    """

    def __init__(self, study: Study, ratings: str | Path, per_rater: int, seed: int | None = None):
        if per_rater < 1:
            raise StudyError(f"--per-rater must be >= 1, got {per_rater}")
        if per_rater > len(study.segments):
            raise StudyError(
                f"--per-rater {per_rater} exceeds the {len(study.segments)} segments of the study"
            )
        self.study = study
        self.per_rater = per_rater
        self.ratings = Path(ratings)
        site = study.site.resolve()
        if self.ratings.resolve().is_relative_to(site):
            raise StudyError(f"the ratings file {self.ratings} must not be inside {site}")
        self.state_path = self.ratings.with_name(self.ratings.name + ".assignments.json")
        self._lock = threading.Lock()
        self._rng = random.Random(seed if seed is not None else secrets.randbits(64))
        self.assignments: dict[str, dict] = {}
        if self.state_path.is_file():
            try:
                self.assignments = json.loads(self.state_path.read_text())["raters"]
            except (ValueError, KeyError, TypeError) as err:
                raise StudyError(f"{self.state_path}: unreadable assignments ({err})") from None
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
        c = Counter({s.id: 0 for s in self.study.segments})
        for a in self.assignments.values():
            c.update(item["segment"] for item in a["segments"])
        return c

    def _save(self) -> None:
        _write_json(self.state_path, {"raters": self.assignments})

    def _assign(self, rater: str) -> dict:
        counts = self.counts()
        ids = [s.id for s in self.study.segments]
        self._rng.shuffle(ids)  # random among equally used segments
        chosen = sorted(ids, key=lambda s: counts[s])[: self.per_rater]
        self._rng.shuffle(chosen)  # presentation order
        items = []
        for seg in chosen:
            videos = [v.id for v in self.study.segment(seg).videos]
            self._rng.shuffle(videos)  # placement on the page
            items.append({"segment": seg, "order": videos})
        return {"created": _now(), "segments": items, "played": {}}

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
            if not rater:
                rater = "r-" + secrets.token_hex(4)
                while rater in self.assignments:
                    rater = "r-" + secrets.token_hex(4)
            if rater not in self.assignments:
                self.assignments[rater] = self._assign(rater)
                self._save()
            return self._view(rater)

    def played(self, body) -> dict:
        b = _fields(body, ("rater", "segment", "video"))
        with self._lock:
            item = self._item(b["rater"], b["segment"])
            if b["video"] not in item["order"]:
                raise ApiError(400, f"unknown video {b['video']!r} for segment {b['segment']}")
            played = self.assignments[b["rater"]]["played"].setdefault(b["segment"], {})
            played.setdefault(b["video"], _now())
            self._save()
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
            fd = os.open(self.ratings, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)  # also against another process on the file
                os.write(fd, lines)
                os.fsync(fd)
            finally:
                os.close(fd)
            self.rated.add((rater, segment))
            mine = self.assignments[rater]["segments"]
            left = sum((rater, i["segment"]) not in self.rated for i in mine)
            return {"ok": True, "remaining": left}


class StudyServer(ThreadingHTTPServer):
    """A threading HTTP server on 127.0.0.1 serving one study."""

    daemon_threads = True
    request_queue_size = 128  # socketserver's 5 resets bursts of simultaneous raters

    def __init__(self, store: RatingStore, port: int = 0, quiet: bool = False):
        self.store = store
        self.site = store.study.site.resolve()
        self.quiet = quiet
        super().__init__((HOST, port), StudyHandler)

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.server_address[1]}/"


class StudyHandler(BaseHTTPRequestHandler):
    server: StudyServer
    server_version = "hmjax-study"
    sys_version = ""

    def log_message(self, format, *args):
        if not self.server.quiet:
            sys.stderr.write(f"{self.address_string()} - {format % args}\n")

    def _send(self, status: int, body: bytes, ctype: str, extra: dict | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Cache-Control", "no-store")
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, status: int, data: dict) -> None:
        self._send(status, json.dumps(data).encode(), "application/json")

    def _error(self, status: int, message: str) -> None:
        self._json(status, {"error": message})

    def do_POST(self):
        routes = {
            "/api/start": self.server.store.start,
            "/api/played": self.server.store.played,
            "/api/rate": self.server.store.rate,
        }
        handler = routes.get(urlsplit(self.path).path)
        if handler is None:
            return self._error(404, f"no such API: {self.path}")
        try:
            length = int(self.headers.get("Content-Length", ""))
        except ValueError:
            return self._error(411, "a Content-Length header is required")
        if length > MAX_BODY or length < 0:
            return self._error(413, f"request body over {MAX_BODY} bytes")
        raw = self.rfile.read(length)
        try:
            body = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            return self._error(400, "the request body is not valid JSON")
        try:
            self._json(200, handler(body))
        except ApiError as err:
            self._error(err.status, err.message)

    def do_GET(self):
        path = unquote(urlsplit(self.path).path)
        if path.startswith("/api/"):
            return self._error(405, "use POST for the API")
        name = "index.html" if path in ("", "/") else path.lstrip("/")
        parts = Path(name).parts
        if any(p.startswith(".") for p in parts) or "\\" in name:
            return self._error(404, "not found")
        target = (self.server.site / name).resolve()
        if not target.is_relative_to(self.server.site) or not target.is_file():
            return self._error(404, "not found")
        ctype = TYPES.get(target.suffix) or mimetypes.guess_type(target.name)[0]
        if ctype is None:
            return self._error(404, "not found")
        self._file(target, ctype)

    do_HEAD = do_GET

    def _file(self, target: Path, ctype: str) -> None:
        size = target.stat().st_size
        start, end = 0, size - 1
        status = HTTPStatus.OK
        extra = {"Accept-Ranges": "bytes"}
        rng = self.headers.get("Range")
        if rng:
            m = re.fullmatch(r"bytes=(\d*)-(\d*)", rng.strip())
            if not m or (not m[1] and not m[2]):
                return self._send(416, b"", "text/plain", {"Content-Range": f"bytes */{size}"})
            if m[1]:
                start = int(m[1])
                end = min(int(m[2]), size - 1) if m[2] else size - 1
            else:  # the last N bytes
                start = max(0, size - int(m[2]))
            if start > end or start >= size:
                return self._send(416, b"", "text/plain", {"Content-Range": f"bytes */{size}"})
            status = HTTPStatus.PARTIAL_CONTENT
            extra["Content-Range"] = f"bytes {start}-{end}/{size}"
        with target.open("rb") as f:
            f.seek(start)
            body = f.read(end - start + 1)
        self._send(status, body, ctype, extra)


def make_server(
    study_dir: str | Path,
    ratings: str | Path | None = None,
    per_rater: int = 10,
    *,
    port: int = 0,
    seed: int | None = None,
    quiet: bool = False,
) -> StudyServer:
    """A :class:`StudyServer` for the study in ``study_dir`` (``port=0``: any free port);
    call ``serve_forever()`` (e.g. in a thread) and ``shutdown()``."""
    study = load_study(study_dir)
    store = RatingStore(
        study, ratings if ratings is not None else Path(study_dir) / "ratings.jsonl",
        per_rater, seed,
    )  # fmt: skip
    return StudyServer(store, port, quiet)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hmjax study serve``."""
    parser.add_argument("study", type=Path, help="study folder written by `hmjax study build`")
    parser.add_argument("--port", type=int, default=8000, help="port on 127.0.0.1 (8000)")
    parser.add_argument(
        "--ratings", type=Path, default=None, help="JSONL file of ratings (STUDY/ratings.jsonl)"
    )
    parser.add_argument("--per-rater", type=int, default=10, help="segments per rater (10)")
    parser.add_argument("--seed", type=int, default=None, help="seed of assignment and order")
    parser.add_argument("--quiet", action="store_true", help="no request log")


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted."""
    try:
        server = make_server(
            args.study, args.ratings, args.per_rater, port=args.port, seed=args.seed,
            quiet=args.quiet,
        )  # fmt: skip
    except (StudyError, OSError) as err:
        print(f"hmjax study serve: error: {err}", file=sys.stderr)
        return 2
    store = server.store
    print(
        f"serving {len(store.study.segments)} segments x {len(store.study.conditions)} "
        f"conditions at {server.url} ({store.per_rater} per rater); ratings -> {store.ratings}"
    )
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0
