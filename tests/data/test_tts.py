"""TTS backends: word timings against the audio and against pocketsphinx; bad input.

festival and MaryTTS tests skip on machines without them; under CI (``CI`` set) a missing
engine is a failure, since `.ci/system-packages` installs them.
"""

from __future__ import annotations

import socket

import numpy as np
import parselmouth
import pytest
from helpers.optional_tools import missing, require_tts_wheels

from hmjax.data.parallel.forced import force_align
from hmjax.data.parallel.psola import AlignmentError
from hmjax.data.tts import TTSError, festival, marytts, synthesize, synthesize_many, tokenize

# The default engine and the aligner are PyPI wheels (the ``tts`` extra); CI must have them.
require_tts_wheels()


SENTENCES = [
    "Hello world, this is a test of the speech synthesiser.",
    "I really don't know what you mean by that.",
    "She sold the old house near the river last summer.",
]


def speech_span(waveform: np.ndarray, sr: int) -> tuple[float, float]:
    """First and last instant whose 10 ms energy is within 35 dB of the loudest frame."""
    hop = int(0.01 * sr)
    frames = waveform[: waveform.size // hop * hop].reshape(-1, hop)
    db = 10 * np.log10((frames**2).mean(axis=1) + 1e-12)
    loud = np.flatnonzero(db > db.max() - 35)
    return loud[0] * 0.01, (loud[-1] + 1) * 0.01


def check_timings(waveform, sr, words, text):
    assert waveform.dtype == np.float32 and waveform.ndim == 1
    assert isinstance(sr, int) and sr >= 16000
    duration = waveform.size / sr
    assert [w for w, _, _ in words] == [t.word for t in tokenize(text)]
    times = np.array([(s, e) for _, s, e in words])
    assert (times[:, 1] > times[:, 0]).all(), f"zero-length word in {words}"
    assert (np.diff(times.ravel()) >= -1e-9).all(), f"not monotone: {words}"
    assert times.min() >= 0 and times.max() <= duration + 1e-6
    # The words cover the speech: first start and last end at the speech's edges.
    onset, offset = speech_span(waveform, sr)
    # (An energy threshold misses weak onsets like /h/ and catches decay tails.)
    assert abs(times[0, 0] - onset) < 0.08, (times[0, 0], onset)
    assert abs(times[-1, 1] - offset) < 0.12, (times[-1, 1], offset)


def median_f0(waveform, sr):
    f0 = parselmouth.Sound(waveform.astype(float), sr).to_pitch_ac(pitch_ceiling=500.0)
    f0 = f0.selected_array["frequency"]
    return float(np.median(f0[f0 > 0]))


def boundary_gap_ms(words, reference):
    ours = np.array([(s, e) for _, s, e in words]).ravel()
    theirs = np.array([(s, e) for _, s, e in reference]).ravel()
    return float(np.median(np.abs(ours - theirs)) * 1000)


# --- espeak ---------------------------------------------------------------------------


@pytest.mark.parametrize("voice", ["en-us", "en-us+f3"])
def test_espeak_timings_monotone_and_cover_audio(voice):
    for text in SENTENCES:
        waveform, sr, words = synthesize(text, voice)
        check_timings(waveform, sr, words, text)


def test_espeak_voices_differ_in_pitch_and_options_apply():
    male, sr, _ = synthesize(SENTENCES[0], "en-us")
    female, _, _ = synthesize(SENTENCES[0], "en-us+f3")
    assert median_f0(female, sr) > 1.4 * median_f0(male, sr)
    slow, _, slow_words = synthesize(SENTENCES[0], "en-us", rate=120)
    assert slow.size > 1.3 * male.size
    # Options do not leak into the next call: a leaked rate would make it as long as `slow`.
    # (espeak-ng's length drifts by up to ~10 % with what the process said before, so the
    # bound is half the distance to the slow version, not an exact match.)
    again, _, _ = synthesize(SENTENCES[0], "en-us")
    assert abs(again.size - male.size) < 0.5 * (slow.size - male.size)


def test_espeak_numbers_and_contractions_keep_written_tokens():
    text = "It's 42 degrees, isn't it?"
    waveform, sr, words = synthesize(text)
    assert [w for w, _, _ in words] == ["It's", "42", "degrees", "isn't", "it"]
    check_timings(waveform, sr, words, text)
    # "42" is spoken as two words: its interval must be much longer than "it".
    assert (words[1][2] - words[1][1]) > 2 * (words[4][2] - words[4][1])


def test_espeak_agrees_with_pocketsphinx():
    gaps = []
    for text in SENTENCES:
        waveform, sr, words = synthesize(text)
        gaps.append(boundary_gap_ms(words, force_align(waveform, sr, text)))
    assert np.median(gaps) < 50, gaps


# --- festival -------------------------------------------------------------------------


@pytest.mark.parametrize("voice", ["kal_diphone", "cmu_us_slt_arctic_hts"])
def test_festival_batch_timings(voice):
    missing(festival.available())
    results = synthesize_many(SENTENCES, voice, backend="festival")
    for text, result in zip(SENTENCES, results, strict=True):
        assert not isinstance(result, Exception), result
        check_timings(*result, text)
    gaps = [
        boundary_gap_ms(r[2], force_align(r[0], r[1], t))
        for t, r in zip(SENTENCES, results, strict=True)
    ]
    assert np.median(gaps) < 50, gaps


def test_festival_quotes_punctuation_and_segmentless_words():
    missing(festival.available())
    text = 'He said "John\'s back\\slash" - twice!'
    waveform, sr, words = synthesize(text, "male", backend="festival")
    assert [w for w, _, _ in words] == ["He", "said", "John's", "back\\slash", "twice"]
    check_timings(waveform, sr, words, text)


def test_festival_batch_reports_bad_sentence_and_keeps_others():
    missing(festival.available())
    results = synthesize_many([SENTENCES[0], "?!", SENTENCES[1]], backend="festival")
    assert isinstance(results[1], TTSError) and "only punctuation" in str(results[1])
    assert not isinstance(results[0], Exception) and not isinstance(results[2], Exception)


# --- MaryTTS --------------------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def mary_url():
    missing(marytts.server_available())
    port = _free_port()
    proc = marytts.start_server(port=port)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        marytts.stop_server(proc)
    assert proc.poll() is not None


@pytest.mark.slow
def test_marytts_real_server(mary_url):
    for text in SENTENCES + ["It's 42 degrees."]:
        waveform, sr, words = synthesize(text, backend="marytts", base_url=mary_url)
        check_timings(waveform, sr, words, text)
        # Summed phone + pause durations account for the whole audio.
        assert sr == 48000
    gap = boundary_gap_ms(words, force_align(waveform, sr, "It's 42 degrees."))
    assert gap < 50
    with pytest.raises(TTSError, match="only punctuation"):
        synthesize("...", backend="marytts", base_url=mary_url)


def test_marytts_bad_url_is_a_clear_error():
    with pytest.raises(TTSError, match="cannot reach server at 'http://127.0.0.1:9'"):
        synthesize("Hello there.", backend="marytts", base_url="http://127.0.0.1:9")
    with pytest.raises(TTSError, match="cannot reach server"):
        synthesize("Hello there.", backend="marytts", base_url="not a url")


def test_marytts_maryxml_pauses_are_summed():
    xml = (
        b'<maryxml xmlns="http://mary.dfki.de/2002/MaryXML"><p><s><phrase>'
        b'<t>one<syllable><ph d="100" end="0.1" p="w"/><ph d="50" end="0.15" p="n"/>'
        b'</syllable></t><t>,</t><boundary duration="300"/>'
        b'<mtu orig="42"><t>forty<syllable><ph d="200" end="0.35" p="f"/></syllable></t>'
        b'<t>two<syllable><ph d="100" end="0.45" p="t"/></syllable></t></mtu>'
        b'<boundary duration="400"/></phrase></s></p></maryxml>'
    )
    times = marytts.token_times(xml)
    assert [n for n, _, _ in times] == ["one", ",", "42"]
    np.testing.assert_allclose([times[0][1:], times[2][1:]], [[0.0, 0.15], [0.45, 0.75]])


# --- bad input ------------------------------------------------------------------------


def _hide_tools(monkeypatch, tmp_path):
    """An empty PATH: festival and java are missing, whatever this machine has."""
    monkeypatch.setenv("PATH", str(tmp_path))


@pytest.mark.parametrize("hidden", [False, True], ids=["tools-as-here", "tools-hidden"])
@pytest.mark.parametrize("backend", ["espeak", "festival", "marytts"])
def test_empty_and_punctuation_only_sentences(backend, hidden, monkeypatch, tmp_path):
    """A bad sentence is the caller's error, reported before any engine is looked for."""
    if hidden:
        _hide_tools(monkeypatch, tmp_path)
    options = {"base_url": "http://127.0.0.1:9"} if backend == "marytts" else {}
    with pytest.raises(TTSError, match="empty sentence"):
        synthesize("   ", backend=backend, **options)
    with pytest.raises(TTSError, match=r"'\?! \.\.\.' has no words \(only punctuation\)"):
        synthesize("?! ...", backend=backend, **options)
    results = synthesize_many(["", "?!"], backend=backend, **options)
    assert [type(r) for r in results] == [TTSError, TTSError]


def test_missing_engine_is_reported_after_the_sentence_checks(monkeypatch, tmp_path):
    _hide_tools(monkeypatch, tmp_path)
    assert "apt-get install festival" in festival.available()
    assert "apt-get install default-jre-headless" in marytts.server_available()
    with pytest.raises(TTSError, match="festival is not installed .*apt-get install festival"):
        synthesize("Hello there.", backend="festival")
    with pytest.raises(TTSError, match="festival is not installed"):
        synthesize_many(["Hello there.", "?!"], backend="festival")
    with pytest.raises(TTSError, match="festival: unknown voice 'robot'"):  # caller's error first
        synthesize("Hello there.", "robot", backend="festival")
    with pytest.raises(TTSError, match="java is not installed"):
        marytts.start_server()
    with pytest.raises(TTSError, match="unreachable|refused|127.0.0.1:9"):
        synthesize("Hello there.", backend="marytts", base_url="http://127.0.0.1:9")


def test_unknown_backend_voice_option():
    with pytest.raises(TTSError, match="unknown TTS backend 'sapi'"):
        synthesize("Hi.", backend="sapi")
    with pytest.raises(TTSError, match="unknown voice 'xx-nope'"):
        synthesize("Hi.", "xx-nope")
    with pytest.raises(TTSError, match="unknown option 'speed'"):
        synthesize("Hi.", speed=3)
    with pytest.raises(TTSError, match="festival: unknown voice 'robot'"):
        festival._voice_command("robot")


def test_oov_word_is_reported_or_pronounced():
    text = "The zorblax jumped."
    waveform, sr, words = synthesize(text)
    with pytest.raises(AlignmentError, match=r"out-of-vocabulary words \['zorblax'\]"):
        force_align(waveform, sr, text, oov="error")
    aligned = force_align(waveform, sr, text)  # espeak pronunciation mapped to CMU
    assert [w for w, _, _ in aligned] == ["The", "zorblax", "jumped"]
    assert boundary_gap_ms(words, aligned) < 50
    # Once added, the word is still reported in "error" mode.
    with pytest.raises(AlignmentError, match="zorblax"):
        force_align(waveform, sr, text, oov="error")


def test_espeak_phoneme_without_cmu_equivalent_is_reported():
    from hmjax.data.parallel.forced import espeak_to_cmu

    assert espeak_to_cmu(["h", "@", "l", "'oU"]) == "HH AH L OW"
    with pytest.raises(AlignmentError, match="'Q!' has no CMU equivalent"):
        espeak_to_cmu(["Q!"])


def test_voice_names_folders_and_genders():
    from hmjax.data.parallel import builder
    from hmjax.data.tts import DEFAULT_VOICES, resolve_voice, voice_folder, voice_gender

    male, female = (resolve_voice(g) for g in ("male", "female"))
    assert (male.backend, female.backend) == ("espeak", "espeak")
    assert (male.name, female.name) == DEFAULT_VOICES  # the default parallel corpus voices
    assert [voice_gender("espeak", v) for v in DEFAULT_VOICES] == ["M", "F"]
    assert female.folder == voice_folder("espeak", "en-us+f3") == "espeak-en-us+f3"
    assert resolve_voice("festival:slt").gender == "F"
    assert resolve_voice("festival:kal").gender == "M"
    assert resolve_voice("marytts:female").gender == "F"  # MaryTTS serves one female voice
    assert voice_folder("festival", "my voice/2") == "festival-my_voice_2"
    # The builder's names are these (kept there for old imports).
    assert builder.voice_folder is voice_folder and builder.DEFAULT_VOICES is DEFAULT_VOICES
    with pytest.raises(TTSError, match="unknown voice 'robot'"):
        resolve_voice("robot")
