"""Host-side data: file formats (the model file included), features, corpora,
videos, TTS voices, the parallel corpus, the simulated corpus."""
