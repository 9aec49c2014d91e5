"""Host-side feature extraction (numpy, never traced by JAX).

Speech (Sec. 3.2, Sadoughi & Busso 2016)::

    out = hmjax.data.features.prosody(waveform, sample_rate, num_frames=None, fps=120.0,
                                 **praat_options)
    out["speech"]        # (T, 6) [F0, I, dF0, dI, ddF0, ddI]; frame t is t / 120 s
    out["voiced"]        # (T,) bool, Praat's voicing decision (not a model feature)
    out["f0_hz"], out["intensity_db"]   # (T,) the interpolated F0 and the intensity

Head motion: :func:`read_iemocap_head`, :func:`read_bvh`, :func:`read_headpose_csv` give
(T, 3) degrees (pitch, yaw, roll) on the same 120 fps grid, short gaps interpolated.

A whole corpus, in parallel processes, cached on disk::

    feats = hmjax.data.features.extract_corpus(corpus, cache_dir="cache/", num_workers=None)
    feats.speech[i], feats.head[i]   # (T_i, 6) and (T_i, 3), aligned frame by frame
    feats.utterances[i].speaker      # also id, session, gender, emotion, voiced, f0_hz
    feats.excluded                   # [(utterance_or_file, reason)], corpus report included

Normalisation, fitted on training folds only and stored as JSON with the model::

    norm = fit_speaker_normaliser(train_speech, train_speakers)     # Sec. 3.2
    z = norm.apply(speech, speaker); norm.to_dict() / SpeechNormaliser.from_dict(d)
    syn = fit_synthetic_normaliser(tts_speech, voices, norm, neutral_speech, neutral_spk)
    syn = fit_parallel_normaliser(tts_speech, voices, speech, speakers, emotions)  # corpus-wide

Worker processes (:func:`hmjax._util.workers.parallel_map`) run the corpus-wide steps.
"""

from hmjax._util.errors import BadInputError, Exclusion
from hmjax.data.features.audio import audio_info, read_wav
from hmjax.data.features.extract import (
    CorpusFeatures,
    FeatureConfig,
    UtteranceFeatures,
    extract_corpus,
    utterance_features,
)
from hmjax.data.features.headmotion import (
    HEAD_ANGLES,
    HeadMotion,
    fill_gaps,
    load_head,
    read_bvh,
    read_headpose_csv,
    read_iemocap_head,
)
from hmjax.data.features.normalise import (
    SpeechNormaliser,
    fit_parallel_normaliser,
    fit_speaker_normaliser,
    fit_synthetic_normaliser,
)
from hmjax.data.features.prosody import (
    SPEECH_FEATURES,
    ProsodyConfig,
    frame_count,
    frame_times,
    prosody,
)

__all__ = [
    "HEAD_ANGLES",
    "SPEECH_FEATURES",
    "BadInputError",
    "CorpusFeatures",
    "Exclusion",
    "FeatureConfig",
    "HeadMotion",
    "ProsodyConfig",
    "SpeechNormaliser",
    "UtteranceFeatures",
    "audio_info",
    "extract_corpus",
    "fill_gaps",
    "fit_parallel_normaliser",
    "fit_speaker_normaliser",
    "fit_synthetic_normaliser",
    "frame_count",
    "frame_times",
    "load_head",
    "prosody",
    "read_bvh",
    "read_headpose_csv",
    "read_iemocap_head",
    "read_wav",
    "utterance_features",
]
