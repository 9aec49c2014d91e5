"""The rating server: ``hmjax study serve DIR --port P --ratings ratings.jsonl --per-rater 10``.

Serves ``DIR/site`` (the page and the videos, nothing else) and a JSON API on 127.0.0.1
only:

- ``POST /api/start {"rater": ID}``: the rater's assignment (``ID`` empty: a new id is
  made). A new rater gets ``--per-rater`` segments, those assigned least often so far
  (ties at random), so every segment is rated about equally often; segment order and the
  placement of the videos on the page are random per rater. At most ``--max-raters``
  raters take part (then a new rater is refused with 403; a known one still gets their
  assignment).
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

Assignments and played reports are stored before they are answered, so a reload or a
restarted server gets the same ones, in the append-only ``RATINGS.assignments.jsonl``:
one JSON object per line, ``{"event": "assign", "rater", "created", "segments": [{"segment",
"order": [video ids]}]}`` or ``{"event": "played", "rater", "segment", "video", "at"}``,
each appended with one ``write`` (then ``fsync``), so storing one costs the same however
many raters came before. Earlier versions rewrote ``RATINGS.assignments.json``
(``{"raters": {rater: {"created", "segments", "played"}}}``) on every change; such a file
is still read, as the state the log continues, and never written again.

Malformed requests get a 4xx status with a JSON ``{"error": message}``, never a dropped
connection: a bad path (a control character, a segment over 255 bytes, a path over 1024
characters), a missing, malformed or oversized ``Content-Length``, a body that is short,
not UTF-8, not JSON, nested too deeply or not an object, an unknown method. A client
that stalls is cut off after ``--timeout`` seconds (408 once its request line came); any
other error is a JSON 500, with the traceback on stderr.

The "played to the end" check rests on the page's reports: it stops a rater who skips a
video in the page, not someone who forges requests; the timestamps are kept for that.
"""

from __future__ import annotations

import contextlib
import json
import mimetypes
import re
import sys
import time
import traceback
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

from hmjax.study.layout import StudyError, load_study
from hmjax.study.store import MAX_RATERS, ApiError, RatingStore

__all__ = ["StudyServer", "make_server"]


HOST = "127.0.0.1"


MAX_BODY = 64 * 1024


MAX_PATH = 1024


TIMEOUT = 20.0  # seconds a client may stall (per read or write; in all for a body)


TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
         ".css": "text/css; charset=utf-8", ".mp4": "video/mp4"}  # fmt: skip


class StudyServer(ThreadingHTTPServer):
    """A threading HTTP server on 127.0.0.1 serving one study; a client that stalls for
    ``timeout`` seconds is cut off."""

    daemon_threads = True
    request_queue_size = 128  # socketserver's 5 resets bursts of simultaneous raters

    def __init__(
        self, store: RatingStore, port: int = 0, quiet: bool = False, timeout: float = TIMEOUT
    ):
        if not timeout > 0:
            raise StudyError(f"--timeout must be > 0 seconds, got {timeout}")
        self.store = store
        self.site = store.study.site.resolve()
        self.quiet = quiet
        self.request_timeout = timeout  # not `timeout`: socketserver's, for handle_request
        super().__init__((HOST, port), StudyHandler)

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.server_address[1]}/"


class StudyHandler(BaseHTTPRequestHandler):
    server: StudyServer
    server_version = "hmjax-study"
    sys_version = ""
    default_request_version = "HTTP/1.0"  # a status line even for a garbled request line

    def setup(self):
        self.timeout = self.server.request_timeout  # the socket's, set by super().setup()
        self._responded = False
        super().setup()

    def log_message(self, format, *args):
        if not self.server.quiet:
            sys.stderr.write(f"{self.address_string()} - {format % args}\n")

    def _send(self, status: int, body: bytes, ctype: str, extra: dict | None = None) -> None:
        self._responded = True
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

    def _json(self, status: int, data: dict, extra: dict | None = None) -> None:
        self._send(status, json.dumps(data).encode(), "application/json", extra)

    def _error(self, status: int, message: str, extra: dict | None = None) -> None:
        self._json(status, {"error": message}, extra)

    # -- errors: every request gets an answer ----------------------------------------------

    def send_error(self, code, message=None, explain=None):
        """The refusals of ``http.server`` itself (request line, headers, method) as JSON."""
        extra = {"Connection": "close"}
        if code == HTTPStatus.NOT_IMPLEMENTED:  # no do_<METHOD>
            code, message = 405, f"method {self.command} not allowed: use GET, HEAD or POST"
            extra["Allow"] = "GET, HEAD, POST"
        message = message or self.responses.get(code, ("error",))[0]
        self.close_connection = True
        self._error(code, f"{message}: {explain}" if explain else message, extra)

    def parse_request(self):
        try:
            return super().parse_request()
        except TimeoutError:  # the headers stalled
            self.close_connection = True
            self._error(408, f"request timed out after {self.timeout:g} s")
            return False

    def _answer(self, respond) -> None:
        """Run ``respond``; a refusal, a stalled client or a bug becomes a JSON error."""
        try:
            respond()
            return
        except ApiError as err:
            status, message = err.status, err.message
        except TimeoutError:
            status, message = 408, f"request timed out after {self.timeout:g} s"
        except ConnectionError:  # the client went away: nobody to answer
            self.close_connection = True
            return
        except Exception:
            traceback.print_exc()
            status, message = 500, "internal error of the study server (its log has the details)"
        self.close_connection = True
        if not self._responded:  # else too late for a status line
            with contextlib.suppress(OSError):
                self._error(status, message)

    def _target(self) -> str:
        """The decoded path of the request target, checked for what no file name holds."""
        try:
            path = unquote(urlsplit(self.path).path)
        except ValueError:
            raise ApiError(400, f"bad request target {self.path[:100]!r}") from None
        if any(ord(c) < 32 or ord(c) == 127 for c in path):
            raise ApiError(400, "the path holds a control character")
        if len(path) > MAX_PATH:
            raise ApiError(400, f"the path is over {MAX_PATH} characters")
        if any(len(p.encode()) > 255 for p in path.split("/")):
            raise ApiError(400, "a path segment is over 255 bytes")
        return path

    def _body(self):
        """The JSON body of a POST, read within ``timeout`` in all."""
        lengths = self.headers.get_all("Content-Length") or []
        if not lengths:
            raise ApiError(411, "a Content-Length header is required")
        if len(set(lengths)) > 1 or not re.fullmatch(r"[0-9]+", lengths[0].strip()):
            raise ApiError(400, f"Content-Length must be one whole number, got {lengths}")
        length = int(lengths[0])
        if length > MAX_BODY:
            raise ApiError(413, f"request body over {MAX_BODY} bytes")
        deadline = time.monotonic() + self.timeout  # a trickle of bytes does not extend it
        raw = bytearray()
        try:
            while len(raw) < length:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError
                self.connection.settimeout(left)
                chunk = self.rfile.read1(length - len(raw))
                if not chunk:
                    raise ApiError(
                        400, f"the body is shorter than its Content-Length ({len(raw)} of "
                        f"{length} bytes)",
                    )  # fmt: skip
                raw += chunk
        finally:
            self.connection.settimeout(self.timeout)
        try:
            return json.loads(raw.decode("utf-8"))
        except RecursionError:
            raise ApiError(400, "the request body is nested too deeply") from None
        except (UnicodeDecodeError, ValueError):
            raise ApiError(400, "the request body is not valid JSON") from None

    # -- methods ---------------------------------------------------------------------------

    def do_POST(self):
        self._answer(self._post)

    def do_GET(self):
        self._answer(self._get)

    do_HEAD = do_GET

    def _post(self) -> None:
        routes = {
            "/api/start": self.server.store.start,
            "/api/played": self.server.store.played,
            "/api/rate": self.server.store.rate,
        }
        handler = routes.get(self._target())
        if handler is None:
            raise ApiError(404, f"no such API: {self.path}")
        self._json(200, handler(self._body()))

    def _get(self) -> None:
        path = self._target()
        if path.startswith("/api/"):
            raise ApiError(405, "use POST for the API")
        name = "index.html" if path in ("", "/") else path.lstrip("/")
        parts = Path(name).parts
        if any(p.startswith(".") for p in parts) or "\\" in name:
            raise ApiError(404, "not found")
        target = (self.server.site / name).resolve()
        if not target.is_relative_to(self.server.site) or not target.is_file():
            raise ApiError(404, "not found")
        ctype = TYPES.get(target.suffix) or mimetypes.guess_type(target.name)[0]
        if ctype is None:
            raise ApiError(404, "not found")
        self._file(target, ctype)

    def _file(self, target: Path, ctype: str) -> None:
        size = target.stat().st_size
        start, end = 0, size - 1
        status = HTTPStatus.OK
        extra = {"Accept-Ranges": "bytes"}
        rng = self.headers.get("Range")
        if rng:
            bad = {"Content-Range": f"bytes */{size}"}
            m = re.fullmatch(r"bytes=([0-9]{0,18})-([0-9]{0,18})", rng.strip())
            if not m or (not m[1] and not m[2]):
                return self._error(416, f"unsupported range {rng[:100]!r}", bad)
            if m[1]:
                start = int(m[1])
                end = min(int(m[2]), size - 1) if m[2] else size - 1
            else:  # the last N bytes
                start = max(0, size - int(m[2]))
            if start > end or start >= size:
                return self._error(416, f"range {rng!r} outside the {size} bytes", bad)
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
    max_raters: int = MAX_RATERS,
    timeout: float = TIMEOUT,
) -> StudyServer:
    """A :class:`StudyServer` for the study in ``study_dir`` (``port=0``: any free port);
    call ``serve_forever()`` (e.g. in a thread) and ``shutdown()``."""
    study = load_study(study_dir)
    store = RatingStore(
        study, ratings if ratings is not None else Path(study_dir) / "ratings.jsonl",
        per_rater, seed, max_raters,
    )  # fmt: skip
    return StudyServer(store, port, quiet, timeout)
