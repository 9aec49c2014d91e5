"""Host-side feature extraction (numpy, never traced)."""
