"""Subtitle and transcript readers (hmjax.data.formats.subtitles) on small files of each format."""

from __future__ import annotations

import pytest

from hmjax._util.errors import BadInputError
from hmjax.data.formats.subtitles import (
    Cue,
    clean_cue_text,
    parse_srt,
    read_plain_transcript,
    read_subtitles,
)

SRT = (
    "1\n"
    "00:00:01,000 --> 00:00:02,500\n"
    "Hello <i>there</i>,\n"
    "my friend.\n"
    "\n"
    "2\n"
    "00:00:03,250 --> 00:01:04,005\n"
    '{\\an8}<font color="#ff0000">Fish &amp; chips</font>\n'
    "\n"
    "3\n"
    "01:00:00,000 --> 01:00:00,100\n"
    "\n"
)

VTT = (
    "WEBVTT - a title\n"
    "Kind: captions\n"
    "\n"
    "NOTE this is a comment\n"
    "spanning two lines\n"
    "\n"
    "STYLE\n"
    "::cue { color: red }\n"
    "\n"
    "intro\n"
    "00:01.000 --> 00:02.000 align:start position:10%\n"
    "<v Roger>Good <00:01.500><c.yellow>morning</c></v>\n"
    "\n"
    "01:02:03.040 --> 01:02:04.000\n"
    "second&nbsp;cue\n"
    "line two\n"
)


def test_srt_timing_multiline_and_tags(tmp_path):
    path = tmp_path / "a.srt"
    path.write_text(SRT)
    cues = read_subtitles(path)
    # The third cue has no text: left out.
    assert cues == [
        Cue(1.0, 2.5, "Hello there, my friend."),
        Cue(3.25, 64.005, "Fish & chips"),
    ]


def test_srt_with_bom_and_crlf(tmp_path):
    path = tmp_path / "b.srt"
    path.write_bytes(b"\xef\xbb\xbf" + SRT.replace("\n", "\r\n").encode())
    assert read_subtitles(path) == read_subtitles(_write(tmp_path / "c.srt", SRT))


def test_vtt_blocks_settings_voice_and_karaoke_tags(tmp_path):
    cues = read_subtitles(_write(tmp_path / "a.vtt", VTT))
    assert cues == [
        Cue(1.0, 2.0, "Good morning"),
        Cue(3723.04, 3724.0, "second cue line two"),
    ]


def test_vtt_with_bom(tmp_path):
    path = tmp_path / "b.vtt"
    path.write_bytes("\ufeff".encode() + VTT.encode())
    assert len(read_subtitles(path)) == 2


def test_srt_file_holding_webvtt_is_read_as_webvtt(tmp_path):
    assert read_subtitles(_write(tmp_path / "x.srt", VTT))[0] == Cue(1.0, 2.0, "Good morning")


def test_plain_transcript(tmp_path):
    path = tmp_path / "t.txt"
    path.write_bytes(b"\xef\xbb\xbf  Hello\r\nworld,  again.\n")
    assert read_plain_transcript(path) == "Hello world, again."


@pytest.mark.parametrize(
    "text, problem",
    [
        ("1\n00:00:01,000 -> 00:00:02,000\nhi\n", "without a timing line"),
        ("1\n00:00:0x,000 --> 00:00:02,000\nhi\n", "bad cue timing"),
        ("1\n00:00:03,000 --> 00:00:02,000\nhi\n", "ends before it starts"),
        ("", "no subtitle cue"),
    ],
)
def test_bad_srt(tmp_path, text, problem):
    path = _write(tmp_path / "bad.srt", text)
    with pytest.raises(BadInputError, match=problem) as err:
        read_subtitles(path)
    assert err.value.path == path


def test_bad_files(tmp_path):
    with pytest.raises(BadInputError, match="missing file"):
        read_subtitles(tmp_path / "none.srt")
    with pytest.raises(BadInputError, match="WEBVTT"):
        read_subtitles(_write(tmp_path / "a.vtt", "00:01.000 --> 00:02.000\nhi\n"))
    with pytest.raises(BadInputError, match="not a subtitle file"):
        read_subtitles(_write(tmp_path / "a.ass", "x"))
    with pytest.raises(BadInputError, match="empty transcript"):
        read_plain_transcript(_write(tmp_path / "e.txt", " \n<i></i>\n"))


def test_clean_cue_text_and_parse_without_path():
    assert clean_cue_text("a<br/>b\n  c &lt;d&gt;") == "ab c <d>"
    assert parse_srt("7\n00:00:00.5 --> 00:00:01.25\nx\n") == [Cue(0.5, 1.25, "x")]


def _write(path, text):
    path.write_text(text)
    return path
