"""Real speech and real head motion end to end: features -> jDBN -> synthesis -> model file."""

from pathlib import Path

import jax
import numpy as np
import pytest

import hmjax
from hmjax.data.corpus import load_folder
from hmjax.data.features import SpeechNormaliser, extract_corpus, fit_speaker_normaliser

CLIPS = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real-clips"
pytestmark = pytest.mark.skipif(
    not CLIPS.is_dir(), reason=f"real clips not found at {CLIPS} (only in the project workspace)"
)


@pytest.mark.slow
def test_train_synthesize_save_load_on_real_clips(tmp_path):
    corpus = load_folder(CLIPS, progress=False)
    feats = extract_corpus(corpus, cache_dir=tmp_path / "cache", num_workers=1, progress=False)
    assert len(feats.speech) == 14 and not feats.excluded
    norm = fit_speaker_normaliser(feats.speech, feats.speakers)
    speech = [norm.apply(s, spk) for s, spk in zip(feats.speech, feats.speakers, strict=True)]
    head = feats.head
    params = hmjax.init_lbg(jax.random.key(0), speech, head, 8)
    params, info = hmjax.fit(params, speech, head, 8)
    assert np.all(np.diff(info.log_likelihoods) > -1e-5 * np.abs(info.log_likelihoods[1:]))
    assert info.num_frames == sum(len(s) for s in speech)

    synth = hmjax.synthesize(params, speech)
    for s, h in zip(synth, head, strict=True):
        assert s.shape == h.shape and np.all(np.isfinite(s))
        # MMSE output is a convex combination of head means: inside their range.
        lo, hi = np.asarray(params.head_means).min(0), np.asarray(params.head_means).max(0)
        assert np.all(s >= lo - 1e-3) and np.all(s <= hi + 1e-3)
    smooth = hmjax.synthesize(params, speech, smooth_hz=4.0)
    assert (
        np.abs(np.diff(smooth[0], 2, axis=0)).mean() < np.abs(np.diff(synth[0], 2, axis=0)).mean()
    )

    path = hmjax.save(tmp_path / "real.npz", params, {"normalization": norm.to_dict()})
    loaded, meta = hmjax.load(path)
    norm2 = SpeechNormaliser.from_dict(meta["normalization"])
    again = [norm2.apply(s, spk) for s, spk in zip(feats.speech, feats.speakers, strict=True)]
    np.testing.assert_allclose(
        hmjax.synthesize(loaded, again)[3],
        hmjax.synthesize(params, speech)[3],
        rtol=1e-5,
        atol=1e-5,
    )
