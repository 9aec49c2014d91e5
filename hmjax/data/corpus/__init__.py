"""Corpus records and readers.

::

    corpus = hmjax.data.corpus.load_iemocap(root, sessions=None, **options)   # IEMOCAP release
    corpus = hmjax.data.corpus.load_folder(root, **options)   # NAME.wav + NAME.headpose.csv/.bvh
    corpus = hmjax.data.corpus.load_beat(root, **options)     # BEAT v0.2.1 (BVH, TextGrid)
    corpus = hmjax.data.corpus.load_beat2(root, **options)    # BEAT2 (SMPL-X .npz, TextGrid)
    corpus = hmjax.data.corpus.load_genea(root, **options)    # GENEA 2023/2022 (BVH, tsv)
    corpus = hmjax.data.corpus.load_zeggs(root, **options)    # ZEGGS clean (BVH, user words)
    corpus = hmjax.data.corpus.load_corpus(root, layout="auto", **options)   # any, detected
    for utt in corpus:     # Utterance: id, speaker, session, gender, emotion, wav_path,
        utt.head           #   transcript, words, head -> (T, 3) deg at 120 fps (pitch, yaw, roll)
    len(corpus); corpus.excluded    # [(utterance_or_file, reason)], nothing dropped silently
    print(corpus.summary())         # kept / excluded, by reason, one line per exclusion
    corpus.to_parquet("manifest.parquet"); Corpus.from_parquet("manifest.parquet")

Full-body takes are split into utterances at the pauses of their words
(:func:`split_take`); an utterance is then ``[start_s, end_s)`` of its take's files.
"""

from hmjax.data.corpus.beat import load_beat
from hmjax.data.corpus.beat2 import load_beat2
from hmjax.data.corpus.folder import load_folder
from hmjax.data.corpus.genea import load_genea
from hmjax.data.corpus.iemocap import load_iemocap, read_wdseg
from hmjax.data.corpus.load import LAYOUTS, detect_layout, load_corpus
from hmjax.data.corpus.records import Corpus, Exclusion, Utterance, Word
from hmjax.data.corpus.takes import Segment, SkippedWords, SplitRule, TakeSplit, split_take
from hmjax.data.corpus.zeggs import load_zeggs

__all__ = [
    "LAYOUTS",
    "Corpus",
    "Exclusion",
    "Segment",
    "SkippedWords",
    "SplitRule",
    "TakeSplit",
    "Utterance",
    "Word",
    "detect_layout",
    "load_beat",
    "load_beat2",
    "load_corpus",
    "load_folder",
    "load_genea",
    "load_iemocap",
    "load_zeggs",
    "read_wdseg",
    "split_take",
]
