"""Utterances that are segments of long takes: audio and motion read from ``start_s`` to
``end_s`` equal whole files holding just that segment, through reading, feature extraction
and the manifest."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers.corpus_fixtures import (
    SR,
    harmonic,
    head_curves,
    vibrato,
    write_headpose_csv,
    write_wav,
)

from hmjax._util.errors import BadInputError
from hmjax.data.corpus import Corpus, Word
from hmjax.data.corpus.build import Candidate, build_corpus
from hmjax.data.features import extract_corpus
from hmjax.data.features.audio import read_wav
from hmjax.data.features.headmotion import load_head

FPS = 120
START_S, END_S = 1.5, 3.25  # on the 120 fps grid and the 16 kHz sample grid


@pytest.fixture(scope="module")
def take(tmp_path_factory):
    """A 5 s take (wav + 120 fps head CSV) and the files of its [1.5, 3.25) s segment alone."""
    root = tmp_path_factory.mktemp("take")
    x, _ = harmonic(vibrato(140.0, 0.05, 3.0), 5.0)
    angles = head_curves(5 * FPS, FPS) + np.linspace(0, 3, 5 * FPS)[:, None]
    write_wav(root / "take.wav", x)
    write_headpose_csv(root / "take.headpose.csv", angles, fps=FPS)
    cut = slice(int(START_S * SR), int(END_S * SR))
    frames = slice(int(START_S * FPS), int(END_S * FPS))
    write_wav(root / "alone.wav", x[cut])
    write_headpose_csv(root / "alone.headpose.csv", angles[frames], fps=FPS)
    return root


def _candidate(root: Path, name: str, **segment) -> Candidate:
    return Candidate(
        id=f"{name}-{segment.get('start_s', 0)}",
        speaker="s1",
        session="1",
        gender=None,
        emotion=None,
        wav_path=root / f"{name}.wav",
        transcript="one two",
        words=(Word("one", 0.2, 0.6), Word("two", 0.8, 1.4)),
        head_path=root / f"{name}.headpose.csv",
        head_format="csv",
        **segment,
    )


def test_reading_a_segment_equals_reading_the_cut_files(take):
    whole, _ = read_wav(take / "take.wav")
    part, rate = read_wav(take / "take.wav", start_s=START_S, end_s=END_S)
    assert rate == SR and np.array_equal(part, whole[int(START_S * SR) : int(END_S * SR)])
    alone = load_head(take / "alone.headpose.csv", "csv").angles
    segment = load_head(take / "take.headpose.csv", "csv", start_s=START_S, end_s=END_S).angles
    assert np.allclose(segment, alone, atol=1e-5)
    tail = load_head(take / "take.headpose.csv", "csv", start_s=4.0).angles
    assert tail.shape == (FPS, 3)


@pytest.mark.parametrize("start_s,end_s", [(6.0, None), (2.0, 1.0), (-1.0, 2.0)])
def test_a_segment_outside_the_files_is_a_bad_input_naming_the_file(take, start_s, end_s):
    with pytest.raises(BadInputError, match=r"take\.wav.*not inside the audio"):
        read_wav(take / "take.wav", start_s=start_s, end_s=end_s)
    with pytest.raises(BadInputError, match=r"take\.headpose\.csv.*not inside the motion"):
        load_head(take / "take.headpose.csv", "csv", start_s=start_s, end_s=end_s)


def test_segment_corpus_gives_the_features_of_the_cut_files(take, tmp_path):
    off_grid = START_S + 0.3 / FPS  # snapped to the frame grid by the build
    corpus = build_corpus(
        [
            _candidate(take, "take", start_s=off_grid, end_s=END_S),
            _candidate(take, "alone"),
            _candidate(take, "take", start_s=4.9, end_s=5.0),  # too short for F0: excluded
        ],
        [],
        root=take,
        layout="test",
        progress=False,
    )
    assert len(corpus) == 2 and len(corpus.excluded) == 1
    segment, alone = corpus
    assert segment.start_s == START_S and segment.end_s == END_S
    shift = off_grid - START_S  # the words keep their times in the take
    expected = tuple(Word(w, a + shift, b + shift) for w, a, b in alone.words)
    assert np.allclose(np.array([w[1:] for w in segment.words]), [w[1:] for w in expected])
    assert segment.num_frames == alone.num_frames == int((END_S - START_S) * FPS)
    assert np.allclose(segment.head, alone.head, atol=1e-5)
    feats = extract_corpus(corpus, cache_dir=tmp_path / "cache", num_workers=1, progress=False)
    a, b = feats.utterances
    assert np.allclose(a.speech, b.speech) and np.allclose(a.head, b.head, atol=1e-5)
    # The cache keeps segments of one take apart.
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 2
    again = extract_corpus(corpus, cache_dir=tmp_path / "cache", num_workers=1, progress=False)
    assert again.cache_hits == 2 and np.array_equal(again.utterances[0].speech, a.speech)


def test_manifest_keeps_segments_and_reads_version_1(take, tmp_path):
    corpus = build_corpus(
        [_candidate(take, "take", start_s=START_S, end_s=END_S)],
        [],
        root=take,
        layout="test",
        progress=False,
    )
    path = corpus.to_parquet(tmp_path / "manifest.parquet")
    back = Corpus.from_parquet(path)
    assert (back[0].start_s, back[0].end_s) == (START_S, END_S)
    assert np.array_equal(back[0].head, corpus[0].without_head().head)
    # A manifest of version 1 (no segment columns) reads as whole files.
    table = pq.read_table(path).drop_columns(["start_s", "end_s"])
    meta = json.loads(table.schema.metadata[b"hmjax"])
    meta["format"] = "hmjax.corpus_manifest/1"
    old = table.replace_schema_metadata({b"hmjax": json.dumps(meta).encode()})
    pq.write_table(old, tmp_path / "v1.parquet")
    v1 = Corpus.from_parquet(tmp_path / "v1.parquet")[0]
    assert (v1.start_s, v1.end_s) == (0.0, None)
    assert dataclasses.replace(v1, start_s=START_S, end_s=END_S).head.shape == (210, 3)


def test_a_long_motion_gap_excludes_only_the_segments_it_falls_in(tmp_path):
    angles = head_curves(5 * FPS, FPS)
    face = np.ones(5 * FPS, dtype=int)
    face[int(3.0 * FPS) : int(3.5 * FPS)] = 0  # 0.5 s without a face: beyond 0.25 s
    write_headpose_csv(tmp_path / "take.headpose.csv", angles, fps=FPS, face=face)
    with pytest.raises(BadInputError, match="motion gap too long"):
        load_head(tmp_path / "take.headpose.csv", "csv")  # the whole take
    before = load_head(tmp_path / "take.headpose.csv", "csv", start_s=0.5, end_s=2.9)
    # (the CSV writes times to 0.1 ms, so the rows are resampled: 0.01 degrees)
    assert np.allclose(before.angles, angles[60:348], atol=0.01) and before.filled_frames == 0
    with pytest.raises(BadInputError, match=r"0\.500 s of missing frames at 3\.000 s of the take"):
        load_head(tmp_path / "take.headpose.csv", "csv", start_s=2.5, end_s=4.5)
    # A short gap inside a segment is filled, as in a whole file.
    inside = load_head(tmp_path / "take.headpose.csv", "csv", start_s=3.4, end_s=4.5)
    assert inside.filled_frames == int(0.1 * FPS) and inside.gaps[: inside.filled_frames].all()
