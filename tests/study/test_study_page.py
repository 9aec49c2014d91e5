"""The rating page in a real headless Chromium (Debian's, driven by Playwright): locked
questions until every video has played to its end, no skipping ahead, ratings landing in
the JSONL, a duplicate refused on the page, a malformed POST refused and not written."""

from __future__ import annotations

import json

import pytest
from helpers.study_fixtures import chromium, clips, lines, play, request, serving, tiny_study

from hmjax.study.store import read_assignments

pytestmark = pytest.mark.slow

CONDITIONS = ("C1", "C2", "C3-1")


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


def _play(page, index: int) -> None:
    play(page, index, rate=1.0)


def _locked(page) -> list[bool]:
    return page.eval_on_selector_all("fieldset.rating", "fs => fs.map(f => f.disabled)")


def test_page_locks_until_played_then_records_ratings(browser, tmp_path):
    study = tiny_study(tmp_path / "study", clips(tmp_path / "clips", CONDITIONS, 0.6), 3)
    ratings = tmp_path / "ratings.jsonl"
    manifest = json.loads((study.root / "manifest.json").read_text())
    condition_of = {v["id"]: v["condition"] for s in manifest["segments"] for v in s["videos"]}
    with serving(study.root, ratings, per_rater=2, seed=3) as server:
        page = browser.new_page()
        page.goto(server.url)
        page.fill("#rater", "tester-1")
        page.click("#start")
        page.wait_for_selector("video[data-video]")
        ids = page.eval_on_selector_all("video[data-video]", "vs => vs.map(v => v.dataset.video)")
        first = read_assignments(ratings)["tester-1"]["segments"][0]
        assert ids == first["order"]  # the server's placement
        assert not any(c in page.content() for c in CONDITIONS)
        assert _locked(page) == [True, True, True]
        assert page.is_disabled("#submit")
        assert page.eval_on_selector_all(
            "input[type=radio]", "rs => rs.every(r => r.matches(':disabled'))"
        )

        # Skipping to the end is undone, and does not count as played.
        page.evaluate(
            """() => new Promise(resolve => {
                const v = document.querySelector('video[data-video]');
                v.addEventListener('seeked', () => setTimeout(resolve, 200), {once: true});
                v.currentTime = v.duration - 0.05;
            })"""
        )
        assert page.evaluate("document.querySelector('video[data-video]').currentTime") < 0.6
        # Faster playback is undone too.
        rate = page.evaluate(
            """() => new Promise(resolve => {
                const v = document.querySelector('video[data-video]');
                v.playbackRate = 4;
                setTimeout(() => resolve(v.playbackRate), 100);
            })"""
        )
        assert rate == 1
        _play(page, 0)
        _play(page, 1)
        page.wait_for_timeout(300)
        assert _locked(page) == [True, True, True]  # two of three played: still locked
        _play(page, 2)
        page.wait_for_function(
            "() => [...document.querySelectorAll('fieldset.rating')].every(f => !f.disabled)"
        )
        # A second tab of the same rater, opened before the submission.
        other = browser.new_page()
        other.goto(server.url)
        other.fill("#rater", "tester-1")
        other.click("#start")
        other.wait_for_selector("video[data-video]")

        chosen = dict(zip(ids, (5, 3, 1), strict=True))
        for k, (vid, value) in enumerate(chosen.items()):
            assert page.is_disabled("#submit")  # until every video is rated
            page.check(f'input[name="rate-{vid}"][value="{value}"]')
            assert page.is_disabled("#submit") == (k < 2)
        page.click("#submit")
        page.wait_for_function("document.getElementById('message').textContent.includes('Saved')")
        page.wait_for_function(
            "document.getElementById('progress').textContent.includes('segment 2 of 2')"
        )
        rows = lines(ratings)
        assert [(r["video"], r["rating"], r["position"]) for r in rows] == [
            (vid, value, pos) for pos, (vid, value) in enumerate(chosen.items(), start=1)
        ]
        assert [r["condition"] for r in rows] == [condition_of[v] for v in ids]
        assert {r["rater"] for r in rows} == {"tester-1"}
        assert {r["segment"] for r in rows} == {first["segment"]}

        # The duplicate from the stale tab is refused, and the page says so.
        other.wait_for_function(
            "() => [...document.querySelectorAll('fieldset.rating')].every(f => !f.disabled)"
        )  # the server already has every video played
        for vid in ids:
            other.check(f'input[name="rate-{vid}"][value="2"]')
        other.click("#submit")
        other.wait_for_function(
            "document.getElementById('message').textContent.includes('already rated')"
        )
        assert "error" in other.get_attribute("#message", "class")
        assert len(lines(ratings)) == 3

        # A malformed POST straight to the API: refused, nothing written.
        videos = page.evaluate("current.videos.map(v => v.video)")
        bad = {"rater": "tester-1", "segment": page.evaluate("current.segment"),
               "ratings": {v: 9 for v in videos}}  # fmt: skip
        status, body, _ = request(server.url + "api/rate", bad)
        assert status == 400 and "integer from 1 to 5" in body["error"]
        assert len(lines(ratings)) == 3
        page.close()
        other.close()
