"""The time-aligned parallel corpus (Sec. 4.1): PSOLA word alignment, silence fill, builder.

Public entry points::

    align(waveform, sample_rate, words, target_words, target_duration_s)
        -> (aligned waveform, AlignmentReport)
    fill_silence(waveform, sample_rate, reference=None) -> waveform
    force_align(waveform, sample_rate, transcript) -> [(word, start_s, end_s)]
    build_parallel_corpus(...)  # in hmjax.data.parallel.builder (imports the corpus readers)
"""

from hmjax.data.parallel.forced import force_align
from hmjax.data.parallel.psola import AlignmentError, AlignmentReport, align, resample
from hmjax.data.parallel.silence import fill_silence

__all__ = [
    "AlignmentError",
    "AlignmentReport",
    "align",
    "fill_silence",
    "force_align",
    "resample",
]
