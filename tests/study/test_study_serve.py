"""hmjax.study.layout and hmjax.study.serve over real HTTP (urllib): opaque names, balanced
assignment, server-side validation, one JSONL line per rating, no interleaving."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from collections import Counter

import pytest
from helpers.study_fixtures import clips, lines, request, serving, tiny_study

from hmjax.study.analyze import analyze, read_ratings
from hmjax.study.layout import StudyError, load_study, write_study
from hmjax.study.serve import MAX_BODY
from hmjax.study.store import ApiError, RatingStore

CONDITIONS = ("C1", "C2", "C3-1")
# The clips are made by an ffmpeg subprocess (fork + exec at once), which JAX's fork warning
# (JAX imported by an earlier test) cannot tell from a bare fork.


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    return clips(tmp_path_factory.mktemp("clips"), CONDITIONS, seconds=0.5)


@pytest.fixture
def study(tmp_path, sources):
    return tiny_study(tmp_path / "study", sources, segments=5)


def _mapping(study):
    manifest = json.loads((study.root / "manifest.json").read_text())
    return {v["id"]: v["condition"] for s in manifest["segments"] for v in s["videos"]}


def test_layout_hides_conditions_from_everything_served(study):
    site = study.site
    served = sorted(p.relative_to(site).as_posix() for p in site.rglob("*") if p.is_file())
    videos = [p for p in served if p.startswith("videos/")]
    assert len(videos) == 5 * 3
    assert set(served) - set(videos) == {"index.html", "study.js", "study.css"}
    for name in videos:
        assert len(name) == len("videos/") + 16 + 4 and name.endswith(".mp4")
        int(name[7:23], 16)  # random hex, nothing else
    for page in ("index.html", "study.js", "study.css"):
        text = (site / page).read_text()
        assert not any(c in text for c in CONDITIONS), page
    mapping = _mapping(study)
    assert Counter(mapping.values()) == {c: 5 for c in CONDITIONS}
    again = load_study(study.root)
    assert [s.id for s in again.segments] == [s.id for s in study.segments]
    assert again.corpus == "simulated"


def test_layout_refuses_bad_stimuli(tmp_path, study):
    one = {"seg01": {"C1": study.site / study.segments[0].videos[0].file}}
    with pytest.raises(StudyError, match="at least two"):
        write_study(tmp_path / "a", one)
    clip = study.site / study.segments[0].videos[0].file
    with pytest.raises(StudyError, match="not"):
        write_study(tmp_path / "b", {"s1": {"C1": clip, "C2": clip}, "s2": {"C1": clip}})
    with pytest.raises(StudyError, match="no video"):
        write_study(tmp_path / "c", {"s1": {"C1": clip, "C2": tmp_path / "nope.mp4"}})
    with pytest.raises(StudyError, match="segment id"):
        write_study(tmp_path / "d", {"../x": {"C1": clip, "C2": clip}})
    with pytest.raises(StudyError, match="already holds a study"):
        write_study(study.root, {"s1": {"C1": clip, "C2": clip}})
    clip.unlink()
    with pytest.raises(StudyError, match="missing"):
        load_study(study.root)


def test_assignment_is_balanced_random_and_persistent(study, tmp_path):
    ratings = tmp_path / "ratings.jsonl"
    store = RatingStore(study, ratings, per_rater=3, seed=1)
    views = {}
    for k in range(10):
        views[f"r{k}"] = store.start({"rater": f"r{k}"})
        counts = store.counts()
        assert sum(counts.values()) == 3 * (k + 1)
        assert max(counts.values()) - min(counts.values()) <= 1  # balanced at every step
    orders = set()
    for view in views.values():
        segs = [s["segment"] for s in view["segments"]]
        assert len(set(segs)) == 3
        for s in view["segments"]:
            assert [v["position"] for v in s["videos"]] == [1, 2, 3]
            orders.add(tuple(_mapping(study)[v["video"]] for v in s["videos"]))
    assert len(orders) > 1  # placement of the conditions varies
    # The same rater again, and a restarted server, give the same assignment.
    assert store.start({"rater": "r3"}) == views["r3"]
    restarted = RatingStore(study, ratings, per_rater=3, seed=2)
    assert restarted.start({"rater": "r3"}) == views["r3"]
    restarted.start({"rater": "new"})
    counts = restarted.counts()
    assert max(counts.values()) - min(counts.values()) <= 1
    generated = restarted.start({"rater": ""})["rater"]
    assert generated.startswith("r-") and generated in restarted.assignments


def test_store_refuses_bad_settings(study, tmp_path):
    with pytest.raises(StudyError, match="exceeds"):
        RatingStore(study, tmp_path / "r.jsonl", per_rater=6)
    with pytest.raises(StudyError, match="must not be inside"):
        RatingStore(study, study.site / "r.jsonl", per_rater=2)
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"rater": "a", "segment": "seg01"}\nnot json\n')
    with pytest.raises(StudyError, match="line 2"):
        RatingStore(study, bad, per_rater=2)


def _play_all(url, rater, segment):
    for v in segment["videos"]:
        status, body, _ = request(
            url + "api/played", {"rater": rater, "segment": segment["segment"], "video": v["video"]}
        )
        assert status == 200, body
    return body


def test_rating_flow_writes_one_line_per_video_and_refuses_duplicates(study, tmp_path):
    ratings = tmp_path / "ratings.jsonl"
    with serving(study.root, ratings, per_rater=2) as server:
        url = server.url
        assert server.server_address[0] == "127.0.0.1"
        status, view, _ = request(url + "api/start", {"rater": "alice"})
        assert status == 200 and view["rater"] == "alice" and len(view["segments"]) == 2
        assert not any(c in json.dumps(view) for c in CONDITIONS)
        seg = view["segments"][0]
        answer = {v["video"]: 1 + k for k, v in enumerate(seg["videos"])}
        submission = {"rater": "alice", "segment": seg["segment"], "ratings": answer}
        status, body, _ = request(url + "api/rate", submission)
        assert status == 409 and "play every video" in body["error"]
        assert ratings.read_text() == ""
        assert _play_all(url, "alice", seg)["complete"] is True
        status, body, _ = request(url + "api/rate", submission)
        assert status == 200 and body == {"ok": True, "remaining": 1}
        rows = lines(ratings)
        mapping = _mapping(study)
        assert [r["position"] for r in rows] == [1, 2, 3]
        assert [r["rating"] for r in rows] == [1, 2, 3]
        assert [r["condition"] for r in rows] == [mapping[v["video"]] for v in seg["videos"]]
        assert {r["rater"] for r in rows} == {"alice"} and {r["segment"] for r in rows} == {
            seg["segment"]
        }
        assert all(r["segment_index"] == 1 and r["timestamp"] and r["played_at"] for r in rows)
        status, body, _ = request(url + "api/rate", submission)
        assert status == 409 and "already rated" in body["error"]
        assert len(lines(ratings)) == 3
        status, view2, _ = request(url + "api/start", {"rater": "alice"})
        assert [s["done"] for s in view2["segments"]] == [True, False]
    # A restarted server still knows the segment is rated.
    with serving(study.root, ratings, per_rater=2) as server:
        status, body, _ = request(server.url + "api/rate", submission)
        assert status == 409 and "already rated" in body["error"]
    assert len(lines(ratings)) == 3


def _bad_cases(seg, other, videos):
    good = {v: 3 for v in videos}
    base = {"rater": "bob", "segment": seg, "ratings": good}
    with_rating = lambda value: {**base, "ratings": {**good, videos[0]: value}}
    return [
        ("not json", None, 400, "not valid JSON"),
        (None, ["a"], 400, "JSON object"),
        (None, {"rater": "bob", "segment": seg}, 400, "missing field(s): ratings"),
        (None, {**base, "extra": 1}, 400, "unexpected field(s): extra"),
        (None, {**base, "rater": 7}, 400, "rater must be a string"),
        (None, {**base, "ratings": [3, 3, 3]}, 400, "ratings must be an object"),
        (None, with_rating(0), 400, "integer from 1 to 5"),
        (None, with_rating(6), 400, "integer from 1 to 5"),
        (None, with_rating("3"), 400, "integer from 1 to 5"),
        (None, with_rating(3.5), 400, "integer from 1 to 5"),
        (None, with_rating(True), 400, "integer from 1 to 5"),
        (None, {**base, "ratings": {videos[0]: 3, videos[1]: 3}}, 400, "missing rating"),
        (None, {**base, "ratings": {**good, "0123456789abcdef": 3}}, 400, "unknown video"),
        (None, {**base, "segment": "seg99"}, 404, "unknown segment"),
        (None, {**base, "segment": other}, 403, "not assigned to rater bob"),
        (None, {**base, "rater": "mallory"}, 403, "unknown rater"),
    ]


def test_malformed_submissions_are_refused_and_never_written(study, tmp_path):
    ratings = tmp_path / "ratings.jsonl"
    with serving(study.root, ratings, per_rater=2) as server:
        url = server.url
        _, view, _ = request(url + "api/start", {"rater": "bob"})
        seg = view["segments"][0]
        _play_all(url, "bob", seg)
        mine = {s["segment"] for s in view["segments"]}
        other = next(s.id for s in study.segments if s.id not in mine)
        videos = [v["video"] for v in seg["videos"]]
        for raw, body, status, message in _bad_cases(seg["segment"], other, videos):
            got, answer, _ = request(
                url + "api/rate", body, raw=None if raw is None else raw.encode()
            )
            assert (got, message in answer["error"]) == (status, True), (body, answer)
        assert ratings.read_text() == ""
        got, answer, _ = request(url + "api/start", {"rater": "no spaces allowed"})
        assert got == 400 and "rater id" in answer["error"]
        got, answer, _ = request(
            url + "api/played", {"rater": "bob", "segment": seg["segment"], "video": "x"}
        )
        assert got == 400 and "unknown video" in answer["error"]
        got, answer, _ = request(url + "api/rate", raw=b"{" + b" " * 70_000 + b"}")
        assert got == 413
        got, answer, _ = request(url + "api/nothing", {})
        assert got == 404
        # The good submission still goes through afterwards.
        good = {"rater": "bob", "segment": seg["segment"], "ratings": {v: 4 for v in videos}}
        assert request(url + "api/rate", good)[0] == 200
    assert [r["rating"] for r in lines(ratings)] == [4, 4, 4]


def test_static_files_ranges_and_nothing_outside_the_site(study, tmp_path):
    with serving(study.root, tmp_path / "r.jsonl", per_rater=2) as server:
        url = server.url
        status, page, hdrs = request(url)
        assert (
            status == 200 and b"study.js" in page and hdrs["Content-Type"].startswith("text/html")
        )
        video = study.segments[0].videos[0].file
        data = (study.site / video).read_bytes()
        status, body, hdrs = request(url + video)
        assert status == 200 and body == data and hdrs["Content-Type"] == "video/mp4"
        status, body, hdrs = request(url + video, headers={"Range": "bytes=10-99"})
        assert status == 206 and body == data[10:100]
        assert hdrs["Content-Range"] == f"bytes 10-99/{len(data)}"
        status, body, _ = request(url + video, headers={"Range": "bytes=-5"})
        assert status == 206 and body == data[-5:]
        assert request(url + video, headers={"Range": f"bytes={len(data)}-"})[0] == 416
        for path in ("manifest.json", "../manifest.json", "%2e%2e/manifest.json",
                     "videos/../../manifest.json", "..%2fmanifest.json", "audio/x.wav",
                     ".hidden", "r.jsonl"):  # fmt: skip
            assert request(url + path)[0] == 404, path
        assert request(url + "api/start")[0] == 405


def test_concurrent_submissions_do_not_interleave(study, tmp_path):
    ratings = tmp_path / "ratings.jsonl"
    raters = [f"c{k}" for k in range(8)]
    with serving(study.root, ratings, per_rater=2) as server:
        url = server.url
        views = {r: request(url + "api/start", {"rater": r})[1] for r in raters}
        for r, view in views.items():
            for seg in view["segments"]:
                _play_all(url, r, seg)
        results = []

        def submit(rater, seg, value):
            body = {"rater": rater, "segment": seg["segment"],
                    "ratings": {v["video"]: value for v in seg["videos"]}}  # fmt: skip
            results.append(request(url + "api/rate", body)[0])

        threads = [
            threading.Thread(target=submit, args=(r, seg, 1 + k % 5))
            for k, r in enumerate(raters)
            for seg in views[r]["segments"]
            for _ in range(2)  # each submission twice at once: exactly one may land
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert Counter(results) == {200: 16, 409: 16}
    rows = lines(ratings)
    assert len(rows) == 8 * 2 * 3
    keys = [(r["rater"], r["segment"]) for r in rows]
    for i in range(0, len(keys), 3):  # each submission's three lines are contiguous
        assert len(set(keys[i : i + 3])) == 1 and [r["position"] for r in rows[i : i + 3]] == [
            1, 2, 3,
        ]  # fmt: skip
    assert len(set(keys)) == 16
    # What the server writes is what the analysis reads.
    result = analyze(read_ratings(ratings))
    assert result.summary.n.tolist() == [16, 16, 16] and result.num_raters == 8


# -- malformed requests, stalled clients, the rater cap and the assignment log ---------------


def _raw(server, data: bytes):
    """``(status, JSON body)`` of raw bytes sent to ``server``; ``(None, None)`` when the
    connection closed without a response."""
    with socket.create_connection(server.server_address, timeout=5) as s:
        s.sendall(data)
        s.shutdown(socket.SHUT_WR)
        chunks = []
        with contextlib.suppress(ConnectionResetError):
            while chunk := s.recv(65536):
                chunks.append(chunk)
    head, _, body = b"".join(chunks).partition(b"\r\n\r\n")
    if not head:
        return None, None
    assert b"application/json" in head, head
    return int(head.split()[1]), json.loads(body)


def _post(path: str, body: bytes, length: str | None = None, extra: str = "") -> bytes:
    length = str(len(body)) if length is None else length
    head = f"POST {path} HTTP/1.0\r\nContent-Length: {length}\r\n{extra}\r\n"
    return head.encode("latin-1") + body


def _bad_requests():
    deep = b"[" * 30_000 + b"]" * 30_000
    many = "".join(f"X-{k}: {k}\r\n" for k in range(150))
    chunked = b"POST /api/start HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n2\r\n{}\r\n0\r\n\r\n"
    long_range = b"GET /index.html HTTP/1.0\r\nRange: bytes=" + b"1" * 5000 + b"-\r\n\r\n"
    twice = _post("/api/start", b"{}", extra="Content-Length: 3\r\n")
    return [  # (what, raw request, status, part of the message)
        ("NUL in the path", b"GET /a\x00b HTTP/1.0\r\n\r\n", 400, "control character"),
        ("%00 in the path", b"GET /videos/%00.mp4 HTTP/1.0\r\n\r\n", 400, "control character"),
        ("300-char segment", f"GET /{'a' * 300} HTTP/1.0\r\n\r\n".encode(), 400, "255"),
        ("300-char file", f"GET /videos/{'b' * 300}.mp4 HTTP/1.0\r\n\r\n".encode(), 400, "255"),
        ("5000-char path", f"GET /{'a/' * 2500} HTTP/1.0\r\n\r\n".encode(), 400, "1024"),
        ("JSON 30000 deep", _post("/api/start", deep), 400, "nested too deeply"),
        ("deep in a field", _post("/api/start", b'{"rater": ' + deep + b"}"), 400, "nested"),
        ("invalid UTF-8", _post("/api/start", b'{"rater": "\xff"}'), 400, "not valid JSON"),
        ("JSON list", _post("/api/start", b'["a"]'), 400, "JSON object"),
        ("JSON string", _post("/api/start", b'"a"'), 400, "JSON object"),
        ("JSON number", _post("/api/start", b"7"), 400, "JSON object"),
        ("JSON null", _post("/api/start", b"null"), 400, "JSON object"),
        ("empty body", _post("/api/start", b""), 400, "not valid JSON"),
        ("huge integer", _post("/api/start", b'{"rater": ' + b"9" * 5000 + b"}"), 400, "JSON"),
        ("body over MAX_BODY", _post("/api/start", b"", str(MAX_BODY + 1)), 413, "over"),
        ("no Content-Length", b"POST /api/start HTTP/1.0\r\n\r\n{}", 411, "Content-Length"),
        ("Content-Length abc", _post("/api/start", b"{}", "abc"), 400, "Content-Length"),
        ("Content-Length -5", _post("/api/start", b"{}", "-5"), 400, "Content-Length"),
        ("Content-Length 1_0", _post("/api/start", b"{}", "1_0"), 400, "Content-Length"),
        ("Content-Length 9 x 23", _post("/api/start", b"{}", "9" * 23), 413, "over"),
        ("two Content-Lengths", twice, 400, "Content-Length"),
        ("body shorter than Content-Length", _post("/api/start", b"{}", "100"), 400, "shorter"),
        ("chunked body", chunked, 411, "Content-Length"),
        ("%2e%2e traversal", b"GET /%2e%2e/manifest.json HTTP/1.0\r\n\r\n", 404, "not found"),
        ("%2f traversal", b"GET /videos%2f..%2f..%2fmanifest.json HTTP/1.0\r\n\r\n", 404, "not"),
        ("bad %-escape", b"GET /%zz%ff HTTP/1.0\r\n\r\n", 404, "not found"),
        ("PUT", b"PUT /api/start HTTP/1.0\r\nContent-Length: 2\r\n\r\n{}", 405, "GET, HEAD"),
        ("DELETE", b"DELETE /index.html HTTP/1.0\r\n\r\n", 405, "not allowed"),
        ("unknown method", b"FROB / HTTP/1.0\r\n\r\n", 405, "not allowed"),
        ("150 headers", f"GET / HTTP/1.0\r\n{many}\r\n".encode(), 431, "headers"),
        ("70 kB header", b"GET / HTTP/1.0\r\nX: " + b"a" * 70_000 + b"\r\n\r\n", 431, "long"),
        ("70 kB request line", b"GET /" + b"a" * 70_000 + b" HTTP/1.0\r\n\r\n", 414, "long"),
        ("garbage request line", b"HELLO\r\n\r\n", 400, "request"),
        ("bad absolute target", b"GET http://[x/ HTTP/1.0\r\n\r\n", 400, "request target"),
        ("HTTP/2.0", b"GET / HTTP/2.0\r\n\r\n", 505, "version"),
        ("Range of 5000 digits", long_range, 416, "range"),
    ]


def test_malformed_requests_get_a_json_4xx_and_the_server_goes_on(study, tmp_path):
    with serving(study.root, tmp_path / "r.jsonl", per_rater=2) as server:
        outcomes = {}
        for what, data, _, message in _bad_requests():
            got, body = _raw(server, data)
            outcomes[what] = (got, message.lower() in (body or {}).get("error", "").lower())
            # the next request is served
            assert request(server.url + "api/start", {"rater": "after"})[0] == 200, what
        expected = {what: (status, True) for what, _, status, _ in _bad_requests()}
        assert outcomes == expected
        # a request that merely closes is no error either
        socket.create_connection(server.server_address).close()
        assert request(server.url)[0] == 200


def test_an_unexpected_error_is_a_json_500_with_the_traceback_on_stderr(
    study, tmp_path, monkeypatch, capsys
):
    with serving(study.root, tmp_path / "r.jsonl", per_rater=2) as server:

        def broken(body):
            raise RuntimeError("boom")

        monkeypatch.setattr(server.store, "start", broken)
        status, body, _ = request(server.url + "api/start", {"rater": "a"})
        assert status == 500 and "internal error" in body["error"] and "boom" not in body["error"]
        assert request(server.url)[0] == 200
    err = capsys.readouterr().err
    assert "Traceback" in err and "RuntimeError: boom" in err


def test_a_stalled_client_gets_408_and_does_not_hold_the_server(study, tmp_path):
    with serving(study.root, tmp_path / "r.jsonl", per_rater=2, timeout=0.5) as server:
        assert server.request_timeout == 0.5
        tick = time.monotonic()
        stalled = [socket.create_connection(server.server_address) for _ in range(3)]
        stalled[0].sendall(_post("/api/start", b'{"rater"', "1000"))  # 8 of 1000 bytes
        stalled[1].sendall(b"POST /api/start HTTP/1.0\r\nContent-")  # headers unfinished
        # stalled[2] sends nothing at all
        assert request(server.url + "api/start", {"rater": "meanwhile"})[0] == 200
        answers = []
        for s in stalled:
            s.settimeout(5)
            with s, contextlib.suppress(ConnectionResetError):
                answers.append(b"".join(iter(lambda s=s: s.recv(65536), b"")))
        assert time.monotonic() - tick < 4  # each was closed, well before the client gave up
        assert answers[0].startswith(b"HTTP/1.0 408") and b"timed out" in answers[0]
        assert answers[1].startswith(b"HTTP/1.0 408")
        assert answers[2] == b""  # no request at all: closed without a response
        # A body trickled one byte at a time also ends at the deadline.
        with socket.create_connection(server.server_address, timeout=5) as s:
            s.sendall(_post("/api/start", b"", "1000"))
            tick = time.monotonic()
            with contextlib.suppress(OSError):
                for _ in range(20):
                    s.sendall(b" ")
                    time.sleep(0.1)
            answer = b"".join(iter(lambda: s.recv(65536), b""))
        assert answer.startswith(b"HTTP/1.0 408") and time.monotonic() - tick < 1.9
        assert request(server.url)[0] == 200


def test_the_number_of_raters_is_capped(study, tmp_path):
    ratings = tmp_path / "ratings.jsonl"
    with pytest.raises(StudyError, match="max-raters"):
        RatingStore(study, ratings, per_rater=2, max_raters=0)
    with serving(study.root, ratings, per_rater=2, max_raters=2) as server:
        url = server.url + "api/start"
        first = request(url, {"rater": "a"})[1]
        assert request(url, {"rater": ""})[0] == 200
        for rater in ("b", ""):
            status, body, _ = request(url, {"rater": rater})
            assert status == 403 and "full" in body["error"] and "2 raters" in body["error"]
        assert request(url, {"rater": "a"})[1] == first  # a known rater still comes in
    # the cap counts the raters of earlier runs
    store = RatingStore(study, ratings, per_rater=2, max_raters=3)
    store.start({"rater": "c"})
    with pytest.raises(ApiError, match="full"):
        store.start({"rater": "d"})


def test_each_start_and_play_appends_one_line_and_survives_a_restart(study, tmp_path):
    ratings = tmp_path / "ratings.jsonl"
    log = tmp_path / "ratings.jsonl.assignments.jsonl"
    store = RatingStore(study, ratings, per_rater=2, seed=0)
    before = b""
    for k in range(6):
        store.start({"rater": f"r{k}"})
        data = log.read_bytes()
        assert data.startswith(before) and data.count(b"\n") == k + 1  # one line, no rewrite
        before = data
    store.start({"rater": "r2"})  # known rater: nothing written
    seg = store.start({"rater": "r0"})["segments"][0]
    video = seg["videos"][0]["video"]
    for _ in range(2):  # a repeated report is stored once
        store.played({"rater": "r0", "segment": seg["segment"], "video": video})
    data = log.read_bytes()
    assert data.startswith(before) and data.count(b"\n") == 7
    views = {f"r{k}": store.start({"rater": f"r{k}"}) for k in range(6)}
    assert views["r0"]["segments"][0]["videos"][0]["played"] is True
    restarted = RatingStore(study, ratings, per_rater=2, seed=5)
    assert {r: restarted.start({"rater": r}) for r in views} == views
    assert restarted.counts() == store.counts()
    assert log.read_bytes() == data


def test_a_corrupt_assignment_line_is_named(study, tmp_path):
    ratings = tmp_path / "ratings.jsonl"
    store = RatingStore(study, ratings, per_rater=2, seed=0)
    store.start({"rater": "a"})
    log = tmp_path / "ratings.jsonl.assignments.jsonl"
    good = log.read_text()
    for bad in ("not json", '{"event": "assign", "rater": "b"}', "[1]",
                '{"event": "played", "rater": "nobody", "segment": "seg01", "video": "x"}',
                good.rstrip("\n")[:-5]):  # fmt: skip
        log.write_text(good + bad + "\n")
        with pytest.raises(StudyError, match=r"assignments\.jsonl, line 2"):
            RatingStore(study, ratings, per_rater=2)


def test_an_old_assignments_json_is_still_read(study, tmp_path):
    ratings = tmp_path / "ratings.jsonl"
    segments = [{"segment": s.id, "order": [v.id for v in s.videos]} for s in study.segments[:2]]
    played = {segments[0]["segment"]: {segments[0]["order"][0]: "2024-01-01T00:00:00.000+00:00"}}
    old = {"raters": {"old": {"created": "2024-01-01", "segments": segments, "played": played}}}
    legacy = tmp_path / "ratings.jsonl.assignments.json"
    legacy.write_text(json.dumps(old))
    store = RatingStore(study, ratings, per_rater=2, seed=0)
    view = store.start({"rater": "old"})
    assert [s["segment"] for s in view["segments"]] == [s.id for s in study.segments[:2]]
    assert [v["played"] for v in view["segments"][0]["videos"]] == [True, False, False]
    store.start({"rater": "new"})  # balanced against the old raters too
    new = {item["segment"] for item in store.assignments["new"]["segments"]}
    assert new <= {s.id for s in study.segments[2:]}
    assert json.loads(legacy.read_text()) == old  # never rewritten
    restarted = RatingStore(study, ratings, per_rater=2, seed=1)
    assert restarted.start({"rater": "old"}) == view
    legacy.write_text("{broken")
    with pytest.raises(StudyError, match="assignments.json"):
        RatingStore(study, ratings, per_rater=2)
