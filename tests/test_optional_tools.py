"""The tools-absent path, exercised on every machine: with each optional tool hidden from
PATH, a test that needs it skips naming the tool and its install command (a user's
``make test``), and fails under CI, which must have installed it."""

from __future__ import annotations

import pytest
from helpers.optional_tools import INSTALL, missing, need

from hmjax.data.tts import festival, marytts


@pytest.fixture
def no_tools(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty folder: nothing is found


@pytest.mark.parametrize("tool", sorted(INSTALL))
def test_missing_tool_skips_with_its_install_command(no_tools, monkeypatch, tool):
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match=f"{tool} is not installed .*apt-get install"):
        need(tool)


@pytest.mark.parametrize("tool", sorted(INSTALL))
def test_missing_tool_fails_under_ci(no_tools, monkeypatch, tool):
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match=f"CI must provide this: {tool}"):
        need(tool)


@pytest.mark.parametrize(
    "reason, tool",
    [(festival.available, "festival"), (marytts.server_available, "java")],
    ids=["festival", "marytts"],
)
def test_engine_reasons_name_the_tool_and_how_to_install_it(no_tools, monkeypatch, reason, tool):
    monkeypatch.delenv("CI", raising=False)
    text = reason()
    assert text is not None and tool in text and "apt-get install" in text
    with pytest.raises(pytest.skip.Exception, match=tool):
        missing(text)


def test_nothing_missing_is_no_skip():
    try:
        result = missing(None)
    except pytest.skip.Exception:  # a skip would hide itself as this test's outcome
        pytest.fail("missing(None) skipped although nothing is missing")
    assert result is None
