"""The jDBN model in JAX: parameters, emissions, batching, inference, EM, MAP
adaptation, LBG initialisation, decoding, synthesis, gradient fitting."""
