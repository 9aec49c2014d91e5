"""Corpus records and readers.

::

    corpus = hmjax.corpus.load_iemocap(root, sessions=None, **options)   # IEMOCAP release
    corpus = hmjax.corpus.load_folder(root, **options)   # NAME.wav + NAME.headpose.csv/.bvh
    corpus = hmjax.corpus.load_corpus(root, layout="auto", **options)   # either, detected
    for utt in corpus:     # Utterance: id, speaker, session, gender, emotion, wav_path,
        utt.head           #   transcript, words, head -> (T, 3) deg at 120 fps (pitch, yaw, roll)
    len(corpus); corpus.excluded    # [(utterance_or_file, reason)], nothing dropped silently
    print(corpus.summary())         # kept / excluded, by reason, one line per exclusion
    corpus.to_parquet("manifest.parquet"); Corpus.from_parquet("manifest.parquet")
"""

from hmjax.corpus.folder import load_folder
from hmjax.corpus.iemocap import load_iemocap, read_wdseg
from hmjax.corpus.load import detect_layout, load_corpus
from hmjax.corpus.records import Corpus, Exclusion, Utterance, Word

__all__ = [
    "Corpus",
    "Exclusion",
    "Utterance",
    "Word",
    "detect_layout",
    "load_corpus",
    "load_folder",
    "load_iemocap",
    "read_wdseg",
]
