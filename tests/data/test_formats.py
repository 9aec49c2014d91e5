"""File formats (hmjax.data.formats): head-pose CSV, TextGrid word tier, speakers.csv, file
names."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from praatio import textgrid

from hmjax._util.errors import BadInputError
from hmjax.data.formats import (
    read_headpose_csv,
    read_speakers,
    read_word_tier,
    safe_name,
    write_headpose_csv,
    write_speakers,
    write_word_tier,
)


def _angles(n: int, seed: int = 0) -> np.ndarray:
    t = np.arange(n) / 120.0
    rng = np.random.default_rng(seed)
    return np.stack([5 * np.sin(3 * t), 20 * np.cos(t), 3 * t], axis=1) + rng.normal(0, 0.1, (n, 3))


def test_headpose_csv_round_trip(tmp_path):
    angles = _angles(300)
    path = write_headpose_csv(tmp_path / "a.headpose.csv", angles)
    motion = read_headpose_csv(path)
    # Times are written with 6 decimals: the median row spacing is 120 fps to 4e-5.
    assert motion.angles.shape == (300, 3) and motion.source_fps == pytest.approx(120.0, rel=1e-4)
    assert motion.filled_frames == 0
    np.testing.assert_allclose(motion.angles, angles, atol=1e-4)
    table = pd.read_csv(path)
    assert list(table.columns) == ["time_s", "pitch_deg", "yaw_deg", "roll_deg", "face_found"]
    np.testing.assert_allclose(table["time_s"], np.arange(300) / 120.0, atol=5e-7)
    assert (table["face_found"] == 1).all()
    assert [p.name for p in tmp_path.iterdir()] == ["a.headpose.csv"]  # no temporary left


def test_headpose_csv_bytes_match_numpy_savetxt(tmp_path):
    """The simulated corpus wrote its CSV with np.savetxt, 4 decimals: the same bytes."""
    angles = _angles(50, seed=1)
    angles[3] = [-1e-7, 0.0, 2.5]  # signed zero after rounding, as printf writes it
    t = np.arange(len(angles)) / 120.0
    np.savetxt(
        tmp_path / "ref.csv",
        np.column_stack([t, angles, np.ones(len(angles))]),
        fmt=["%.6f", "%.4f", "%.4f", "%.4f", "%d"],
        delimiter=",",
        header="time_s,pitch_deg,yaw_deg,roll_deg,face_found",
        comments="",
    )
    write_headpose_csv(tmp_path / "ours.csv", angles, decimals=4)
    assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()


def test_word_tier_round_trip_and_praatio_bytes(tmp_path):
    words = [("hello", 0.1, 0.42), ("", 0.5, 0.5), ("world", 0.5, 0.93)]
    path = write_word_tier(tmp_path / "u.TextGrid", words, 1.2)
    assert read_word_tier(path) == [("hello", 0.1, 0.42), ("world", 0.5, 0.93)]
    grid = textgrid.Textgrid()
    grid.addTier(
        textgrid.IntervalTier("words", [(0.1, 0.42, "hello"), (0.5, 0.93, "world")], 0, 1.2)
    )
    grid.save(str(tmp_path / "ref.TextGrid"), format="long_textgrid", includeBlankSpaces=True)
    assert path.read_bytes() == (tmp_path / "ref.TextGrid").read_bytes()
    # A word past the given duration stretches the tier instead of failing.
    late = write_word_tier(tmp_path / "late.TextGrid", [("late", 0.5, 2.0)], 1.0)
    assert textgrid.openTextgrid(str(late), includeEmptyIntervals=False).maxTimestamp == 2.0


def test_word_tier_reader_refusals(tmp_path):
    (tmp_path / "junk.TextGrid").write_text("not a textgrid")
    with pytest.raises(BadInputError, match="unreadable TextGrid"):
        read_word_tier(tmp_path / "junk.TextGrid")
    path = write_word_tier(tmp_path / "u.TextGrid", [("hi", 0.0, 0.3)], 0.5, tier="phones")
    assert read_word_tier(path, "words") == [("hi", 0.0, 0.3)]  # the only interval tier
    blank = write_word_tier(tmp_path / "blank.TextGrid", [], 0.5)
    with pytest.raises(BadInputError, match="no words in tier 'words'"):
        read_word_tier(blank)


def test_speakers_round_trip_quotes_only_what_needs_it(tmp_path):
    rows = [
        {"name": "a", "speaker": "spk1", "session": "S1", "gender": "F", "emotion": "neu"},
        {"name": "b", "speaker": 'x, "y"', "session": "S2", "gender": None, "emotion": None},
    ]
    path = write_speakers(tmp_path / "speakers.csv", rows)
    lines = path.read_text().splitlines()
    assert lines == ["name,speaker,session,gender,emotion", "a,spk1,S1,F,neu", 'b,"x, ""y""",S2,,']
    assert read_speakers(path) == {
        "a": {"speaker": "spk1", "session": "S1", "gender": "F", "emotion": "neu"},
        "b": {"speaker": 'x, "y"', "session": "S2", "gender": None, "emotion": None},
    }


def test_safe_name():
    assert safe_name("espeak-en-us+f3") == "espeak-en-us+f3"
    assert safe_name("Ses01F_impro01_F000") == "Ses01F_impro01_F000"
    assert safe_name("a b/c:d\u00e9") == "a_b_c_d_"
