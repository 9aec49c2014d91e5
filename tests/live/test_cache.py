"""Feature cache: hit, miss, invalidation by option or source, corrupt entries; workers."""

from __future__ import annotations

import os

import numpy as np
import pytest
from helpers.corpus_fixtures import harmonic, head_curves, write_headpose_csv, write_wav

from hmjax.data.corpus import load_folder
from hmjax.data.features import FeatureConfig, ProsodyConfig, extract_corpus, prosody, read_wav


def _corpus(root, n=3):
    for i in range(n):
        write_wav(root / f"u{i}.wav", harmonic(120.0 + 30 * i, 1.0, seed=i)[0])
        write_headpose_csv(root / f"u{i}.headpose.csv", head_curves(25, fps=25.0) + i)
    (root / "speakers.csv").write_text(
        "name,speaker,gender\n" + "".join(f"u{i},s{i % 2},{'FM'[i % 2]}\n" for i in range(n))
    )
    return load_folder(root, progress=False)


@pytest.fixture
def corpus(tmp_path):
    (tmp_path / "data").mkdir()
    return _corpus(tmp_path / "data")


def test_features_are_aligned_and_equal_to_direct_extraction(corpus):
    feats = extract_corpus(corpus, num_workers=1, progress=False)
    assert feats.ids == list(corpus.ids) and feats.excluded == []
    for utt, f in zip(corpus, feats, strict=True):
        assert f.speech.shape == (utt.num_frames, 6) and f.head.shape == (utt.num_frames, 3)
        np.testing.assert_array_equal(f.head, utt.head)
        waveform, sr = read_wav(utt.wav_path)
        direct = prosody(waveform, sr, num_frames=utt.num_frames)
        np.testing.assert_array_equal(f.speech, direct["speech"])
        np.testing.assert_array_equal(f.voiced, direct["voiced"])
        assert f.speaker == utt.speaker


def test_hit_miss_and_invalidation(corpus, tmp_path):
    cache = tmp_path / "cache"
    first = extract_corpus(corpus, cache_dir=cache, num_workers=1, progress=False)
    assert (first.cache_hits, first.cache_misses) == (0, 3)
    assert len(list(cache.glob("*.npz"))) == 3
    second = extract_corpus(corpus, cache_dir=cache, num_workers=1, progress=False)
    assert (second.cache_hits, second.cache_misses) == (3, 0)
    for a, b in zip(first, second, strict=True):
        for name in ("speech", "head", "voiced", "f0_hz", "intensity_db"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # Any feature option recomputes everything ...
    semis = FeatureConfig(prosody=ProsodyConfig(f0_unit="semitones"))
    third = extract_corpus(corpus, cache_dir=cache, num_workers=1, config=semis, progress=False)
    assert (third.cache_hits, third.cache_misses) == (0, 3)
    assert not np.allclose(third.speech[0][:, 0], first.speech[0][:, 0])
    assert len(list(cache.glob("*.npz"))) == 3  # entries are replaced, not piled up
    # ... a per-gender ceiling only that gender's utterances (u0, u2 are F).
    by_gender = FeatureConfig(pitch_ceiling_by_gender={"M": 300.0})
    extract_corpus(corpus, cache_dir=cache, num_workers=1, progress=False)
    fourth = extract_corpus(
        corpus, cache_dir=cache, config=by_gender, num_workers=1, progress=False
    )
    assert (fourth.cache_hits, fourth.cache_misses) == (2, 1)
    # A changed source file (mtime) recomputes that utterance only.
    wav = corpus["u1"].wav_path
    st = os.stat(wav)
    os.utime(wav, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    fifth = extract_corpus(corpus, cache_dir=cache, config=by_gender, num_workers=1, progress=False)
    assert (fifth.cache_hits, fifth.cache_misses) == (2, 1)


def test_corrupt_entry_is_recomputed_not_fatal(corpus, tmp_path):
    cache = tmp_path / "cache"
    ref = extract_corpus(corpus, cache_dir=cache, num_workers=1, progress=False)
    entries = sorted(cache.glob("*.npz"))
    entries[0].write_bytes(b"garbage, not a zip file")
    entries[1].write_bytes(entries[1].read_bytes()[:100])  # truncated
    again = extract_corpus(corpus, cache_dir=cache, num_workers=1, progress=False)
    assert again.excluded == [] and again.cache_corrupt == 2 and again.cache_hits == 1
    for a, b in zip(ref, again, strict=True):
        np.testing.assert_array_equal(a.speech, b.speech)
    healed = extract_corpus(corpus, cache_dir=cache, num_workers=1, progress=False)
    assert healed.cache_hits == 3
    # Entries hold arrays only: they load without pickle.
    with np.load(entries[0], allow_pickle=False) as data:
        assert data["speech"].dtype == np.float64 and data["voiced"].dtype == bool


def test_bad_utterance_is_reported_and_the_rest_goes_on(corpus, tmp_path):
    # The wav goes silent after the corpus was built: extraction reports it by file.
    write_wav(corpus["u1"].wav_path, np.zeros(16000))
    feats = extract_corpus(corpus, cache_dir=tmp_path / "c", num_workers=1, progress=False)
    assert feats.ids == ["u0", "u2"]
    ((item, reason),) = feats.excluded
    assert item == "u1" and "all zeros" in reason and "u1.wav" in reason


@pytest.mark.slow
def test_worker_processes_give_the_same_features(corpus, tmp_path):
    serial = extract_corpus(corpus, num_workers=1, progress=False)
    parallel = extract_corpus(corpus, cache_dir=tmp_path / "c", num_workers=2, progress=False)
    assert parallel.ids == serial.ids and parallel.cache_misses == 3
    for a, b in zip(serial, parallel, strict=True):
        np.testing.assert_array_equal(a.speech, b.speech)
        np.testing.assert_array_equal(a.head, b.head)
