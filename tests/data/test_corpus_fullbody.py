"""Full-body corpora: splitting takes at pauses, and the BEAT, GENEA, ZEGGS, BEAT2 readers on
fixtures in their published layouts (tests/fullbody_fixtures.py)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from helpers.corpus_fixtures import head_curves, write_headpose_csv, write_iemocap, write_wav
from helpers.fullbody_fixtures import (
    BEAT_JOINTS,
    BEAT_TAKES,
    GENEA_TAKES,
    body_rotations,
    head_in_torso,
    skeleton,
    write_beat,
    write_beat2,
    write_genea,
    write_zeggs,
)

from hmjax._util.errors import BadInputError
from hmjax.data.corpus import (
    Corpus,
    SplitRule,
    Word,
    detect_layout,
    load_beat,
    load_beat2,
    load_corpus,
    load_genea,
    load_zeggs,
    split_take,
)
from hmjax.data.corpus.beat import parse_beat_name
from hmjax.data.corpus.folder import read_textgrid_words
from hmjax.data.corpus.genea import read_tsv_words
from hmjax.data.corpus.zeggs import parse_zeggs_name

# ---- split_take ------------------------------------------------------------------------


def _random_take(rng: np.random.Generator) -> tuple[list[Word], float]:
    """Words with pauses of every kind: none, short, utterance-ending, long; isolated words."""
    words, t = [], rng.uniform(0.0, 1.0)
    for i in range(int(rng.integers(1, 90))):
        length = rng.uniform(0.1, 0.6)
        words.append(Word(f"w{i}", t, t + length))
        kind = rng.choice(["none", "short", "cut", "pause", "long"], p=[0.5, 0.15, 0.1, 0.15, 0.1])
        t += (
            length
            + {
                "none": rng.uniform(0.0, 0.1),
                "short": rng.uniform(0.15, 0.5),
                "cut": rng.uniform(0.1, 0.2),
                "pause": rng.uniform(0.5, 1.0),
                "long": rng.uniform(1.0, 4.0),
            }[kind]
        )
    return words, t + rng.uniform(0.0, 1.0)


@pytest.mark.parametrize("seed", range(40))
def test_split_take_invariants(seed):
    rng = np.random.default_rng(seed)
    words, duration = _random_take(rng)
    rule = SplitRule(min_s=1.0, max_s=float(rng.choice([4.0, 8.0, 15.0])))
    split = split_take(words, duration, rule)
    # Every word lands in exactly one segment or one skipped group.
    placed = [(w.word, round(s.start_s + w.start_s, 9)) for s in split.segments for w in s.words]
    placed += [(w.word, round(w.start_s, 9)) for g in split.skipped for w in g.words]
    assert Counter(placed) == Counter((w.word, round(w.start_s, 9)) for w in words)
    previous_end = 0.0
    for seg in split.segments:
        assert rule.min_s - 1e-9 <= seg.duration_s <= rule.max_s + 1e-9
        assert previous_end - 1e-9 <= seg.start_s < seg.end_s <= duration + 1e-9
        previous_end = seg.end_s
        assert seg.words and all(
            0 <= w.start_s < w.end_s <= seg.duration_s + 1e-9 for w in seg.words
        )
        assert seg.words[0].start_s <= rule.margin_s + 1e-9  # a little margin, no more
        assert seg.duration_s - max(w.end_s for w in seg.words) <= rule.margin_s + 1e-9
        # Cuts fall inside pauses: no word of the take straddles a segment boundary.
        for bound in (seg.start_s, seg.end_s):
            assert not any(w.start_s < bound - 1e-9 and w.end_s > bound + 1e-9 for w in words)
        # A pause of join_pause_s or more never lies inside a segment.
        absolute = sorted(seg.start_s + w.start_s for w in seg.words)
        ends = sorted(seg.start_s + w.end_s for w in seg.words)
        assert all(b - a < rule.join_pause_s for a, b in zip(ends[:-1], absolute[1:], strict=True))
    for group in split.skipped:
        assert group.reason and group.words


def test_split_prefers_the_longest_pause():
    # 19 s of speech, 0.05 s between words, except a 0.2 s pause near 6.5 s and a 0.3 s one
    # near 12.7 s: too long for max_s = 15, cut once, at the longer pause.
    words = []
    for i in range(38):
        start = 0.5 + 0.5 * i + (0.15 if i > 11 else 0.0) + (0.25 if i > 23 else 0.0)
        words.append(Word("la", start, start + 0.45))
    split = split_take(words, 20.35)
    assert len(split.segments) == 2 and not split.skipped
    cut = split.segments[0].end_s
    assert 12.6 < cut < 12.9  # in the 0.3 s pause, not the 0.2 s one
    assert split.segments[1].start_s == pytest.approx(cut)  # mid-pause: shorter than 2 margins


def test_isolated_short_word_is_reported_not_lost():
    words = [Word("hello", 0.5, 0.9), Word("there", 0.95, 1.6), Word("okay", 4.0, 4.4)]
    words += [Word("see", 7.0, 7.4), Word("you", 7.45, 8.2)]
    split = split_take(words, 9.0)
    assert [tuple(w.word for w in s.words) for s in split.segments] == [
        ("hello", "there"),
        ("see", "you"),
    ]
    (skipped,) = split.skipped
    assert [w.word for w in skipped.words] == ["okay"]
    assert "too short" in skipped.reason and skipped.start_s == pytest.approx(3.8)
    # Margins: 0.2 s around the words when the pauses are long.
    assert split.segments[0].start_s == pytest.approx(0.3)
    assert split.segments[0].end_s == pytest.approx(1.8)
    assert split.segments[1].words[0] == Word("see", pytest.approx(0.2), pytest.approx(0.6))


def test_short_piece_joins_its_neighbour_across_the_shorter_pause():
    # "yes" ends an utterance (0.6 s pause) but cannot stand alone: joined to the right,
    # across the shorter of its two pauses (0.6 s < 0.8 s).
    words = [Word("first", 0.3, 2.0), Word("yes", 2.8, 3.1), Word("second", 3.7, 5.5)]
    split = split_take(words, 6.0)
    assert [[w.word for w in s.words] for s in split.segments] == [["first"], ["yes", "second"]]
    assert not split.skipped


def test_continuous_speech_too_long_is_reported():
    words = [Word(f"w{i}", 0.2 + 0.5 * i, 0.2 + 0.5 * i + 0.48) for i in range(40)]  # 20 s
    split = split_take(words, 21.0, max_s=15.0)
    assert not split.segments
    (skipped,) = split.skipped
    assert len(skipped.words) == 40 and "no pause" in skipped.reason


def test_bad_words_are_reported_and_bad_rules_refused():
    words = [Word("ok", 1.0, 1.0), Word("late", 9.5, 10.5), Word("fine", 0.5, 2.0)]
    split = split_take(words, 10.0)
    reasons = {w.words[0].word: w.reason for w in split.skipped}
    assert reasons["ok"] == "word without duration"
    assert "outside the take" in reasons["late"]
    assert [w.word for w in split.segments[0].words] == ["fine"]
    with pytest.raises(ValueError, match="min_s < max_s"):
        split_take(words, 10.0, min_s=5.0, max_s=2.0)
    with pytest.raises(ValueError, match="min_pause_s"):
        split_take(words, 10.0, pause_s=2.0, join_pause_s=1.0)
    with pytest.raises(ValueError, match="duration_s"):
        split_take(words, float("nan"))


# ---- names and transcripts ----------------------------------------------------------------


def test_beat_and_zeggs_names():
    assert parse_beat_name("1_wayne_0_65_72").emotion == "happiness"
    assert parse_beat_name("1_wayne_0_64_65").emotion is None  # spans two emotions
    assert parse_beat_name("12_zhao_1_3_3").emotion == "neutral"  # conversation
    name = parse_beat_name("2_scott_0_111_111")
    assert (name.speaker, name.scenario, name.language, name.emotion) == (
        "2_scott",
        "speech",
        "english",
        "disgust",
    )
    assert parse_beat_name("scott_0_1_1") is None
    z = parse_zeggs_name("001_Neutral_0_mirror_x_0_9")
    assert (z.take, z.style, z.mirrored, z.stretch) == ("001_Neutral_0", "Neutral", True, 0.9)
    assert parse_zeggs_name("067_Speech_2_x_1_0").stretch == 1.0


def test_tsv_words(tmp_path):
    path = tmp_path / "t.tsv"
    path.write_text("0.5\t1.0\tHello,\n1.0\t2.0\tyou know\n\n2.5\t3.0\t...\n")
    words = read_tsv_words(path)
    assert [w.word for w in words] == ["Hello", "you", "know"]
    assert words[1].start_s == 1.0 and words[2].end_s == 2.0
    assert words[1].end_s == pytest.approx(1.0 + 3 / 7)  # shared by letters: 3 and 4
    path.write_text("0.5\t1.0\tfine\n1.0\tlater\n")
    with pytest.raises(BadInputError, match="line 2") as err:
        read_tsv_words(path)
    assert str(path) in str(err.value)


# ---- readers on the fixtures --------------------------------------------------------------

WRITERS = {"beat": write_beat, "genea": write_genea, "zeggs": write_zeggs, "beat2": write_beat2}
LOADERS = {"beat": load_beat, "genea": load_genea, "zeggs": load_zeggs, "beat2": load_beat2}


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory):
    return {name: write(tmp_path_factory.mktemp(name)) for name, write in WRITERS.items()}


@pytest.fixture(scope="module")
def corpora(fixtures):
    return {name: LOADERS[name](fx.root, progress=False) for name, fx in fixtures.items()}


def _take_of(utt_id: str) -> str:
    return utt_id.rsplit("_", 1)[0]


def _take_words(layout: str, utt) -> tuple[Word, ...]:
    """The take's words, read straight from its transcript file."""
    wav = Path(utt.wav_path)
    if layout == "genea":
        return read_tsv_words(wav.parents[1] / "tsv" / f"{wav.stem}.tsv")
    if layout == "beat2":
        return read_textgrid_words(wav.parents[1] / "textgrid" / f"{wav.stem}.TextGrid")
    if wav.with_suffix(".tsv").is_file():
        return read_tsv_words(wav.with_suffix(".tsv"))
    return read_textgrid_words(wav.with_suffix(".TextGrid"))


def test_detect_layout(fixtures, tmp_path):
    for name, fx in fixtures.items():
        assert detect_layout(fx.root) == name
    # The release folders themselves, too.
    assert detect_layout(fixtures["beat"].root / "beat_english_v0.2.1") == "beat"
    assert detect_layout(fixtures["genea"].root / "genea2023_dataset") == "genea"
    assert detect_layout(fixtures["zeggs"].root / "data" / "clean") == "zeggs"
    assert detect_layout(fixtures["beat2"].root / "BEAT2" / "beat_english_v2.0.0") == "beat2"
    # IEMOCAP and folder corpora are detected as before.
    assert detect_layout(write_iemocap(tmp_path / "iemocap")) == "iemocap"
    folder = tmp_path / "folder"
    folder.mkdir()
    write_wav(folder / "001_Neutral_0.wav", np.zeros(10))  # a ZEGGS-like name, no _x_ suffix
    write_headpose_csv(folder / "001_Neutral_0.headpose.csv", head_curves(10, 25.0))
    assert detect_layout(folder) == "folder"
    assert detect_layout(tmp_path / "nowhere") == "folder"


@pytest.mark.parametrize("layout", list(WRITERS))
def test_counts_and_exclusion_reasons(layout, fixtures, corpora):
    fx, corpus = fixtures[layout], corpora[layout]
    assert corpus.layout == layout and len(corpus) == fx.kept
    assert len(corpus.excluded) == sum(fx.excluded.values())
    for fragment, count in fx.excluded.items():
        found = [e for e in corpus.excluded if fragment in e.reason]
        assert len(found) == count, (fragment, corpus.summary())
    assert 55 <= corpus.duration_s <= 100  # enough speech for the quick experiment
    assert all(2.0 <= u.duration_s <= 8.0 for u in corpus)
    again = load_corpus(fx.root, progress=False)
    assert again.layout == layout and again.ids == corpus.ids


def test_beat_speakers_sessions_emotions(corpora):
    corpus = corpora["beat"]
    assert corpus.speakers == ("2_scott", "4_lawrence", "6_carla")
    assert all(u.session == u.speaker and u.gender is None for u in corpus)
    emotions = {_take_of(u.id): u.emotion for u in corpus}
    assert emotions == {
        "2_scott_0_65_65": "happiness",
        "2_scott_1_1_1": "neutral",
        "2_scott_0_66_66": "happiness",  # its second utterance: the gap is in the first
        "4_lawrence_0_73_73": "anger",
        "4_lawrence_1_3_3": "neutral",
        "6_carla_0_3_3": "neutral",
        "6_carla_1_2_2": "neutral",
    }
    assert {u.head_format for u in corpus} == {"bvh"}
    assert corpus["2_scott_0_65_65_000"].head_options["joint"] == "Head"
    assert [t for t, *_ in BEAT_TAKES if t not in emotions] == ["4_lawrence_0_74_74"]
    gap = [e for e in corpus.excluded if "motion gap too long" in e.reason]
    assert [e.item for e in gap] == ["2_scott_0_66_66_000"] and "2_scott_0_66_66_001" in corpus


def test_genea_speakers_and_main_agent_only(corpora):
    corpus = corpora["genea"]
    assert corpus.speakers == ("12", "17", "25")
    assert all(u.session == u.speaker and "main-agent" in str(u.wav_path) for u in corpus)
    speaker_of = {f"{s}_2023_v0_{n}_main-agent": str(m) for s, n, m, *_ in GENEA_TAKES}
    assert all(speaker_of[_take_of(u.id)] == u.speaker for u in corpus)
    assert not any("interloctr" in e.item for e in corpus.excluded)


def test_zeggs_one_speaker_sessions_are_takes(fixtures, corpora):
    corpus = corpora["zeggs"]
    assert corpus.speakers == ("zeggs",) and {u.gender for u in corpus} == {"F"}
    assert corpus.sessions == ("001_Neutral_0", "006_Sad_0", "011_Happy_0")
    assert {u.emotion for u in corpus} == {"Neutral", "Sad", "Happy"}
    by_style = load_zeggs(fixtures["zeggs"].root, session_by="style", progress=False)
    assert by_style.sessions == ("Happy", "Neutral", "Sad")


def test_beat2_speakers_emotions_and_splits(fixtures, corpora):
    corpus = corpora["beat2"]
    assert corpus.speakers == ("1_wayne", "3_solomon", "5_stewart")
    assert {u.head_format for u in corpus} == {"smplx"}
    emotions = {_take_of(u.id): u.emotion for u in corpus}
    assert emotions["1_wayne_0_103_103"] == "fear" and emotions["3_solomon_0_81_81"] == "sadness"
    assert emotions["3_solomon_1_2_2"] == "neutral"
    train = load_beat2(fixtures["beat2"].root, split_types=["train"], progress=False)
    assert {_take_of(u.id) for u in train} == {"1_wayne_0_1_1", "3_solomon_0_81_81"}
    reasons = dict(train.excluded)
    assert "split 'test' not selected" in reasons["1_wayne_0_103_103"]


def test_reader_selections(fixtures):
    beat = load_beat(fixtures["beat"].root, speakers=[4], recording_types=[0], progress=False)
    assert {_take_of(u.id) for u in beat} == {"4_lawrence_0_73_73"}
    assert (
        "recording type 1 (english conversation) not selected"
        in dict(beat.excluded)["4_lawrence_1_3_3"]
    )
    val = load_genea(fixtures["genea"].root, splits=["val"], progress=False)
    assert {u.speaker for u in val} == {"17"} and len(val) == 3
    with pytest.raises(ValueError, match="unknown GENEA split"):
        load_genea(fixtures["genea"].root, splits=["dev"])
    with pytest.raises(FileNotFoundError):
        load_beat(fixtures["genea"].root)


def test_genea_2022_layout(fixtures, tmp_path):
    # 2022: dataset_v1/<split>/{bvh,wav,tsv}/<split>_2022_v1_<NNN>.* and <split>_metadata.csv
    # (one speaker per file); same files as the 2023 fixture's first main-agent take.
    source = fixtures["genea"].root / "genea2023_dataset" / "trn" / "main-agent"
    split = tmp_path / "dataset_v1" / "trn"
    for kind in ("bvh", "wav", "tsv"):
        (split / kind).mkdir(parents=True)
        data = (source / kind / f"trn_2023_v0_000_main-agent.{kind}").read_bytes()
        (split / kind / f"trn_2022_v1_000.{kind}").write_bytes(data)
    (split / "trn_metadata.csv").write_text("trn_2022_v1_000,fingers_incl,12\n")
    assert detect_layout(tmp_path) == "genea"
    corpus = load_genea(tmp_path, progress=False)
    assert corpus.ids == tuple(f"trn_2022_v1_000_{k:03d}" for k in range(4))
    assert corpus.speakers == ("12",) and not corpus.excluded


@pytest.mark.parametrize("layout", list(WRITERS))
def test_segments_words_and_bounds(layout, corpora):
    corpus = corpora[layout]
    by_take: dict[str, list] = {}
    for u in corpus:
        by_take.setdefault(_take_of(u.id), []).append(u)
    for take, utts in by_take.items():
        words = _take_words(layout, utts[0])
        placed = []
        previous_end = 0.0
        first = 1 if take == "2_scott_0_66_66" else 0  # utterance 000 has a motion gap
        for k, u in enumerate(utts, start=first):
            assert u.id == f"{take}_{k:03d}"
            assert previous_end - 1e-6 <= u.start_s < u.end_s
            previous_end = u.end_s
            assert u.duration_s == pytest.approx(u.end_s - u.start_s, abs=0.02)
            assert u.transcript == " ".join(w.word for w in u.words)
            for w in u.words:  # relative to the segment, inside it
                assert 0 <= w.start_s < w.end_s <= u.duration_s + 0.01
                placed.append((w.word, round(u.start_s + w.start_s, 4)))
            for bound in (u.start_s, u.end_s):  # cut in a pause
                assert not any(w.start_s < bound < w.end_s for w in words)
        if first:  # what is kept lies after the gap (2-3 s)
            assert utts[0].start_s >= 3.0
            words = [w for w in words if w.start_s >= utts[0].start_s]
        skipped = 1 if take == "6_carla_1_2_2" else 0  # the isolated "okay"
        assert len(placed) == len(words) - skipped
        assert Counter(placed) <= Counter((w.word, round(w.start_s, 4)) for w in words)


@pytest.mark.parametrize("layout", list(WRITERS))
def test_head_is_the_known_rotation_in_the_torso(layout, fixtures, corpora):
    corpus = corpora[layout]
    if layout == "zeggs":  # the mirrored take too: yaw and roll change sign
        corpus = load_zeggs(fixtures["zeggs"].root, include_mirrored=True, progress=False)
        assert sum("mirror" in u.id for u in corpus) == 6  # words of the take it mirrors
    tolerance = 1e-3 if layout == "beat" else 0.02  # 120 fps source, or resampled to 120
    for u in corpus:
        t = u.start_s + np.arange(u.num_frames) / 120.0
        expected = head_in_torso(t) * (np.array([1.0, -1.0, -1.0]) if "mirror" in u.id else 1.0)
        np.testing.assert_allclose(u.head, expected, atol=tolerance, err_msg=u.id)


def test_the_fixture_torso_and_neck_move_so_the_head_test_has_power():
    # World-space head = hips * spine * neck * head: the fixtures' torso turns it by up to
    # 25 deg, and the head joint's own rotation lacks the neck's share; a reader that took
    # either for the head-in-torso rotation would fail the test above.
    t = np.arange(0, 20, 0.1)
    joints = skeleton(BEAT_JOINTS)
    local = body_rotations(joints, BEAT_JOINTS, t)
    world = local["Hips"] * local["Spine"] * local["Neck"] * local["Head"]
    in_torso = local["Neck"] * local["Head"]

    def angles(r):
        return r.as_euler("ZYX", degrees=True)[:, [2, 1, 0]]

    np.testing.assert_allclose(angles(in_torso), head_in_torso(t), atol=1e-9)
    assert np.abs(angles(world) - head_in_torso(t)).max() > 10
    assert np.abs(angles(local["Head"]) - head_in_torso(t)).max() > 2


def test_manifest_round_trip_keeps_segments(corpora, tmp_path):
    corpus = corpora["beat"]
    back = Corpus.from_parquet(corpus.to_parquet(tmp_path / "beat.parquet"))
    assert back.ids == corpus.ids and back.excluded == corpus.excluded
    u, v = corpus[3], back[3]
    assert (v.start_s, v.end_s, v.words) == (u.start_s, u.end_s, u.words)
    np.testing.assert_allclose(v.head, u.head)  # reloaded from the take's segment


@pytest.mark.parametrize(
    "layout,sessions",
    [
        ("beat", ["4_lawrence"]),
        ("beat2", ["3_solomon", "5_stewart"]),
        ("genea", ["17"]),
        ("zeggs", ["006_Sad_0"]),  # a take
    ],
)
def test_sessions_keep_only_those_speakers_or_takes(layout, sessions, fixtures, corpora):
    full = corpora[layout]
    part = load_corpus(fixtures[layout].root, sessions=sessions, progress=False)
    assert part.layout == layout and part.sessions == tuple(sessions)
    assert part.ids == tuple(u.id for u in full if u.session in set(sessions))
