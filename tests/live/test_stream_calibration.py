"""Expressiveness 1.0 on a default model: the training corpus' head amplitude, measured on a
held-out SIMULATED corpus (another seed) spoken by the model's voice."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.optional_tools import require_tts_wheels

require_tts_wheels()

from hmjax.data.features import SpeechNormaliser  # noqa: E402
from hmjax.data.simulated import generate_demo_corpus  # noqa: E402
from hmjax.data.tts.voices import resolve_voice  # noqa: E402
from hmjax.jdbn.synthesis import synthesize  # noqa: E402
from hmjax.live.agent.calibration import offline_gain, training_data  # noqa: E402
from hmjax.live.agent.defaults import default_model  # noqa: E402
from hmjax.live.agent.model import load_speak_model  # noqa: E402
from hmjax.live.stream import HeadMotionStream, MotionPipeline  # noqa: E402
from hmjax.protocol import load_feature_set  # noqa: E402


@pytest.mark.slow
def test_expressiveness_one_gives_the_corpus_amplitude_on_held_out_speech(tmp_path):
    voice = resolve_voice("female")
    path = default_model(voice, minutes=1.5, root=tmp_path / "cache", progress=False, log=print)
    model = load_speak_model(path)
    stream = HeadMotionStream(model, lag_s=0.2)
    assert stream.calibrated and path.with_name(path.name + ".gains.json").is_file()
    assert np.all(stream.gain > 1.2)  # MMSE shrinks the motion; the gain undoes it
    again = HeadMotionStream(model, lag_s=0.2)  # read back from the gains file
    np.testing.assert_array_equal(again.gain, stream.gain)
    target = np.concatenate(training_data(model)[1]).std(0)

    held_out = tmp_path / "held-out"
    generate_demo_corpus(held_out, 1.0, 11, parallel_voices=(voice.name,), progress=False)
    fs = load_feature_set(held_out, held_out / "parallel", voices=[voice.folder], progress=False)
    norm = SpeechNormaliser.from_dict(model.metadata["normalization"])
    speech = [norm.apply(s, voice.folder) for s in fs.synthetic[voice.folder] if s is not None]
    assert len(speech) >= 8

    def ratio(frames):
        return np.concatenate(frames).std(0) / target

    streamed = []
    for x in speech:
        p = MotionPipeline(model.params, stream.lag_frames, 4.0, stream.filter_delay_frames)
        raw = np.concatenate([p.push(x), p.flush()])
        streamed.append(stream.neutral + stream.gain * (raw - stream.neutral))
    assert np.all(np.abs(ratio(streamed) - 1) < 0.10), ratio(streamed)
    gain = offline_gain(model, 4.0)
    offline = synthesize(model.params, speech, smooth_hz=4.0, gain=gain)
    assert np.all(np.abs(ratio(offline) - 1) < 0.10), ratio(offline)
    raw = synthesize(model.params, speech, smooth_hz=4.0)
    assert np.all(ratio(raw) < 0.8)  # uncalibrated MMSE is clearly smaller
