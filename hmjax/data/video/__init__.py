"""Corpora from talking-head video: videos in, a folder corpus out (``hmjax corpus from-video``).

:func:`build_corpus` decodes each video (:mod:`hmjax.data.features.video`), tracks the head
(:mod:`hmjax.data.features.facetrack`), checks the track (:mod:`hmjax.data.video.quality`), times
the words (:mod:`hmjax.data.video.transcribe`), cuts utterances at pauses and writes the layout
:func:`hmjax.data.corpus.load_folder` reads (:mod:`hmjax.data.video.build`).
"""

from hmjax.data.video.build import VIDEO_SUFFIXES, build_corpus, find_videos
from hmjax.data.video.quality import QualityLimits, Stretch, TrackQuality, assess_track
from hmjax.data.video.records import FileReport, UtteranceRecord, VideoCorpusReport
from hmjax.data.video.smooth import lowpass_angles

__all__ = [
    "VIDEO_SUFFIXES",
    "FileReport",
    "QualityLimits",
    "Stretch",
    "TrackQuality",
    "UtteranceRecord",
    "VideoCorpusReport",
    "assess_track",
    "build_corpus",
    "find_videos",
    "lowpass_angles",
]
